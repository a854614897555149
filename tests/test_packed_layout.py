"""The packed batch layout computes what the padded one computes: same losses and gradients on the same sample."""

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.policies.factory import make_policy_config

from lerobot_dcrl.demos.training import TrainingBatch
from lerobot_dcrl.envs.metaworld_tasks import PAPER_STATE_INDICES
from lerobot_dcrl.modeling_dcrl import DcrlPolicy
from lerobot_dcrl.network.ragged import PackedLayout, Sequences, bucket

CONTINUOUS = {"state": 39, "action": 4, "discrete": False}
DISCRETE = {"state": 7, "action": 1, "discrete": True}


def _policy(kind: dict) -> DcrlPolicy:
    torch.manual_seed(0)
    features = {
        "input_features": {
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(kind["state"],))
        },
        "output_features": {"action": PolicyFeature(type=FeatureType.ACTION, shape=(kind["action"],))},
    }
    config = make_policy_config(
        "dcrl", device="cpu", discrete_actions=kind["discrete"],
        state_indices=None if kind["discrete"] else list(PAPER_STATE_INDICES),
        dropout=0.0, **features,
    )  # fmt: skip
    return DcrlPolicy(config)


def _sample(kind: dict, n_per_sample: list[int], history_lengths: list[int], seed: int = 0) -> TrainingBatch:
    """A packed sample with collections of the given sizes (lengths 1..40) and histories of the given lengths."""
    rng = np.random.default_rng(seed)
    demo_lengths = np.zeros((len(n_per_sample), 5), np.int64)
    for b, n in enumerate(n_per_sample):
        demo_lengths[b, :n] = rng.integers(1, 41, size=n)
    total, steps = int(demo_lengths.sum()), int(sum(history_lengths))
    states = rng.normal(size=(total, kind["state"])).astype(np.float32)
    if kind["discrete"]:
        demo_actions = rng.integers(4, size=(total, 1)).astype(np.float32)
        actions = rng.integers(4, size=(steps, 1)).astype(np.float32)
    else:
        demo_actions = rng.uniform(-1, 1, size=(total, 4)).astype(np.float32)
        actions = rng.uniform(-1, 1, size=(steps, 4)).astype(np.float32)
    history = rng.normal(size=(steps, kind["state"])).astype(np.float32)
    return TrainingBatch(
        np.concatenate([states, demo_actions], 1), demo_lengths, history, actions, np.array(history_lengths)
    )


def _loss_and_gradients(policy: DcrlPolicy, sample: TrainingBatch, layout: str):
    policy.config.batch_layout = layout
    policy.zero_grad()
    per_sample, _ = policy.behaviour_cloning_loss(sample)
    per_sample.mean().backward()
    return per_sample.detach(), {
        name: p.grad.clone() for name, p in policy.named_parameters() if p.grad is not None
    }


@pytest.mark.parametrize("kind", [CONTINUOUS, DISCRETE], ids=["continuous", "discrete"])
def test_packed_loss_and_gradients_equal_the_padded_ones(kind):
    policy = _policy(kind)
    sample = _sample(  # histories past SELF_ATTENTION_CHUNK (128) are decoded in chunks of queries
        kind, n_per_sample=[0, 1, 2, 3, 4, 5, 5, 1], history_lengths=[1, 7, 300, 2, 12, 129, 5, 19]
    )
    packed_loss, packed_grads = _loss_and_gradients(policy, sample, "packed")
    padded_loss, padded_grads = _loss_and_gradients(policy, sample, "padded")
    torch.testing.assert_close(packed_loss, padded_loss, atol=1e-5, rtol=1e-5)
    assert packed_grads.keys() == padded_grads.keys() and "network.demo_embedding.weight" in packed_grads
    for name, grad in packed_grads.items():
        torch.testing.assert_close(grad, padded_grads[name], atol=1e-5, rtol=1e-4, msg=name)


def test_a_batch_without_any_demonstration_is_the_no_demonstration_policy():
    policy = _policy(CONTINUOUS)
    sample = _sample(CONTINUOUS, n_per_sample=[0, 0, 0], history_lengths=[3, 9, 1])
    empty = TrainingBatch(
        sample.demo_steps[:0],
        sample.demo_lengths[:, :0],
        sample.history,
        sample.actions,
        sample.history_lengths,
    )
    for layout in ("packed", "padded"):
        policy.config.batch_layout = layout
        with torch.no_grad():
            torch.testing.assert_close(policy.sample_features(empty), policy.sample_features(sample))


def test_packed_features_ignore_what_the_padded_layout_pads_with():
    """The packed features of one sample do not depend on the other samples of its batch (no leak between
    the sequences a bucket holds)."""
    policy = _policy(CONTINUOUS)
    sample = _sample(CONTINUOUS, n_per_sample=[3, 2], history_lengths=[6, 30])
    alone = TrainingBatch(
        sample.demo_steps[: sample.demo_lengths[0].sum()], sample.demo_lengths[:1], sample.history[:6],
        sample.actions[:6], sample.history_lengths[:1],
    )  # fmt: skip
    with torch.no_grad():
        torch.testing.assert_close(policy.sample_features(sample)[:6], policy.sample_features(alone))


def test_buckets_cover_every_query_once_and_pad_little():
    lengths = torch.tensor([1, 5, 8, 40, 41, 120, 3, 7])
    starts = torch.cumsum(lengths, 0) - lengths
    sequences = Sequences.spans(starts, lengths, int(lengths.sum()), causal=True)
    for chunk in (None, 16):
        buckets = bucket(sequences, query_chunk=chunk)
        slots = buckets.query_index[buckets.query_slot]
        torch.testing.assert_close(slots, torch.arange(int(lengths.sum())))  # each query in its own slot
        assert buckets.padded_work <= 2 * buckets.real_work
    layout = PackedLayout.build(torch.tensor([[4, 2, 0], [0, 0, 0]]), torch.tensor([3, 2]))
    assert layout.demo_lengths.tolist() == [[4, 2, 0], [1, 0, 0]]  # the empty collection's zero step
    assert layout.demo_source.tolist() == [0, 1, 2, 3, 4, 5, -1]
    with pytest.raises(ValueError, match="at least one step"):
        PackedLayout.build(torch.tensor([[4]]), torch.tensor([0]))
