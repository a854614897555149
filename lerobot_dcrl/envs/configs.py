"""LeRobot env types of this plugin: ``--env.type=dcrl_metaworld`` and ``--env.type=dcrl_maze``.

``create_envs`` returns LeRobot's ``{group: {task_id: VectorEnv}}``: one group per item of ``--env.task``
(for Meta-World a task, a difficulty group, ``fold<k>`` or ``fold<k>-train``; for the mazes a map, ``train``
or ``test``), one vector env of ``n_envs`` copies per task. Async vector envs are created lazily (LeRobot's
``_LazyAsyncVectorEnv``: only the task being evaluated has worker processes) and every sub-env freezes after
its episode ends (LeRobot's ``FreezeAfterEpisodeEnd``), as LeRobot's own Meta-World integration does.
"""

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_dcrl.envs import metaworld_tasks
from lerobot_dcrl.envs.maze import generator as maze_generator

MAX_DEMOS = 5  # the paper's collections hold 1 to 5 demonstrations
VectorEnvs = dict[str, dict[int, gym.vector.VectorEnv]]


def _features(action_dim: int, state_dim: int) -> dict[str, PolicyFeature]:
    return {
        "action": PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,)),
        "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(state_dim,)),
    }


def _features_map() -> dict[str, str]:
    return {"action": ACTION, "agent_pos": OBS_STATE}


@EnvConfig.register_subclass("dcrl_metaworld")
@dataclass
class DcrlMetaworldEnvConfig(EnvConfig):
    """Meta-World v3, state observations, the paper's modified reward, demonstrations in the observation.

    ``task``: comma-separated task names, LeRobot difficulty groups, ``all``, ``fold<k>``, ``fold<k>-train``.
    ``n_demos`` (0-5) demonstrations of the current task are sampled from the LeRobot dataset
    ``demo_repo_id`` at ``demo_root`` at every reset. Left unset, the observation carries no demonstration key,
    and a ``dcrl`` policy trained with demonstrations refuses it (name ``--env.n_demos``; ``0`` evaluates it
    with none on purpose, see ``lerobot_dcrl.demos.source``); ``demo_dropout`` removes that fraction of each one's steps
    (the paper's demonstration-dropout test, e.g. 0.33 or 0.66; 0 by default). ``demo_task_shift=s`` (not 0)
    gives the env of the i-th task of ``task`` demonstrations of the (i + s)-th (cyclically): demonstrations of
    another task of the same split, the control that shows whether a policy reads the task from them.
    ``render_frames=False`` makes ``render()`` return
    black frames: lerobot-eval records videos of up to 10 episodes per task, and software (OSMesa)
    rendering costs ~150 ms a frame.
    """

    task: str = "fold1"
    fps: int = 80
    episode_length: int = 500
    n_demos: int | None = None  # None: no demonstration key (a dcrl policy with max_demos > 0 refuses)
    demo_repo_id: str = "local/dcrl_metaworld"
    demo_root: str | None = None
    demo_max_len: int = 500
    demo_dropout: float = 0.0
    demo_task_shift: int = 0
    render_frames: bool = True
    render_size: int = 256
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: _features(metaworld_tasks.ACTION_DIM, metaworld_tasks.FULL_STATE_DIM)
    )
    features_map: dict[str, str] = field(default_factory=_features_map)

    def __post_init__(self):
        metaworld_tasks.resolve_task_groups(self.task)  # unknown names and bad folds fail here, clearly
        check_n_demos(self.n_demos, self.demo_root)
        demo_task_of(self)

    @property
    def gym_kwargs(self) -> dict:
        return {**episode_kwargs(self), "render_frames": self.render_frames, "render_size": self.render_size}

    def task_groups(self) -> dict[str, list[str]]:
        return metaworld_tasks.resolve_task_groups(self.task)

    def task_description(self, task: str) -> str:
        return metaworld_tasks.task_description(task)

    def env_factory(self, **overrides) -> Callable[..., gym.Env]:
        """``factory(task=...)`` builds one env of this config (``overrides`` replace its gym kwargs)."""
        from lerobot_dcrl.envs.metaworld_env import DcrlMetaworldEnv

        return partial(DcrlMetaworldEnv, **{**self.gym_kwargs, **overrides})

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> VectorEnvs:
        return create_task_envs(self, n_envs, use_async_envs)


@EnvConfig.register_subclass("dcrl_maze")
@dataclass
class DcrlMazeEnvConfig(EnvConfig):
    """The navigation benchmark: 60 VizDoom mazes (MAP01-50 train, MAP51-60 test), 7-dim states, 4 actions.

    ``task``: comma-separated maps (``MAP51``), ``train``, ``test`` or ``all``. Demonstrations as for
    ``dcrl_metaworld`` (``n_demos`` 0-5 from ``demo_root``; ``demo_task_shift``: another maze's). ``render()``
    draws the maze from above.
    """

    task: str = "test"
    fps: int = 8  # 35 Doom tics per second / 4 tics per action
    episode_length: int = 300
    tics_per_action: int = 4
    n_demos: int | None = None  # None: no demonstration key (a dcrl policy with max_demos > 0 refuses)
    demo_repo_id: str = "local/dcrl_maze"
    demo_root: str | None = None
    demo_max_len: int = 300
    demo_dropout: float = 0.0
    demo_task_shift: int = 0
    render_size: int = 256
    features: dict[str, PolicyFeature] = field(default_factory=lambda: _features(1, 7))
    features_map: dict[str, str] = field(default_factory=_features_map)

    def __post_init__(self):
        maze_generator.resolve_map_groups(self.task)
        check_n_demos(self.n_demos, self.demo_root)
        demo_task_of(self)

    @property
    def gym_kwargs(self) -> dict:
        return {
            **episode_kwargs(self),
            "tics_per_action": self.tics_per_action,
            "render_size": self.render_size,
        }

    def task_groups(self) -> dict[str, list[str]]:
        return maze_generator.resolve_map_groups(self.task)

    def task_description(self, task: str) -> str:
        from lerobot_dcrl.envs.maze.maze_env import task_description

        return task_description(task)

    def env_factory(self, **overrides) -> Callable[..., gym.Env]:
        """``factory(task=...)`` builds one env of this config (``overrides`` replace its gym kwargs)."""
        from lerobot_dcrl.envs.maze.maze_env import DcrlMazeEnv

        return partial(DcrlMazeEnv, **{**self.gym_kwargs, **overrides})

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> VectorEnvs:
        return create_task_envs(self, n_envs, use_async_envs)


def episode_kwargs(config) -> dict:
    """The env arguments both env types share: demonstrations and the time limit."""
    return {
        "n_demos": config.n_demos,
        "demo_repo_id": config.demo_repo_id,
        "demo_root": config.demo_root,
        "demo_max_len": config.demo_max_len,
        "demo_dropout": config.demo_dropout,
        "max_episode_steps": config.episode_length,
    }


def check_n_demos(n_demos: int | None, demo_root: str | None) -> None:
    if n_demos is None:
        return
    if not 0 <= n_demos <= MAX_DEMOS:
        raise ValueError(f"n_demos must be between 0 and {MAX_DEMOS}, got {n_demos}")
    if n_demos > 0 and not demo_root:
        raise ValueError("n_demos > 0 needs a demonstration dataset: pass --env.demo_root=<dataset dir>")


def demo_task_of(config) -> dict[str, str]:
    """Each task of ``config.task`` -> the task its demonstrations come from: itself, or with
    ``demo_task_shift=s`` the task s places further in the split (the `other` control)."""
    tasks = task_names(config)
    shift = config.demo_task_shift
    if shift == 0:
        return {t: t for t in tasks}
    if len(tasks) < 2:
        raise ValueError(
            f"demo_task_shift={shift} draws demonstrations of another task of the split, but {config.task!r} "
            "has one task only"
        )
    if shift % len(tasks) == 0:
        raise ValueError(f"demo_task_shift={shift} is a multiple of the split's {len(tasks)} tasks: no shift")
    return {t: tasks[(i + shift) % len(tasks)] for i, t in enumerate(tasks)}


def create_task_envs(config, n_envs: int, use_async_envs: bool) -> VectorEnvs:
    """What ``lerobot-eval`` asks of an env type: a vector env per task of ``config.task``."""
    groups = config.task_groups()
    demo_tasks = demo_task_of(config)
    check_demonstrations(list(dict.fromkeys(demo_tasks.values())), config, config.n_demos)
    make_env = config.env_factory()
    if config.demo_task_shift:
        make_env = partial(_with_demo_task, make_env, demo_tasks)
    return build_vector_envs(groups, make_env, n_envs, use_async_envs)


def _with_demo_task(make_env: Callable[..., gym.Env], demo_tasks: dict[str, str], task: str) -> gym.Env:
    return make_env(task=task, demo_task=demo_tasks[task])


def task_names(config) -> list[str]:
    """The distinct tasks of ``config.task``, in order."""
    return list(dict.fromkeys(t for tasks in config.task_groups().values() for t in tasks))


def check_demonstrations(tasks: list[str], config, n_demos: int) -> None:
    """Fail before any worker starts if a task has fewer than ``n_demos`` demonstrations in the config's
    dataset (``demo_repo_id`` at ``demo_root``)."""
    if not n_demos:
        return
    from lerobot_dcrl.demos.dataset import demonstration_dim, episodes_by_task
    from lerobot_dcrl.demos.source import check_enough_demonstrations

    demonstration_dim(config.demo_root, config.features["agent_pos"].shape[0])  # the benchmark's dataset?

    by_task = episodes_by_task(config.demo_repo_id, config.demo_root)
    for task in tasks:
        check_enough_demonstrations(task, len(by_task.get(config.task_description(task), [])), n_demos)


def build_vector_envs(
    groups: dict[str, list[str]], make_env: Callable[..., gym.Env], n_envs: int, use_async_envs: bool
) -> VectorEnvs:
    """One vector env of ``n_envs`` copies of ``make_env(task=...)`` per task, grouped as LeRobot expects."""
    from lerobot.envs.utils import _LazyAsyncVectorEnv, freeze_after_episode_end

    envs: VectorEnvs = {}
    for group, tasks in groups.items():
        envs[group] = {}
        for task_id, task in enumerate(tasks):
            factories = [partial(make_env, task=task) for _ in range(n_envs)]
            if use_async_envs and n_envs > 1:
                envs[group][task_id] = _LazyAsyncVectorEnv(factories)
            else:
                envs[group][task_id] = gym.vector.SyncVectorEnv(
                    [freeze_after_episode_end(f) for f in factories],
                    autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP,
                )
    return envs
