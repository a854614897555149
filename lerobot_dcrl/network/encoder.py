"""The demonstration encoder: axial attention over a collection of demonstrations.

A collection is an array (B, n, T, H) of embedded steps. A temporal layer attends along T, within each
demonstration; a cross-demonstration layer attends along n, across the demonstrations at each time step.
Neither ever attends over all n*T tokens at once (supplementary 2.2: O(nT(n+T)) instead of O(n^2 T^2)).
There is no positional encoding over the demonstration axis, so the encoding is equivariant to the order of
the demonstrations, and the decoder, which attends to all of them, is invariant to it.
"""

from typing import Literal

from torch import Tensor, nn

from lerobot_dcrl.network.attention import FeedForward, MultiHeadAttention, attention_mask_or_self
from lerobot_dcrl.network.ragged import AttentionBuckets, PackedLayout

Axis = Literal["time", "demos"]


class EncoderBlock(nn.Module):
    """A post-norm transformer encoder layer (self-attention, feed-forward) on (N, L, H) with key padding."""

    def __init__(self, hidden_dim: int, n_heads: int, feedforward_dim: int, dropout: float):
        super().__init__()
        self.attention = MultiHeadAttention(hidden_dim, n_heads, dropout)
        self.feedforward = FeedForward(hidden_dim, feedforward_dim, dropout)
        self.norm1 = nn.LayerNorm(hidden_dim)
        self.norm2 = nn.LayerNorm(hidden_dim)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: Tensor, valid: Tensor) -> Tensor:
        """``x`` (N, L, H); ``valid`` (N, L) True for real steps. Returns (N, L, H)."""
        mask = attention_mask_or_self(valid.unsqueeze(1).expand(-1, x.shape[1], -1))
        x = self.norm1(x + self.dropout(self.attention(x, x, mask)))
        return self.norm2(x + self.dropout(self.feedforward(x)))

    def forward_packed(self, x: Tensor, buckets: AttentionBuckets) -> Tensor:
        """The same layer on flat steps ``x`` (N, H), attending within the sequences of ``buckets``."""
        x = self.norm1(x + self.dropout(self.attention.self_attend_packed(x, buckets)))
        return self.norm2(x + self.dropout(self.feedforward(x)))


class AxialEncoderLayer(nn.Module):
    """An encoder block applied along one axis of (B, n, T, H): ``time`` (temporal) or ``demos`` (cross-demo)."""

    def __init__(self, axis: Axis, hidden_dim: int, n_heads: int, feedforward_dim: int, dropout: float):
        super().__init__()
        if axis not in ("time", "demos"):
            raise ValueError(f"axis must be 'time' or 'demos', got {axis!r}")
        self.axis = axis
        self.block = EncoderBlock(hidden_dim, n_heads, feedforward_dim, dropout)

    def forward(self, x: Tensor, valid: Tensor) -> Tensor:
        """``x`` (B, n, T, H), ``valid`` (B, n, T). Padded positions come out as zeros."""
        if self.axis == "demos":
            x, valid = x.transpose(1, 2), valid.transpose(1, 2)  # (B, T, n, H): sequences over demos
        outer = x.shape[:2]
        y = self.block(x.flatten(0, 1), valid.flatten(0, 1)).unflatten(0, outer)
        if self.axis == "demos":
            y, valid = y.transpose(1, 2), valid.transpose(1, 2)
        return y.masked_fill(~valid.unsqueeze(-1), 0.0)

    def forward_packed(self, x: Tensor, layout: PackedLayout) -> Tensor:
        """Flat demonstration steps (N_d, H) of a packed batch -> (N_d, H)."""
        return self.block.forward_packed(x, layout.temporal if self.axis == "time" else layout.cross_demo)


class DemonstrationEncoder(nn.Module):
    """Alternating temporal and cross-demonstration layers (the paper: 2 of each), temporal first."""

    def __init__(
        self,
        hidden_dim: int,
        n_heads: int,
        feedforward_dim: int,
        n_temporal: int,
        n_cross: int,
        dropout: float,
    ):
        super().__init__()
        axes: list[Axis] = []
        for i in range(max(n_temporal, n_cross)):
            axes += ["time"] * (i < n_temporal) + ["demos"] * (i < n_cross)
        self.layers = nn.ModuleList(
            AxialEncoderLayer(axis, hidden_dim, n_heads, feedforward_dim, dropout) for axis in axes
        )

    def forward(self, x: Tensor, valid: Tensor) -> Tensor:
        x = x.masked_fill(~valid.unsqueeze(-1), 0.0)
        for layer in self.layers:
            x = layer(x, valid)
        return x

    def forward_packed(self, x: Tensor, layout: PackedLayout) -> Tensor:
        for layer in self.layers:
            x = layer.forward_packed(x, layout)
        return x
