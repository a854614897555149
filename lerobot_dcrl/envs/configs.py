"""LeRobot env types of this plugin: ``--env.type=dcrl_metaworld``.

``create_envs`` returns LeRobot's ``{group: {task_id: VectorEnv}}``: one group per item of ``--env.task``
(a task, a difficulty group, ``fold<k>`` or ``fold<k>-train``), one vector env of ``n_envs`` copies per task.
Async vector envs are created lazily (LeRobot's ``_LazyAsyncVectorEnv``: only the task being evaluated has
worker processes) and every sub-env freezes after its episode ends (LeRobot's ``FreezeAfterEpisodeEnd``),
as LeRobot's own Meta-World integration does.
"""

from dataclasses import dataclass, field
from functools import partial

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_dcrl.envs import metaworld_tasks

MAX_DEMOS = 5  # the paper's collections hold 1 to 5 demonstrations


@EnvConfig.register_subclass("dcrl_metaworld")
@dataclass
class DcrlMetaworldEnvConfig(EnvConfig):
    """Meta-World v3, state observations, the paper's modified reward, demonstrations in the observation.

    ``task``: comma-separated task names, LeRobot difficulty groups, ``all``, ``fold<k>``, ``fold<k>-train``.
    ``n_demos`` (0-5) demonstrations of the current task are sampled from the LeRobot dataset
    ``demo_repo_id`` at ``demo_root`` at every reset. ``render_frames=False`` makes ``render()`` return
    black frames: lerobot-eval records videos of up to 10 episodes per task, and software (OSMesa)
    rendering costs ~150 ms a frame.
    """

    task: str = "fold1"
    fps: int = 80
    episode_length: int = 500
    n_demos: int = 0
    demo_repo_id: str = "local/dcrl_metaworld"
    demo_root: str | None = None
    demo_max_len: int = 500
    render_frames: bool = True
    render_size: int = 256
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            "action": PolicyFeature(type=FeatureType.ACTION, shape=(metaworld_tasks.ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(metaworld_tasks.FULL_STATE_DIM,)),
        }
    )
    features_map: dict[str, str] = field(default_factory=lambda: {"action": ACTION, "agent_pos": OBS_STATE})

    def __post_init__(self):
        metaworld_tasks.resolve_task_groups(self.task)  # unknown names and bad folds fail here, clearly
        if not 0 <= self.n_demos <= MAX_DEMOS:
            raise ValueError(f"n_demos must be between 0 and {MAX_DEMOS}, got {self.n_demos}")
        if self.n_demos > 0 and not self.demo_root:
            raise ValueError("n_demos > 0 needs a demonstration dataset: pass --env.demo_root=<dataset dir>")

    @property
    def gym_kwargs(self) -> dict:
        return {
            "n_demos": self.n_demos,
            "demo_repo_id": self.demo_repo_id,
            "demo_root": self.demo_root,
            "demo_max_len": self.demo_max_len,
            "max_episode_steps": self.episode_length,
            "render_frames": self.render_frames,
            "render_size": self.render_size,
        }

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        from lerobot.envs.utils import _LazyAsyncVectorEnv, freeze_after_episode_end

        from lerobot_dcrl.envs.metaworld_env import DcrlMetaworldEnv

        groups = metaworld_tasks.resolve_task_groups(self.task)
        self._check_demonstrations(groups)
        envs: dict[str, dict[int, gym.vector.VectorEnv]] = {}
        for group, tasks in groups.items():
            envs[group] = {}
            for task_id, task in enumerate(tasks):
                factories = [partial(DcrlMetaworldEnv, task=task, **self.gym_kwargs) for _ in range(n_envs)]
                if use_async_envs and n_envs > 1:
                    envs[group][task_id] = _LazyAsyncVectorEnv(factories)
                else:
                    envs[group][task_id] = gym.vector.SyncVectorEnv(
                        [freeze_after_episode_end(f) for f in factories],
                        autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP,
                    )
        return envs

    def _check_demonstrations(self, groups: dict[str, list[str]]) -> None:
        """Fail before any worker starts if a task has fewer than ``n_demos`` demonstrations."""
        if self.n_demos == 0:
            return
        from lerobot_dcrl.demos.dataset import episodes_by_task
        from lerobot_dcrl.demos.source import check_enough_demonstrations

        by_task = episodes_by_task(self.demo_repo_id, self.demo_root)
        for task in {t for tasks in groups.values() for t in tasks}:
            n_available = len(by_task.get(metaworld_tasks.task_description(task), []))
            check_enough_demonstrations(task, n_available, self.n_demos)
