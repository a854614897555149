"""The paper network's matmul FLOPs on a batch's real steps, and what ``torch.matmul`` reaches here: the model
FLOP/s fraction that ``bc_throughput.py`` and ``rl_throughput.py`` print."""

import time

import numpy as np
import torch

from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.demos.training import TrainingBatch


def network_flops(batch: TrainingBatch, demo_dim: int, observation_dim: int, action_dim: int) -> float:
    """Matmul FLOPs of one training step (forward + backward = 3 x forward) on the batch's real steps (each
    collection encoded once, whatever the histories that read it), with the paper's network (Table 1): 2
    temporal + 2 cross-demonstration encoder layers, 2 decoder layers."""
    cfg = DcrlConfig()
    h, f = cfg.hidden_dim, cfg.feedforward_dim
    lengths = batch.demo_lengths
    n_demo_steps, n_history = int(lengths.sum()), int(batch.history_lengths.sum())
    per_layer = 4 * 2 * h * h + 2 * 2 * h * f  # q, k, v, out projections and the feed-forward, per step
    temporal_keys = float((lengths.astype(np.float64) ** 2).sum())  # each step attends its demonstration
    steps = np.arange(lengths.max())
    present = (steps < lengths[..., None]).sum(1)  # (B, T): demonstrations present at each time
    cross_keys = float((present.astype(np.float64) ** 2).sum())
    history = batch.history_lengths.astype(np.float64)
    self_keys = float((history * (history + 1) / 2).sum())
    memory_keys = float((history * lengths.sum(1)[batch.collection_of_history]).sum())
    encoder = 2 * (n_demo_steps * per_layer + 2 * 2 * temporal_keys * h)
    encoder += 2 * (n_demo_steps * per_layer + 2 * 2 * cross_keys * h)
    decoder = cfg.n_decoder_layers * (
        n_history * (per_layer + 2 * 2 * h * h)  # self-attention block, cross-attention q and out
        + n_demo_steps * 2 * 2 * h * h  # cross-attention keys and values of the demonstrations
        + 2 * 2 * (self_keys + memory_keys) * h
    )
    embeddings = 2 * h * (n_demo_steps * demo_dim + n_history * observation_dim)
    head = n_history * 2 * (h * 64 + 64 * 64 + 64 * action_dim)
    return 3.0 * (encoder + decoder + embeddings + head)


def matmul_flops_per_s(rows: int) -> float:
    """FLOP/s of the feed-forward's two matmuls, (rows, 64) @ (64, 512) and (rows, 512) @ (512, 64)."""
    cfg = DcrlConfig()
    a, b = torch.randn(rows, cfg.hidden_dim), torch.randn(cfg.hidden_dim, cfg.feedforward_dim)
    c, d = torch.randn(rows, cfg.feedforward_dim), b.T.contiguous()
    for _ in range(2):
        a @ b, c @ d
    start = time.perf_counter()
    for _ in range(5):
        a @ b, c @ d
    return 5 * 2 * 2 * rows * cfg.hidden_dim * cfg.feedforward_dim / (time.perf_counter() - start)
