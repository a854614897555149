"""Demonstrations read from a LeRobot dataset built by ``datasets_build``.

The dataset holds one episode per demonstration; its ``task`` strings are the tasks' natural-language
descriptions. Beside ``meta/info.json`` the exporter writes ``meta/dcrl_provenance.json`` (expert kind,
attempted/kept counts and success rate per task, and ``demo_content``: whether demonstrations are
state-action sequences or state-only). Only JSON and parquet are read: nothing is unpickled.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_dcrl.demos.collection import (
    DemonstrationCollection,
    pad_demonstrations,
    sample_demonstration_indices,
)

PROVENANCE_FILE = Path("meta") / "dcrl_provenance.json"
STATE_KEY = "observation.state"
ACTION_KEY = "action"
DEMO_CONTENTS = ("state_action", "state")


def check_dataset_root(root: str | Path) -> Path:
    """Fail clearly when ``root`` is not a local LeRobot dataset (LeRobot would otherwise try the Hub)."""
    root = Path(root)
    if not (root / "meta" / "info.json").is_file():
        raise FileNotFoundError(
            f"no LeRobot dataset at {root} (meta/info.json is missing); build one with "
            f"`dcrl-export --root {root} ...` (see README)"
        )
    return root


def read_provenance(root: str | Path) -> dict:
    """The exporter's provenance record, or an empty record for datasets built elsewhere."""
    path = check_dataset_root(root) / PROVENANCE_FILE
    if not path.is_file():
        return {"demo_content": "state_action", "tasks": {}}
    with open(path) as f:
        return json.load(f)


def demo_content(root: str | Path) -> str:
    """``state_action`` or ``state``: what each step of the dataset's demonstrations holds."""
    content = read_provenance(root).get("demo_content", "state_action")
    if content not in DEMO_CONTENTS:
        raise ValueError(f"{Path(root) / PROVENANCE_FILE}: unknown demo_content {content!r}")
    return content


def demonstration_dim(root: str | Path, expected_state_dim: int) -> int:
    """Per-step size of a dataset's demonstrations, checking its state size against the benchmark's."""
    with open(check_dataset_root(root) / "meta" / "info.json") as f:
        features = json.load(f)["features"]
    for key in (STATE_KEY, ACTION_KEY):
        if key not in features:
            raise ValueError(f"dataset {root} has no {key!r} feature; it is not a demonstration dataset")
    (state_dim,) = features[STATE_KEY]["shape"]
    if state_dim != expected_state_dim:
        raise ValueError(
            f"dataset {root} has {state_dim}-dim states, but this benchmark's states are {expected_state_dim}-dim "
            "(a dataset of the other benchmark?)"
        )
    (action_dim,) = features[ACTION_KEY]["shape"]
    return state_dim if demo_content(root) == "state" else state_dim + action_dim


def episodes_by_task(repo_id: str, root: str | Path) -> dict[str, list[int]]:
    """Task string -> the dataset's episode indices of that task (from the episode metadata only)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata(repo_id, root=check_dataset_root(root))
    table = meta.episodes.select_columns(["episode_index", "tasks"]).to_dict()
    result: dict[str, list[int]] = {}
    for episode_index, tasks in zip(table["episode_index"], table["tasks"], strict=True):
        result.setdefault(tasks[0], []).append(int(episode_index))
    return result


@dataclass
class DemonstrationBank:
    """The demonstrations of some tasks, as ``(T, d)`` float32 arrays keyed by task string."""

    demonstrations: dict[str, list[np.ndarray]]
    demo_content: str
    state_dim: int
    dim: int  # per-step vector size: state_dim, plus the action dim for state-action demonstrations

    def n_available(self, task: str) -> int:
        return len(self.demonstrations.get(task, []))

    def sample(self, task: str, n: int, rng: np.random.Generator, max_len: int) -> DemonstrationCollection:
        """A collection of ``n`` distinct demonstrations of ``task``, padded to ``max_len`` steps."""
        if task not in self.demonstrations:
            raise KeyError(
                f"no demonstrations of task {task!r} in this bank (it has: {sorted(self.demonstrations)})"
            )
        chosen = sample_demonstration_indices(self.n_available(task), n, rng)
        demos = [self.demonstrations[task][i] for i in chosen]
        return pad_demonstrations(demos, max_len, self.dim)

    @classmethod
    def from_dataset(
        cls, repo_id: str, root: str | Path, tasks: list[str] | None = None
    ) -> "DemonstrationBank":
        """Load the demonstrations of ``tasks`` (task strings; all when None) from a local LeRobot dataset."""
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        root = check_dataset_root(root)
        content = demo_content(root)
        by_task = episodes_by_task(repo_id, root)
        wanted = list(by_task) if tasks is None else tasks
        missing = [t for t in wanted if t not in by_task]
        if missing:
            raise ValueError(f"dataset {root} has no demonstrations of task(s) {missing}")
        episodes = sorted(e for t in wanted for e in by_task[t])
        frames = LeRobotDataset(repo_id, root=root, episodes=episodes).hf_dataset.with_format("numpy")
        columns = [STATE_KEY] if content == "state" else [STATE_KEY, ACTION_KEY]
        table = frames.select_columns([*columns, "episode_index"])[:]
        vectors = np.concatenate([np.asarray(table[c], dtype=np.float32) for c in columns], axis=1)
        episode_index = np.asarray(table["episode_index"])
        if not np.isfinite(vectors).all():
            bad = sorted({int(e) for e in episode_index[~np.isfinite(vectors).all(axis=1)]})
            raise ValueError(f"dataset {root}: episode(s) {bad} contain NaN or inf in {columns}")
        starts = _episode_starts(episode_index)
        per_episode = {e: vectors[a:b] for e, (a, b) in starts.items()}
        return cls(
            demonstrations={t: [per_episode[e] for e in by_task[t]] for t in wanted},
            demo_content=content,
            state_dim=np.asarray(table[STATE_KEY]).shape[1],
            dim=vectors.shape[1],
        )


def _episode_starts(episode_index: np.ndarray) -> dict[int, tuple[int, int]]:
    """Episode index -> (first row, end row) for a frame table sorted by episode."""
    boundaries = np.flatnonzero(np.diff(episode_index)) + 1
    starts = np.concatenate([[0], boundaries])
    ends = np.concatenate([boundaries, [len(episode_index)]])
    return {int(episode_index[a]): (int(a), int(b)) for a, b in zip(starts, ends, strict=True)}
