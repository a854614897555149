"""Export speed against the simulator: is writing the LeRobot dataset much slower than rolling out?

In one run, for the same tasks, episodes and seeds, it times
  (a) pure rollouts of the expert (the exporter's own rollout loop, nothing written), and
  (b) the full export (rollouts, LeRobot add_frame/save_episode/finalize per task, aggregation, provenance),
both with the same kind of worker pool over tasks (forked from one forkserver, started before either timing),
and prints the ratio (b)/(a). Target: <= 1.5 with all cores.
It also prints the single-process ratio, which shows the writing overhead without process start-up.

    .venv/bin/python benchmarks/export_speed.py [--tasks reach-v3,push-v3,...] [--episodes 50] [--workers N]
"""

import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from datasets_build.export import ExportSettings, collect_task_episodes, export_dataset, make_worker_pool
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.envs import metaworld_tasks

DEFAULT_TASKS = "reach-v3,push-v3,button-press-v3,drawer-close-v3"


def _rollouts_only(args: tuple[str, ExportSettings]) -> int:
    task, settings = args
    steps = []
    collect_task_episodes(task, settings, lambda episode, keep: steps.append(episode.length))
    return sum(steps)


def time_rollouts(tasks: list[str], settings: ExportSettings, workers: int) -> tuple[float, int]:
    start = time.perf_counter()
    if workers <= 1:
        steps = sum(_rollouts_only((t, settings)) for t in tasks)
    else:
        with make_worker_pool(min(workers, len(tasks))) as pool:
            steps = sum(pool.map(_rollouts_only, [(t, settings) for t in tasks]))
    return time.perf_counter() - start, steps


def time_export(tasks: list[str], settings: ExportSettings, workers: int) -> float:
    scratch = Path(tempfile.mkdtemp(prefix="export_speed_"))
    try:
        start = time.perf_counter()
        export_dataset(tasks, scratch / "dataset", settings, workers=workers)
        return time.perf_counter() - start
    finally:
        shutil.rmtree(scratch)


@dataclass
class ExportSpeedConfig:
    """``python benchmarks/export_speed.py``: the export's time against pure rollouts of the same episodes."""

    # Meta-World tasks, comma-separated (reach-v3,push-v3,...) or a split such as fold1-train.
    tasks: str = DEFAULT_TASKS
    # Episodes per task.
    episodes: int = 50
    # Worker processes over tasks (this machine's core count by default); a second run uses 1.
    workers: int = os.cpu_count()
    # The expert that acts: scripted (as measured in the README) or ppo (the committed PPO experts).
    expert: str = "scripted"

    def __post_init__(self):
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")
        if self.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {self.workers}")


@one_line_errors("export_speed")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(ExportSpeedConfig, argv, "benchmarks/export_speed.py")
    tasks = metaworld_tasks.resolve_tasks(config.tasks)
    settings = ExportSettings(episodes=config.episodes, expert=config.expert)
    print(f"{len(tasks)} tasks x {config.episodes} episodes, {config.expert} expert")
    # Outside both timings: start the shared forkserver, and import LeRobot's dataset code in this process
    # (the export aggregates here; a one-off import must not be charged to whichever timing runs first).
    import lerobot.datasets.aggregate  # noqa: F401

    with make_worker_pool(config.workers) as pool:
        pool.map(abs, range(config.workers))
    for workers in sorted({config.workers, 1}, reverse=True):
        rollout_s, steps = time_rollouts(tasks, settings, workers)
        export_s = time_export(tasks, settings, workers)
        print(
            f"workers={workers}: rollouts {rollout_s:.1f}s ({steps / rollout_s:.0f} steps/s), "
            f"export {export_s:.1f}s, ratio export/rollouts = {export_s / rollout_s:.2f}"
        )


if __name__ == "__main__":
    main()
