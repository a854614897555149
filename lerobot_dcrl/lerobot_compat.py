"""The one home of every LeRobot name that moved between the versions the plugin supports (0.6.1 and 0.7.x).

Everything else imports what moved from here, never with its own ``try/except ImportError``. A name that 0.7
removed without a public replacement has a small equivalent of ours here (or in the module named beside it),
used on both versions, so the two stacks run the same code.

=====================================  ==========================================  ================================
what                                   LeRobot 0.6.1                               LeRobot 0.7.x
=====================================  ==========================================  ================================
Meta-World's task table                ``lerobot/envs/metaworld_config.json``      ``lerobot/sim/integrations/...``
experiment tracking config             ``configs.default.WandBConfig``             ``configs.default.TrackioConfig``
its logger                             ``common.wandb_utils.WandBLogger``          ``common.trackio_utils.TrackioLogger``
how make_env builds a plugin's envs    the config's ``create_envs``                ``sim_settings()`` + an integration
lazy async vector envs                 ``envs.utils._LazyAsyncVectorEnv``          ``sim.LocalVectorEnv`` (LeRobot's)
freeze a finished sub-env              ``envs.utils.FreezeAfterEpisodeEnd``        not needed (``LocalVectorEnv``)
RL training state                      ``common.train_utils.*_training_state``     (ours: ``rl.checkpoint``, both)
=====================================  ==========================================  ================================

The RL stage's sub-envs freeze with our own ``lerobot_dcrl.envs.freeze`` on both versions; the 0.7 simulator
integration is ``lerobot_dcrl.envs.integration``.
"""

from functools import cache
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from packaging.version import Version

try:
    LEROBOT_VERSION: Version | None = Version(version("lerobot"))
except PackageNotFoundError:  # tools/gpu_train_dcbc.py (the GPU path) runs where LeRobot is not installed
    LEROBOT_VERSION = None
LEROBOT_07 = LEROBOT_VERSION is not None and Version("0.7") <= LEROBOT_VERSION


@cache
def metaworld_task_table_path() -> Path:
    """LeRobot's Meta-World task table (``TASK_DESCRIPTIONS``, ``TASK_POLICY_MAPPING``), read as JSON."""
    import lerobot

    root = Path(lerobot.__file__).parent
    path = root / ("sim/integrations" if LEROBOT_07 else "envs") / "metaworld_config.json"
    if not path.is_file():
        raise FileNotFoundError(f"LeRobot {LEROBOT_VERSION} has no Meta-World task table at {path}")
    return path


# -- experiment tracking: LeRobot 0.7 logs with Trackio (--trackio.*), 0.6.1 with W&B (--wandb.*) ------------
TRACKER = "trackio" if LEROBOT_07 else "wandb"  # the name of lerobot-train's tracking section and flags


def tracking_off_flags() -> list[str]:
    """What turns lerobot-train's tracking off (Trackio is ON by default in 0.7)."""
    return [f"--{TRACKER}.enable=false"]


def tracking_config(cfg):
    """A run config's tracking section (``cfg.trackio`` or ``cfg.wandb``)."""
    return getattr(cfg, TRACKER)


# -- envs: LeRobot 0.7 builds them through a simulator integration; 0.6.1 through the config's create_envs --------
# (0.7's LocalVectorEnv starts a task's workers when it first runs and never steps a finished env: it needs
# neither of 0.6.1's LazyAsyncVectorEnv and lerobot_freeze_after_episode_end.)


def __getattr__(name: str):
    """The moved LeRobot classes, imported when first asked for (so that importing this module needs LeRobot's
    metadata only, not LeRobot: the GPU path imports the library without it)."""
    if name == "TrackingConfig":
        from lerobot.configs import default

        return default.TrackioConfig if LEROBOT_07 else default.WandBConfig
    if name in ("LazyAsyncVectorEnv", "lerobot_freeze_after_episode_end") and not LEROBOT_07:
        from lerobot.envs import utils

        return utils._LazyAsyncVectorEnv if name == "LazyAsyncVectorEnv" else utils.freeze_after_episode_end
    raise AttributeError(f"module {__name__!r} has no attribute {name!r} (on LeRobot {LEROBOT_VERSION})")
