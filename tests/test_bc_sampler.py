"""The behaviour-cloning sample (supplementary 3.3): whole-demonstration histories, collections that never hold
a history's own episode, and several histories decoded against one encoded collection."""

import numpy as np
import pytest
import torch

from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.demos.training import TrainingBatch, group_histories, sample_training_batch, uniform_frames
from tests.test_packed_layout import CONTINUOUS, DISCRETE, _loss_and_gradients, _policy, _sample


def _bank(episodes_per_task=(6, 2, 9), seed=0) -> DemonstrationBank:
    """A bank of tasks with the given episode counts, episodes of 3..40 steps, 39-dim states, 4-dim actions."""
    rng = np.random.default_rng(seed)
    task_ids = np.repeat(np.arange(len(episodes_per_task)), episodes_per_task)
    lengths = rng.integers(3, 41, size=len(task_ids))
    starts = np.cumsum(lengths) - lengths
    total = int(lengths.sum())
    return DemonstrationBank(
        states=rng.normal(size=(total, 39)).astype(np.float32),
        actions=rng.uniform(-1, 1, size=(total, 4)).astype(np.float32),
        starts=starts, lengths=lengths, episode_index=np.arange(len(task_ids)), first_index=starts,
        task_ids=task_ids, tasks=[f"task-{i}" for i in range(len(episodes_per_task))], demo_content="state_action",
    )  # fmt: skip


def _collection_rows(bank: DemonstrationBank, batch: TrainingBatch) -> list[list[int]]:
    """The bank rows of each collection's demonstrations, recovered from their steps (first state + length)."""
    out, offset = [], 0
    for lengths in batch.demo_lengths:
        rows = []
        for length in lengths[lengths > 0]:
            first = batch.demo_steps[offset, :39]
            rows.append(
                next(
                    r for r in range(len(bank.lengths))
                    if bank.lengths[r] == length and np.array_equal(bank.states[bank.starts[r]], first)
                )
            )  # fmt: skip
            offset += int(length)
        out.append(rows)
    return out


@pytest.mark.parametrize("per_collection", [1, 3, 8])
def test_whole_histories_train_every_step_and_never_see_their_own_episode(per_collection):
    bank = _bank()
    rng = np.random.default_rng(1)
    episodes, _ = uniform_frames(bank, 64, rng)
    batch = sample_training_batch(bank, episodes, 5, rng, histories_per_collection=per_collection)
    rows = bank.rows_of_episodes(episodes)
    np.testing.assert_array_equal(batch.history_lengths, bank.lengths[rows])  # every step has its loss
    np.testing.assert_array_equal(batch.history, np.concatenate([bank.states[bank.starts[r] : bank.starts[r] + bank.lengths[r]] for r in rows]))  # fmt: skip
    np.testing.assert_array_equal(batch.actions, np.concatenate([bank.actions[bank.starts[r] : bank.starts[r] + bank.lengths[r]] for r in rows]))  # fmt: skip
    collections = _collection_rows(bank, batch)
    readers = batch.collection_of_history
    for c, demo_rows in enumerate(collections):
        histories = rows[readers == c]
        assert 1 <= len(histories) <= per_collection and 1 <= len(demo_rows) <= 5
        assert len(set(demo_rows)) == len(demo_rows)  # distinct demonstrations
        assert set(bank.task_ids[demo_rows]) == set(bank.task_ids[histories])  # one task
        assert not set(demo_rows) & set(histories.tolist())  # never a history's own episode
    if per_collection > 1:
        assert len(collections) < batch.size  # collections are shared
    else:
        assert batch.history_collection is None and len(collections) == batch.size


def test_a_task_with_two_episodes_still_leaves_one_for_the_collection():
    bank = _bank((2,))
    groups = group_histories(bank, np.array([0, 1, 0, 1, 1]), per_collection=4)
    for group in groups:  # the two episodes never share a group: the other one is the collection
        assert len({[0, 1, 0, 1, 1][i] for i in group}) == 1
    assert sorted(np.concatenate(groups).tolist()) == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="histories_per_collection must be >= 1"):
        group_histories(bank, np.array([0]), per_collection=0)


def _expanded(sample: TrainingBatch) -> TrainingBatch:
    """The same (collection, history) pairs with a copy of the collection for every history."""
    offsets = np.concatenate([[0], np.cumsum(sample.demo_lengths.sum(1))])
    steps = [sample.demo_steps[offsets[c] : offsets[c + 1]] for c in sample.collection_of_history]
    return TrainingBatch(
        np.concatenate(steps), sample.demo_lengths[sample.collection_of_history], sample.history,
        sample.actions, sample.history_lengths,
    )  # fmt: skip


@pytest.mark.parametrize("kind", [CONTINUOUS, DISCRETE], ids=["continuous", "discrete"])
def test_k_histories_against_one_collection_equal_k_separate_samples(kind):
    policy = _policy(kind)
    collections = _sample(kind, n_per_sample=[3, 0, 5, 1], history_lengths=[1, 1, 1, 1], seed=2)
    histories = _sample(kind, n_per_sample=[0] * 7, history_lengths=[5, 40, 1, 17, 33, 8, 2], seed=3)
    shared = TrainingBatch(
        collections.demo_steps, collections.demo_lengths, histories.history, histories.actions,
        histories.history_lengths, history_collection=np.array([2, 0, 2, 3, 0, 2, 1]),
    )  # fmt: skip
    shared_loss, shared_grads = _loss_and_gradients(policy, shared, "packed")
    for reference, layout in ((_expanded(shared), "packed"), (shared, "padded")):
        loss, grads = _loss_and_gradients(policy, reference, layout)
        torch.testing.assert_close(shared_loss, loss, atol=1e-5, rtol=1e-5)
        assert grads.keys() == shared_grads.keys() and "network.demo_embedding.weight" in grads
        for name, grad in grads.items():
            torch.testing.assert_close(shared_grads[name], grad, atol=1e-5, rtol=1e-4, msg=name)
    bad = TrainingBatch(*(getattr(shared, f) for f in ("demo_steps", "demo_lengths", "history", "actions",
                                                        "history_lengths")), np.array([4, 0, 0, 0, 0, 0, 0]))  # fmt: skip
    with pytest.raises(ValueError, match="must read one of the 4 collections"):
        policy.behaviour_cloning_loss(bad)
