"""The DCRL network on its own (no LeRobot): axial attention against a plain reference, masks, invariances."""

import itertools
import math

import pytest
import torch
import torch.nn.functional as F  # noqa: N812

from lerobot_dcrl.network.dcrl_network import DcrlNetwork, DcrlNetworkConfig
from lerobot_dcrl.network.encoder import DemonstrationEncoder

torch.manual_seed(0)
H, HEADS = 16, 4


def _plain_block(block, x):
    """One post-norm encoder layer on an unpadded sequence x (L, H), written out with plain tensor ops."""
    attention, (ff_in, _, _, ff_out) = block.attention, block.feedforward

    def project(linear, z):
        return (z @ linear.weight.T + linear.bias).view(len(z), HEADS, -1).transpose(0, 1)

    q, k, v = project(attention.query, x), project(attention.key, x), project(attention.value, x)
    weights = torch.softmax(q @ k.transpose(1, 2) / math.sqrt(H // HEADS), dim=-1)
    attended = (weights @ v).transpose(0, 1).reshape(len(x), H) @ attention.out.weight.T + attention.out.bias
    x = F.layer_norm(x + attended, (H,), block.norm1.weight, block.norm1.bias)
    hidden = torch.relu(x @ ff_in.weight.T + ff_in.bias) @ ff_out.weight.T + ff_out.bias
    return F.layer_norm(x + hidden, (H,), block.norm2.weight, block.norm2.bias)


def _reference_encoder(encoder, x, lengths):
    """Per-axis loops: each demonstration alone along time, each time step alone across the demos present."""
    batch, n, steps, _ = x.shape
    valid = torch.arange(steps) < lengths.unsqueeze(-1)
    x = x * valid.unsqueeze(-1)
    for layer in encoder.layers:
        y = torch.zeros_like(x)
        for b in range(batch):
            if layer.axis == "time":
                for i in range(n):
                    if lengths[b, i] > 0:
                        y[b, i, : lengths[b, i]] = _plain_block(layer.block, x[b, i, : lengths[b, i]])
            else:
                for t in range(steps):
                    present = valid[b, :, t]
                    if present.any():
                        y[b, present, t] = _plain_block(layer.block, x[b, present, t])
        x = y
    return x


def test_axial_encoder_matches_the_per_axis_reference():
    encoder = DemonstrationEncoder(H, HEADS, 32, n_temporal=2, n_cross=2, dropout=0.0).eval()
    assert [layer.axis for layer in encoder.layers] == ["time", "demos", "time", "demos"]
    x = torch.randn(2, 3, 7, H)
    lengths = torch.tensor([[7, 3, 0], [5, 6, 2]])
    valid = torch.arange(7) < lengths.unsqueeze(-1)
    with torch.no_grad():
        fast = encoder(x, valid)
        slow = _reference_encoder(encoder, x, lengths)
    torch.testing.assert_close(fast, slow, atol=1e-5, rtol=1e-5)


def _network(discrete=False, window=None):
    config = DcrlNetworkConfig(
        demo_dim=5, observation_dim=3, action_dim=4 if discrete else 2, discrete_actions=discrete, hidden_dim=H,
        n_heads=HEADS, feedforward_dim=32, history_window=window,
    )  # fmt: skip
    return DcrlNetwork(config).eval()


@pytest.fixture
def inputs():
    demos = torch.randn(2, 3, 6, 5)
    lengths = torch.tensor([[6, 2, 4], [3, 6, 1]])
    return demos, lengths, torch.randn(2, 8, 3)


@torch.no_grad()
def test_padding_steps_and_absent_demonstrations_change_nothing(inputs):
    net, (demos, lengths, history) = _network(), inputs
    reference = net(demos, lengths, history)
    noisy = demos.clone()
    noisy[0, 1, 2:] = 1e3  # past demo 1's length
    noisy[1, 2, 1:] = -7.0
    torch.testing.assert_close(net(noisy, lengths, history), reference)
    extra = torch.cat([noisy, torch.randn(2, 2, 6, 5)], dim=1)  # two absent demonstrations (length 0)
    torch.testing.assert_close(
        net(extra, torch.cat([lengths, torch.zeros(2, 2, dtype=torch.long)], 1), history), reference
    )
    longer = torch.cat([demos, torch.randn(2, 3, 4, 5)], dim=2)  # more padding steps
    torch.testing.assert_close(net(longer, lengths, history), reference, atol=1e-5, rtol=1e-5)


@torch.no_grad()
def test_output_is_invariant_to_the_order_of_demonstrations(inputs):
    net, (demos, lengths, history) = _network(), inputs
    order = torch.tensor([2, 0, 1])
    torch.testing.assert_close(
        net(demos[:, order], lengths[:, order], history), net(demos, lengths, history), atol=1e-5, rtol=1e-5
    )


@torch.no_grad()
def test_demonstrations_matter(inputs):
    net, (demos, lengths, history) = _network(), inputs
    assert not torch.allclose(net(demos, lengths, history), net(torch.randn_like(demos), lengths, history))


@torch.no_grad()
def test_no_demonstration_is_an_all_zero_demonstration(inputs):
    net, (_, _, history) = _network(), inputs
    none = net(torch.zeros(2, 0, 0, 5), torch.zeros(2, 0, dtype=torch.long), history)
    zero_step = net(torch.zeros(2, 1, 1, 5), torch.ones(2, 1, dtype=torch.long), history)
    torch.testing.assert_close(none, zero_step)
    all_absent = net(torch.randn(2, 2, 4, 5), torch.zeros(2, 2, dtype=torch.long), history)
    torch.testing.assert_close(all_absent, zero_step)


@torch.no_grad()
@pytest.mark.parametrize("window", [None, 4])
def test_history_is_causal_and_the_cache_reproduces_the_full_pass(inputs, window):
    net, (demos, lengths, history) = _network(window=window), inputs
    full = net(demos, lengths, history)
    changed_future = history.clone()
    changed_future[:, 5:] += 3.0
    torch.testing.assert_close(net(demos, lengths, changed_future)[:, :5], full[:, :5])
    memory, cache, steps = net.encode(demos, lengths), None, []
    for t in range(history.shape[1]):
        out, cache = net.decode(memory, history[:, t : t + 1], cache)
        steps.append(out)
    torch.testing.assert_close(torch.cat(steps, 1), full, atol=1e-5, rtol=1e-5)
    if window is not None:
        assert len(cache.positions) == window - 1  # only what future steps can still see
        changed_past = history.clone()
        changed_past[:, :4] += 3.0  # steps 0-3: outside the last-4 window (4-7) of step 7
        torch.testing.assert_close(net(demos, lengths, changed_past)[:, 7], full[:, 7])
        assert not torch.allclose(net(demos, lengths, changed_past)[:, 6], full[:, 6])


@torch.no_grad()
def test_the_history_cache_grows_by_doubling_not_by_copying_every_step(inputs):
    """Each step writes its keys and values into the cache's buffers; they are reallocated (a copy of the
    history) only when full, at twice the steps: O(log L) copies per episode instead of one per step, and the
    steps decoded through a chunk first, then one by one, equal the full pass."""
    net, (demos, lengths, _) = _network(), inputs
    history = torch.randn(2, 40, 3)
    memory, cache, buffers = net.encode(demos, lengths), None, []
    for t in range(history.shape[1]):
        _, cache = net.decode(memory, history[:, t : t + 1], cache)
        buffers.append(cache.keys_values[0][0].data_ptr())
    reallocations = sum(a != b for a, b in itertools.pairwise(buffers))
    assert reallocations <= 1 + math.ceil(math.log2(history.shape[1]))
    assert cache.keys_values[0][0].shape[2] >= len(cache.positions) == history.shape[1]
    out, cache = net.decode(memory, history[:, :3], None)  # a chunk, then single steps after it
    steps = [out]
    for t in range(3, history.shape[1]):
        out, cache = net.decode(memory, history[:, t : t + 1], cache)
        steps.append(out)
    torch.testing.assert_close(torch.cat(steps, 1), net(demos, lengths, history), atol=1e-5, rtol=1e-5)


def test_continuous_head_gaussian_log_prob_entropy_and_bc_loss(inputs):
    net, (demos, lengths, history) = _network(), inputs
    features = net(demos, lengths, history)
    distribution = net.action_head.distribution(features)
    actions = torch.rand(2, 8, 2) * 2 - 1
    assert distribution.log_prob(actions).shape == (2, 8) and distribution.entropy().shape == (2, 8)
    mean = net.action_head.mode(features)
    torch.testing.assert_close(net.action_head.behaviour_cloning_loss(features, mean), torch.zeros(2, 8))
    loss = net.action_head.behaviour_cloning_loss(features, actions).mean()
    loss.backward()
    assert net.demo_embedding.weight.grad.abs().sum() > 0  # gradients reach the demonstration encoder
    assert net.value(features).shape == (2, 8)


def test_discrete_head_categorical_log_prob_entropy_and_cross_entropy(inputs):
    net, (demos, lengths, history) = _network(discrete=True), inputs
    features = net(demos, lengths, history)
    distribution = net.action_head.distribution(features)
    actions = torch.randint(0, 4, (2, 8))
    assert distribution.log_prob(actions).shape == (2, 8)
    assert (distribution.entropy() <= math.log(4) + 1e-6).all()
    torch.testing.assert_close(
        net.action_head.behaviour_cloning_loss(features, actions), -distribution.log_prob(actions)
    )
    assert net.action_head.mode(features).shape == (2, 8)


def test_wrong_input_sizes_are_clear_errors(inputs):
    net, (demos, lengths, history) = _network(), inputs
    with pytest.raises(ValueError, match="demonstration steps have 4 features, expected 5"):
        net(demos[..., :4], lengths, history)
    with pytest.raises(ValueError, match="history steps have 2 features, expected 3"):
        net(demos, lengths, history[..., :2])
