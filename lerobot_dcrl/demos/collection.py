"""Collections of demonstrations: their padded format and the paper's sampling of distinct demonstrations.

A demonstration is an array ``(T, d)`` of per-step vectors (state, or state and action). A collection of
``n`` demonstrations is stored padded as ``demos (n, max_len, d)`` with ``lengths (n,)``; steps past a
demonstration's length are zeros and must be ignored by the consumer (the policy masks them). One function
samples collections for training, RL and evaluation alike.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DemonstrationCollection:
    demos: np.ndarray  # (n, max_len, d) float32, zero past each length
    lengths: np.ndarray  # (n,) int64

    @property
    def n(self) -> int:
        return self.demos.shape[0]


def sample_demonstration_indices(n_available: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` distinct indices drawn uniformly without replacement from ``range(n_available)``."""
    if n > n_available:
        raise ValueError(f"cannot sample {n} distinct demonstrations from {n_available} available")
    return rng.choice(n_available, size=n, replace=False)
