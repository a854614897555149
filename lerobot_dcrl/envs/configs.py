"""LeRobot env types of this plugin: ``--env.type=dcrl_metaworld`` and ``--env.type=dcrl_maze``.

LeRobot's ``make_env`` returns ``{group: {task_id: VectorEnv}}``: one group per item of ``--env.task`` (for
Meta-World a task, a difficulty group, ``fold<k>`` or ``fold<k>-train``; for the mazes a map, ``train`` or
``test``), one vector env of ``n_envs`` copies per task. How it gets them depends on the LeRobot version:

- 0.7: from ``sim_settings()``, through the plugin's simulator integration (``lerobot_dcrl.envs.integration``);
  LeRobot's ``LocalVectorEnv`` never steps a finished env and starts a task's workers when it first runs;
- 0.6.1: from ``create_envs``; async vector envs are created lazily (LeRobot's ``_LazyAsyncVectorEnv``: only the
  task being evaluated has worker processes) and every sub-env freezes after its episode ends (LeRobot's
  ``FreezeAfterEpisodeEnd``), as LeRobot's own Meta-World integration does.
"""

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import ClassVar

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_dcrl.checks import require_finite_numbers
from lerobot_dcrl.cli_errors import arm
from lerobot_dcrl.demos.dataset import demonstration_root
from lerobot_dcrl.demos.keys import MAX_DEMOS
from lerobot_dcrl.envs.benchmarks import MAZE, METAWORLD, Benchmark, family_derangement
from lerobot_dcrl.envs.demonstrations import make_env_with_demonstrations
from lerobot_dcrl.envs.maze import generator as maze_generator
from lerobot_dcrl.lerobot_compat import LEROBOT_07

VectorEnvs = dict[str, dict[int, gym.vector.VectorEnv]]


def _features(benchmark: Benchmark) -> dict[str, PolicyFeature]:
    """The policy features of a benchmark's env (a discrete action is one index)."""
    return {
        "action": PolicyFeature(type=FeatureType.ACTION, shape=tuple(benchmark.action_feature["shape"])),
        "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(benchmark.state_dim,)),
    }


def _features_map() -> dict[str, str]:
    return {"action": ACTION, "agent_pos": OBS_STATE}


@dataclass
class DcrlEnvConfig(EnvConfig):
    """What both env types share: the benchmark's registry entry, demonstrations in the observation, and
    LeRobot's ``create_envs`` (one vector env per task).

    ``n_demos`` (0-5) demonstrations of the current task are sampled from the LeRobot dataset
    ``demo_repo_id`` at ``demo_root`` at every reset. Left unset, the observation carries no demonstration key,
    and a ``dcrl`` policy trained with demonstrations refuses it (name ``--env.n_demos``; ``0`` evaluates it
    with none on purpose, see ``lerobot_dcrl.demos.source``).
    """

    benchmark: ClassVar[Benchmark]

    # Demonstrations per collection, 0-5 (None: no demonstration key; a dcrl policy with max_demos > 0 refuses).
    n_demos: int | None = None
    # Local folder of the demonstrations' LeRobot dataset; unset with n_demos > 0: the Hub dataset demo_repo_id,
    # through LeRobot's cache (downloaded when missing; HF_HUB_OFFLINE=1 and not cached: an error).
    demo_root: str | None = None
    # Fraction of each demonstration's steps removed at random (the paper's dropout test, e.g. 0.33, 0.66).
    demo_dropout: float = 0.0
    # Whose demonstrations each task's env shows: `own` (its own task's), or `other`: those of a task of ANOTHER
    # family of the same split (the unrelated-task control that shows whether a policy reads the task from
    # them), by a fixed family derangement of `task`'s tasks seeded by demo_derangement_seed; on the mazes'
    # hidden-goal tasks also `other_goal`: the same maze's next goal (MAP51:g3 shows MAP51:g4's).
    demos_of: str = "own"
    # Seed of the `other` control's derangement (the same seed, the same mapping; it is written in the results).
    demo_derangement_seed: int = 0
    # Side of the rendered frames (lerobot-eval's videos), in pixels.
    render_size: int = 256
    features_map: dict[str, str] = field(default_factory=_features_map)

    def __post_init__(self):
        arm()  # under lerobot-eval: this config's errors in one line
        require_finite_numbers(self, "env.")
        self.benchmark.resolve_task_groups(self.task)  # unknown names and bad folds fail here, clearly
        check_n_demos(self.n_demos)
        if self.n_demos and not self.demo_root:  # the Hub dataset demo_repo_id, through LeRobot's cache
            self.demo_root = str(demonstration_root(self.demo_repo_id, None))
        demo_task_of(self)

    @property
    def gym_kwargs(self) -> dict:
        return {**episode_kwargs(self), "render_size": self.render_size}

    def task_groups(self) -> dict[str, list[str]]:
        return self.benchmark.resolve_task_groups(self.task)

    def task_description(self, task: str) -> str:
        return self.benchmark.task_description(task)

    def env_factory(self, **overrides) -> Callable[..., gym.Env]:
        """``factory(task=...)`` builds one env of this config (``overrides`` replace its gym kwargs)."""
        return partial(make_env_with_demonstrations, self.benchmark, **{**self.gym_kwargs, **overrides})

    def sim_settings(self) -> dict:
        """LeRobot 0.7's description of the env (``lerobot.envs.make_env`` builds it through the plugin's
        integration, ``lerobot_dcrl.envs.integration``); the demonstrations are checked here, before any worker
        starts."""
        demo_tasks = demo_task_of(self)
        check_demonstrations(list(dict.fromkeys(demo_tasks.values())), self, self.n_demos)
        return {
            "type": self.type,
            "task": self.task,
            "fps": self.fps,
            "control_mode": "delta",
            "semantics": f"{self.type}-{'discrete' if self.benchmark.discrete_actions else 'delta'}-v1",
            "robot_type": self.benchmark.robot_type,
            "kwargs": {"env_type": self.type, "gym_kwargs": self.gym_kwargs, "demo_tasks": demo_tasks},
        }

    # LeRobot 0.6.1 builds envs by create_envs; 0.7's make_env refuses a config that has it
    if not LEROBOT_07:

        def create_envs(self, n_envs: int, use_async_envs: bool = False) -> VectorEnvs:
            return create_task_envs(self, n_envs, use_async_envs)


@EnvConfig.register_subclass(METAWORLD.env_type)
@dataclass
class DcrlMetaworldEnvConfig(DcrlEnvConfig):
    """Meta-World v3, state observations, the paper's modified reward, demonstrations in the observation.

    ``render_frames=False`` makes ``render()`` return black frames: lerobot-eval records videos of up to 10
    episodes per task, and software (OSMesa) rendering costs ~150 ms a frame.
    """

    benchmark: ClassVar[Benchmark] = METAWORLD

    # Comma-separated task names (reach-v3), LeRobot difficulty groups, `all`, `fold<k>` or `fold<k>-train`, or
    # Meta-World's ML45 split: `ml45` (its 5 test tasks) or `ml45-train`.
    task: str = "fold1"
    fps: int = METAWORLD.fps
    # Steps of an episode (at most Meta-World's 500).
    episode_length: int = METAWORLD.episode_length
    # Repo id of the demonstrations' LeRobot dataset.
    demo_repo_id: str = METAWORLD.repo_id
    # Steps of a demonstration the env passes on (longer ones are cut).
    demo_max_len: int = METAWORLD.episode_length
    # False: render() returns black frames (software rendering costs ~150 ms a frame).
    render_frames: bool = True
    features: dict[str, PolicyFeature] = field(default_factory=lambda: _features(METAWORLD))

    @property
    def gym_kwargs(self) -> dict:
        return {**super().gym_kwargs, "render_frames": self.render_frames}


@EnvConfig.register_subclass(MAZE.env_type)
@dataclass
class DcrlMazeEnvConfig(DcrlEnvConfig):
    """The navigation benchmark: 60 VizDoom mazes (MAP01-50 train, MAP51-60 test), 7-dim states, 4 actions.
    ``render()`` draws the maze from above."""

    benchmark: ClassVar[Benchmark] = MAZE

    # Comma-separated maps (MAP51), `train` (MAP01-50), `test` (MAP51-60) or `all`; or the hidden-goal variant's
    # tasks (ours, docs/envs.md): (maze, goal) pairs MAP51:g3, `train_goals`, `test_goals`, `all_goals`, whose
    # state keeps the goal out (0, 0), so that only the demonstrations say where to go.
    task: str = "test"
    fps: int = MAZE.fps
    # Steps of an episode (at most 300).
    episode_length: int = MAZE.episode_length
    # Doom tics an action lasts (35 tics a second).
    tics_per_action: int = 4
    # Repo id of the demonstrations' LeRobot dataset.
    demo_repo_id: str = MAZE.repo_id
    # Steps of a demonstration the env passes on (longer ones are cut).
    demo_max_len: int = MAZE.episode_length
    features: dict[str, PolicyFeature] = field(default_factory=lambda: _features(MAZE))

    @property
    def gym_kwargs(self) -> dict:
        return {**super().gym_kwargs, "tics_per_action": self.tics_per_action}


def episode_kwargs(config) -> dict:
    """The env arguments both env types share: demonstrations (``envs.demonstrations``) and the time limit."""
    return {
        "n_demos": config.n_demos,
        "demo_repo_id": config.demo_repo_id,
        "demo_root": config.demo_root,
        "demo_max_len": config.demo_max_len,
        "demo_dropout": config.demo_dropout,
        "max_episode_steps": config.episode_length,
    }


def check_n_demos(n_demos: int | None) -> None:
    if n_demos is not None and not 0 <= n_demos <= MAX_DEMOS:
        raise ValueError(f"n_demos must be between 0 and {MAX_DEMOS}, got {n_demos}")


DEMOS_OF = ("own", "other", "other_goal")


def demo_task_of(config) -> dict[str, str]:
    """Each task of ``config.task`` -> the task its demonstrations come from: itself, or with
    ``demos_of=other`` a task of another family of the split (``benchmarks.family_derangement``)."""
    if config.demos_of not in DEMOS_OF:
        raise ValueError(f"demos_of must be one of {DEMOS_OF}, got {config.demos_of!r}")
    tasks = config_tasks(config)
    if config.demos_of == "own":
        return {t: t for t in tasks}
    if config.demos_of == "other_goal":
        return {t: next_goal_task(t) for t in tasks}
    return family_derangement(tasks, config.benchmark.task_family, config.demo_derangement_seed)


def next_goal_task(task: str) -> str:
    """A hidden-goal task's control with the same maze: its maze's next goal (``MAP51:g4`` for ``MAP51:g3``)."""
    maze, goal = maze_generator.split_goal_task(task)
    if goal is None:
        raise ValueError(f"demos_of=other_goal is for the mazes' hidden-goal tasks (MAP51:g3), not {task!r}")
    return f"{maze}{maze_generator.GOAL_SEPARATOR}{(goal + 1) % maze_generator.GOALS_PER_MAZE}"


def create_task_envs(config, n_envs: int, use_async_envs: bool) -> VectorEnvs:
    """What ``lerobot-eval`` asks of an env type: a vector env per task of ``config.task``."""
    groups = config.task_groups()
    demo_tasks = demo_task_of(config)
    check_demonstrations(list(dict.fromkeys(demo_tasks.values())), config, config.n_demos)
    make_env = config.env_factory()
    if config.demos_of != "own":
        make_env = partial(_with_demo_task, make_env, demo_tasks)
    return build_vector_envs(groups, make_env, n_envs, use_async_envs)


def _with_demo_task(make_env: Callable[..., gym.Env], demo_tasks: dict[str, str], task: str) -> gym.Env:
    return make_env(task=task, demo_task=demo_tasks[task])


def config_tasks(config) -> list[str]:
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


def make_task_env(config, task: str, n_envs: int, demo_task: str | None = None) -> gym.vector.VectorEnv:
    """One task's vector env of ``n_envs`` sub-envs in this process, as LeRobot's ``make_env`` builds it, its
    demonstrations from ``demo_task`` (default: the config's own choice; ``lerobot_dcrl/experiments/studies/demonstration_swap.py`` gives
    any task's)."""
    demo_task = demo_task or demo_task_of(config)[task]
    if LEROBOT_07:
        from lerobot.sim import LocalVectorEnv, SimSettings

        settings = config.sim_settings()
        settings["task"] = task
        settings["kwargs"] = {**settings["kwargs"], "demo_tasks": {task: demo_task}}
        return LocalVectorEnv(SimSettings(**settings), n_envs, task_group=task, task_id=0)
    make_env = partial(config.env_factory(), demo_task=demo_task)
    return build_vector_envs({task: [task]}, make_env, n_envs, use_async_envs=False)[task][0]


def build_vector_envs(
    groups: dict[str, list[str]], make_env: Callable[..., gym.Env], n_envs: int, use_async_envs: bool
) -> VectorEnvs:
    """One vector env of ``n_envs`` copies of ``make_env(task=...)`` per task, grouped as LeRobot expects."""
    from lerobot_dcrl.lerobot_compat import LazyAsyncVectorEnv, lerobot_freeze_after_episode_end

    envs: VectorEnvs = {}
    for group, tasks in groups.items():
        envs[group] = {}
        for task_id, task in enumerate(tasks):
            factories = [partial(make_env, task=task) for _ in range(n_envs)]
            if use_async_envs and n_envs > 1:
                envs[group][task_id] = LazyAsyncVectorEnv(factories)
            else:
                envs[group][task_id] = gym.vector.SyncVectorEnv(
                    [lerobot_freeze_after_episode_end(f) for f in factories],
                    autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP,
                )
    return envs
