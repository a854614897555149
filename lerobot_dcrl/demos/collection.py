"""Collections of demonstrations: padding to a fixed shape and the paper's sampling.

A demonstration is an array ``(T, d)`` of per-step vectors (state, or state and action). A collection of
``n`` demonstrations is stored padded as ``demos (n, max_len, d)`` with ``lengths (n,)``; steps past a
demonstration's length are zeros and must be ignored by the consumer (the policy masks them). One function
samples collections for training, RL and evaluation alike.
"""

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DemonstrationCollection:
    demos: np.ndarray  # (n, max_len, d) float32, zero past each length
    lengths: np.ndarray  # (n,) int64

    @property
    def n(self) -> int:
        return self.demos.shape[0]


def pad_demonstrations(
    demonstrations: Sequence[np.ndarray], max_len: int, dim: int
) -> DemonstrationCollection:
    """Stack demonstrations into a zero-padded ``(n, max_len, dim)`` array (longer ones are an error)."""
    demos = np.zeros((len(demonstrations), max_len, dim), dtype=np.float32)
    lengths = np.zeros(len(demonstrations), dtype=np.int64)
    for i, demo in enumerate(demonstrations):
        if demo.ndim != 2 or demo.shape[1] != dim:
            raise ValueError(f"demonstration {i} has shape {demo.shape}; expected (T, {dim})")
        if len(demo) > max_len:
            raise ValueError(f"demonstration {i} has {len(demo)} steps, more than max_len={max_len}")
        demos[i, : len(demo)] = demo
        lengths[i] = len(demo)
    return DemonstrationCollection(demos, lengths)


def sample_demonstration_indices(n_available: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` distinct indices drawn uniformly without replacement from ``range(n_available)``."""
    if n > n_available:
        raise ValueError(f"cannot sample {n} distinct demonstrations from {n_available} available")
    return rng.choice(n_available, size=n, replace=False)
