"""The paired tests and the one rule of every claim's verdict, on constructed outcomes with known answers."""

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lerobot_dcrl.evaluation.paired import (
    NOT_MEASURED,
    Claim,
    find_claim,
    mcnemar,
    paired_claim,
    paired_outcomes,
    sign_test,
    verdict,
)
from lerobot_dcrl.evaluation.protocol import task_summary
from lerobot_dcrl.evaluation.results import TaskResult
from tests.scans import code_files


def _task(success: list[float]) -> TaskResult:
    """One task's result on seeds 1000 + i."""
    return TaskResult.from_json(task_summary({"seed": [1000 + i for i in range(len(success))], "success": success,
                                              "return": success, "discounted_return": success,
                                              "solved_at_first_step": [0.0] * len(success)}))  # fmt: skip


def test_mcnemar_counts_only_discordant_pairs_and_gives_the_exact_binomial_p():
    # 10 pairs where A alone succeeds, 0 where B alone does, 7 where both, 3 where neither
    a = np.array([1] * 10 + [1] * 7 + [0] * 3, dtype=bool)
    b = np.array([0] * 10 + [1] * 7 + [0] * 3, dtype=bool)
    test = mcnemar(a, b)
    assert (test.a_ahead, test.b_ahead) == (10, 0)
    assert test.p_value == pytest.approx(2 * 0.5**10)  # two-sided exact: 2 / 1024
    assert test.verdict == "holds"
    assert mcnemar(b, a).verdict == "contradicted"  # the same evidence against the reversed claim
    # 6 against 4 discordant pairs: p = P(|X - 5| >= 1) = 1 - P(X = 5) for X ~ Bin(10, 1/2)
    close = mcnemar(np.array([1] * 6 + [0] * 4, bool), np.array([0] * 6 + [1] * 4, bool))
    assert close.p_value == pytest.approx(1 - 252 / 1024) and close.verdict == "unresolved"
    same = mcnemar(np.ones(5, bool), np.ones(5, bool))  # no discordant pair: nothing to say
    assert same.p_value == 1.0 and same.verdict == "unresolved"
    with pytest.raises(ValueError, match="same length"):
        mcnemar(np.ones(3, bool), np.ones(4, bool))


def test_the_rule_labels_each_case():
    assert verdict(0.009, +1) == "holds"
    assert verdict(0.009, -1) == "contradicted"
    assert verdict(0.011, +1) == verdict(0.011, -1) == verdict(0.001, 0) == "unresolved"


def test_sign_test_across_tasks_drops_ties():
    test = sign_test([0.5, 0.4, 0.9, 0.1, 0.3], [0.1, 0.4, 0.2, 0.0, 0.2])
    assert (test.a_ahead, test.b_ahead) == (4, 0)  # the tie (0.4, 0.4) is dropped
    assert test.p_value == pytest.approx(2 / 16) and test.verdict == "unresolved"


def test_outcomes_pair_up_by_seed():
    from lerobot_dcrl.evaluation.results import Outcomes

    a = Outcomes({"seed": [1000, 1001, 1002], "success": [1.0, 0.0, 1.0]})
    b = Outcomes({"seed": [1002, 1001, 1003], "success": [0.0, 1.0, 1.0]})  # other order, one seed not in a
    success_a, success_b = paired_outcomes(a, b)
    np.testing.assert_array_equal(success_a, [False, True])  # seeds 1001, 1002
    np.testing.assert_array_equal(success_b, [True, False])
    with pytest.raises(ValueError, match="share no seed"):
        paired_outcomes(Outcomes({"seed": [1], "success": [1.0]}), Outcomes({"seed": [2], "success": [1.0]}))
    with pytest.raises(ValueError, match="one length"):
        Outcomes({"seed": [1, 2], "success": [1.0]})


def test_the_family_derangement_never_stays_in_a_family_and_is_reproducible():
    from lerobot_dcrl.envs import metaworld_tasks
    from lerobot_dcrl.envs.benchmarks import family_derangement

    family = metaworld_tasks.task_family
    assert family("button-press-topdown-wall-v3") == family("button-press-v3") == "button-press"
    assert family("pick-place-wall-v3") == family("pick-out-of-hole-v3") == "pick"
    assert family("plate-slide-back-side-v3") == "plate-slide" and family("hammer-v3") == "hammer"
    for split in ("fold1", "fold2", "fold3", "fold1-train", "all"):
        tasks = metaworld_tasks.resolve_tasks(split)
        for seed in range(5):
            mapping = family_derangement(tasks, family, seed)
            assert sorted(mapping.values()) == sorted(tasks)  # a permutation
            assert all(family(task) != family(other) for task, other in mapping.items())  # never a twin
            assert mapping == family_derangement(tasks, family, seed)  # the same for the same seed
    assert family_derangement(tasks, family, 0) != family_derangement(tasks, family, 1)
    with pytest.raises(ValueError, match="1 families"):
        family_derangement(["door-open-v3", "door-close-v3", "door-lock-v3"], family, 0)
    with pytest.raises(ValueError, match="the largest of 3"):  # 3 doors of 4 tasks: no door can stay out
        family_derangement(["door-open-v3", "door-close-v3", "door-lock-v3", "reach-v3"], family, 0)


# -- claims: one type, ``Claim``, looked up by its id --------------------------------------------------------
REPO = Path(__file__).resolve().parent.parent


def stored_claims(name: str) -> list[dict]:
    """A committed result's claims, as stored (a list, or the sampler check's split -> claim)."""
    claims = json.loads((REPO / "results" / f"{name}.json").read_text()).get("claims", [])
    return list(claims.values()) if isinstance(claims, dict) else claims


WITH_CLAIMS = sorted(p.stem for p in (REPO / "results").glob("*.json") if stored_claims(p.stem))


def test_every_committed_result_with_claims_is_checked():
    assert {"demos_matter", "few_shot_metaworld", "rl_vs_bc", "bc_sampler_quality", "maze_few_shot"} <= set(
        WITH_CLAIMS
    )


@pytest.mark.parametrize("name", WITH_CLAIMS)
def test_every_committed_claim_reads_as_a_claim_and_writes_back_as_it_was(name):
    """Each committed claim reads as a ``Claim`` (an id, a verdict of the rule) and writes back as it is stored;
    within a result, a claim is one (id, policy, scope, variant): registered ids repeat only across those."""
    stored = stored_claims(name)
    claims = [Claim.from_json(c) for c in stored]
    assert [c.to_json() for c in claims] == stored
    keys = [(c.id, *(c.details.get(k) for k in ("policy", "scope", "variant"))) for c in claims]
    assert len(set(keys)) == len(keys), keys
    for c in claims:
        assert (
            find_claim(
                claims, c.id, **{k: c.details[k] for k in ("policy", "scope", "variant") if k in c.details}
            )
            is c
        )


def test_a_claim_is_built_decided_and_found_by_its_id():
    a = {"reach-v3": _task([1.0] * 12), "push-v3": _task([1.0] * 12)}
    b = {"reach-v3": _task([0.0] * 12), "push-v3": _task([1.0] * 12)}
    claim = paired_claim("own1_beats_none", "own n=1 beats none", [a], [b])
    assert (claim.verdict, claim.a_ahead, claim.b_ahead, claim.tasks_a_ahead, claim.tasks) == (
        "holds",
        12,
        0,
        1,
        2,
    )
    assert claim.p_value == pytest.approx(2 * 0.5**12) and not claim.registered
    stored = claim.to_json()
    assert list(stored)[:3] == ["id", "registered", "claim"] and Claim.from_json(stored) == claim
    not_measured = paired_claim("own1_beats_none", "own n=1 beats none", [a], [])
    assert not_measured.to_json() == {"id": "own1_beats_none", "registered": False, "claim": "own n=1 beats none",
                                      "test": "exact McNemar", "p_value": None, "verdict": NOT_MEASURED}  # fmt: skip
    sampler = replace(claim, sides=("new", "old"))  # a study that names its two sides
    assert {"new_ahead", "old_ahead"} <= set(sampler.to_json()) and "a_ahead" not in sampler.to_json()
    assert Claim.from_json(sampler.to_json()) == sampler
    shared = [claim.with_details(policy="dcrl"), claim.with_details(policy="dcbc_mt")]
    assert find_claim(shared, "own1_beats_none", policy="dcbc_mt") is shared[1]
    assert find_claim(shared, "own5_beats_own1", required=False) is None


def test_a_bad_claim_or_an_unknown_id_is_refused_in_one_line():
    claim = Claim("own1_beats_none", "own n=1 beats none", "holds")
    for bad, error in (
        (
            lambda: find_claim([claim], "own1_beats_other3"),
            r"no claim own1_beats_other3 among the claims \(own1_beats_none\)",
        ),
        (
            lambda: find_claim([claim, claim], "own1_beats_none"),
            "2 claims have the id own1_beats_none: name their",
        ),
        (lambda: Claim("own n=1 beats none", "own n=1 beats none", "holds"), "snake_case"),
        (lambda: Claim("own1_beats_none", "x", "holds!"), r"verdict 'holds!' is none of"),
        (
            lambda: Claim.from_json({"claim": "own n=1 beats none", "verdict": "holds"}),
            r"lacks \['id', 'registered'\]",
        ),
        (lambda: claim.with_details(verdict="holds"), r"its details \['verdict'\] are the claim's own keys"),
    ):
        with pytest.raises(ValueError, match=error) as raised:
            bad()
        assert "\n" not in str(raised.value)


# A claim looked up, compared or built by its sentence, or read by the "claim" key: only paired.py knows that key.
CLAIM_LOOKUPS = re.compile(
    r"""\[\s*["']claim["']\s*\]|\.get\(\s*["']claim["']|["']claim["']\s*:|\.sentence\s*(==|!=|\.startswith|\.endswith|\s+in\b|:)"""
    r"""|(==|!=|\bin)\s*\w+\.sentence\b|\{\s*\w+\.sentence\s*:"""
)
CLAIM_HOME = "lerobot_dcrl/evaluation/paired.py"


def claim_sentence_lookups(paths) -> list[str]:
    return [f"{path.relative_to(REPO)}:{i}: {line.strip()}" for path in paths
            for i, line in enumerate(path.read_text().splitlines(), 1) if CLAIM_LOOKUPS.search(line)]  # fmt: skip


def test_claims_are_looked_up_by_their_id_never_by_their_sentence():
    """Outside ``evaluation/paired.py`` no code finds a claim by its English sentence or reads the JSON's
    ``"claim"`` key: ``find_claim(claims, "dcrl_own1_beats_other3")``, not ``c["claim"].startswith("dcrl: own")``
    (a reworded sentence would silently find nothing, or another claim)."""
    paths = code_files(CLAIM_HOME)
    assert len(paths) > 100
    assert claim_sentence_lookups(paths) == []
    assert claim_sentence_lookups([REPO / CLAIM_HOME])  # the scan sees what it looks for
