"""The two benchmarks the exporter knows: what their datasets hold and how their episodes are produced.

``metaworld``: the 50 Meta-World v3 tasks, 39-dim states, 4-dim continuous actions, experts ``scripted``/``ppo``.
``maze``: the 60 VizDoom mazes, 7-dim states, one discrete action index (int64), experts ``planner``/``ppo``.
The exporter's default expert is ``ppo`` for both; the ``teacher`` (scripted or planner) is what a PPO expert
clones in its warm start.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from datasets_build.expert_inputs import maze_waypoint_input
from lerobot_dcrl.envs import metaworld_tasks
from lerobot_dcrl.envs.maze import generator as maze_generator


def _scalar(dtype: str) -> dict:
    return {"dtype": dtype, "shape": (1,), "names": None}


@dataclass(frozen=True)
class Benchmark:
    name: str
    default_repo_id: str
    default_tasks: str
    teacher: str  # the scripted/planner expert a PPO expert is warm-started from
    fps: int
    robot_type: str
    state_dim: int
    action_feature: dict
    discrete_actions: bool
    resolve_tasks: Callable[[str], list[str]]
    check_task: Callable[[str], None]
    task_description: Callable[[str], str]
    make_env: Callable[[str], gym.Env]
    expert_kinds: tuple[str, ...]
    info_columns: dict[str, str] = field(default_factory=dict)  # dataset feature -> per-step info key
    # PPO experts' input: task -> encoder of one state; None: the state as it is
    expert_input: Callable[[str], Callable[[np.ndarray], np.ndarray]] | None = None
    worker_preload: tuple[str, ...] = ()

    @property
    def features(self) -> dict:
        return {
            "observation.state": {"dtype": "float32", "shape": (self.state_dim,), "names": None},
            "action": self.action_feature,
            "next.reward": _scalar("float32"),
            **{column: _scalar("float32") for column in self.info_columns},
            "next.success": _scalar("bool"),
            "next.done": _scalar("bool"),
        }


def _metaworld_env(task: str) -> gym.Env:
    from lerobot_dcrl.envs.metaworld_env import DcrlMetaworldEnv

    return DcrlMetaworldEnv(task, render_frames=False)


def _maze_env(task: str) -> gym.Env:
    from lerobot_dcrl.envs.maze.maze_env import DcrlMazeEnv

    return DcrlMazeEnv(task)


def _maze_description(task: str) -> str:
    from lerobot_dcrl.envs.maze.maze_env import task_description

    return task_description(task)


BENCHMARKS = {
    "metaworld": Benchmark(
        name="metaworld",
        default_repo_id="local/dcrl_metaworld",
        default_tasks="fold1",
        teacher="scripted",
        fps=80,
        robot_type="sawyer",
        state_dim=metaworld_tasks.FULL_STATE_DIM,
        action_feature={
            "dtype": "float32",
            "shape": (metaworld_tasks.ACTION_DIM,),
            "names": ["x", "y", "z", "gripper"],
        },
        discrete_actions=False,
        resolve_tasks=metaworld_tasks.resolve_tasks,
        check_task=metaworld_tasks.check_task,
        task_description=metaworld_tasks.task_description,
        make_env=_metaworld_env,
        expert_kinds=("scripted", "ppo"),
        info_columns={"next.original_reward": "original_reward"},
        worker_preload=("metaworld", "metaworld.policies"),
    ),
    "maze": Benchmark(
        name="maze",
        default_repo_id="local/dcrl_maze",
        default_tasks="all",
        teacher="planner",
        fps=8,
        robot_type="doom_player",
        state_dim=7,
        action_feature={"dtype": "int64", "shape": (1,), "names": ["action_index"]},
        discrete_actions=True,
        resolve_tasks=maze_generator.resolve_maps,
        check_task=maze_generator.check_map,
        task_description=_maze_description,
        make_env=_maze_env,
        expert_kinds=("planner", "ppo"),
        expert_input=maze_waypoint_input,
        worker_preload=("vizdoom",),
    ),
}


def get_benchmark(name: str) -> Benchmark:
    if name not in BENCHMARKS:
        raise ValueError(f"unknown benchmark {name!r}; available: {sorted(BENCHMARKS)}")
    return BENCHMARKS[name]
