"""Multi-head attention, feed-forward blocks and masks shared by the encoder and the decoder.

Masks are boolean and True where a key may be attended. A query whose keys are all masked (an absent
demonstration, or a time step past every demonstration's end) would get NaN from the softmax; such
queries are themselves padding, so ``attention_mask_or_self`` lets them attend everything, which keeps
every value finite, and the layers zero padded positions afterwards. Padding can therefore never change a
valid output.
"""

import math
from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot_dcrl.network.ragged import rows_to_slots, slots_to_rows

if TYPE_CHECKING:
    from lerobot_dcrl.network.ragged import AttentionBuckets


class MultiHeadAttention(nn.Module):
    """Scaled dot-product attention with separate query and key/value inputs (Xavier-initialized)."""

    def __init__(self, hidden_dim: int, n_heads: int, dropout: float = 0.0):
        super().__init__()
        if hidden_dim % n_heads:
            raise ValueError(f"hidden_dim={hidden_dim} is not divisible by n_heads={n_heads}")
        self.n_heads = n_heads
        self.head_dim = hidden_dim // n_heads
        self.dropout = dropout
        self.query = nn.Linear(hidden_dim, hidden_dim)
        self.key = nn.Linear(hidden_dim, hidden_dim)
        self.value = nn.Linear(hidden_dim, hidden_dim)
        self.out = nn.Linear(hidden_dim, hidden_dim)
        for linear in (self.query, self.key, self.value, self.out):
            nn.init.xavier_uniform_(linear.weight)
            nn.init.zeros_(linear.bias)

    def split_heads(self, x: Tensor) -> Tensor:
        """(N, L, H) -> (N, heads, L, head_dim)."""
        return x.unflatten(-1, (self.n_heads, self.head_dim)).transpose(1, 2)

    def keys_values(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Per-head keys and values of ``x`` (N, L, H), each (N, heads, L, head_dim)."""
        return self.split_heads(self.key(x)), self.split_heads(self.value(x))

    def attend(self, queries: Tensor, keys: Tensor, values: Tensor, mask: Tensor | None) -> Tensor:
        """``queries`` (N, Lq, H) attend per-head ``keys``/``values``; ``mask`` (N, Lq, Lk) True = allowed (None:
        every key)."""
        q = self.split_heads(self.query(queries))
        dropout = self.dropout if self.training else 0.0
        mask = None if mask is None else mask.unsqueeze(1)
        y = F.scaled_dot_product_attention(q, keys, values, attn_mask=mask, dropout_p=dropout)
        return self.out(y.transpose(1, 2).flatten(-2))

    def forward(self, queries: Tensor, context: Tensor, mask: Tensor) -> Tensor:
        return self.attend(queries, *self.keys_values(context), mask)

    # -- the packed layout (``lerobot_dcrl.network.ragged``): flat steps, attention per bucket of sequences --
    def keys_values_packed(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """Per-head keys and values of flat steps ``x`` (N, H), each (N, heads, head_dim)."""
        shape = (self.n_heads, self.head_dim)
        return self.key(x).unflatten(-1, shape), self.value(x).unflatten(-1, shape)

    def _attend_buckets(self, q: Tensor, keys: Tensor, values: Tensor, buckets: "AttentionBuckets") -> Tensor:
        """Per-head query, key and value slots (slots, heads, head_dim), bucket after bucket -> output slots."""
        dropout = self.dropout if self.training else 0.0
        query_slots = q.split([b.groups * b.query_width for b in buckets.buckets])
        key_slots, value_slots = (
            z.split([b.groups * b.key_width for b in buckets.buckets]) for z in (keys, values)
        )
        outputs = []
        for b, q_b, k_b, v_b in zip(buckets.buckets, query_slots, key_slots, value_slots, strict=True):
            y = F.scaled_dot_product_attention(
                *(z.view(b.groups, -1, self.n_heads, self.head_dim).transpose(1, 2) for z in (q_b, k_b, v_b)),
                attn_mask=b.mask,
                dropout_p=dropout,
            )  # (G, heads, Lq, head_dim)
            outputs.append(y.transpose(1, 2).flatten(0, 1))
        return torch.cat(outputs)

    def self_attend_packed(self, x: Tensor, buckets: "AttentionBuckets") -> Tensor:
        """Self-attention of flat steps ``x`` (N, H) within the sequences of ``buckets`` (their queries maybe
        cut into chunks, each with the keys it sees); returns (N, H), each step's output as in the padded
        layout. Keys and values are projected once per step, then gathered into the buckets' key slots."""
        return self.attend_packed(x, *self.keys_values_packed(x), buckets)

    def attend_packed(
        self, queries: Tensor, keys: Tensor, values: Tensor, buckets: "AttentionBuckets"
    ) -> Tensor:
        """Flat ``queries`` (Nq, H) attend flat per-head ``keys``/``values`` (Nk, heads, head_dim) within the
        sequences of ``buckets``; returns (Nq, H), each query's output as in the padded layout."""
        q = rows_to_slots(queries, buckets.query_index, buckets.query_slot)
        q = self.query(q).unflatten(-1, (self.n_heads, self.head_dim))
        y = self._attend_buckets(q, keys[buckets.key_index], values[buckets.key_index], buckets)
        return self.out(slots_to_rows(y, buckets.query_slot).flatten(-2))

    @torch.no_grad()
    def weights(self, queries: Tensor, context: Tensor, mask: Tensor) -> Tensor:
        """The attention weights (N, heads, Lq, Lk) that ``forward`` applies (for analysis: the fused kernel
        of ``forward`` never materializes them)."""
        q = self.split_heads(self.query(queries))
        k = self.split_heads(self.key(context))
        scores = (q @ k.transpose(-1, -2)) / math.sqrt(self.head_dim)
        return scores.masked_fill(~mask.unsqueeze(1), float("-inf")).softmax(dim=-1)


class FeedForward(nn.Sequential):
    def __init__(self, hidden_dim: int, feedforward_dim: int, dropout: float = 0.0):
        super().__init__(
            nn.Linear(hidden_dim, feedforward_dim),
            nn.ReLU(inplace=True),  # no second (N, feedforward_dim) activation: the step is memory-bound
            nn.Dropout(dropout),
            nn.Linear(feedforward_dim, hidden_dim),
        )


def attention_mask_or_self(mask: Tensor) -> Tensor:
    """Let queries whose every key is masked attend all keys (they are padding; this avoids NaN)."""
    return mask | ~mask.any(dim=-1, keepdim=True)


def sinusoidal_positions(positions: Tensor, dim: int) -> Tensor:
    """The transformer's sine/cosine encoding of integer ``positions`` (any shape) -> (*shape, dim)."""
    half = dim // 2
    frequencies = torch.exp(-math.log(10_000.0) * torch.arange(half, device=positions.device) / half)
    angles = positions.unsqueeze(-1).float() * frequencies
    return torch.cat([angles.sin(), angles.cos()], dim=-1)


def lengths_to_mask(lengths: Tensor, max_len: int) -> Tensor:
    """(…,) lengths -> (…, max_len) True for the first ``length`` steps."""
    return torch.arange(max_len, device=lengths.device) < lengths.unsqueeze(-1)
