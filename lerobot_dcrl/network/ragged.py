"""The packed (unpadded) layout of a training batch: every real step once, attention over sequences bucketed by size.

The padded layout holds a batch as (B, n_max, T_max, H) demonstrations and (B, t_max, H) histories: every
linear layer, feed-forward and layer norm runs on every padding position too. On behaviour-cloning batches of
Meta-World expert episodes (about 68 steps on average, several hundred at most, n ~ Uniform{1..5}) about a
quarter of those positions are real. The packed layout keeps the real steps only, flat:

    demonstration steps (N_d, H)   in (sample, demonstration, time) order; a collection without any
                                   demonstration is one all-zero step, as in the padded layout
    history steps       (N_h, H)   in (sample, time) order

Position-wise layers run on these flat arrays as they are. Attention needs sequences, and each attention of the
network is a set of them, listed by ``Sequences`` (the flat indices of each sequence's queries and keys):

    temporal encoder layer      one sequence per demonstration (its steps)
    cross-demonstration layer   one per (collection, time step): the demonstrations present at that step
    decoder self-attention      one per history, causal
    decoder cross-attention     queries: one history's steps; keys: every step of its collection (several
                                histories may read one collection: ``history_collection``)

``bucket`` sorts a set's sequences by size and groups them so that each group is padded only to its own
largest member (``AttentionBuckets``); ``MultiHeadAttention.self_attend_packed`` gathers the steps into the
buckets' slots (``rows_to_slots``), runs the fused attention kernel per bucket with its mask and brings the
outputs back to the flat steps (``slots_to_rows``). Padding slots repeat step 0 and are masked or dropped, so
every real output equals the padded layout's (the tests compare losses and gradients).
"""

from dataclasses import dataclass

import torch
from torch import Tensor

BUCKET_SLACK = 0.25  # a bucket is closed before its padded attention work exceeds (1 + slack) x its real work
QUERY_CHUNK = 512  # history steps per chunk of the cross-attention to the demonstrations (long RL episodes)
# history steps per chunk of the causal self-attention: a chunk attends only the keys its last step sees, so a
# 500-step RL episode computes 0.6 of the full square's query-key pairs (docs/benchmarks.md)
SELF_ATTENTION_CHUNK = 128


@dataclass
class Sequences:
    """A set of attention sequences over flat query and key steps.

    Sequence ``s`` has queries ``query_order[query_starts[s] : query_starts[s] + query_lengths[s]]`` and keys
    ``key_order[key_starts[s] : ...]`` (``*_order`` None: the identity). ``causal``: self-attention, queries
    and keys the same steps, query ``i`` sees keys ``0..query_offsets[s] + i`` (the offset is that of a chunk
    of a longer sequence's queries, see ``chunked``).
    """

    query_starts: Tensor  # (S,) long
    query_lengths: Tensor  # (S,) long, >= 1
    key_starts: Tensor  # (S,) long
    key_lengths: Tensor  # (S,) long, >= 1
    n_queries: int  # flat query steps in all (every one belongs to exactly one sequence)
    n_keys: int
    causal: bool = False
    query_order: Tensor | None = None  # (n_queries,) long
    key_order: Tensor | None = None  # (n_keys,) long
    query_offsets: Tensor | None = None  # (S,) long; None: 0

    @classmethod
    def spans(cls, starts: Tensor, lengths: Tensor, n_steps: int, causal: bool = False) -> "Sequences":
        """Self-attention within contiguous spans of one flat array."""
        return cls(starts, lengths, starts, lengths, n_steps, n_steps, causal)

    def chunked(self, size: int) -> "Sequences":
        """The same attention with every sequence's queries cut into chunks of at most ``size`` (queries do not
        interact, so each chunk is a sequence of its own with all of the keys; a causal chunk keeps only the
        keys its last query sees). Chunks make the sizes within a bucket alike, and the buckets few."""
        n_chunks = (self.query_lengths + size - 1) // size
        sequence, chunk = span_positions(n_chunks)
        offsets = chunk * size + (0 if self.query_offsets is None else self.query_offsets[sequence])
        query_lengths = torch.minimum(self.query_lengths[sequence] - chunk * size, torch.tensor(size))
        key_lengths = self.key_lengths[sequence]
        if self.causal:
            key_lengths = torch.minimum(key_lengths, offsets + query_lengths)
        return Sequences(
            self.query_starts[sequence] + chunk * size, query_lengths, self.key_starts[sequence], key_lengths,
            self.n_queries, self.n_keys, self.causal, self.query_order, self.key_order, offsets,
        )  # fmt: skip


@dataclass
class Bucket:
    groups: int  # G sequences
    query_width: int  # Lq
    key_width: int  # Lk
    mask: Tensor | None  # additive (G, 1, Lq or 1, Lk): 0 where a query may attend a key, -inf where not;
    # None where every query may attend every key of its sequence (no padding, not causal)


@dataclass
class AttentionBuckets:
    """Sequences grouped into padded buckets. The buckets' query slots (sum of G * Lq) and key slots are
    gathered in one indexing each, bucket after bucket; padding slots point at step 0 (their keys are masked,
    their queries' outputs dropped)."""

    buckets: list[Bucket]
    query_index: Tensor  # (query slots,) flat query step of each slot, 0 for padding
    key_index: Tensor  # (key slots,) flat key step of each slot, 0 for padding
    query_slot: Tensor  # (n_queries,) the slot that holds each flat query step
    padded_work: int  # sum over buckets of G * Lq * Lk
    real_work: int  # sum over sequences of Lq * Lk

    @property
    def n_queries(self) -> int:
        return len(self.query_slot)

    @property
    def query_slots(self) -> int:
        return len(self.query_index)


def _greedy_groups(query_lengths: Tensor, key_lengths: Tensor, slack: float) -> list[Tensor]:
    """Sequence indices in groups: sorted by key then query length (descending), a group closed before its
    padded work G * max Lq * max Lk exceeds (1 + slack) x the sum of its members' Lq * Lk."""
    order = torch.argsort(key_lengths * (int(query_lengths.max()) + 1) + query_lengths, descending=True)
    q, k = query_lengths[order].tolist(), key_lengths[order].tolist()
    groups, start, max_q, real = [], 0, 0, 0
    for i in range(len(order)):
        new_max_q, new_real = max(max_q, q[i]), real + q[i] * k[i]
        if i > start and (i - start + 1) * new_max_q * k[start] > (1 + slack) * new_real:
            groups.append(order[start:i])
            start, new_max_q, new_real = i, q[i], q[i] * k[i]
        max_q, real = new_max_q, new_real
    groups.append(order[start:])
    return groups


def _padded_index(starts: Tensor, lengths: Tensor, width: int, order: Tensor | None):
    """(G, width) flat indices of G sequences' steps, 0 past each length; and the valid mask."""
    offsets = torch.arange(width, device=starts.device)
    valid = offsets < lengths.unsqueeze(1)
    position = (starts.unsqueeze(1) + offsets).masked_fill(~valid, 0)
    index = position if order is None else order[position]
    return index.masked_fill(~valid, 0), valid


def bucket(
    sequences: Sequences, slack: float = BUCKET_SLACK, query_chunk: int | None = None
) -> AttentionBuckets:
    """Group ``sequences`` (their queries first cut into chunks of ``query_chunk``) into padded buckets of
    similar size (see the module docstring)."""
    s = sequences if query_chunk is None else sequences.chunked(query_chunk)
    buckets, query_index, key_index, query_valid = [], [], [], []
    padded_work = 0
    for members in _greedy_groups(s.query_lengths, s.key_lengths, slack):
        q_len, k_len = s.query_lengths[members], s.key_lengths[members]
        width_q, width_k = int(q_len.max()), int(k_len.max())
        q_index, q_valid = _padded_index(s.query_starts[members], q_len, width_q, s.query_order)
        k_index, k_valid = _padded_index(s.key_starts[members], k_len, width_k, s.key_order)
        allowed = k_valid.unsqueeze(1)  # (G, 1, Lk): a padded key is masked for every query
        if s.causal:  # padded query rows still see key 0, so no row is all masked
            offset = 0 if s.query_offsets is None else s.query_offsets[members].view(-1, 1, 1)
            query_position = offset + torch.arange(width_q, device=allowed.device).view(1, -1, 1)
            allowed = allowed & (
                torch.arange(width_k, device=allowed.device).view(1, 1, -1) <= query_position
            )
        mask = (
            None  # an additive float mask: the CPU flash kernel runs faster with it than with a boolean one
        )
        if not bool(allowed.all()):
            mask = torch.zeros(allowed.shape).masked_fill_(~allowed, float("-inf")).unsqueeze(1)
        buckets.append(Bucket(len(members), width_q, width_k, mask))
        query_index.append(q_index.flatten())
        key_index.append(k_index.flatten())
        query_valid.append(q_valid.flatten())
        padded_work += len(members) * width_q * width_k
    query_index, valid = torch.cat(query_index), torch.cat(query_valid)
    query_slot = torch.empty(s.n_queries, dtype=torch.long, device=valid.device)
    query_slot[query_index[valid]] = valid.nonzero().squeeze(1)
    real_work = int((s.query_lengths * s.key_lengths).sum())
    return AttentionBuckets(buckets, query_index, torch.cat(key_index), query_slot, padded_work, real_work)


class _RowsToSlots(torch.autograd.Function):
    """``x[index]`` for slots in which every row of ``x`` appears once (``slot_of_row``) and padding slots
    repeat row 0. Padding slots get no gradient (masked keys, dropped queries), so the backward is a gather
    ``grad[slot_of_row]`` instead of a scatter-add over every slot."""

    @staticmethod
    def forward(ctx, x: Tensor, index: Tensor, slot_of_row: Tensor) -> Tensor:
        ctx.save_for_backward(slot_of_row)
        return x[index]

    @staticmethod
    def backward(ctx, grad: Tensor):
        (slot_of_row,) = ctx.saved_tensors
        return grad[slot_of_row], None, None


class _SlotsToRows(torch.autograd.Function):
    """``y[slot_of_row]``: each row's output from its slot; the backward writes each row's gradient into its
    slot, zeros into the padding slots."""

    @staticmethod
    def forward(ctx, y: Tensor, slot_of_row: Tensor) -> Tensor:
        ctx.save_for_backward(slot_of_row)
        ctx.n_slots = len(y)
        return y[slot_of_row]

    @staticmethod
    def backward(ctx, grad: Tensor):
        (slot_of_row,) = ctx.saved_tensors
        slots = grad.new_zeros(ctx.n_slots, *grad.shape[1:])
        slots[slot_of_row] = grad  # an indexed assignment: ~2.5x faster than index_copy_ on CPU here
        return slots, None


def rows_to_slots(x: Tensor, index: Tensor, slot_of_row: Tensor) -> Tensor:
    """Flat steps (N, …) -> bucket slots (slots, …); see ``_RowsToSlots``."""
    return _RowsToSlots.apply(x, index, slot_of_row)


def slots_to_rows(y: Tensor, slot_of_row: Tensor) -> Tensor:
    """Bucket slots (slots, …) -> flat steps (N, …); see ``_SlotsToRows``."""
    return _SlotsToRows.apply(y, slot_of_row)


def span_starts(lengths: Tensor) -> Tensor:
    """Start of each span of a flat array made of consecutive spans of ``lengths`` (any shape, flattened)."""
    flat = lengths.flatten()
    return torch.cumsum(flat, 0) - flat


def span_positions(lengths: Tensor) -> tuple[Tensor, Tensor]:
    """For a flat array of consecutive spans of ``lengths`` (K,): each step's span (N,) and position in it."""
    span = torch.repeat_interleave(torch.arange(len(lengths), device=lengths.device), lengths)
    return span, torch.arange(len(span), device=lengths.device) - span_starts(lengths)[span]


@dataclass
class PackedLayout:
    """Everything the packed network needs to know about one batch, built once from its lengths.

    ``demo_lengths`` (C, n): a collection with no demonstration (n = 0 or all lengths 0) gets one step of
    length 1 in its first slot (``zero_step``), filled with zeros, as the padded layout does. History ``b``
    reads collection ``history_collection[b]`` (None: collection ``b``, C = B).
    """

    demo_lengths: Tensor  # (C, n) with the zero steps; n >= 1
    demo_source: Tensor  # (N_d,): each packed demonstration step's row in the input steps, -1 = zero step
    demo_positions: Tensor  # (N_d,) time step within its demonstration
    history_lengths: Tensor  # (B,)
    history_positions: Tensor  # (N_h,)
    history_sample: Tensor  # (N_h,) the sample each history step belongs to
    temporal: AttentionBuckets
    cross_demo: AttentionBuckets
    self_attention: AttentionBuckets
    memory: AttentionBuckets

    @classmethod
    def build(
        cls,
        demo_lengths: Tensor,
        history_lengths: Tensor,
        slack: float = BUCKET_SLACK,
        history_collection: Tensor | None = None,
    ) -> "PackedLayout":
        if (history_lengths < 1).any():
            raise ValueError("every history needs at least one step")
        if history_collection is None:
            history_collection = torch.arange(len(history_lengths), device=history_lengths.device)
        if len(history_collection) != len(history_lengths) or (
            len(history_collection)
            and not 0 <= int(history_collection.min()) <= int(history_collection.max()) < len(demo_lengths)
        ):
            raise ValueError(
                f"history_collection must name one of the {len(demo_lengths)} collections for each of the "
                f"{len(history_lengths)} histories"
            )
        if demo_lengths.shape[1] == 0:
            demo_lengths = demo_lengths.new_zeros(len(demo_lengths), 1)
        given_rows = torch.arange(int(demo_lengths.sum()), device=demo_lengths.device)
        empty = demo_lengths.sum(1) == 0
        lengths = demo_lengths.clone()
        lengths[empty, 0] = 1
        demo_span, demo_positions = span_positions(lengths.flatten())
        source = torch.full((len(demo_span),), -1, dtype=torch.long, device=lengths.device)
        source[~empty.repeat_interleave(lengths.sum(1))] = given_rows
        n_demo_steps = len(demo_span)

        demo_starts = span_starts(lengths)
        present = lengths.flatten() > 0
        temporal = Sequences.spans(demo_starts[present], lengths.flatten()[present], n_demo_steps)

        # cross-demonstration sequences: the steps of one collection at one time, ordered (sample, time, demo)
        sample_of_step = demo_span // lengths.shape[1]
        slot_key = sample_of_step * (int(lengths.max()) + 1) + demo_positions
        by_time = torch.argsort(slot_key, stable=True)
        _, group_sizes = torch.unique_consecutive(slot_key[by_time], return_counts=True)
        group_starts = span_starts(group_sizes)
        cross_demo = Sequences(
            group_starts, group_sizes, group_starts, group_sizes, n_demo_steps, n_demo_steps,
            query_order=by_time, key_order=by_time,
        )  # fmt: skip

        history_sample, history_positions = span_positions(history_lengths)
        history_starts = span_starts(history_lengths)
        collection_lengths = lengths.sum(1)
        self_attention = Sequences.spans(history_starts, history_lengths, len(history_sample), causal=True)
        memory = Sequences(
            history_starts, history_lengths, span_starts(collection_lengths)[history_collection],
            collection_lengths[history_collection], len(history_sample), n_demo_steps,
        )  # fmt: skip
        return cls(
            lengths, source, demo_positions, history_lengths, history_positions, history_sample,
            bucket(temporal, slack), bucket(cross_demo, slack), bucket(self_attention, slack, SELF_ATTENTION_CHUNK),
            bucket(memory, slack, QUERY_CHUNK),
        )  # fmt: skip

    def real_step_share(self) -> float:
        """Share of the attention query slots (the only padded computation left) that are real steps."""
        sets = (self.temporal, self.cross_demo, self.self_attention, self.memory)
        return sum(s.n_queries for s in sets) / sum(s.query_slots for s in sets)
