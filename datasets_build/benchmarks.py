"""What the exporter and the experts add to each benchmark of the registry (``lerobot_dcrl.envs.benchmarks``).

``metaworld``: experts ``scripted``/``ppo``, plus Meta-World's original reward as a dataset column. ``maze``:
experts ``planner``/``ppo``; the PPO experts read the planner's next waypoint. The exporter's default expert is
``ppo`` for both; the ``teacher`` (scripted or planner) is what a PPO expert clones in its warm start.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from datasets_build.expert_inputs import maze_waypoint_input
from lerobot_dcrl.envs.benchmarks import MAZE, METAWORLD, Benchmark


def _scalar(dtype: str) -> dict:
    return {"dtype": dtype, "shape": (1,), "names": None}


@dataclass(frozen=True)
class Demonstrators:
    benchmark: Benchmark  # the registry's entry: tasks, env, dataset defaults
    default_tasks: str  # what the exporter exports without --tasks
    teacher: str  # the scripted/planner expert a PPO expert is warm-started from
    expert_kinds: tuple[str, ...]
    info_columns: dict[str, str] = field(default_factory=dict)  # dataset feature -> per-step info key
    # PPO experts' input: task -> encoder of one state; None: the state as it is
    expert_input: Callable[[str], Callable[[np.ndarray], np.ndarray]] | None = None
    env_options: dict = field(default_factory=dict)  # options of the env the demonstrators play

    @property
    def name(self) -> str:
        return self.benchmark.name

    @property
    def features(self) -> dict:
        """The exported dataset's features."""
        return {
            "observation.state": {"dtype": "float32", "shape": (self.benchmark.state_dim,), "names": None},
            "action": self.benchmark.action_feature,
            "next.reward": _scalar("float32"),
            **{column: _scalar("float32") for column in self.info_columns},
            "next.success": _scalar("bool"),
            "next.done": _scalar("bool"),
        }

    def make_env(self, task: str) -> gym.Env:
        """The env a demonstrator plays (no demonstrations in it, no frames rendered)."""
        return self.benchmark.make_env(task, **self.env_options)


DEMONSTRATORS = {
    "metaworld": Demonstrators(
        benchmark=METAWORLD,
        default_tasks="fold1",
        teacher="scripted",
        expert_kinds=("scripted", "ppo"),
        info_columns={"next.original_reward": "original_reward"},
        env_options={"render_frames": False},
    ),
    "maze": Demonstrators(
        benchmark=MAZE,
        default_tasks="all",
        teacher="planner",
        expert_kinds=("planner", "ppo"),
        expert_input=maze_waypoint_input,
    ),
}


def get_demonstrators(name: str) -> Demonstrators:
    if name not in DEMONSTRATORS:
        raise ValueError(f"unknown benchmark {name!r}; available: {sorted(DEMONSTRATORS)}")
    return DEMONSTRATORS[name]
