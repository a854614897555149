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

A decided claim is a ``Claim``: a stable ``id`` (what a study, a test or a reader looks it up by: ``find_claim``),
its sentence (for the reader, never looked up), its test, counts, p-value and verdict, and whether it was
registered before its evidence was seen (``results/preregistered/``) or is exploratory; it reads and writes the
result files' JSON (``from_json``, ``to_json``).
"""

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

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


# a claim's id: snake_case words, a registered id's variant after ":" (``own1_beats_other3_pooled:strongest_partner``)
CLAIM_ID = re.compile(r"[a-z0-9]+(?:_[a-z0-9]+)*(?::[a-z0-9]+(?:_[a-z0-9]+)*)*")


@dataclass(frozen=True)
class Claim:
    """A claim ("A beats B", or a study's variant of it: "A is not below B", "the success is at least x") with its
    verdict by THE RULE, as the result files store it: each field under the JSON key named in its comment
    (``to_json``; ``from_json`` reads it back, refusing a claim without an id or with an unknown verdict). Counts
    and tests a claim has not (a claim not measured, a level claim's discordant pairs) are None and not written."""

    # "id": stable, snake_case (CLAIM_ID), what the claim is looked up by; a registered claim's as registered (one
    # id may be registered for several policies, scopes or variants: those are in ``details``)
    id: str
    # "claim": the claim in English, for the reader; never looked up (look up by ``id``)
    sentence: str
    # "verdict": THE RULE's (VERDICTS), or NOT_MEASURED
    verdict: str
    # "registered": registered before its evidence was seen (results/preregistered/); else exploratory
    registered: bool = False
    # "test": the test that decides the verdict, e.g. "exact McNemar"
    test: str | None = None
    # "<sides[0]>_ahead", "<sides[1]>_ahead": the discordant pairs where A, B is the better
    a_ahead: int | None = None
    b_ahead: int | None = None
    # what the JSON calls A and B in those two keys ("a", "b"; the sampler check's "new", "old")
    sides: tuple[str, str] = ("a", "b")
    # "success", "episodes": a level claim's pooled success rate and the episodes it pools
    success: float | None = None
    episodes: int | None = None
    # "p_value": the deciding test's two-sided p; None (written as null) when not measured
    p_value: float | None = None
    # "tasks", "tasks_a_ahead", "tasks_b_ahead": the sign test across tasks (or mazes): how many, where A's success
    # rate is the higher, where B's is
    tasks: int | None = None
    tasks_a_ahead: int | None = None
    tasks_b_ahead: int | None = None
    # "sign_test_p", "sign_test_verdict": its two-sided p and THE RULE on it (reported beside the verdict)
    sign_test_p: float | None = None
    sign_test_verdict: str | None = None
    # the study's own keys, written after these: variant, scope, policy, deciding, target, derangements, ...
    details: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.id, str) or not CLAIM_ID.fullmatch(self.id):
            raise ValueError(
                f"a claim's id must be snake_case (a registered id's variant after ':'), got {self.id!r}"
            )
        for name in ("verdict", "sign_test_verdict"):
            value = getattr(self, name)
            if value not in (*VERDICTS, NOT_MEASURED) and not (name == "sign_test_verdict" and value is None):
                raise ValueError(
                    f"claim {self.id!r}: {name} {value!r} is none of {[*VERDICTS, NOT_MEASURED]}"
                )
        if clash := sorted(set(self.details) & {*_JSON_KEYS.values(), *self._ahead_keys()}):
            raise ValueError(f"claim {self.id!r}: its details {clash} are the claim's own keys")

    def _ahead_keys(self) -> tuple[str, str]:
        return f"{self.sides[0]}_ahead", f"{self.sides[1]}_ahead"

    def with_details(self, **details) -> "Claim":
        """The claim with more of the study's own keys (``details``)."""
        return replace(self, details={**self.details, **details})

    def to_json(self) -> dict:
        """The result files' shape: id, registered, the sentence ("claim"), the test, its counts, p_value, verdict,
        the sign test, then ``details``; a count or test the claim has not is left out."""
        out = {}
        for name, key in _JSON_KEYS.items():
            value = getattr(self, name)
            if name == "a_ahead":
                key = self._ahead_keys()[0]
            elif name == "b_ahead":
                key = self._ahead_keys()[1]
            if value is not None or name == "p_value":
                out[key] = value
        return {**out, **self.details}

    @classmethod
    def from_json(cls, stored: Mapping) -> "Claim":
        """A claim as ``to_json`` writes it (a result file's); one line naming what is missing or wrong."""
        missing = [key for key in ("id", "claim", "verdict", "registered") if key not in stored]
        if missing:
            raise ValueError(f"a stored claim lacks {missing}: {dict(stored)!r:.200}")
        ahead = [k for k in stored if k.endswith("_ahead") and not k.startswith("tasks_")]
        if len(ahead) not in (0, 2):
            raise ValueError(
                f"claim {stored['id']!r}: one count of each side (<a>_ahead, <b>_ahead), got {ahead}"
            )
        sides = tuple(k.removesuffix("_ahead") for k in ahead) if ahead else ("a", "b")
        own = {
            name: stored.get(key) for name, key in _JSON_KEYS.items() if name not in ("a_ahead", "b_ahead")
        }
        if ahead:
            own.update(a_ahead=stored[ahead[0]], b_ahead=stored[ahead[1]])
        details = {k: v for k, v in stored.items() if k not in {*_JSON_KEYS.values(), *ahead}}
        return cls(**own, sides=sides, details=details)


# field -> its JSON key, in the order written (a_ahead and b_ahead: under ``sides``)
_JSON_KEYS = {name: name for name in ("id", "registered", "sentence", "test", "a_ahead", "b_ahead", "success",
              "episodes", "p_value", "verdict", "tasks", "tasks_a_ahead", "tasks_b_ahead", "sign_test_p",
              "sign_test_verdict")} | {"sentence": "claim"}  # fmt: skip
assert set(_JSON_KEYS) == {f.name for f in fields(Claim)} - {"sides", "details"}


def find_claim(claims: Iterable[Claim], claim_id: str, required: bool = True, **details) -> Claim | None:
    """The one claim of ``claims`` with the id ``claim_id`` (and these ``details``, e.g. ``policy="dcrl"`` where a
    registered id is shared); an error naming the id when there is none (None when not ``required``) or several."""
    claims = list(claims)
    found = [c for c in claims if c.id == claim_id and all(c.details.get(k) == v for k, v in details.items())]
    which = claim_id + "".join(f", {k}={v!r}" for k, v in details.items())
    if len(found) > 1:
        raise ValueError(f"{len(found)} claims have the id {which}: name their policy, scope or variant too")
    if not found and required:
        raise ValueError(f"no claim {which} among the claims ({', '.join(sorted({c.id for c in claims}))})")
    return found[0] if found else None


def paired_claim(claim_id: str, sentence: str, a: Sequence[Mapping], b: Sequence[Mapping]) -> Claim:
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
        return Claim(claim_id, sentence, NOT_MEASURED, test="exact McNemar")
    pairs, rates_a, rates_b = [], [], []
    for group_a, group_b in zip(a, b, strict=True):
        for task in group_a:
            success_a, success_b = paired_outcomes(group_a[task].outcomes, group_b[task].outcomes)
            pairs.append((success_a, success_b))
            rates_a.append(success_a.mean())
            rates_b.append(success_b.mean())
    pooled = mcnemar(np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs]))
    across = sign_test(rates_a, rates_b)
    return Claim(claim_id, sentence, pooled.verdict, test=pooled.test, a_ahead=pooled.a_ahead,
                 b_ahead=pooled.b_ahead, p_value=pooled.p_value, tasks=len(rates_a), tasks_a_ahead=across.a_ahead,
                 tasks_b_ahead=across.b_ahead, sign_test_p=across.p_value, sign_test_verdict=across.verdict)  # fmt: skip
