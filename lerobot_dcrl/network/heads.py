"""Policy and value heads (supplementary Table 1: MLPs of 64, 64, output units) and action distributions.

Continuous actions (Meta-World, 4-dim in [-1, 1]): a diagonal Gaussian whose mean is the policy MLP's output
and whose log standard deviation is a learned, state-independent vector (as in PPO); behaviour cloning fits
the mean. Discrete actions (the maze's 4 actions): a categorical over the MLP's logits.
"""

from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.distributions import Categorical, Distribution, Independent, Normal


def mlp(in_dim: int, hidden_dims: Sequence[int], out_dim: int) -> nn.Sequential:
    """Linear layers with ReLU between them (PyTorch's default Kaiming-uniform initialization)."""
    layers: list[nn.Module] = []
    for width in hidden_dims:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class GaussianActionHead(nn.Module):
    discrete = False

    def __init__(self, hidden_dim: int, hidden_dims: Sequence[int], action_dim: int, init_log_std: float):
        super().__init__()
        self.mean = mlp(hidden_dim, hidden_dims, action_dim)
        self.log_std = nn.Parameter(torch.full((action_dim,), init_log_std))

    def distribution(self, features: Tensor) -> Distribution:
        """The Gaussian of the actions (no argument validation: it runs at every step of a rollout and on every
        minibatch, and its inputs are the network's own outputs)."""
        mean = self.mean(features)
        normal = Normal(mean, self.log_std.exp().expand_as(mean), validate_args=False)
        return Independent(normal, 1, validate_args=False)

    def mode(self, features: Tensor) -> Tensor:
        return self.mean(features)

    def behaviour_cloning_loss(self, features: Tensor, actions: Tensor) -> Tensor:
        """Squared error of the mean, summed over action dims: (…, A) -> (…)."""
        return (self.mean(features) - actions).pow(2).sum(-1)


class CategoricalActionHead(nn.Module):
    discrete = True

    def __init__(self, hidden_dim: int, hidden_dims: Sequence[int], n_actions: int):
        super().__init__()
        self.logits = mlp(hidden_dim, hidden_dims, n_actions)

    def distribution(self, features: Tensor) -> Distribution:
        """The categorical of the action indices (no argument validation, as the Gaussian's)."""
        return Categorical(logits=self.logits(features), validate_args=False)

    def mode(self, features: Tensor) -> Tensor:
        return self.logits(features).argmax(-1)

    def behaviour_cloning_loss(self, features: Tensor, actions: Tensor) -> Tensor:
        """Cross-entropy of the demonstrator's action index: (…) -> (…)."""
        logits = self.logits(features)
        return nn.functional.cross_entropy(
            logits.flatten(0, -2), actions.flatten().long(), reduction="none"
        ).view(actions.shape)
