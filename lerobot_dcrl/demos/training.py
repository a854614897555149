"""Behaviour-cloning training samples (supplementary 3.3), drawn from a demonstration bank.

A sample is a collection ``d`` and a history ``h`` (supplementary 3.3). For each sampled episode ``e`` of the
training dataset:
- the history: the whole of ``e`` (its states, with the demonstrator's action as the target at every step).
  The decoder is causal, so one pass gives every step's prediction, each seeing only the steps before and at
  it;
- the collection: ``n ~ Uniform{1..k}`` distinct demonstrations of ``e``'s task, excluding ``e`` itself
  (so the policy cannot copy its own trajectory), with ``k = min(max_demos, episodes of the task - 1)``.

``lerobot-train`` draws frames uniformly over the dataset, so an episode is drawn with probability
proportional to its length; the loss is averaged over the steps of each history, then over the histories,
so every step of the dataset carries the same expected weight (docs/policy.md).

Several histories per collection (``histories_per_collection = k``): the batch's histories of one task are
grouped, up to ``k`` a group, and each group is decoded against ONE collection drawn from the task's other
episodes (none of the group's own), so the encoder's cost (most of a sample's) is shared by ``k``
histories. Each (collection, history) pair is drawn as before; only pairs of the same group share the
collection. ``TrainingBatch.history_collection`` says which collection each history reads.

The prefix sampler (``frame_index`` given: the history is ``e``'s steps ``0..f``) was this project's
sample before whole histories; it weights step ``t`` of a ``T``-step episode by ``(H_T - H_t) / T`` and
under-trains the end of every task. It stays as the reference of ``benchmarks/bc_throughput.py`` and of the
quality check in docs/results.md (``--policy.bc_history=prefix``).

Fine-tuning on the k demonstrations of a test task (``sample_finetuning_batch``) follows supplementary 3.3
instead: the collection is ``n ~ Uniform{1..k}`` distinct ones of the k, and the history one of the k, drawn
uniformly and whole (it may also be in the collection: the paper counts k x sum_i k!/(k-i)! samples).
"""

from dataclasses import dataclass

import numpy as np

from lerobot_dcrl.demos.collection import sample_demonstration_indices
from lerobot_dcrl.demos.dataset import DemonstrationBank

HISTORIES_PER_COLLECTION = 4  # the dcrl policy's default (chosen by measurement: docs/benchmarks.md)


@dataclass
class TrainingBatch:
    """B training samples (histories) over C <= B collections, packed: only real steps are stored (the
    network's packed layout reads them as they are; ``padded`` gives the padded arrays of the reference
    layout, one collection per history).

    Collection ``c`` is ``demo_lengths[c]`` (0 for unused slots); its demonstrations' steps follow one
    another in ``demo_steps``, collections in order. History ``b`` is ``history_lengths[b]`` steps of
    ``history``, with the demonstrator's action at each of them in ``actions``, and reads collection
    ``history_collection[b]`` (None: collection ``b``, one collection per history).
    """

    demo_steps: np.ndarray  # (sum of demo_lengths, dim) float32
    demo_lengths: np.ndarray  # (C, max_demos) int64, 0 for unused slots
    history: np.ndarray  # (sum of history_lengths, state_dim) float32
    actions: np.ndarray  # (sum of history_lengths, action_dim) float32, or (…,) int64 indices
    history_lengths: np.ndarray  # (B,) int64, >= 1
    history_collection: np.ndarray | None = None  # (B,) int64 in 0..C-1; None: the identity (C = B)

    @property
    def size(self) -> int:
        return len(self.history_lengths)

    @property
    def collection_of_history(self) -> np.ndarray:
        """(B,) the collection each history reads."""
        if self.history_collection is None:
            return np.arange(self.size)
        return self.history_collection

    def padded(self) -> "PaddedTrainingBatch":
        """The same samples padded, one collection per history (a shared collection repeated): collections
        to (B, max_demos, T_max, dim) with T_max the longest demonstration, histories to the longest history;
        zeros past every length."""
        max_len = int(self.demo_lengths.max(initial=0))
        demos = _pad_spans(self.demo_steps, self.demo_lengths.flatten(), max_len)
        demos = demos.reshape(*self.demo_lengths.shape, max_len, self.demo_steps.shape[-1])
        collection = self.collection_of_history
        steps = int(self.history_lengths.max())
        return PaddedTrainingBatch(
            demos[collection],
            self.demo_lengths[collection],
            _pad_spans(self.history, self.history_lengths, steps),
            _pad_spans(self.actions, self.history_lengths, steps),
            self.history_lengths,
        )


@dataclass
class PaddedTrainingBatch:
    demos: np.ndarray  # (B, max_demos, T, dim), zero past each length
    demo_lengths: np.ndarray  # (B, max_demos), 0 for unused slots
    history: np.ndarray  # (B, t, state_dim), zero past each length
    actions: np.ndarray  # (B, t, action_dim): the demonstrator's action at each history step
    history_lengths: np.ndarray  # (B,)


def span_rows(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Concatenated row ranges ``starts[i] : starts[i] + lengths[i]`` (flat int64)."""
    lengths = lengths.astype(np.int64)
    offsets = np.cumsum(lengths) - lengths
    return np.arange(lengths.sum()) - np.repeat(offsets - starts.astype(np.int64), lengths)


def _pad_spans(flat: np.ndarray, lengths: np.ndarray, width: int) -> np.ndarray:
    """Consecutive spans of ``flat`` (sum of lengths, …) -> (len(lengths), width, …), zeros past each span."""
    out = np.zeros((len(lengths), width, *flat.shape[1:]), dtype=flat.dtype)
    out[np.arange(width) < lengths[:, None]] = flat
    return out


def check_trainable(bank: DemonstrationBank) -> None:
    """Every task needs two episodes: one to imitate, one other as its demonstration."""
    single = [t for i, t in enumerate(bank.tasks) if np.sum(bank.task_ids == i) < 2]
    if single:
        raise ValueError(f"dcrl training needs >= 2 episodes per task; these tasks have one: {single}")


def choose_collections(
    candidates: list[np.ndarray], max_demos: int, rng: np.random.Generator, fixed_n: bool = False
) -> np.ndarray:
    """Per item, ``n ~ Uniform{1..k}`` (``n = k`` if ``fixed_n``) distinct bank rows of its candidates, with
    ``k = min(max_demos, len(candidates))``: (B, max_demos), -1 in unused slots (the paper's collections, for
    BC samples and RL episodes alike). ``max_demos = 0``: no demonstration (the no-demonstration policy)."""
    chosen = np.full((len(candidates), max_demos), -1, dtype=np.int64)
    for i, rows in enumerate(candidates if max_demos > 0 else []):
        k = min(max_demos, len(rows))
        n = k if fixed_n else rng.integers(1, k + 1)
        chosen[i, :n] = rows[sample_demonstration_indices(len(rows), n, rng)]
    return chosen


def group_histories(bank: DemonstrationBank, rows: np.ndarray, per_collection: int) -> list[np.ndarray]:
    """Positions in ``rows`` (bank rows of the batch's histories) grouped to share a collection: histories of
    one task, in batch order, up to ``per_collection`` a group, and never so many distinct episodes that
    the task has none left for the collection."""
    if per_collection < 1:
        raise ValueError(f"histories_per_collection must be >= 1, got {per_collection}")
    if per_collection == 1:  # one collection per history, in batch order
        return [np.array([i]) for i in range(len(rows))]
    groups: list[np.ndarray] = []
    for task_id in dict.fromkeys(bank.task_ids[rows].tolist()):
        available = int(np.sum(bank.task_ids == task_id))
        group: list[int] = []
        for position in np.flatnonzero(bank.task_ids[rows] == task_id):
            distinct = len(set(rows[group].tolist()) | {int(rows[position])})
            if group and (len(group) == per_collection or distinct > available - 1):
                groups.append(np.array(group))
                group = []
            group.append(int(position))
        groups.append(np.array(group))
    return groups


def sample_training_batch(
    bank: DemonstrationBank,
    episode_index: np.ndarray,
    max_demos: int,
    rng: np.random.Generator,
    histories_per_collection: int = 1,
    frame_index: np.ndarray | None = None,
) -> TrainingBatch:
    """Samples for the episodes ``episode_index`` (dataset indices, one history each): whole histories, or
    the prefixes up to steps ``frame_index`` (the reference sampler, see the module docstring), their
    collections shared by up to ``histories_per_collection`` histories of a task."""
    rows = bank.rows_of_episodes(episode_index)
    groups = group_histories(bank, rows, histories_per_collection)
    candidates = []
    for group in groups:
        task_rows = np.flatnonzero(bank.task_ids == bank.task_ids[rows[group[0]]])
        candidates.append(np.setdiff1d(task_rows, rows[group]))
    chosen = choose_collections(candidates, max_demos, rng)
    history_collection = np.empty(len(rows), np.int64)
    for c, group in enumerate(groups):
        history_collection[group] = c
    lengths = bank.lengths[rows] if frame_index is None else np.asarray(frame_index) + 1
    shared = histories_per_collection > 1
    return _training_batch(bank, chosen, rows, lengths, history_collection if shared else None)


def uniform_frames(
    bank: DemonstrationBank, size: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """``size`` frames drawn uniformly over all of the bank's frames, as ``lerobot-train``'s shuffled sampler
    draws them: their dataset episode indices and steps within the episode."""
    rows = np.searchsorted(
        np.cumsum(bank.lengths), rng.integers(int(bank.lengths.sum()), size=size), side="right"
    )
    return bank.episode_index[rows], rng.integers(bank.lengths[rows])


def sample_finetuning_batch(
    bank: DemonstrationBank, demo_rows: np.ndarray, batch_size: int, rng: np.random.Generator
) -> TrainingBatch:
    """``batch_size`` fine-tuning samples from the bank rows ``demo_rows`` of the k demonstrations at hand:
    collections of ``n ~ Uniform{1..k}`` distinct ones, each with one of the k as its whole history."""
    chosen = choose_collections([demo_rows] * batch_size, len(demo_rows), rng)
    rows = rng.choice(demo_rows, size=batch_size)
    return _training_batch(bank, chosen, rows, bank.lengths[rows])


def _training_batch(
    bank: DemonstrationBank,
    chosen: np.ndarray,
    rows: np.ndarray,
    history_lengths: np.ndarray,
    history_collection: np.ndarray | None = None,
) -> TrainingBatch:
    """Collections of the bank rows ``chosen`` (C, max_demos; -1 unused) and the first ``history_lengths``
    steps of episodes ``rows`` as histories, with the demonstrator's actions as targets."""
    present = chosen >= 0
    demo_lengths = np.where(present, bank.lengths[np.where(present, chosen, 0)], 0).astype(np.int64)
    demo_frames = span_rows(bank.starts[chosen[present]], demo_lengths[present])
    history_lengths = np.asarray(history_lengths).astype(np.int64)
    history_frames = span_rows(bank.starts[rows], history_lengths)
    return TrainingBatch(
        bank.steps(demo_frames), demo_lengths, bank.states[history_frames], bank.actions[history_frames],
        history_lengths, history_collection,
    )  # fmt: skip
