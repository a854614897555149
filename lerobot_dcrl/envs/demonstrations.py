"""Every env of both benchmarks with its demonstrations: the env class inside the demonstrations wrapper.

The env classes (``metaworld_env.DcrlMetaworldEnv``, ``maze.maze_env.DcrlMazeEnv``) know their task, state and
reward (and the mazes' hidden goal); ``make_env_with_demonstrations`` puts one in the demonstrations wrapper
(``lerobot_dcrl.demos.source.Demonstrations``) and is where the demonstration options of both are declared.
The env configs' ``gym_kwargs`` (``--env.n_demos``, ``--env.demo_root``, ...), the LeRobot 0.7 integration and
the gymnasium ids (``gym.make("dcrl/Maze-v0", task="MAP51", n_demos=3, demo_root=...)``) build their envs here.
"""

import gymnasium as gym

from lerobot_dcrl.demos.source import Demonstrations
from lerobot_dcrl.envs.benchmarks import BENCHMARKS, Benchmark, get_benchmark


def make_env_with_demonstrations(
    benchmark: Benchmark,
    task: str,
    n_demos: int | None = None,
    demo_repo_id: str | None = None,
    demo_root: str | None = None,
    demo_max_len: int | None = None,
    demo_dropout: float = 0.0,
    demo_task: str | None = None,
    **options,
) -> gym.Env:
    """One env of ``benchmark``'s ``task`` with ``n_demos`` demonstrations in every observation.

    The env class gets ``task`` and ``options``, its own (``max_episode_steps``, ``render_size``, ...); the
    demonstrations are of ``demo_task`` (default ``task``; another task's is the ``other`` control), from the
    dataset ``demo_repo_id`` at ``demo_root``, padded to ``demo_max_len`` steps (default an episode's), with
    ``demo_dropout`` of their steps removed, drawn at every reset from the env's RNG right after its own draws.
    """
    env = benchmark.make_env(task, **options)
    demo_task = task if demo_task is None else demo_task
    benchmark.check_task(demo_task)
    description = benchmark.task_description(demo_task)
    max_len = benchmark.episode_length if demo_max_len is None else demo_max_len
    return Demonstrations(
        env, demo_task, description, n_demos, demo_repo_id, demo_root, max_len, demo_dropout
    )


def register_gym_envs() -> None:
    """Register ``dcrl/MetaWorld-v0`` and ``dcrl/Maze-v0`` with gymnasium (task and demonstration options as
    ``gym.make`` kwargs), for users outside LeRobot. Called when the plugin is imported."""
    for b in BENCHMARKS.values():
        if b.gym_id not in gym.registry:
            gym.register(
                b.gym_id,
                entry_point=f"{__name__}:{make_registered_env.__name__}",
                max_episode_steps=None,
                disable_env_checker=True,
                kwargs={"benchmark": b.name},
            )


def make_registered_env(benchmark: str, task: str, **options) -> gym.Env:
    """The gymnasium ids' entry point: ``make_env_with_demonstrations`` of the benchmark named ``benchmark``
    (a name in the spec's kwargs, so that the spec stays serialisable)."""
    return make_env_with_demonstrations(get_benchmark(benchmark), task, **options)
