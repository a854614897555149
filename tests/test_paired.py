"""The paired tests and the one rule of every claim's verdict, on constructed outcomes with known answers."""

import numpy as np
import pytest

from lerobot_dcrl.evaluation.paired import mcnemar, paired_outcomes, sign_test, verdict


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
