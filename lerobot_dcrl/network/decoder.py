"""The history decoder: the agent's observation history attends to itself (causally) and to the demonstrations.

Causal self-attention (step t sees steps <= t, or only the last ``window`` steps in the paper's no-history
variant) is our choice; the paper does not say. It buys two things: one forward pass over a whole episode
gives every step's output (training), and at inference a key/value cache is extended by one step at a time
instead of re-running the whole history. Training and incremental inference run the same code: a forward
over new steps with an empty cache is the training pass.
"""

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from lerobot_dcrl.network.attention import FeedForward, MultiHeadAttention


@dataclass
class DemonstrationMemory:
    """Per decoder layer, the cross-attention keys and values of the encoded demonstrations (computed once)."""

    keys_values: list[tuple[Tensor, Tensor]]  # (B, heads, n*T, head_dim) each
    valid: Tensor  # (B, n*T)


@dataclass
class HistoryCache:
    """Per decoder layer, the self-attention keys and values of the history steps seen so far."""

    keys_values: list[tuple[Tensor, Tensor]]  # (B, heads, L, head_dim) each
    positions: Tensor  # (L,) the steps' positions in the episode


def self_attention_mask(query_positions: Tensor, key_positions: Tensor, window: int | None) -> Tensor:
    """(Lq, Lk) True where a query may attend a key: key position <= query position, within ``window``."""
    allowed = key_positions.unsqueeze(0) <= query_positions.unsqueeze(1)
    if window is not None:
        allowed &= key_positions.unsqueeze(0) > query_positions.unsqueeze(1) - window
    return allowed


class DecoderLayer(nn.Module):
    """Post-norm transformer decoder layer: causal self-attention, cross-attention to demos, feed-forward."""

    def __init__(self, hidden_dim: int, n_heads: int, feedforward_dim: int, dropout: float):
        super().__init__()
        self.self_attention = MultiHeadAttention(hidden_dim, n_heads, dropout)
        self.cross_attention = MultiHeadAttention(hidden_dim, n_heads, dropout)
        self.feedforward = FeedForward(hidden_dim, feedforward_dim, dropout)
        self.norm1 = nn.LayerNorm(hidden_dim)
        self.norm2 = nn.LayerNorm(hidden_dim)
        self.norm3 = nn.LayerNorm(hidden_dim)
        self.dropout = nn.Dropout(dropout)

    def forward(
        self,
        x: Tensor,
        self_mask: Tensor,
        past: tuple[Tensor, Tensor] | None,
        memory: tuple[Tensor, Tensor],
        memory_mask: Tensor,
    ) -> tuple[Tensor, tuple[Tensor, Tensor]]:
        keys, values = self.self_attention.keys_values(x)
        if past is not None:
            keys, values = torch.cat([past[0], keys], dim=2), torch.cat([past[1], values], dim=2)
        mask = self_mask.expand(x.shape[0], -1, -1)
        x = self.norm1(x + self.dropout(self.self_attention.attend(x, keys, values, mask)))
        x = self.norm2(x + self.dropout(self.cross_attention.attend(x, *memory, memory_mask)))
        x = self.norm3(x + self.dropout(self.feedforward(x)))
        return x, (keys, values)


class HistoryDecoder(nn.Module):
    def __init__(
        self,
        hidden_dim: int,
        n_heads: int,
        feedforward_dim: int,
        n_layers: int,
        dropout: float,
        window: int | None,
    ):
        super().__init__()
        self.window = window
        self.layers = nn.ModuleList(
            DecoderLayer(hidden_dim, n_heads, feedforward_dim, dropout) for _ in range(n_layers)
        )

    def memory(self, encoding: Tensor, valid: Tensor) -> DemonstrationMemory:
        """Cross-attention keys/values of an encoded collection (B, n, T, H) with ``valid`` (B, n, T)."""
        flat = encoding.flatten(1, 2)
        return DemonstrationMemory(
            [layer.cross_attention.keys_values(flat) for layer in self.layers], valid.flatten(1)
        )

    def forward(
        self, x: Tensor, positions: Tensor, memory: DemonstrationMemory, cache: HistoryCache | None = None
    ) -> tuple[Tensor, HistoryCache]:
        """Decode new history steps ``x`` (B, t, H) at episode ``positions`` (t,), after the cached ones."""
        key_positions = positions if cache is None else torch.cat([cache.positions, positions])
        self_mask = self_attention_mask(positions, key_positions, self.window)
        memory_mask = memory.valid.unsqueeze(1).expand(-1, x.shape[1], -1)
        new_keys_values = []
        for i, layer in enumerate(self.layers):
            past = None if cache is None else cache.keys_values[i]
            x, keys_values = layer(x, self_mask, past, memory.keys_values[i], memory_mask)
            new_keys_values.append(keys_values)
        return x, self._trimmed(HistoryCache(new_keys_values, key_positions))

    def _trimmed(self, cache: HistoryCache) -> HistoryCache:
        """Drop cached steps that no future query can attend (only in the windowed variant)."""
        if self.window is None or len(cache.positions) < self.window:
            return cache
        keep = slice(len(cache.positions) - (self.window - 1), None)
        return HistoryCache(
            [(k[:, :, keep], v[:, :, keep]) for k, v in cache.keys_values], cache.positions[keep]
        )
