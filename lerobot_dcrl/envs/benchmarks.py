"""The benchmark registry: every fact about the two benchmarks that more than one tool needs, in one place.

``metaworld``: the 50 Meta-World v3 tasks (state observations, 4-dim continuous actions, 500-step episodes
at 80 Hz: frame_skip 5 x 2.5 ms). ``maze``: the 60 VizDoom mazes (7-dim states, one discrete action index of
4, 300-step episodes at 8.75 Hz: 35 Doom tics a second, 4 tics an action). Each entry says how its tasks are
named and resolved (tasks, groups, folds, splits), their descriptions (the dataset's task strings), the env
that plays them, the LeRobot env type and dataset defaults, and the flags the experiments pass for it.

The env configs (``envs.configs``), the exporter (``datasets_build``) and the experiments read these facts from
here; what belongs to the demonstrators only (expert kinds, expert inputs, extra dataset columns) stays in
``datasets_build.benchmarks``. Env classes are named by their gymnasium entry point, so that this module
imports no simulator.
"""

from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym

from lerobot_dcrl.envs import metaworld_tasks
from lerobot_dcrl.envs.maze import generator as maze_generator
from lerobot_dcrl.envs.seeding import task_rng


@dataclass(frozen=True)
class Benchmark:
    name: str  # "metaworld" | "maze": the exporter's --benchmark, the experiments' names
    env_type: str  # LeRobot's --env.type
    gym_id: str  # the gymnasium id (``gym.make("dcrl/Maze-v0", task="MAP51")``)
    entry_point: str  # "module:Class" of the env (without demonstrations: ``envs.demonstrations`` adds them)
    repo_id: str  # the default repo id of its demonstration dataset
    fps: int  # control steps a second (the dataset's fps)
    episode_length: int  # steps of an episode
    robot_type: str  # the dataset's robot_type
    state_dim: int  # observation.state
    action_feature: dict  # the dataset's action feature (dtype, shape, names)
    discrete_actions: bool  # the action is one index (int64), not a vector
    all_tasks: str  # the task spec naming every task ("all")
    resolve_tasks: Callable[[str], list[str]]  # a task spec ("fold1", "MAP01,MAP02", "test") -> names
    resolve_task_groups: Callable[[str], dict[str, list[str]]]  # a spec -> LeRobot's {group: tasks}
    check_task: Callable[[str], None]  # one task name, or a one-line error
    task_description: Callable[[str], str]  # the dataset's task string of a task
    task_family: Callable[[str], str]  # tasks of one family share objects and motions (the `other` control)
    # the dims of observation.state the paper's policy reads (None: all of them), written with every export
    # into the dataset's provenance (``policy_inputs``), where the policy reads it
    paper_state_indices: tuple[int, ...] | None = None
    n_discrete_actions: int | None = None  # how many action indices (discrete_actions only)
    env_options: tuple[str, ...] = ()  # what the experiments give `lerobot-eval` and the RL stage on it
    # what the experiments' RL stage adds on it (the measured reasons are beside each entry)
    rl_options: tuple[str, ...] = ()
    # its cross-validation folds (Meta-World's 10 of supplementary 4.1.1: fold k holds out 5 tasks); 0: one split,
    # the tasks ``train`` and ``test`` (the mazes' MAP01-50 and MAP51-60)
    n_folds: int = 0
    simulator_modules: tuple[str, ...] = ()  # modules a worker process imports ahead (seconds each)

    @property
    def env_args(self) -> tuple[str, ...]:
        """The env flags of the tools (``lerobot-eval``, ``lerobot-dcrl-rl``) on this benchmark."""
        return (f"--env.type={self.env_type}", *self.env_options)

    def policy_inputs(self) -> dict:
        """What a dcrl policy trained on this benchmark's datasets needs to know of them (the provenance's
        ``policy_inputs``, ``lerobot_dcrl.demos.dataset.PolicyInputs``): the state's size and the paper's dims
        of it, the action's kind and size, the longest demonstration (an episode)."""
        return {"state_dim": self.state_dim,
                "paper_state_indices": None if self.paper_state_indices is None else list(self.paper_state_indices),
                "discrete_actions": self.discrete_actions,
                "action_size": self.n_discrete_actions if self.discrete_actions else self.action_feature["shape"][0],
                "demo_max_len": self.episode_length}  # fmt: skip

    def split(self, fold: int | None) -> tuple[str, str]:
        """The task specs of the training and the held-out tasks: fold ``k``'s (``fold<k>-train``, ``fold<k>``) on a
        benchmark with folds, else (``train``, ``test``); a one-line error for a fold it does not have."""
        if self.n_folds:
            if fold is None or not 1 <= fold <= self.n_folds:
                raise ValueError(f"{self.name} experiments need --fold 1..{self.n_folds}, got {fold}")
            return f"fold{fold}-train", f"fold{fold}"
        if fold is not None:
            raise ValueError(
                f"--fold is for a benchmark with folds; {self.name} has one split (train / test)"
            )
        return "train", "test"

    def make_env(self, task: str, **kwargs) -> gym.Env:
        """The env class's env of ``task`` (``kwargs``: its options, e.g. ``max_episode_steps``), without
        demonstrations (``lerobot_dcrl.envs.demonstrations.make_env_with_demonstrations`` adds them)."""
        return gym.envs.registration.load_env_creator(self.entry_point)(task=task, **kwargs)


METAWORLD = Benchmark(
    name="metaworld",
    env_type="dcrl_metaworld",
    gym_id="dcrl/MetaWorld-v0",
    entry_point="lerobot_dcrl.envs.metaworld_env:DcrlMetaworldEnv",
    repo_id="local/dcrl_metaworld",
    fps=80,
    episode_length=500,  # Meta-World's max_path_length
    robot_type="sawyer",
    state_dim=metaworld_tasks.FULL_STATE_DIM,
    action_feature={
        "dtype": "float32",
        "shape": (metaworld_tasks.ACTION_DIM,),
        "names": ["x", "y", "z", "gripper"],
    },
    discrete_actions=False,
    all_tasks="all",
    resolve_tasks=metaworld_tasks.resolve_tasks,
    resolve_task_groups=metaworld_tasks.resolve_task_groups,
    check_task=metaworld_tasks.check_task,
    task_description=metaworld_tasks.task_description,
    task_family=metaworld_tasks.task_family,
    paper_state_indices=metaworld_tasks.PAPER_STATE_INDICES,  # 13 of the 39 (supplementary 4.1.2)
    env_options=("--env.render_frames=false",),  # no frames: software rendering costs ~150 ms each
    # the Gaussian's standard deviation reset to e^-2 = 0.14 (BC never trained it), so that the rollouts act about
    # as the deterministic evaluation does (round 2 of results/rl_vs_bc; e^-1 until 2026-12-24). (The early stop
    # at a KL of 1.5 x 0.02 is the scales' RL recipe since 2026-12-24, for both benchmarks: scales.py.)
    rl_options=("--ppo.initial_log_std=-2.0",),
    n_folds=metaworld_tasks.N_FOLDS,
    simulator_modules=("metaworld", "metaworld.policies"),
)

MAZE = Benchmark(
    name="maze",
    env_type="dcrl_maze",
    gym_id="dcrl/Maze-v0",
    entry_point="lerobot_dcrl.envs.maze.maze_env:DcrlMazeEnv",
    repo_id="local/dcrl_maze",
    fps=8,  # 35 Doom tics a second / 4 tics an action, rounded down (LeRobot's fps is an integer)
    episode_length=300,
    robot_type="doom_player",
    state_dim=7,  # position (2), velocity (2), goal (2), orientation
    action_feature={"dtype": "int64", "shape": (1,), "names": ["action_index"]},
    discrete_actions=True,
    all_tasks="all",
    resolve_tasks=maze_generator.resolve_maps,
    resolve_task_groups=maze_generator.resolve_map_groups,
    check_task=maze_generator.check_map,
    task_description=maze_generator.task_description,
    # every maze its own (the free space is the same, the walls differ); a hidden-goal task's is its maze's
    task_family=lambda task: maze_generator.split_goal_task(task)[0],
    n_discrete_actions=4,  # forward, backward, turn left, turn right (maze_env.ACTIONS)
    # rewards scaled for the losses (unscaled, the +100 goal and -20 a step near walls wreck the shared critic and
    # the policy with it: results/maze_reward_scaling.md)
    rl_options=("--ppo.normalize_rewards=true",),
    simulator_modules=("vizdoom",),
)

BENCHMARKS = {b.name: b for b in (METAWORLD, MAZE)}


def get_benchmark(name: str) -> Benchmark:
    if name not in BENCHMARKS:
        raise ValueError(f"unknown benchmark {name!r}; available: {sorted(BENCHMARKS)}")
    return BENCHMARKS[name]


def get_benchmark_by_env_type(env_type: str) -> Benchmark:
    """The benchmark of a LeRobot ``--env.type`` (``dcrl_metaworld``, ``dcrl_maze``)."""
    for benchmark in BENCHMARKS.values():
        if benchmark.env_type == env_type:
            return benchmark
    raise ValueError(
        f"no dcrl benchmark has the env type {env_type!r}: {[b.env_type for b in BENCHMARKS.values()]}"
    )


def benchmark_of_task(task: str) -> Benchmark:
    """The benchmark whose task ``task`` is (a Meta-World name such as ``reach-v3``, or a maze ``MAP51``)."""
    for benchmark in BENCHMARKS.values():
        try:
            benchmark.check_task(task)
        except ValueError:
            continue
        return benchmark
    raise ValueError(
        f"unknown task {task!r}: name a Meta-World task (reach-v3, ...) or a maze (MAP01..MAP60)"
    )


def family_derangement(
    tasks: list[str], family_of: Callable[[str], str], seed: int, tries: int = 10_000
) -> dict[str, str]:
    """The unrelated-task control's mapping: a permutation of ``tasks`` that sends every task to a task of
    ANOTHER family (so never to itself), drawn uniformly among such permutations by rejection from a generator
    seeded by ``seed`` and the tasks (the same mapping for the same split and seed, in every process)."""
    families = {t: family_of(t) for t in tasks}
    largest = max((list(families.values()).count(f) for f in set(families.values())), default=0)
    if len(set(families.values())) < 2 or 2 * largest > len(tasks):
        raise ValueError(
            f"the unrelated-task control needs every task sent to another family, but {len(tasks)} task(s) "
            f"{tasks} have {len(set(families.values()))} families, the largest of {largest}: name more tasks"
        )
    rng = task_rng(seed, ",".join(tasks))
    for _ in range(tries):
        order = rng.permutation(len(tasks))
        mapping = {t: tasks[j] for t, j in zip(tasks, order, strict=True)}
        if all(families[t] != families[o] for t, o in mapping.items()):
            return mapping
    raise RuntimeError(f"no family derangement of {tasks} found in {tries} draws")
