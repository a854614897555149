"""Export expert demonstrations of Meta-World tasks or of the navigation mazes as ONE LeRobot v3 dataset.

    lerobot-dcrl-export --benchmark metaworld --tasks all --episodes 200 --dataset.root data/dcrl_metaworld
    lerobot-dcrl-export --benchmark maze --tasks all --episodes 200 --dataset.root data/dcrl_maze
    lerobot-dcrl-export --tasks fold1-train --episodes 10 --expert scripted --dataset.root data/small

Each task (a Meta-World task or a maze) is rolled out by its expert until ``--episodes`` successful episodes are kept (failed episodes
are dropped by default, ``--keep_failures`` keeps them; at most ``--max_attempts_factor x episodes``
attempts per task). Frames carry ``observation.state``, ``action``, ``next.reward``, ``next.success``,
``next.done`` and the task description as ``task``; Meta-World frames also ``next.original_reward`` (its
``next.reward`` is the paper's modified reward); maze actions are int64 action indices. ``meta/dcrl_provenance.json`` records, per task, the expert kind, attempted and kept counts and
the success rate, and the export settings.

Resumable and crash-safe: every task is first written as its own finalized LeRobot dataset under
``<root>.parts/<task>`` (renamed into place only when complete, so re-running skips finished tasks); the
parts are then aggregated with LeRobot's ``aggregate_datasets`` into a temporary directory that atomically
replaces ``<root>``. An interrupted run therefore never leaves an unreadable dataset at ``<root>``.
Tasks run in parallel worker processes (``--workers``, default: all cores).
"""

import contextlib
import dataclasses
import json
import multiprocessing as mp
import multiprocessing.pool
import os
import shlex
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from queue import Empty

import numpy as np
from tqdm import tqdm

from datasets_build.benchmarks import DEMONSTRATORS, Demonstrators, get_demonstrators
from datasets_build.card import card_kwargs, card_tags, write_card
from datasets_build.experts import (
    DemonstratorVariant,
    Episode,
    check_expert_kind,
    make_expert,
    rollout_episode,
)
from lerobot_dcrl.atomic import (
    STAGING_MARKER,
    building,
    exclusive,
    remove_directory,
    remove_stale,
    write_json,
)
from lerobot_dcrl.checks import require_finite_numbers
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config, settings_of
from lerobot_dcrl.demos.dataset import PROVENANCE_FILE, check_dataset_root, episodes_by_task
from lerobot_dcrl.hub import check_push
from lerobot_dcrl.returns import episode_metrics
from lerobot_dcrl.training.early_stopping import held_out_episodes

DEFAULT_REPO_ID = DEMONSTRATORS["metaworld"].benchmark.repo_id
DEFAULT_SEED = 100_000  # far from lerobot-eval's seeds (1000 + i), so demonstrations and eval starts differ
PART_SETTINGS_FILE = "export_settings.json"
PART_RECORD_FILE = "part_record.json"

FEATURES = DEMONSTRATORS["metaworld"].features


@dataclasses.dataclass(frozen=True)
class ExportSettings:
    """Everything that determines a task's exported episodes (stored with the parts to guard resumes)."""

    # Episodes kept per task.
    episodes: int = 10
    # The benchmark: metaworld or maze.
    benchmark: str = "metaworld"
    # The demonstrator: ppo (the committed expert of each task, experts/); metaworld: scripted; maze: planner.
    expert: str = "ppo"
    # Gaussian demonstrator noise sigma, added to each action (then clipped to [-1, 1]).
    action_noise_std: float = 0.0
    # Domain-shifted demonstrator: the gain on its actions.
    action_scale: float = 1.0
    # Domain-shifted demonstrator: steps of delay of its actions.
    action_delay: int = 0
    # Demonstrations are state sequences only (no actions).
    state_only: bool = False
    # Also keep the unsuccessful episodes (dropped by default).
    keep_failures: bool = False
    # Seed of each task's first attempt (attempt i: seed + i; far from lerobot-eval's 1000 + i).
    seed: int = DEFAULT_SEED
    # Give up on a task after this many attempts per kept episode.
    max_attempts_factor: int = 3

    def __post_init__(self):
        require_finite_numbers(self)
        if self.episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {self.episodes}")
        if self.action_noise_std < 0 or not np.isfinite(self.action_noise_std):
            raise ValueError(f"action_noise_std must be a finite number >= 0, got {self.action_noise_std}")
        if self.max_attempts_factor < 1:
            raise ValueError(f"max_attempts_factor must be >= 1, got {self.max_attempts_factor}")
        benchmark = get_demonstrators(self.benchmark)
        check_expert_kind(self.expert)
        if self.expert not in benchmark.expert_kinds:
            raise ValueError(
                f"expert {self.expert!r} is not for {self.benchmark}; use one of {benchmark.expert_kinds}"
            )
        if not self.action_scale > 0 or self.action_delay < 0:
            raise ValueError(
                f"action_scale must be > 0 and action_delay >= 0, got {self.action_scale}, {self.action_delay}"
            )
        if benchmark.benchmark.discrete_actions and not self.variant.is_identity:
            raise ValueError(
                f"demonstrator variants are for continuous actions; {self.benchmark} actions are discrete"
            )

    @property
    def variant(self) -> DemonstratorVariant:
        return DemonstratorVariant(self.action_noise_std, self.action_scale, self.action_delay)

    @property
    def bench(self) -> Demonstrators:
        return get_demonstrators(self.benchmark)

    @property
    def demo_content(self) -> str:
        return "state" if self.state_only else "state_action"


# -- one task ---------------------------------------------------------------------------------------------
def episode_seeds(settings: ExportSettings) -> range:
    """The seeds a task's attempts use, in order (the same for every task)."""
    return range(settings.seed, settings.seed + settings.episodes * settings.max_attempts_factor)


def collect_task_episodes(
    task: str, settings: ExportSettings, on_attempt: Callable[[Episode, bool], None]
) -> dict:
    """Roll out ``task``'s demonstrator; ``on_attempt(episode, kept)`` sees each attempt.

    Returns the expert's ``details``, the counts (attempted, kept, successes) and the return of every kept
    episode, in order, undiscounted
    and discounted with the paper's gamma (0.99). Meta-World's modified reward telescopes, so its undiscounted
    return hardly depends on the path; the discounted return is what a slower (noisier) demonstrator loses.
    """
    env = settings.bench.make_env(task)
    expert = make_expert(settings.expert, task, settings.benchmark)
    counts = {
        "expert_details": expert.details,
        "attempted": 0,
        "kept": 0,
        "successes": 0,
        "episode_returns": [],
        "episode_discounted_returns": [],
    }
    try:
        for seed in episode_seeds(settings):
            episode = rollout_episode(env, expert, seed, settings.variant, settings.bench.info_columns)
            keep = episode.success or settings.keep_failures
            counts["attempted"] += 1
            counts["successes"] += int(episode.success)
            counts["kept"] += int(keep)
            if keep:
                figures = episode_metrics(episode.rewards, episode.success)
                counts["episode_returns"].append(round(figures["return"], 4))
                counts["episode_discounted_returns"].append(round(figures["discounted_return"], 4))
            on_attempt(episode, keep)
            if counts["kept"] == settings.episodes:
                break
    finally:
        env.close()
    return counts


def write_episode(dataset, episode: Episode, task_string: str) -> None:
    for t in range(episode.length):
        dataset.add_frame(
            {
                "observation.state": episode.states[t],
                "action": episode.actions[t],
                "next.reward": episode.rewards[t : t + 1],
                **{name: column[t : t + 1] for name, column in episode.columns.items()},
                "next.success": episode.successes[t : t + 1],
                "next.done": episode.dones[t : t + 1],
                "task": task_string,
            }
        )
    dataset.save_episode()


@contextlib.contextmanager
def skip_noop_image_embedding() -> Iterator[None]:
    """Skip LeRobot's per-episode ``embed_images`` pass when no feature needs embedding.

    LeRobot 0.6.1's ``DatasetWriter._save_episode_data`` runs ``datasets.Dataset.map(embed_table_storage)``
    row by row on every saved episode, images or not. For a state-only dataset it returns the table
    unchanged (``embed_table_storage`` only rewrites features for which ``require_storage_embed`` holds), but
    it costs ~1.5 ms a frame, more than the simulator step. The files written are byte-for-byte the same.
    """
    from datasets.features.features import require_storage_embed
    from lerobot.datasets import dataset_writer

    original = dataset_writer.embed_images

    def embed_images(dataset):
        if any(require_storage_embed(feature) for feature in dataset.features.values()):
            return original(dataset)
        return dataset

    dataset_writer.embed_images = embed_images
    try:
        yield
    finally:
        dataset_writer.embed_images = original


def export_task_part(task: str, settings: ExportSettings, part_dir: Path, progress=None) -> dict:
    """Write ``task``'s episodes as a finalized LeRobot dataset at ``part_dir`` (skipped if already there)."""
    record_path = part_dir / PART_RECORD_FILE
    if record_path.is_file():
        return json.loads(record_path.read_text())
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    remove_stale(part_dir)  # a killed export's staging of this part (marked, ours)
    with building(part_dir) as staging:
        bench = settings.bench
        dataset = LeRobotDataset.create(
            f"parts/{task}", fps=bench.benchmark.fps, features=bench.features, root=staging, robot_type=bench.benchmark.robot_type,
            use_videos=False,
        )  # fmt: skip
        description = bench.benchmark.task_description(task)

        def on_attempt(episode: Episode, keep: bool) -> None:
            if keep:
                write_episode(dataset, episode, description)
            if progress is not None:
                progress.put((task, int(keep)))

        with skip_noop_image_embedding():
            counts = collect_task_episodes(task, settings, on_attempt)
        dataset.finalize()
        record = {
            "task": task,
            "description": description,
            "expert": settings.expert,
            **counts,
            "success_rate": counts["successes"] / counts["attempted"],
        }
        (staging / PART_RECORD_FILE).write_text(json.dumps(record, indent=2))
    return record


# -- worker processes -------------------------------------------------------------------------------------
# Workers fork from a forkserver that imported LeRobot's dataset code and Meta-World once, instead of each
# worker importing them again (seconds of CPU per worker on a 2-core machine).
_WORKER_PRELOAD = [
    "lerobot_dcrl_forkserver",  # first: the forkserver dies with the exporter, even while importing
    "datasets_build.export",
    "lerobot.datasets.lerobot_dataset",
    *sorted({module for bench in DEMONSTRATORS.values() for module in bench.benchmark.simulator_modules}),
]
_worker_progress = None  # the progress queue of this worker process (set by the pool initializer)


def _init_worker(progress) -> None:
    """One worker per core: keep its libraries' own thread pools to one thread, so workers do not contend."""
    import pyarrow
    import torch

    from lerobot_dcrl_forkserver import (
        die_with_parent,  # here: the exporter's own process must not arm itself
    )

    global _worker_progress
    die_with_parent()
    _worker_progress = progress
    pyarrow.set_cpu_count(1)
    torch.set_num_threads(1)


def make_worker_pool(workers: int, progress=None) -> mp.pool.Pool:
    """A process pool for per-task work; ``progress`` (a queue from ``worker_context()``) reaches each worker."""
    return worker_context().Pool(workers, initializer=_init_worker, initargs=(progress,))


def worker_context() -> mp.context.BaseContext:
    context = mp.get_context("forkserver")
    context.set_forkserver_preload(_WORKER_PRELOAD)
    return context


def _export_task_part_in_worker(args: tuple[str, ExportSettings, Path]) -> dict:
    return export_task_part(*args, progress=_worker_progress)


# -- the whole dataset ------------------------------------------------------------------------------------
def parts_dir_for(root: Path) -> Path:
    return root.with_name(root.name + ".parts")


def _check_parts_settings(parts_dir: Path, settings: ExportSettings) -> None:
    path = parts_dir / PART_SETTINGS_FILE
    wanted = dataclasses.asdict(settings)
    if path.is_file():
        stored = json.loads(path.read_text())
        if stored != wanted:
            raise ValueError(
                f"{parts_dir} holds tasks exported with other settings ({stored}), not {wanted}; "
                f"export to another --dataset.root or delete {parts_dir}"
            )
    else:
        parts_dir.mkdir(parents=True, exist_ok=True)
        write_json(path, wanted)


def _run_parts(tasks: list[str], settings: ExportSettings, parts_dir: Path, workers: int) -> dict[str, dict]:
    """Export every task's part (in ``workers`` processes), under one progress bar over episodes and tasks."""
    todo = [t for t in tasks if not (parts_dir / t / PART_RECORD_FILE).is_file()]
    records = {t: export_task_part(t, settings, parts_dir / t) for t in tasks if t not in todo}
    total = len(todo) * settings.episodes
    with tqdm(total=total, desc="export", unit="episode", disable=not todo) as bar:

        def task_done(record: dict) -> None:
            records[record["task"]] = record
            bar.set_postfix_str(
                f"tasks {len(records) - len(tasks) + len(todo)}/{len(todo)}, last {record['task']}"
            )

        if workers <= 1 or len(todo) <= 1:
            for task in todo:
                task_done(export_task_part(task, settings, parts_dir / task, _BarQueue(bar)))
            return {t: records[t] for t in tasks}
        queue = worker_context().Queue()
        with make_worker_pool(min(workers, len(todo)), queue) as pool:
            finished = pool.imap_unordered(
                _export_task_part_in_worker, [(t, settings, parts_dir / t) for t in todo]
            )
            for _ in todo:
                while True:
                    _drain(queue, bar)
                    try:
                        task_done(finished.next(timeout=0.2))
                        break
                    except mp.TimeoutError:
                        continue
            _drain(queue, bar)
    return {t: records[t] for t in tasks}


class _BarQueue:
    """A queue stand-in that advances the progress bar directly (in-process export)."""

    def __init__(self, bar: tqdm):
        self.bar = bar

    def put(self, item: tuple[str, int]) -> None:
        self.bar.update(item[1])


def _drain(queue, bar: tqdm) -> None:
    with contextlib.suppress(Empty):
        while True:
            _, kept = queue.get_nowait()
            bar.update(kept)


def _provenance(tasks: list[str], records: dict[str, dict], settings: ExportSettings) -> dict:
    return {
        "format_version": 1,
        "benchmark": settings.benchmark,
        "demo_content": settings.demo_content,
        # what the policy reads of the dataset (lerobot_dcrl.demos.dataset.policy_inputs): no benchmark guessed
        "policy_inputs": get_demonstrators(settings.benchmark).benchmark.policy_inputs(),
        "kept_episodes": "all" if settings.keep_failures else "successful only",
        "settings": dataclasses.asdict(settings),
        "tasks": {t: records[t] for t in tasks},
    }


def aggregate_parts(parts: list[Path], repo_id: str, out: Path) -> None:
    """The per-task part datasets ``parts`` as one LeRobot dataset at ``out`` (LeRobot's ``aggregate_datasets``),
    each part's data file kept as a file of its own (``concatenate_data=False``): concatenating appends every
    part to one growing parquet file, rewritten each time, so its cost grows with the square of the parts
    (``benchmarks/aggregate_speed.py``: 300 maze parts took 33 minutes, the last ones 15 s each)."""
    from lerobot.datasets.aggregate import aggregate_datasets

    aggregate_datasets(repo_ids=[f"parts/{p.name}" for p in parts], aggr_repo_id=repo_id, roots=list(parts),
                       aggr_root=out, concatenate_data=False)  # fmt: skip


def export_dataset(
    tasks: list[str],
    root: str | Path,
    settings: ExportSettings = ExportSettings(),
    repo_id: str = DEFAULT_REPO_ID,
    workers: int | None = None,
    parts_dir: Path | None = None,
    command: str | None = None,
) -> Path:
    """Export ``tasks`` to one LeRobot dataset at ``root``; returns ``root``. Safe to interrupt and re-run.

    ``parts_dir`` (default ``<root>.parts``) holds the finished per-task parts; datasets that share one
    (see ``subset_dataset``) reuse each other's episodes.
    """

    for task in tasks:
        settings.bench.benchmark.check_task(task)
    if not tasks:
        raise ValueError("no tasks to export")
    root = Path(root).resolve()
    _check_replaceable(root)  # before the lock: a refused root gets no lock file beside it
    with exclusive(lock_file_for(root), f"the dataset root {root}"):
        if _is_complete(root, tasks, settings):
            return _record_policy_inputs(root, settings)
        _check_replaceable(root)
        parts_dir = parts_dir or parts_dir_for(root)
        _check_parts_settings(parts_dir, settings)
        records = _run_parts(tasks, settings, parts_dir, workers or os.cpu_count() or 1)
        empty = [t for t in tasks if records[t]["kept"] == 0]
        if empty:
            raise RuntimeError(
                f"no episode kept for task(s) {empty}: the expert never succeeded (see {parts_dir})"
            )
        remove_stale(root)
        with building(root) as staging:
            aggregate_parts([parts_dir / t for t in tasks], repo_id, staging)
            _finish(staging, _provenance(tasks, records, settings), repo_id, command)
    return root


def remove_parts(root: Path) -> int:
    """Delete ``<root>.parts`` once the dataset at ``root`` is final (``--remove_parts``); returns the bytes freed.

    The parts are a second copy of the data, kept so that a rerun resumes and more tasks can be added, and so that
    ``--subset_of`` aggregates them (minutes) instead of deleting episodes from the whole (hours). Removed only
    when everything in them is the exporter's own (finished parts, their settings, marked staging)."""
    root = Path(root).resolve()
    parts_dir = parts_dir_for(root)
    if not (root / PROVENANCE_FILE).is_file():
        raise ValueError(
            f"--remove_parts: {root} is not a finished export; its parts are what a rerun resumes from"
        )
    with exclusive(lock_file_for(root), f"the dataset root {root}"):
        remove_stale(parts_dir)  # a killed removal's trash (marked, ours)
        if not parts_dir.is_dir():
            return 0
        foreign = [p.name for p in parts_dir.iterdir()
                   if p.name != PART_SETTINGS_FILE and not (p / PART_RECORD_FILE).is_file() and not (p / STAGING_MARKER).is_file()]  # fmt: skip
        if foreign:
            raise FileExistsError(f"--remove_parts: {parts_dir} holds {sorted(foreign)}, not written by lerobot-dcrl-export; "
                                  "delete it yourself if you mean to")  # fmt: skip
        freed = sum(p.stat().st_size for p in parts_dir.rglob("*") if p.is_file())
        remove_directory(parts_dir)
    return freed


def lock_file_for(root: Path) -> Path:
    """The advisory lock of a dataset root: one export or subset writes it at a time."""
    return root.with_name(root.name + ".lock")


def _check_replaceable(root: Path) -> None:
    if root.exists() and not (root / PROVENANCE_FILE).is_file():
        raise FileExistsError(
            f"{root} exists and was not written by lerobot-dcrl-export; refusing to replace it"
        )


def _finish(staging: Path, provenance: dict, repo_id: str, command: str | None) -> None:
    """Provenance, card, and ``meta/stats.json`` with sorted keys (LeRobot's aggregation orders them by a set,
    which differs from process to process; sorted, an export is the same bytes however it was interrupted)."""
    stats = staging / "meta" / "stats.json"
    stats.write_text(json.dumps(json.loads(stats.read_text()), indent=4, sort_keys=True))
    if command is not None:
        provenance["command"] = command
    (staging / PROVENANCE_FILE).write_text(json.dumps(provenance, indent=2))
    write_card(staging, repo_id)


def subset_dataset(
    source: str | Path,
    tasks: list[str],
    root: str | Path,
    repo_id: str = DEFAULT_REPO_ID,
    command: str | None = None,
    hold_out_share: float = 0.0,
) -> Path:
    """A dataset at ``root`` holding only ``tasks`` of an exported ``source`` dataset; with ``hold_out_share``,
    without the last share of each task's episodes (``lerobot_dcrl.training.early_stopping.held_out_episodes``: the
    episodes early stopping validates on, recorded in the subset's provenance as ``held_out``).

    This is how a fold's training set is made: ``--subset_of data/all --tasks fold3-train`` writes a dataset
    with the 45 training tasks of fold 3 and no episode of its five test tasks. Nothing is rolled out again;
    episodes keep the source's order. Where the source's ``.parts`` still hold every wanted task (exported with
    the same settings) and nothing is held out, the subset aggregates those parts (LeRobot's
    ``aggregate_datasets``, as the export did: minutes); otherwise it is cut from the source dataset itself
    with LeRobot's ``delete_episodes``, which re-processes every kept episode's metadata and slows with the
    dataset's size (hours for a fold's 4,500 episodes; the measurement is in docs/datasets.md).
    """
    from lerobot.datasets.dataset_tools import delete_episodes
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    source = check_dataset_root(source).resolve()
    target = Path(root).resolve()
    if target == source or source in target.parents:
        raise ValueError(f"--dataset.root {root} is {'the source dataset' if target == source else 'inside the source dataset'} "
                         f"{source}: the subset would replace it; choose a --dataset.root outside it")  # fmt: skip
    provenance = json.loads((source / PROVENANCE_FILE).read_text())
    missing = [t for t in tasks if t not in provenance["tasks"]]
    if missing:
        raise ValueError(f"{source} has no episodes of task(s) {missing}; export them there first")
    settings = ExportSettings(**provenance["settings"])
    _check_replaceable(target)
    held_out_record = {"share": hold_out_share}
    with exclusive(lock_file_for(target), f"the dataset root {target}"):
        if _is_complete(target, tasks, settings, hold_out_share):
            return _record_policy_inputs(target, settings)
        _check_replaceable(target)
        dataset = LeRobotDataset(repo_id, root=source)
        wanted = {provenance["tasks"][t]["description"] for t in tasks}
        episodes = dataset.meta.episodes
        dropped = [i for i in range(dataset.meta.total_episodes) if episodes[i]["tasks"][0] not in wanted]
        if hold_out_share:
            by_task = {d: e for d, e in episodes_by_task(repo_id, source).items() if d in wanted}
            held_out_record["episodes"] = held_out_episodes(by_task, hold_out_share)
            dropped = sorted({*dropped, *held_out_record["episodes"]})
        remove_stale(target)
        ordered = [t for t in provenance["tasks"] if t in tasks]  # the source's order
        parts = _finished_parts(parts_dir_for(source), ordered, settings) if not hold_out_share else None
        with building(target) as staging:
            if parts is not None:
                aggregate_parts(parts, repo_id, staging)
            elif dropped:
                delete_episodes(dataset, dropped, output_dir=staging, repo_id=repo_id)
            else:
                shutil.copytree(source, staging)
            records = {t: provenance["tasks"][t] for t in tasks}
            subset = {**_provenance(tasks, records, settings), "subset_of": str(source)}
            if hold_out_share:
                subset["held_out"] = held_out_record
            _finish(staging, subset, repo_id, command)
    return target


def _finished_parts(parts_dir: Path, tasks: list[str], settings: ExportSettings) -> list[Path] | None:
    """The finished parts of ``tasks`` in ``parts_dir`` if every one is there, exported with ``settings``."""
    stored = parts_dir / PART_SETTINGS_FILE
    if not stored.is_file() or json.loads(stored.read_text()) != dataclasses.asdict(settings):
        return None
    parts = [parts_dir / t for t in tasks]
    return parts if all((p / PART_RECORD_FILE).is_file() for p in parts) else None


def _record_policy_inputs(root: Path, settings: ExportSettings) -> Path:
    """A finished dataset exported before its provenance recorded ``policy_inputs`` gets them (the only key
    added; nothing else is rewritten, nothing rolled out again): re-running its export command upgrades it."""
    path = root / PROVENANCE_FILE
    stored = json.loads(path.read_text())
    if "policy_inputs" not in stored:
        write_json(path, {**stored, "policy_inputs": _provenance([], {}, settings)["policy_inputs"]})
    return root


def _is_complete(root: Path, tasks: list[str], settings: ExportSettings, hold_out_share: float = 0.0) -> bool:
    """Whether ``root`` already holds exactly ``tasks`` exported with ``settings`` (a subset: without the
    episodes ``hold_out_share`` holds out)."""
    path = root / PROVENANCE_FILE
    if not path.is_file():
        return False
    stored = json.loads(path.read_text())
    held_out = stored.get("held_out", {}).get("share", 0.0)
    return (
        stored["settings"] == dataclasses.asdict(settings)
        and list(stored["tasks"]) == tasks
        and held_out == hold_out_share
    )


def summarize(root: str | Path, repo_id: str = DEFAULT_REPO_ID) -> str:
    """A human-readable summary of an exported dataset, loaded back with ``LeRobotDataset``."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root = check_dataset_root(root)
    dataset = LeRobotDataset(repo_id, root=root)
    provenance = json.loads((root / PROVENANCE_FILE).read_text())
    lines = [
        f"dataset {repo_id} at {root}",
        f"  {dataset.meta.total_episodes} episodes, {dataset.meta.total_frames} frames, "
        f"{dataset.meta.total_tasks} tasks, fps {dataset.meta.fps}, demo content: {provenance['demo_content']}",
        f"  {'task':<30} {'expert':<9} {'kept':>5} {'tried':>6} {'success':>8}",
    ]
    for task, record in provenance["tasks"].items():
        lines.append(
            f"  {task:<30} {record['expert']:<9} {record['kept']:>5} {record['attempted']:>6} "
            f"{record['success_rate']:>8.0%}"
        )
    return "\n".join(lines)


def push_to_hub(root: str | Path, hub_repo_id: str) -> None:
    """Upload an exported dataset with its card (uses the token of ``huggingface-cli login``; never printed)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(hub_repo_id, root=check_dataset_root(root))
    dataset.push_to_hub(tags=card_tags(root), **card_kwargs(root, hub_repo_id))


@dataclasses.dataclass
class ExportDatasetConfig:
    # The dataset's directory (required).
    root: Path | None = None
    # Its id: to load it with, and the Hub repository of --dataset.push_to_hub (default local/dcrl_<benchmark>).
    repo_id: str | None = None
    # Upload it to --dataset.repo_id, with its card (the token of huggingface-cli login).
    push_to_hub: bool = False


@dataclasses.dataclass(frozen=True)
class ExportConfig(ExportSettings):
    """``lerobot-dcrl-export``'s flags: the export settings above, and the command's own."""

    dataset: ExportDatasetConfig = dataclasses.field(default_factory=ExportDatasetConfig)
    # Meta-World: names, difficulty groups, all, fold<k>[-train] (default fold1); mazes: MAP01.., train, test,
    # all (default all).
    tasks: str | None = None
    # Parallel worker processes (default: one per core).
    workers: int | None = None
    # Write only --tasks of this exported dataset (e.g. a fold's training tasks), from its parts.
    subset_of: Path | None = None
    # With --subset_of: leave out the last SHARE of each task's episodes (early stopping's validation set).
    hold_out_share: float = 0.0
    # Once the dataset is final, delete <root>.parts (a second copy of the data, kept to resume and add tasks,
    # and from which --subset_of builds a subset in minutes instead of hours; docs/datasets.md).
    remove_parts: bool = False

    def __post_init__(self):
        super().__post_init__()
        if self.dataset.root is None:
            raise ValueError("--dataset.root is required: the directory to write the dataset to")
        if self.tasks is not None and not self.tasks.strip(" ,"):  # '' would otherwise mean the default fold
            raise ValueError(
                "--tasks is empty: name tasks (reach-v3,push-v3), a group or fold (fold1-train), or all"
            )
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"--workers must be >= 1 (leave it out for one per core), got {self.workers}")
        if self.hold_out_share and self.subset_of is None:
            raise ValueError(
                "--hold_out_share holds episodes out of a subset: give --subset_of=<exported dataset>"
            )
        if self.remove_parts and self.subset_of is not None:
            raise ValueError(
                "--remove_parts deletes the parts of the dataset an export writes; a subset has none (to free the "
                "source's, rerun its export command with --remove_parts=true: a finished export only removes them)"
            )

    def settings(self) -> ExportSettings:
        """The settings that determine the episodes (what the parts store)."""
        return settings_of(self, ExportSettings)


@one_line_errors("lerobot-dcrl-export")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(ExportConfig, argv, "lerobot-dcrl-export")
    bench = get_demonstrators(config.benchmark)
    tasks = bench.benchmark.resolve_tasks(config.tasks if config.tasks is not None else bench.default_tasks)
    repo_id = config.dataset.repo_id or bench.benchmark.repo_id
    command = shlex.join(["lerobot-dcrl-export", *(sys.argv[1:] if argv is None else argv)])
    check_push(config.dataset.push_to_hub, repo_id, "dataset")
    root = config.dataset.root
    if config.subset_of is not None:
        root = subset_dataset(config.subset_of, tasks, root, repo_id, command, config.hold_out_share)
    else:
        root = export_dataset(tasks, root, config.settings(), repo_id, config.workers, command=command)
    print(summarize(root, repo_id))
    if config.remove_parts:
        print(f"removed {parts_dir_for(root)} ({remove_parts(root) / 2**20:.1f} MiB)")
    if config.dataset.push_to_hub:
        push_to_hub(root, repo_id)


if __name__ == "__main__":
    main()
