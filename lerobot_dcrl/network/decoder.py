"""The history decoder: the agent's observation history attends to itself (causally) and to the demonstrations.

Causal self-attention (step t sees steps <= t) is our choice; the paper does not say. It buys two things: one
forward pass over a whole episode gives every step's output (training), and at inference a key/value cache
is extended by one step at a time instead of re-running the whole history. Training and incremental
inference run the same code: a forward over new steps with an empty cache is the training pass.

The paper's no-history variant sees only the last k observations. Restricting each layer's attention to a
window would not do (stacked layers see further back), so in that mode every step is decoded from its own
window of the last k embedded observations: the windows are independent sequences for self-attention and
one long query sequence for the cross-attention to the demonstrations (which treats queries independently).
"""

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from lerobot_dcrl.network.attention import FeedForward, MultiHeadAttention, attention_mask_or_self
from lerobot_dcrl.network.ragged import PackedLayout


@dataclass
class DemonstrationMemory:
    """Per decoder layer, the cross-attention keys and values of the encoded demonstrations (computed once)."""

    keys_values: list[tuple[Tensor, Tensor]]  # (B, heads, n*T, head_dim) each
    valid: Tensor  # (B, n*T)


@dataclass
class HistoryCache:
    """What the next step needs of the steps seen so far.

    Full history: per decoder layer, the self-attention keys and values of every step. Last-k history: the
    embedded inputs of the last k - 1 steps (``recent``).
    """

    positions: Tensor  # (L,) the cached steps' positions in the episode
    # per layer, buffers (B, heads, capacity >= L, head_dim) whose first L steps are the cached keys and values
    # (``extend_steps``: written in place, grown by doubling); empty in last-k mode
    keys_values: list[tuple[Tensor, Tensor]]
    recent: Tensor | None = None  # (B, L, H) in last-k mode


def extend_steps(buffer: Tensor | None, length: int, new: Tensor) -> Tensor:
    """``buffer`` (B, heads, capacity, head_dim) with ``new`` (B, heads, t, head_dim) written after its first
    ``length`` steps, in place while it has room, else in a buffer of twice the steps: a step costs its own
    keys and values, not a copy of the whole history (``torch.cat``'s). A cache is extended once per step, so
    no earlier ``HistoryCache`` may be extended again (its steps past ``length`` are overwritten)."""
    steps = new.shape[2]
    if buffer is None or length + steps > buffer.shape[2]:
        grown = new.new_empty(*new.shape[:2], max(2 * (length + steps), 16), new.shape[3])
        if buffer is not None:
            grown[:, :, :length] = buffer[:, :, :length]
        buffer = grown
    buffer[:, :, length : length + steps] = new
    return buffer


class DecoderLayer(nn.Module):
    """Post-norm transformer decoder layer: self-attention, cross-attention to demos, feed-forward.

    Works on S independent streams of L steps, ``x`` (B, S, L, H): self-attention stays within a stream,
    cross-attention and the feed-forward treat all S*L steps alike.
    """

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
        self_mask: Tensor | None,
        past: tuple[Tensor, Tensor] | None,
        memory: tuple[Tensor, Tensor],
        memory_valid: Tensor,
        past_length: int = 0,
    ) -> tuple[Tensor, tuple[Tensor, Tensor]]:
        """``self_mask`` (S, L, L_past + L) True = allowed (None: every key); ``past``: the key/value buffers of
        the cache, whose first ``past_length`` steps are the earlier steps' (``extend_steps``), only with S == 1.
        Returns the output and the buffers (with these steps) or, without a cache, these steps' keys and values."""
        batch, streams, steps, hidden = x.shape
        seq = x.flatten(0, 1)
        keys, values = self.self_attention.keys_values(seq)
        if past is not None:
            end = past_length + steps
            buffers = extend_steps(past[0], past_length, keys), extend_steps(past[1], past_length, values)
            keys, values = buffers[0][:, :, :end], buffers[1][:, :, :end]
        mask = None if self_mask is None else self_mask.repeat(batch, 1, 1)
        seq = self.norm1(seq + self.dropout(self.self_attention.attend(seq, keys, values, mask)))
        flat = seq.view(batch, streams * steps, hidden)
        cross_mask = memory_valid.unsqueeze(1).expand(-1, streams * steps, -1)
        flat = self.norm2(flat + self.dropout(self.cross_attention.attend(flat, *memory, cross_mask)))
        flat = self.norm3(flat + self.dropout(self.feedforward(flat)))
        return flat.view(batch, streams, steps, hidden), (keys, values) if past is None else buffers

    def forward_packed(self, x: Tensor, memory: tuple[Tensor, Tensor], layout: PackedLayout) -> Tensor:
        """The same layer on the flat history steps (N_h, H) of a packed batch (full history only);
        ``memory``: flat per-head keys/values of the encoded demonstration steps (N_d, heads, head_dim)."""
        x = self.norm1(x + self.dropout(self.self_attention.self_attend_packed(x, layout.self_attention)))
        x = self.norm2(x + self.dropout(self.cross_attention.attend_packed(x, *memory, layout.memory)))
        return self.norm3(x + self.dropout(self.feedforward(x)))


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
        if window is not None and window < 1:
            raise ValueError(f"the history window must be >= 1, got {window}")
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
        """Decode new embedded steps ``x`` (B, t, H) at episode ``positions`` (t,), after the cached ones."""
        if self.window is None:
            return self._decode_full(x, positions, memory, cache)
        return self._decode_windows(x, positions, memory, cache)

    def forward_packed(self, x: Tensor, encoded: Tensor, layout: PackedLayout) -> Tensor:
        """Decode the flat embedded history steps (N_h, H) of a packed batch against its flat encoded
        demonstration steps (N_d, H); full history only (the last-k windows use the padded layout)."""
        if self.window is not None:
            raise ValueError("the packed layout decodes full histories; last-k histories use the padded one")
        for layer in self.layers:
            x = layer.forward_packed(x, layer.cross_attention.keys_values_packed(encoded), layout)
        return x

    def _run_layers(
        self,
        x: Tensor,
        self_mask: Tensor,
        memory: DemonstrationMemory,
        past: list | None,
        past_length: int = 0,
    ) -> tuple[Tensor, list[tuple[Tensor, Tensor]]]:
        keys_values = []
        for i, layer in enumerate(self.layers):
            x, layer_keys_values = layer(
                x,
                self_mask,
                None if past is None else past[i],
                memory.keys_values[i],
                memory.valid,
                past_length,
            )
            keys_values.append(layer_keys_values)
        return x, keys_values

    def _decode_full(
        self, x: Tensor, positions: Tensor, memory: DemonstrationMemory, cache: HistoryCache | None
    ) -> tuple[Tensor, HistoryCache]:
        key_positions = positions if cache is None else torch.cat([cache.positions, positions])
        # one new step sees every cached one: no mask (each step of a rollout and of lerobot-eval)
        one_step = len(positions) == 1
        causal = None if one_step else (key_positions.unsqueeze(0) <= positions.unsqueeze(1)).unsqueeze(0)
        y, keys_values = self._run_layers(
            x.unsqueeze(1),
            causal,
            memory,
            cache and cache.keys_values,
            0 if cache is None else len(cache.positions),
        )
        return y.squeeze(1), HistoryCache(key_positions, keys_values)

    def _decode_windows(
        self, x: Tensor, positions: Tensor, memory: DemonstrationMemory, cache: HistoryCache | None
    ) -> tuple[Tensor, HistoryCache]:
        k = self.window
        recent = x if cache is None else torch.cat([cache.recent, x], dim=1)
        recent_positions = positions if cache is None else torch.cat([cache.positions, positions])
        offset = recent.shape[1] - x.shape[1]
        index = (
            offset
            + torch.arange(x.shape[1], device=x.device).unsqueeze(1)
            + torch.arange(1 - k, 1, device=x.device)
        )
        valid = index >= 0  # (t, k): window steps before the episode's start are padding
        windows = recent[:, index.clamp_min(0)]  # (B, t, k, H)
        causal = torch.ones(k, k, dtype=torch.bool, device=x.device).tril()
        self_mask = attention_mask_or_self(causal & valid.unsqueeze(1))  # (t, k, k)
        y, _ = self._run_layers(windows, self_mask, memory, None)
        keep = slice(max(recent.shape[1] - (k - 1), 0), None)
        return y[:, :, -1], HistoryCache(recent_positions[keep], [], recent[:, keep])
