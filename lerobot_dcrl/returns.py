"""An episode's figures in the paper's terms: one home for the discount, the (discounted) return and success.

The paper reports discounted returns (gamma = 0.99, Table 2; the per-task figures of supplementary 4.2.1 and
5.2.1); with its modified Meta-World reward the
undiscounted return telescopes to R(s_T) - R(s_0) and barely depends on how fast a task is done, so both are
reported. The exporter (per demonstration), the RL trainer (per update) and the evaluation protocol (per
evaluated episode) all compute them here.
"""

import numpy as np

DISCOUNT = 0.99  # the paper's gamma


def discounted_return(
    rewards: np.ndarray, gamma: float = DISCOUNT, mask: np.ndarray | None = None
) -> np.ndarray:
    """sum_t gamma^t r_t over the last axis: rewards (..., T) -> (...); steps where ``mask`` is False count 0."""
    rewards = np.asarray(rewards, dtype=np.float64)
    weights = gamma ** np.arange(rewards.shape[-1])
    return (rewards * weights * (1 if mask is None else mask)).sum(axis=-1)


def returns_to_go(rewards: np.ndarray, gamma: float = DISCOUNT) -> np.ndarray:
    """G_t = sum_(k >= t) gamma^(k - t) r_k of one episode: rewards (T,) -> (T,)."""
    out, running = np.zeros_like(rewards), 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def episode_metrics(rewards: np.ndarray, success: bool, gamma: float = DISCOUNT) -> dict[str, float]:
    """One episode's success, return, discounted return and length (rewards (T,) of its steps)."""
    return {
        "success": float(success),
        "return": float(np.sum(rewards, dtype=np.float64)),
        "discounted_return": float(discounted_return(rewards, gamma)),
        "episode_length": float(len(rewards)),
    }


def mean_metrics(episodes: list[dict[str, float]]) -> dict[str, float]:
    """The mean of each metric over episodes (of ``episode_metrics``)."""
    return {key: float(np.mean([e[key] for e in episodes])) for key in episodes[0]}
