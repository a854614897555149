"""Behaviour cloning of the demonstration-conditioned network in plain PyTorch (no LeRobot import).

What the ``dcrl`` policy computes on a training sample, kept apart from LeRobot so that a machine with nothing
but PyTorch can train the same network on the same samples (``tools/gpu_train_dcbc.py``):

- ``DcrlInputs``: raw states and demonstrations -> the network's inputs (standardized with the training
  dataset's statistics, the selected state coordinates, one-hot discrete actions);
- ``sample_features``: the decoder features of every history step of a packed ``TrainingBatch``, in the packed
  or the padded layout (the same features);
- ``behaviour_cloning_loss``: the paper's loss (squared error, or cross-entropy for discrete actions) at
  every step of each history, averaged per sample (per history: ``lerobot-train`` draws a history's
  episode with probability proportional to its length, so each dataset step weighs the same).
"""

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor, nn
from torch.nn import functional as F  # noqa: N812

from lerobot_dcrl.demos.training import TrainingBatch
from lerobot_dcrl.envs.maze import state as maze_state
from lerobot_dcrl.network.attention import lengths_to_mask
from lerobot_dcrl.network.dcrl_network import DcrlNetwork
from lerobot_dcrl.network.ragged import PackedLayout

BATCH_LAYOUTS = ("packed", "padded")
# What the network sees of a state: `selected` (the paper's: the state_indices coordinates, standardized);
# `maze_egocentric` (mazes, our choice): those without the raw heading, plus lerobot_dcrl.envs.maze.state.egocentric
STATE_FEATURES = ("selected", "maze_egocentric")


class DcrlInputs(nn.Module):
    """The network's input preparation, with the training dataset's state statistics as buffers."""

    def __init__(
        self,
        state_dim: int,
        state_indices: Sequence[int],
        action_dim: int,
        discrete_actions: bool,
        n_discrete_actions: int,
        demo_content: str,
        min_state_std: float,
        state_features: str = "selected",
    ):
        super().__init__()
        if state_features not in STATE_FEATURES:
            raise ValueError(f"state_features must be one of {STATE_FEATURES}, got {state_features!r}")
        if state_features == "maze_egocentric" and state_dim != maze_state.STATE_DIM:
            raise ValueError(
                f"state_features=maze_egocentric reads the maze's {maze_state.STATE_DIM}-value state, but "
                f"observation.state has {state_dim}"
            )
        self.state_features = state_features
        self.state_dim, self.action_dim = state_dim, action_dim
        self.discrete_actions, self.n_discrete_actions = discrete_actions, n_discrete_actions
        self.demo_content, self.min_state_std = demo_content, min_state_std
        self.register_buffer(
            "state_indices", torch.tensor(list(state_indices), dtype=torch.long), persistent=False
        )
        # the selected coordinates the network reads as they are (maze_egocentric drops the raw heading)
        kept = [i for i, index in enumerate(state_indices)
                if state_features == "selected" or index != maze_state.HEADING]  # fmt: skip
        self.register_buffer("kept", torch.tensor(kept, dtype=torch.long), persistent=False)
        self.register_buffer("state_mean", torch.zeros(state_dim))
        self.register_buffer("state_std", torch.ones(state_dim))

    @property
    def observation_dim(self) -> int:
        extra = maze_state.EGOCENTRIC_DIM if self.state_features == "maze_egocentric" else 0
        return len(self.kept) + extra

    @property
    def raw_demo_dim(self) -> int:
        """Per-step size of the demonstrations taken in (full state, plus action unless state-only)."""
        return self.state_dim + (0 if self.demo_content == "state" else self.action_dim)

    @property
    def demo_dim(self) -> int:
        """Per-step size of a demonstration inside the network (discrete actions one-hot)."""
        if self.demo_content == "state":
            return self.observation_dim
        return self.observation_dim + (self.n_discrete_actions if self.discrete_actions else self.action_dim)

    def set_state_statistics(self, mean, std) -> None:
        self.state_mean.copy_(torch.as_tensor(np.asarray(mean), dtype=torch.float32).reshape(-1))
        self.state_std.copy_(torch.as_tensor(np.asarray(std), dtype=torch.float32).reshape(-1))

    def prepare_states(self, states: Tensor) -> Tensor:
        """Raw states (…, state_dim) -> standardized, selected network observations (…, observation_dim); with
        ``maze_egocentric``, the heading replaced by its egocentric features (computed from the raw state)."""
        std = self.state_std.clamp_min(self.min_state_std)
        selected = ((states - self.state_mean) / std)[..., self.state_indices]
        if self.state_features == "selected":
            return selected
        return torch.cat([selected[..., self.kept], maze_state.egocentric(states)], -1)

    def prepare_demo_steps(self, steps: Tensor) -> Tensor:
        """Raw demonstration steps (…, raw_demo_dim) -> network demonstration steps (…, demo_dim)."""
        actions = steps[..., self.state_dim :]
        if self.discrete_actions and actions.shape[-1]:  # action index -> one-hot
            actions = F.one_hot(actions[..., 0].long(), self.n_discrete_actions).to(steps.dtype)
        return torch.cat([self.prepare_states(steps[..., : self.state_dim]), actions], -1)

    def prepare_demos(self, demos: Tensor, lengths: Tensor) -> Tensor:
        """Raw demonstrations (B, n, T, raw_demo_dim) -> network demonstration steps, zero past each length."""
        return self.prepare_demo_steps(demos) * lengths_to_mask(lengths, demos.shape[2]).unsqueeze(-1)


def sample_features(network: DcrlNetwork, inputs: DcrlInputs, sample: TrainingBatch, layout: str) -> Tensor:
    """Decoder features (N_h, H) of every history step of a packed sample, in (sample, time) order, with
    gradients, computed in ``layout`` (``packed`` or ``padded``: the same features; last-k histories are
    always computed padded)."""
    device = inputs.state_mean.device
    if layout == "padded" or network.config.history_window is not None:
        padded = sample.padded()
        demos, demo_lengths, history, history_lengths = (
            torch.from_numpy(x).to(device)
            for x in (padded.demos, padded.demo_lengths, padded.history, padded.history_lengths)
        )
        features = network(
            inputs.prepare_demos(demos, demo_lengths), demo_lengths, inputs.prepare_states(history)
        )
        return features[lengths_to_mask(history_lengths, history.shape[1])]
    demo_steps, demo_lengths, history, history_lengths, history_collection = (
        torch.from_numpy(x).to(device)
        for x in (
            sample.demo_steps, sample.demo_lengths, sample.history, sample.history_lengths,
            sample.collection_of_history,
        )
    )  # fmt: skip
    packed = PackedLayout.build(demo_lengths, history_lengths, history_collection=history_collection)
    return network.forward_packed(
        inputs.prepare_demo_steps(demo_steps), inputs.prepare_states(history), packed
    )


def sample_actions(inputs: DcrlInputs, sample: TrainingBatch) -> Tensor:
    """The sample's actions, flat: (N_h, A), or (N_h,) indices when discrete."""
    actions = torch.from_numpy(sample.actions).to(inputs.state_mean.device)
    return actions.reshape(-1).long() if inputs.discrete_actions else actions


def per_sample_mean(per_step: Tensor, history_lengths: np.ndarray) -> Tensor:
    """Mean over each sample's history steps of a flat per-step quantity (N_h,) -> (B,)."""
    lengths = torch.from_numpy(history_lengths).to(per_step.device)
    sample = torch.repeat_interleave(torch.arange(len(lengths), device=per_step.device), lengths)
    return per_step.new_zeros(len(lengths)).index_add(0, sample, per_step) / lengths


def behaviour_cloning_loss(
    network: DcrlNetwork, inputs: DcrlInputs, sample: TrainingBatch, layout: str
) -> Tensor:
    """Per-sample loss (B,): the behaviour-cloning loss at every step of each history, averaged."""
    features = sample_features(network, inputs, sample, layout)
    per_step = network.action_head.behaviour_cloning_loss(features, sample_actions(inputs, sample))
    return per_sample_mean(per_step, sample.history_lengths)
