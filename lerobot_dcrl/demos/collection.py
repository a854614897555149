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


def drop_steps(
    collection: DemonstrationCollection, fraction: float, rng: np.random.Generator
) -> DemonstrationCollection:
    """Demonstration dropout (the paper's robustness test, supplementary 4.6): from each demonstration of T steps,
    ``round(fraction * T)`` steps, drawn uniformly without replacement, are removed (at least one step is
    kept); the others keep their order and move up, and the lengths shrink accordingly."""
    if not 0.0 <= fraction < 1.0:
        raise ValueError(f"the demonstration dropout must be in [0, 1), got {fraction}")
    demos = np.zeros_like(collection.demos)
    lengths = collection.lengths.copy()
    for i, length in enumerate(collection.lengths):
        keep = max(1, int(length) - round(fraction * int(length))) if length else 0
        steps = np.sort(rng.choice(int(length), size=keep, replace=False))
        demos[i, :keep] = collection.demos[i, steps]
        lengths[i] = keep
    return DemonstrationCollection(demos, lengths)


def sample_demonstration_indices(n_available: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` distinct indices drawn uniformly without replacement from ``range(n_available)``."""
    if n > n_available:
        raise ValueError(f"cannot sample {n} distinct demonstrations from {n_available} available")
    return rng.choice(n_available, size=n, replace=False)
