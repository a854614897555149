"""Few-shot fine-tuning (supplementary 3.3): its samples and its stopping rule, on a real exported dataset."""

import copy

import numpy as np
import pytest
import torch

from datasets_build.export import DEFAULT_REPO_ID
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.demos.training import sample_finetuning_batch
from lerobot_dcrl.training.finetune import FinetuneSettings, finetune_policy


@pytest.fixture(scope="module")
def bank(exported_root):
    return DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)


@pytest.fixture(scope="module")
def policy(exported_root):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    from lerobot_dcrl import DcrlConfig

    meta = LeRobotDatasetMetadata(DEFAULT_REPO_ID, root=exported_root)
    return make_policy(DcrlConfig(device="cpu"), ds_meta=meta).eval()


def test_finetuning_samples_use_only_the_k_demonstrations(bank):
    """k = 1 of a task's 2 episodes: every history and every demonstration step of a batch is that episode, step
    for step (matched by content, not length), and each collection holds it once."""
    task_rows = bank.episodes_of(bank.tasks[0])
    assert len(task_rows) == 2  # one to leave out
    k_rows = task_rows[:1]
    batch = sample_finetuning_batch(bank, k_rows, 64, np.random.default_rng(0))
    assert ((batch.demo_lengths > 0).sum(1) == 1).all()  # n ~ Uniform{1..k}

    def episode(row):
        frames = slice(bank.starts[row], bank.starts[row] + bank.lengths[row])
        return bank.states[frames], bank.actions[frames]

    allowed = [episode(row) for row in k_rows]
    offset = 0
    for length in batch.history_lengths:  # whole demonstrations as histories
        states, actions = batch.history[offset : offset + length], batch.actions[offset : offset + length]
        offset += length
        assert any(len(s) == length and np.array_equal(s, states) and np.array_equal(a, actions)
                   for s, a in allowed)  # fmt: skip
    steps = {bytes(np.ascontiguousarray(row)) for row in bank.steps(np.concatenate([
        np.arange(bank.starts[r], bank.starts[r] + bank.lengths[r]) for r in k_rows]))}  # fmt: skip
    assert all(bytes(np.ascontiguousarray(row)) in steps for row in batch.demo_steps)


@pytest.mark.slow
def test_finetuning_stops_at_the_first_step_under_the_threshold(policy, bank):
    k_rows = bank.episodes_of(bank.tasks[0])
    never = FinetuneSettings(batch_size=4, loss_threshold=-1.0, max_steps=6)
    reference = finetune_policy(copy.deepcopy(policy), bank, k_rows, never)
    assert not reference.reached_threshold and reference.updates == 6
    first_best = int(np.argmin(reference.losses))
    threshold = reference.losses[first_best] + 1e-9  # first crossed at step first_best
    tuned = copy.deepcopy(policy)
    result = finetune_policy(
        tuned, bank, k_rows, FinetuneSettings(batch_size=4, loss_threshold=threshold, max_steps=6)
    )
    assert result.reached_threshold and len(result.losses) == first_best + 1 and result.updates == first_best
    np.testing.assert_allclose(result.losses, reference.losses[: first_best + 1])

    untouched = copy.deepcopy(policy)
    at_once = finetune_policy(untouched, bank, k_rows, FinetuneSettings(batch_size=4, loss_threshold=1e9))
    assert at_once.updates == 0 and len(at_once.losses) == 1
    for before, after in zip(policy.parameters(), untouched.parameters(), strict=True):
        torch.testing.assert_close(before, after)


def test_default_threshold_is_the_papers_squared_error_one(policy):
    from lerobot_dcrl.training.finetune import loss_threshold

    assert loss_threshold(policy, FinetuneSettings()) == 0.05  # continuous Meta-World actions


def test_no_demonstration_is_a_clear_error(policy, bank):
    with pytest.raises(ValueError, match="at least one demonstration"):
        finetune_policy(policy, bank, np.array([], dtype=np.int64), FinetuneSettings())
