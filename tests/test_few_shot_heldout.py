"""The held-out few-shot experiment at the smoke scale, end to end (real exports, lerobot-train, lerobot-dcrl-rl and
LeRobot's eval loop), its result's contract, and a rerun that evaluates nothing again."""

import json

import pytest

from lerobot_dcrl.envs import metaworld_tasks
from lerobot_dcrl.experiments import few_shot_heldout
from lerobot_dcrl.experiments.paired import VERDICTS

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("experiments")]  # processes; the experiments' fixture

ROW_KEYS = {
    "fold",
    "split",
    "task",
    "policy",
    "demos",
    "n",
    "episodes",
    "success",
    "success_ci95",
    "floor",
    "budget",
}
SUMMARY_KEYS = {"folds", "heldout_tasks", "own_n1_mean", "other_n3_mean", "none_mean", "no_demo_mean",
                "tasks_own_beats_other", "p_own_vs_other", "p_dcrl_vs_dcbc_mt"}  # fmt: skip


@pytest.fixture(scope="module")
def heldout(experiments_root):
    """The held-out experiment on the experiments' smoke stages (it trains only the budget curve's continuation)."""
    root = experiments_root
    results = root / "results" / "few_shot_metaworld"
    few_shot_heldout.main(["--folds=[1]", "--scale=smoke", f"--work_root={root}", f"--results={results}"])
    return root, results


def test_the_result_holds_every_policy_condition_and_claim(heldout):
    _, results = heldout
    report = json.loads(results.with_suffix(".json").read_text())
    rows = report["rows"]
    assert all(set(r) >= ROW_KEYS for r in rows)
    test_tasks = metaworld_tasks.fold_test_tasks(1)[:2]  # the smoke scale keeps two, of two families
    cells = {(r["policy"], r["demos"], r["n"]) for r in rows if r["split"] == "test" and "step" not in r}
    assert cells == {(p, d, n) for p in ("dcbc_mt", "dcrl") for d, n in few_shot_heldout.TEST_CONDITIONS} | {
        ("no_demo", "none", 0)
    }
    for policy, demos, n in cells:
        mine = [r for r in rows if (r["split"], r["policy"], r["demos"], r["n"]) == ("test", policy, demos, n)
                and "step" not in r]  # fmt: skip
        assert {r["task"] for r in mine} == {*test_tasks, "all"}
        pooled = next(r for r in mine if r["task"] == "all")
        assert (
            pooled["episodes"] == 2 * 2
            and pooled["success_ci95"][0] <= pooled["success"] <= pooled["success_ci95"][1]
        )
    family = metaworld_tasks.task_family
    for r in rows:
        if r["demos"] == "other" and r["task"] != "all":  # an unrelated task's, never the task's own family
            assert family(r["demo_task"]) != family(r["task"])
    assert {r["split"] for r in rows} == {
        "test",
        "train",
    }  # fold 1's training tasks, the in-distribution reference
    assert {r["step"] for r in rows if "step" in r} == {
        4,
        8,
    }  # the smoke budget curve: 1 and 2 x the BC steps
    assert set(report["summary"]) >= SUMMARY_KEYS and report["summary"]["folds"] == [1]
    assert all(c["verdict"] in VERDICTS for c in report["claims"])
    assert {c["claim"] for c in report["claims"]} >= {"dcrl: own n=1 beats other n=3 (held out)",
                                                      "dcrl beats dcbc_mt with own n=1 (held out)"}  # fmt: skip
    assert (
        results.with_suffix(".png").stat().st_size > 0
        and "| claim |" in results.with_suffix(".md").read_text()
    )


def test_a_rerun_evaluates_no_finished_cell_again(heldout, monkeypatch):
    root, results = heldout
    from lerobot_dcrl.experiments import protocol, stages

    monkeypatch.setattr(protocol, "protocol_main", lambda: pytest.fail("a finished cell was evaluated again"))
    monkeypatch.setattr(stages, "run", lambda *a, **k: pytest.fail("a finished stage ran again"))
    before = results.with_suffix(".json").read_text()
    few_shot_heldout.main(["--folds=[1]", "--scale=smoke", f"--work_root={root}", f"--results={results}"])
    assert json.loads(results.with_suffix(".json").read_text()) == json.loads(before)
