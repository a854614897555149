"""The demonstration-conditioned policy network (supplementary 2.3, Table 1), in plain PyTorch.

    demonstrations (B, n, T, d) --linear + time encoding--> axial encoder --> memory (once per episode)
    history (B, t, d_obs) --linear + time encoding--> causal decoder (attends to memory) --> features (B, t, H)
    features --> action head (Gaussian or categorical) and value head

A collection with no demonstration (n = 0, the paper's no-demonstration policy) is fed as one all-zero
step, so the architecture is the same for every n. This module knows nothing of LeRobot, datasets or
normalization: it takes normalized arrays.
"""

from dataclasses import dataclass, field, fields

import torch
from torch import Tensor, nn

from lerobot_dcrl.network.attention import lengths_to_mask, sinusoidal_positions
from lerobot_dcrl.network.decoder import DemonstrationMemory, HistoryCache, HistoryDecoder
from lerobot_dcrl.network.encoder import DemonstrationEncoder
from lerobot_dcrl.network.heads import CategoricalActionHead, GaussianActionHead, mlp
from lerobot_dcrl.network.ragged import PackedLayout


@dataclass
class DcrlArchitecture:
    """The network's hyperparameters (supplementary Table 1). Declared here once: the policy's config
    (``DcrlConfig``, the ``--policy.*`` flags) inherits them, and ``DcrlNetworkConfig`` adds the input sizes."""

    # Width H of every embedding, attention layer and the memory (Table 1: 64).
    hidden_dim: int = 64
    # Attention heads of every attention layer (Table 1: 8).
    n_heads: int = 8
    # Width of the feed-forward block of every transformer layer (Table 1: 512, ReLU).
    feedforward_dim: int = 512
    # Encoder layers attending over time, within each demonstration (Table 1: 2).
    n_temporal_layers: int = 2
    # Encoder layers attending across the demonstrations, at each time step (Table 1: 2).
    n_cross_demo_layers: int = 2
    # Decoder layers over the agent's history, each attending to the demonstration memory (Table 1: 2).
    n_decoder_layers: int = 2
    # Hidden widths of the policy and value MLPs on the decoder's features (Table 1: 64, 64).
    head_hidden_dims: list[int] = field(default_factory=lambda: [64, 64])
    # Dropout of the transformer layers (the paper: none).
    dropout: float = 0.0
    # Initial log standard deviation of the Gaussian action head (continuous actions).
    init_log_std: float = 0.0

    def architecture(self) -> dict:
        """These hyperparameters as keyword arguments (of ``DcrlNetworkConfig``)."""
        return {f.name: getattr(self, f.name) for f in fields(DcrlArchitecture)}


@dataclass(kw_only=True)
class DcrlNetworkConfig(DcrlArchitecture):
    """A network's hyperparameters and its input and output sizes."""

    demo_dim: int  # per-step size of a demonstration (state, or state and action)
    observation_dim: int  # per-step size of the agent's history
    action_dim: int  # continuous: action size; discrete: number of actions
    discrete_actions: bool = False
    history_window: int | None = None  # None: full history (paper default); k: the last k steps only


class DcrlNetwork(nn.Module):
    def __init__(self, config: DcrlNetworkConfig):
        super().__init__()
        self.config = config
        h = config.hidden_dim
        self.demo_embedding = nn.Linear(config.demo_dim, h)
        self.history_embedding = nn.Linear(config.observation_dim, h)
        self.encoder = DemonstrationEncoder(
            h, config.n_heads, config.feedforward_dim, config.n_temporal_layers, config.n_cross_demo_layers,
            config.dropout,
        )  # fmt: skip
        self.decoder = HistoryDecoder(
            h,
            config.n_heads,
            config.feedforward_dim,
            config.n_decoder_layers,
            config.dropout,
            config.history_window,
        )
        if config.discrete_actions:
            self.action_head = CategoricalActionHead(h, config.head_hidden_dims, config.action_dim)
        else:
            self.action_head = GaussianActionHead(
                h, config.head_hidden_dims, config.action_dim, config.init_log_std
            )
        self.value_head = mlp(h, config.head_hidden_dims, 1)

    def encode(self, demos: Tensor, demo_lengths: Tensor) -> DemonstrationMemory:
        """Encode a collection ``demos`` (B, n, T, demo_dim), ``demo_lengths`` (B, n) (0 = no demonstration)."""
        return self.decoder.memory(*self.embed_demonstrations(demos, demo_lengths))

    def embed_demonstrations(self, demos: Tensor, demo_lengths: Tensor) -> tuple[Tensor, Tensor]:
        """The axial encoder's output (B, n, T, H) for a collection, and its valid steps (B, n, T): the
        learned embedding of the demonstrations (the paper's t-SNE figures average it over n and T)."""
        self._check_last_dim(demos, self.config.demo_dim, "demonstration")
        demos, demo_lengths = _with_zero_demonstration_where_empty(demos, demo_lengths.long())
        valid = lengths_to_mask(demo_lengths, demos.shape[2])
        steps = torch.arange(demos.shape[2], device=demos.device)
        x = self.demo_embedding(demos) + sinusoidal_positions(steps, self.config.hidden_dim)
        return self.encoder(x, valid), valid

    def decode(
        self, memory: DemonstrationMemory, history: Tensor, cache: HistoryCache | None = None
    ) -> tuple[Tensor, HistoryCache]:
        """Features (B, t, H) of new history steps (B, t, observation_dim) following the ``cache``d ones."""
        self._check_last_dim(history, self.config.observation_dim, "history")
        start = 0 if cache is None else int(cache.positions[-1]) + 1
        positions = torch.arange(start, start + history.shape[1], device=history.device)
        x = self.history_embedding(history) + sinusoidal_positions(positions, self.config.hidden_dim)
        return self.decoder(x, positions, memory, cache)

    def forward(self, demos: Tensor, demo_lengths: Tensor, history: Tensor) -> Tensor:
        """Features of every history step, from one pass: (B, t, H)."""
        return self.decode(self.encode(demos, demo_lengths), history)[0]

    def forward_packed(self, demo_steps: Tensor, history: Tensor, layout: PackedLayout) -> Tensor:
        """Features (N_h, H) of every step of a packed batch (``lerobot_dcrl.network.ragged``): the real
        demonstration steps (N, demo_dim) in (sample, demonstration, time) order, the history steps (N_h,
        observation_dim) in (sample, time) order. Equal to ``forward`` on the same batch padded."""
        self._check_last_dim(demo_steps, self.config.demo_dim, "demonstration")
        self._check_last_dim(history, self.config.observation_dim, "history")
        steps = torch.cat([demo_steps, demo_steps.new_zeros(1, demo_steps.shape[-1])])[layout.demo_source]
        h = self.config.hidden_dim
        encoded = self.encoder.forward_packed(
            self.demo_embedding(steps) + sinusoidal_positions(layout.demo_positions, h), layout
        )
        x = self.history_embedding(history) + sinusoidal_positions(layout.history_positions, h)
        return self.decoder.forward_packed(x, encoded, layout)

    def value(self, features: Tensor) -> Tensor:
        return self.value_head(features).squeeze(-1)

    @staticmethod
    def _check_last_dim(x: Tensor, expected: int, what: str) -> None:
        if x.shape[-1] != expected:
            raise ValueError(
                f"{what} steps have {x.shape[-1]} features, expected {expected} (shape {tuple(x.shape)})"
            )


def _with_zero_demonstration_where_empty(demos: Tensor, lengths: Tensor) -> tuple[Tensor, Tensor]:
    """Give every collection without a demonstration (n = 0, or all lengths 0) one all-zero step."""
    if demos.shape[1] == 0 or demos.shape[2] == 0:
        batch = demos.shape[0]
        return demos.new_zeros(batch, 1, 1, demos.shape[-1]), lengths.new_ones(batch, 1)
    empty = lengths.sum(dim=1) == 0
    if not empty.any():
        return demos, lengths
    lengths = lengths.clone()
    lengths[empty, 0] = 1
    demos = demos.clone()
    demos[empty, 0, 0] = 0.0
    return demos, lengths
