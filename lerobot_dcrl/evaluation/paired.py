"""Paired comparisons of two conditions run on the same seeds, and the one rule every claim's verdict follows.

Two conditions (two policies, or one policy with two kinds of demonstrations) evaluated by the protocol with the
same seeds meet the same initial states, so their episodes pair up by (task, seed). Only the discordant pairs
say which condition is better: ``b`` episodes where A succeeds and B fails, ``c`` where B succeeds and A fails.

- ``mcnemar``: the exact McNemar test, a two-sided binomial test of ``b`` successes in ``b + c`` trials at 1/2
  (``scipy.stats.binomtest``), pooled over every pair given (e.g. all the tasks of a fold).
- ``sign_test``: across tasks, the number of tasks where A's success rate beats B's against those where B's
  beats A's (ties dropped), by the same two-sided binomial test: it asks whether the effect holds task by task
  rather than being carried by a few tasks.

THE RULE (``verdict``), for a claim "A beats B": ``holds`` when the paired test gives p < ``ALPHA`` (0.01) and A
is ahead; ``contradicted`` when p < ``ALPHA`` and B is ahead; ``unresolved`` otherwise. No claim is settled by a
point estimate or by whether two intervals overlap.
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

ALPHA = 0.01
VERDICTS = ("holds", "contradicted", "unresolved")
# THE RULE in a sentence, for the result files that state it
RULE = (
    f"holds when the paired test gives p < {ALPHA} in the claimed direction, contradicted when p < {ALPHA} "
    "against it, unresolved otherwise (lerobot_dcrl/evaluation/paired.py)"
)


@dataclass(frozen=True)
class PairedTest:
    """A paired test of "A beats B": its name, the counts it used, its two-sided p-value and who is ahead
    (+1 A, -1 B, 0 neither)."""

    test: str
    a_ahead: int  # discordant pairs (or tasks) where A is the better
    b_ahead: int
    p_value: float

    @property
    def direction(self) -> int:
        return int(np.sign(self.a_ahead - self.b_ahead))

    @property
    def verdict(self) -> str:
        return verdict(self.p_value, self.direction)


def _binomial_p(a_ahead: int, b_ahead: int) -> float:
    from scipy.stats import binomtest

    trials = a_ahead + b_ahead
    return 1.0 if trials == 0 else float(binomtest(a_ahead, trials, 0.5).pvalue)


def paired_outcomes(a, b) -> tuple[np.ndarray, np.ndarray]:
    """Two conditions' per-episode outcomes of one task (``evaluation.results.Outcomes``: ``seeds``,
    ``success``) as aligned success arrays over the seeds both ran; an error if they share none."""
    seeds_a, seeds_b = a.seeds, b.seeds
    common = sorted(set(seeds_a) & set(seeds_b))
    if not common:
        raise ValueError("the two conditions share no seed: they cannot be compared paired")
    index_a = {s: i for i, s in enumerate(seeds_a)}
    index_b = {s: i for i, s in enumerate(seeds_b)}
    success_a, success_b = a.success, b.success
    return (np.array([success_a[index_a[s]] for s in common], dtype=bool),
            np.array([success_b[index_b[s]] for s in common], dtype=bool))  # fmt: skip


def mcnemar(success_a: np.ndarray, success_b: np.ndarray) -> PairedTest:
    """The exact McNemar test of paired successes (same length, pair i the same seed)."""
    success_a, success_b = np.asarray(success_a, dtype=bool), np.asarray(success_b, dtype=bool)
    if success_a.shape != success_b.shape:
        raise ValueError(
            f"paired outcomes must have the same length, got {success_a.shape} and {success_b.shape}"
        )
    a_ahead, b_ahead = int((success_a & ~success_b).sum()), int((~success_a & success_b).sum())
    return PairedTest("exact McNemar", a_ahead, b_ahead, _binomial_p(a_ahead, b_ahead))


def sign_test(rates_a: list[float], rates_b: list[float]) -> PairedTest:
    """The sign test across tasks of per-task success rates (ties dropped)."""
    rates_a, rates_b = np.asarray(rates_a, dtype=float), np.asarray(rates_b, dtype=float)
    a_ahead, b_ahead = int((rates_a > rates_b).sum()), int((rates_a < rates_b).sum())
    return PairedTest("sign test across tasks", a_ahead, b_ahead, _binomial_p(a_ahead, b_ahead))


def verdict(p_value: float, direction: int) -> str:
    """THE RULE (module docstring): ``holds``, ``contradicted`` or ``unresolved`` for "A beats B"."""
    if p_value < ALPHA and direction > 0:
        return "holds"
    if p_value < ALPHA and direction < 0:
        return "contradicted"
    return "unresolved"


NOT_MEASURED = (
    "not measured"  # a claim whose conditions are not (all) evaluated, or lack per-episode outcomes
)


def paired_claim(claim: str, a: Sequence[Mapping], b: Sequence[Mapping]) -> dict:
    """ "A beats B" over matching groups of per-task results (e.g. one per fold: task -> a result with
    ``outcomes``, ``lerobot_dcrl.evaluation.results.TaskResult``), pooled (``mcnemar``) and task by task
    (``sign_test``); the verdict by the rule. A group missing on either side, or results without per-episode
    outcomes (evaluated before they were recorded), give ``not measured``."""
    if (
        not a
        or not b
        or len(a) != len(b)
        or any(r.outcomes is None for group in (*a, *b) for r in group.values())
    ):
        return {"claim": claim, "test": "exact McNemar", "p_value": None, "verdict": NOT_MEASURED}
    pairs, rates_a, rates_b = [], [], []
    for group_a, group_b in zip(a, b, strict=True):
        for task in group_a:
            success_a, success_b = paired_outcomes(group_a[task].outcomes, group_b[task].outcomes)
            pairs.append((success_a, success_b))
            rates_a.append(success_a.mean())
            rates_b.append(success_b.mean())
    pooled = mcnemar(np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs]))
    across = sign_test(rates_a, rates_b)
    return {"claim": claim, "test": pooled.test, "a_ahead": pooled.a_ahead, "b_ahead": pooled.b_ahead,
            "p_value": pooled.p_value, "verdict": pooled.verdict, "tasks": len(rates_a),
            "tasks_a_ahead": across.a_ahead, "tasks_b_ahead": across.b_ahead, "sign_test_p": across.p_value,
            "sign_test_verdict": across.verdict}  # fmt: skip
