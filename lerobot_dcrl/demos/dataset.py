"""Demonstrations read from a LeRobot dataset built by ``datasets_build``.

The dataset holds one episode per demonstration; its ``task`` strings are the tasks' natural-language
descriptions. Beside ``meta/info.json`` the exporter writes ``meta/dcrl_provenance.json`` (expert kind,
attempted/kept counts and success rate per task, and ``demo_content``: whether demonstrations are
state-action sequences or state-only). Only JSON and parquet are read: nothing is unpickled.
"""

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_dcrl.demos.collection import DemonstrationCollection, sample_demonstration_indices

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
            f"`lerobot-dcrl-export --dataset.root {root} ...` (see README)"
        )
    return root


def demonstration_root(repo_id: str, root: str | Path | None) -> Path:
    """Where the demonstrations' LeRobot dataset lies: ``root`` when given; else LeRobot's cache of ``repo_id``
    (``HF_LEROBOT_HOME/<repo_id>``), downloaded from the Hub first when it is not there (not with
    ``HF_HUB_OFFLINE=1``: then a clear error)."""
    if root:
        return check_dataset_root(root)
    from huggingface_hub import constants as hub
    from lerobot.utils import constants

    cached = Path(constants.HF_LEROBOT_HOME) / repo_id
    if (cached / "meta" / "info.json").is_file():
        return cached
    if hub.HF_HUB_OFFLINE or os.environ.get("HF_HUB_OFFLINE", "").lower() in ("1", "true", "yes"):
        raise ValueError(
            f"the demonstrations {repo_id!r} are not in LeRobot's cache ({cached}) and HF_HUB_OFFLINE=1 forbids "
            "downloading them: unset HF_HUB_OFFLINE, or pass --env.demo_root=<a local copy>"
        )
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return Path(LeRobotDataset(repo_id).root)


def read_provenance(root: str | Path) -> dict:
    """The exporter's provenance record, or an empty record for datasets built elsewhere."""
    path = check_dataset_root(root) / PROVENANCE_FILE
    if not path.is_file():
        return {"demo_content": "state_action", "tasks": {}}
    with open(path) as f:
        return json.load(f)


def demonstrator_figures(root: str | Path, tasks: list[str] | None = None) -> dict[str, dict[str, float]]:
    """Per task (all, or ``tasks``), from the exporter's provenance record: the demonstrators' success rate over
    the episodes they attempted, and the mean (discounted) return over the episodes kept in the dataset (all of
    them attempted when failures are kept, the successful ones otherwise)."""
    return {
        task: {
            "success": r["successes"] / r["attempted"],
            "return": float(np.mean(r["episode_returns"])),
            "discounted_return": float(np.mean(r["episode_discounted_returns"])),
        }
        for task, r in read_provenance(root)["tasks"].items()
        if tasks is None or task in tasks
    }


@dataclass(frozen=True)
class PolicyInputs:
    """What a dataset tells the dcrl policy trained on it (the provenance's ``policy_inputs``, written by the
    exporter from the benchmark registry, ``Benchmark.policy_inputs``), so that the policy knows no benchmark."""

    state_dim: int
    paper_state_indices: tuple[int, ...] | None  # the dims the paper's policy reads (None: all)
    discrete_actions: bool
    action_size: int  # the action's dims, or the number of action indices when discrete
    demo_max_len: int  # the longest demonstration (the benchmark's episode length)


def policy_inputs(root: str | Path) -> PolicyInputs | None:
    """The dataset's ``PolicyInputs``, from its provenance; None for a dataset this project did not export."""
    provenance = read_provenance(root)
    stored = provenance.get("policy_inputs")
    if stored is None and "benchmark" in provenance:
        raise ValueError(
            f"{Path(root) / PROVENANCE_FILE} was exported before datasets recorded what a policy reads "
            f"(policy_inputs): re-run its export command (it adds them; nothing is rolled out again): "
            f"{provenance.get('command', 'lerobot-dcrl-export --dataset.root ' + str(root) + ' ...')}"
        )
    if stored is None:
        return None
    indices = stored["paper_state_indices"]
    return PolicyInputs(int(stored["state_dim"]), None if indices is None else tuple(int(i) for i in indices),
                        bool(stored["discrete_actions"]), int(stored["action_size"]), int(stored["demo_max_len"]))  # fmt: skip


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
    """Every episode of some tasks, as flat frame arrays plus an episode table.

    Frames of all episodes are concatenated: ``states`` (N, state_dim) and ``actions`` (N, action_dim).
    Episode ``e`` (a row of the table, not a dataset episode index) spans rows ``starts[e]:starts[e] +
    lengths[e]`` and belongs to task ``tasks[task_ids[e]]``. A demonstration step is the state, followed by
    the action unless ``demo_content == "state"``.
    """

    states: np.ndarray
    actions: np.ndarray
    starts: np.ndarray  # (E,) int64
    lengths: np.ndarray  # (E,) int64
    episode_index: np.ndarray  # (E,) the dataset's episode indices
    first_index: np.ndarray  # (E,) the dataset's global frame index of each episode's first frame
    task_ids: np.ndarray  # (E,) int64 into ``tasks``
    tasks: list[str]
    demo_content: str

    @property
    def state_dim(self) -> int:
        return self.states.shape[1]

    @property
    def dim(self) -> int:
        """Per-step size of a demonstration: state_dim, plus the action size for state-action ones."""
        return self.state_dim + (0 if self.demo_content == "state" else self.actions.shape[1])

    def episodes_of(self, task: str) -> np.ndarray:
        """Table rows of ``task``'s episodes."""
        if task not in self.tasks:
            raise KeyError(f"no demonstrations of task {task!r} in this bank (it has: {self.tasks})")
        return np.flatnonzero(self.task_ids == self.tasks.index(task))

    def rows_of_episodes(self, episode_index: np.ndarray) -> np.ndarray:
        """Table rows of dataset episode indices (an error for an episode not in the bank)."""
        rows = np.searchsorted(self.episode_index, episode_index)
        rows = np.minimum(rows, len(self.episode_index) - 1)
        if not np.array_equal(self.episode_index[rows], episode_index):
            raise KeyError(
                f"episode(s) {np.setdiff1d(episode_index, self.episode_index)} are not in the bank"
            )
        return rows

    def n_available(self, task: str) -> int:
        return len(self.episodes_of(task)) if task in self.tasks else 0

    def steps(self, frames: np.ndarray) -> np.ndarray:
        """Demonstration steps (…, dim) of frame rows (…): the state, then the action unless state-only."""
        if self.demo_content == "state":
            return self.states[frames]
        return np.concatenate([self.states[frames], self.actions[frames]], axis=-1)

    def collection(self, episodes: np.ndarray, max_len: int) -> DemonstrationCollection:
        """Episodes (…, n) (table rows; -1 = no demonstration) as a padded collection (…, n, max_len, dim)."""
        present = episodes >= 0
        rows = np.where(present, episodes, 0)
        lengths = np.where(present, self.lengths[rows], 0)
        if lengths.size and lengths.max() > max_len:
            raise ValueError(f"a demonstration has {lengths.max()} steps, more than max_len={max_len}")
        steps = np.arange(max_len)
        frame = self.starts[rows][..., None] + np.minimum(steps, np.maximum(lengths[..., None] - 1, 0))
        vectors = self.steps(frame)
        vectors[steps >= lengths[..., None]] = 0.0
        return DemonstrationCollection(vectors.astype(np.float32, copy=False), lengths.astype(np.int64))

    def sample(self, task: str, n: int, rng: np.random.Generator, max_len: int) -> DemonstrationCollection:
        """A collection of ``n`` distinct demonstrations of ``task``, padded to ``max_len`` steps."""
        candidates = self.episodes_of(task)
        return self.collection(candidates[sample_demonstration_indices(len(candidates), n, rng)], max_len)

    @classmethod
    def from_dataset(
        cls, repo_id: str, root: str | Path, tasks: list[str] | None = None
    ) -> "DemonstrationBank":
        """Load the episodes of ``tasks`` (task strings; all when None) from a local LeRobot dataset."""
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        root = check_dataset_root(root)
        by_task = episodes_by_task(repo_id, root)
        wanted = list(by_task) if tasks is None else tasks
        missing = [t for t in wanted if t not in by_task]
        if missing:
            raise ValueError(f"dataset {root} has no demonstrations of task(s) {missing}")
        episodes = sorted(e for t in wanted for e in by_task[t])
        frames = LeRobotDataset(repo_id, root=root, episodes=episodes).hf_dataset.with_format("numpy")
        table = frames.select_columns([STATE_KEY, ACTION_KEY, "episode_index", "index"])[:]
        states = np.asarray(table[STATE_KEY], dtype=np.float32)
        actions = np.asarray(table[ACTION_KEY], dtype=np.float32).reshape(len(states), -1)
        frame_episode = np.asarray(table["episode_index"])
        finite = np.isfinite(states).all(axis=1) & np.isfinite(actions).all(axis=1)
        if not finite.all():
            bad = sorted({int(e) for e in frame_episode[~finite]})
            raise ValueError(
                f"dataset {root}: episode(s) {bad} contain NaN or inf in {STATE_KEY} or {ACTION_KEY}"
            )
        spans = _episode_starts(frame_episode)
        task_of = {e: t for t in wanted for e in by_task[t]}
        order = sorted(spans)
        return cls(
            states=states,
            actions=actions,
            starts=np.array([spans[e][0] for e in order], dtype=np.int64),
            lengths=np.array([spans[e][1] - spans[e][0] for e in order], dtype=np.int64),
            episode_index=np.array(order, dtype=np.int64),
            first_index=np.asarray(table["index"], dtype=np.int64)[[spans[e][0] for e in order]],
            task_ids=np.array([wanted.index(task_of[e]) for e in order], dtype=np.int64),
            tasks=wanted,
            demo_content=demo_content(root),
        )


def _episode_starts(episode_index: np.ndarray) -> dict[int, tuple[int, int]]:
    """Episode index -> (first row, end row) for a frame table sorted by episode."""
    boundaries = np.flatnonzero(np.diff(episode_index)) + 1
    starts = np.concatenate([[0], boundaries])
    ends = np.concatenate([boundaries, [len(episode_index)]])
    return {int(episode_index[a]): (int(a), int(b)) for a, b in zip(starts, ends, strict=True)}
