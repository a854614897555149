"""Behaviour-cloning training samples (supplementary 3.3), drawn from a demonstration bank.

For each sampled frame (episode ``e``, step ``f``) of the training dataset:
- the collection: ``n ~ Uniform{1..k}`` distinct demonstrations of ``e``'s task, excluding ``e`` itself
  (so the policy cannot copy its own trajectory), with ``k = min(max_demos, episodes of the task - 1)``;
- the history: ``e``'s own observations of steps ``0..f``, with the demonstrator's actions as targets at
  every one of those steps. The decoder is causal, so the loss at every step of the history costs no more
  than the loss at step ``f`` alone; each step's prediction sees only steps before and at it.

Fine-tuning on the k demonstrations of a test task (``sample_finetuning_batch``) follows supplementary 3.3
instead: the collection is ``n ~ Uniform{1..k}`` distinct ones of the k, and the history one of the k, drawn
uniformly and whole (it may also be in the collection: the paper counts k x sum_i k!/(k-i)! samples).
"""

from dataclasses import dataclass

import numpy as np

from lerobot_dcrl.demos.collection import sample_demonstration_indices
from lerobot_dcrl.demos.dataset import DemonstrationBank


@dataclass
class TrainingBatch:
    """B training samples, packed: only real steps are stored (the network's packed layout reads them as they
    are; ``padded`` gives the padded arrays of the reference layout).

    Sample ``b``'s collection is ``demo_lengths[b]`` (0 for unused slots); its demonstrations' steps follow
    one another in ``demo_steps``, samples in order. Its history is ``history_lengths[b]`` steps of
    ``history``, with the demonstrator's action at each of them in ``actions``.
    """

    demo_steps: np.ndarray  # (sum of demo_lengths, dim) float32
    demo_lengths: np.ndarray  # (B, max_demos) int64, 0 for unused slots
    history: np.ndarray  # (sum of history_lengths, state_dim) float32
    actions: np.ndarray  # (sum of history_lengths, action_dim) float32, or (…,) int64 indices
    history_lengths: np.ndarray  # (B,) int64, >= 1

    @property
    def size(self) -> int:
        return len(self.history_lengths)

    def padded(self) -> "PaddedTrainingBatch":
        """The same samples padded: collections to (B, max_demos, T_max, dim) with T_max the longest
        demonstration, histories to the longest history; zeros past every length."""
        max_len = int(self.demo_lengths.max(initial=0))
        demos = _pad_spans(self.demo_steps, self.demo_lengths.flatten(), max_len)
        steps = int(self.history_lengths.max())
        return PaddedTrainingBatch(
            demos.reshape(*self.demo_lengths.shape, max_len, self.demo_steps.shape[-1]),
            self.demo_lengths,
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


def sample_training_batch(
    bank: DemonstrationBank,
    episode_index: np.ndarray,
    frame_index: np.ndarray,
    max_demos: int,
    rng: np.random.Generator,
) -> TrainingBatch:
    """Collections and histories for frames (``episode_index``, step ``frame_index`` within the episode)."""
    rows = bank.rows_of_episodes(episode_index)
    others = [bank.episodes_of(bank.tasks[bank.task_ids[row]]) for row in rows]
    chosen = choose_collections([o[o != row] for o, row in zip(others, rows, strict=True)], max_demos, rng)
    return _training_batch(bank, chosen, rows, frame_index)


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
    return _training_batch(bank, chosen, rows, bank.lengths[rows] - 1)


def _training_batch(
    bank: DemonstrationBank, chosen: np.ndarray, rows: np.ndarray, frame_index: np.ndarray
) -> TrainingBatch:
    """Collections of the bank rows ``chosen`` (B, max_demos; -1 unused) and histories of episodes ``rows``
    up to their steps ``frame_index``, with the demonstrator's actions as targets."""
    present = chosen >= 0
    demo_lengths = np.where(present, bank.lengths[np.where(present, chosen, 0)], 0).astype(np.int64)
    demo_frames = span_rows(bank.starts[chosen[present]], demo_lengths[present])
    history_lengths = (frame_index + 1).astype(np.int64)
    history_frames = span_rows(bank.starts[rows], history_lengths)
    return TrainingBatch(
        bank.steps(demo_frames), demo_lengths, bank.states[history_frames], bank.actions[history_frames],
        history_lengths,
    )  # fmt: skip
