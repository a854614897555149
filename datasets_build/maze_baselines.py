"""The navigation benchmark's baselines in real VizDoom, on the evaluation protocol's seeds: what a maze policy
must beat to be worth running (issue "Mazes where a policy is worth running").

- ``random``: a uniformly random action at every step (its generator seeded by the episode's seed);
- ``greedy``: a memoryless controller that needs no demonstration and no map: turn toward the goal while the
  heading is more than 10 degrees off it, else move forward (``maze_planner.steer``);
- ``planner``: the oracle, the export's expert (``maze_planner.MazePlannerExpert``: the maze's shortest cell path,
  followed by the same controller; it knows the map).

Each maze's episodes start from the protocol's seeds (``--seed`` + i, i < ``--episodes``: the seeds that
``lerobot-dcrl-eval --seed=1000`` gives its episodes, so a baseline and a policy meet the same starts and goals and
pair episode by episode) in ``DcrlMazeEnv`` with no demonstration. Per maze, the protocol's summary
(``protocol.task_summary``: success with its 95% Wilson interval, return, discounted return, the floor, and every
episode's outcome) and the mean number of steps of the successful episodes.

    .venv/bin/python -m datasets_build.maze_baselines --tasks=test --episodes=20 --results=results/maze_baselines

Writes ``<results>.json`` (``baselines``: name -> maze -> summary, and ``pooled``) and ``<results>.md``.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from datasets_build.maze_planner import MazePlannerExpert, state_parts, steer
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.envs.benchmarks import MAZE
from lerobot_dcrl.envs.maze.maze_env import ACTIONS, DcrlMazeEnv
from lerobot_dcrl.evaluation.protocol import success_interval, task_summary
from lerobot_dcrl.evaluation.results import ResultRow
from lerobot_dcrl.reporting.tables import markdown_table, row_success, write_result
from lerobot_dcrl.returns import episode_metrics

GREEDY_TURN_THRESHOLD = 10.0  # degrees


class RandomController:
    def __init__(self, task: str):
        self.rng = np.random.default_rng()

    def begin(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observation: np.ndarray) -> np.ndarray:
        return np.array([self.rng.integers(len(ACTIONS))], dtype=np.int64)


class GreedyController:
    def __init__(self, task: str):
        pass

    def begin(self, seed: int) -> None:
        pass

    def act(self, observation: np.ndarray) -> np.ndarray:
        position, goal, angle = state_parts(observation)
        return steer(position, goal, angle, GREEDY_TURN_THRESHOLD)


class PlannerController(MazePlannerExpert):
    def begin(self, seed: int) -> None:
        pass


BASELINES = {"random": RandomController, "greedy": GreedyController, "planner": PlannerController}


def run_episode(env: DcrlMazeEnv, controller, seed: int) -> dict[str, float]:
    """One episode from ``env.reset(seed=seed)``: success, return, discounted return, length, and whether the
    first step succeeded (the protocol's floor)."""
    controller.begin(seed)
    observation, _ = env.reset(seed=seed)
    rewards, successes, done = [], [], False
    while not done:
        observation, reward, terminated, truncated, info = env.step(controller.act(observation["agent_pos"]))
        rewards.append(reward)
        successes.append(bool(info["is_success"]))
        done = terminated or truncated
    metrics = episode_metrics(np.asarray(rewards), any(successes))
    return {"seed": seed, **metrics, "solved_at_first_step": float(successes[0])}


def evaluate_baseline(name: str, tasks: list[str], episodes: int, seed: int, progress: bool = True) -> dict:
    """Maze -> the protocol's summary of ``name`` on the seeds ``seed`` .. ``seed + episodes - 1``, with the mean
    steps of its successful episodes."""
    results = {}
    with tqdm(
        total=len(tasks) * episodes, desc=f"{name} baseline", unit="episode", disable=not progress
    ) as bar:
        for task in tasks:
            env, controller = DcrlMazeEnv(task), BASELINES[name](task)
            rows = []
            for i in range(episodes):
                rows.append(run_episode(env, controller, seed + i))
                bar.update()
            env.close()
            columns = {key: [row[key] for row in rows] for key in rows[0]}
            summary = task_summary(columns)
            lengths = [row["episode_length"] for row in rows if row["success"]]
            summary["steps_to_goal"] = float(np.mean(lengths)) if lengths else None
            results[task] = summary
    return results


def pooled(per_task: dict[str, dict]) -> dict:
    """The baseline over every maze's episodes: success with its interval, mean return and discounted return,
    the floor, and the mean steps of the successful episodes."""
    outcomes = [summary["outcomes"] for summary in per_task.values()]
    column = {key: np.concatenate([o[key] for o in outcomes]) for key in outcomes[0]}
    successes, episodes = int(column["success"].sum()), len(column["success"])
    won = column["success"] > 0
    return {"episodes": episodes, "success": successes / episodes, "success_ci95": success_interval(successes, episodes),
            "return": float(column["return"].mean()), "discounted_return": float(column["discounted_return"].mean()),
            "floor": float(column["solved_at_first_step"].mean()),
            "steps_to_goal": float(column["episode_length"][won].mean()) if won.any() else None}  # fmt: skip


def markdown(report: dict) -> str:
    rows = []
    for name, result in report["baselines"].items():
        p = ResultRow.from_json(result["pooled"])
        steps = "" if p["steps_to_goal"] is None else f"{p['steps_to_goal']:.0f}"
        rows.append([name, f"{p.floor:.1%}", row_success(p), steps, f"{p.discounted_return:.1f}",
                     f"{p.undiscounted_return:.1f}", p.episodes])  # fmt: skip
    header = [
        "baseline",
        "floor",
        "success [95% CI]",
        "steps to the goal",
        "discounted return",
        "return",
        "episodes",
    ]
    intro = (
        f"Mazes {', '.join(report['tasks'])}; {report['episodes']} episodes a maze on seeds {report['seed']} + i (the "
        "protocol's: every maze result meets the same starts and goals); no demonstration. Success with its 95% "
        "Wilson interval; floor: episodes solved at their first step; steps: mean length of the successful "
        "episodes; returns: the paper's navigation reward (supplementary 5.1.3), discounted with gamma = 0.99."
    )
    legend = (
        "random: a uniformly random action each step; greedy: turn toward the goal while more than "
        f"{GREEDY_TURN_THRESHOLD:.0f} degrees off it, else forward (no map, no memory, no demonstration); planner: "
        "the maze's shortest cell path, followed by the same kind of controller (the oracle, the export's expert)."
    )
    lines = ["# Maze baselines (real VizDoom)", "", intro, "", *markdown_table(header, rows), "", legend]
    return "\n".join(lines) + "\n"


@dataclass
class MazeBaselinesConfig:
    """``python -m datasets_build.maze_baselines``: evaluate the maze baselines and write their result."""

    # Mazes: a comma-separated list (MAP51,MAP52), or a split: train (MAP01-50) or test (MAP51-60).
    tasks: str = "test"
    # Episodes per maze, on the seeds seed + i.
    episodes: int = 20
    # The first episode's seed (the evaluation protocol's: lerobot-dcrl-eval --seed=1000).
    seed: int = 1000
    # Which baselines, comma-separated (random, greedy, planner).
    baselines: str = "random,greedy,planner"
    # The result's path without its suffix: <results>.json and .md.
    results: Path = Path("results/maze_baselines")

    def __post_init__(self):
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        if unknown := sorted(set(self.baselines.split(",")) - set(BASELINES)):
            raise ValueError(f"unknown baselines {unknown}; use some of {sorted(BASELINES)}")


@one_line_errors("maze_baselines")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(MazeBaselinesConfig, argv, "datasets_build.maze_baselines")
    tasks = MAZE.resolve_tasks(config.tasks)
    baselines = {}
    for name in config.baselines.split(","):
        per_task = evaluate_baseline(name, tasks, config.episodes, config.seed)
        baselines[name] = {"per_task": per_task, "pooled": pooled(per_task)}
    report = {"tasks": tasks, "episodes": config.episodes, "seed": config.seed, "baselines": baselines}
    text = markdown(report)
    write_result(config.results, report, text)
    print(text)


if __name__ == "__main__":
    main()
