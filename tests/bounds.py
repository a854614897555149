"""How a re-measurement of a committed checkpoint is judged against its committed result (the result checks)."""

from scipy.stats import binom

from lerobot_dcrl.evaluation.protocol import success_interval

ALPHA = 0.01  # how often a healthy checkpoint may fail its check


def fewest_successes(successes: int, episodes: int, trials: int, alpha: float = ALPHA) -> int:
    """The fewest successes in ``trials`` new episodes a checkpoint whose committed result is ``successes`` of
    ``episodes`` must show: the largest b with P(X < b) <= ``alpha`` for X ~ Binomial(trials, p_low), where
    p_low is the committed result's lower 95% Wilson bound. A healthy checkpoint (true rate >= p_low, which the
    committed result makes likely) falls under it with probability at most ``alpha``; one that lost what it
    learned (the committed floor and controls are near 0) falls under it almost always."""
    low = success_interval(successes, episodes)[0]
    return max(b for b in range(trials + 1) if binom.cdf(b - 1, trials, low) <= alpha)
