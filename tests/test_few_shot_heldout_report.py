"""The held-out result written from hand-built cells (no process, no simulator): a result of the BC policies alone
(``--policies``: the RL stages of folds 4-10 wait for their recipe) decides what its cells allow and says "not
measured" for the rest, in the JSON and the Markdown."""

import json

from lerobot_dcrl.evaluation.paired import NOT_MEASURED, Claim
from lerobot_dcrl.evaluation.protocol import task_summary
from lerobot_dcrl.evaluation.results import TaskResult
from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.studies import few_shot_heldout

BUDGET = {"bc_steps": 1200, "bc_batch_size": 256}


def _result(successes: list[int]) -> TaskResult:
    episodes = len(successes)
    return TaskResult.from_json(task_summary({"seed": list(range(1000, 1000 + episodes)), "success": successes,
                                              "discounted_return": successes, "return": successes,
                                              "solved_at_first_step": [0] * episodes}))  # fmt: skip


def test_a_result_of_the_bc_policies_alone_leaves_the_rl_claims_not_measured(tmp_path, monkeypatch):
    s = setting_for("metaworld", 4, "cpu", tmp_path, "cpu")
    own = [1] * 8 + [0] * 2  # own n=1 and n=3: 8 of 10 an episode's task; the controls 1 of 10
    control = [1] + [0] * 9
    cells = []
    for demos, n in few_shot_heldout.TEST_CONDITIONS:
        seeds = few_shot_heldout.DERANGEMENT_SEEDS if demos == "other" else (None,)
        for d in seeds:
            per_task = {t: _result(own if demos == "own" else control) for t in s.test_tasks}
            cells.append(
                few_shot_heldout.Cell(4, "test", "dcbc_mt", demos, n, per_task, BUDGET, derangement=d)
            )
    cells.append(few_shot_heldout.Cell(4, "test", "no_demo_bc", "none", 0,
                                       {t: _result(control) for t in s.test_tasks}, BUDGET))  # fmt: skip
    asked = []
    monkeypatch.setattr(few_shot_heldout, "fold_cells",
                        lambda setting, curve, policies: asked.append(policies) or cells)  # fmt: skip
    report = few_shot_heldout.write_results([s], tmp_path / "bc_only", ("dcbc_mt", "no_demo_bc"))
    assert asked == [("dcbc_mt", "no_demo_bc")]
    assert report["summary"]["heldout_tasks"] == 5 and report["summary"]["own_n1_mean"] is None
    assert report["summary"]["dcbc_mt_own_n1_mean"] == 0.8
    claims = [Claim.from_json(c) for c in report["claims"]]
    for c in claims:
        on_dcrl = c.details.get("policy") == "dcrl" or c.id.startswith("dcrl")
        if on_dcrl:
            assert c.verdict == NOT_MEASURED, c.id
    pooled = next(c for c in claims if c.registered and c.id == "own1_beats_other3_pooled"
                  and c.details["policy"] == "dcbc_mt" and c.details["scope"] == "folds 4-10")  # fmt: skip
    assert pooled.verdict == "holds" and pooled.a_ahead == 3 * 35  # 7 seeds x 5 tasks, each derangement
    text = (tmp_path / "bc_only.md").read_text()
    assert "own n=1 not measured" in text and "DCBC+MT own n=1 80.0%" in text
    assert json.loads((tmp_path / "bc_only.json").read_text())["summary"]["own_n1_mean"] is None
