"""The held-out few-shot experiment at the smoke scale, end to end (real exports, lerobot-train, lerobot-dcrl-rl and
LeRobot's eval loop), its result's contract, and a rerun that evaluates nothing again."""

import json
from pathlib import Path

import pytest

from lerobot_dcrl.envs import metaworld_tasks
from lerobot_dcrl.evaluation.paired import VERDICTS, Claim, find_claim
from lerobot_dcrl.experiments.scales import get_scale
from lerobot_dcrl.experiments.studies import few_shot_heldout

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
    root, results = heldout
    report = json.loads(results.with_suffix(".json").read_text())
    rows = report["rows"]
    assert all(set(r) >= ROW_KEYS for r in rows)
    test_tasks = metaworld_tasks.fold_test_tasks(1)[:2]  # the smoke scale keeps two, of two families
    cells = {(r["policy"], r["demos"], r["n"]) for r in rows if r["split"] == "test" and "step" not in r}
    assert cells == {
        (p, d, n)
        for p in ("dcbc_mt", "dcrl", "dcbc_mt_seed2000")
        for d, n in few_shot_heldout.TEST_CONDITIONS
    } | {("no_demo", "none", 0), ("no_demo_bc", "none", 0)}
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
    # its point at the BC budget is dcbc_mt's own checkpoint: dcbc_mt's held-out cells, not evaluated again
    steps = get_scale("smoke").bc.steps
    for demos, n in few_shot_heldout.CURVE_CONDITIONS:
        at_budget, dcbc_mt = ([(r["task"], r["episodes"], r["success"]) for r in rows if r["split"] == "test"
                               and (r["policy"], r["demos"], r["n"]) == ("dcbc_mt", demos, n) and r.get("step") == step
                               and r.get("derangement", 0) == 0]  # the curve's other cells: derangement 0's
                              for step in (steps, None))  # fmt: skip
        assert at_budget == dcbc_mt and at_budget
    assert not list(root.glob(f"*/eval/few_shot_heldout/dcbc_mt_step{steps}"))
    assert set(report["summary"]) >= SUMMARY_KEYS and report["summary"]["folds"] == [1]
    assert all(c["verdict"] in VERDICTS for c in report["claims"] if not c.get("registered"))
    exploratory = {c["id"]: c for c in report["claims"] if not c["registered"]}
    assert set(exploratory) >= {
        "dcrl_own1_beats_other3",
        "dcrl_beats_dcbc_mt_own1",
        "dcbc_mt_curve_top_beats_budget",
    }
    assert exploratory["dcbc_mt_curve_top_beats_budget"]["claim"].startswith(
        "dcbc_mt: own n=1 after 8 BC steps beats after 4"
    )
    text = results.with_suffix(".md").read_text()
    assert results.with_suffix(".png").stat().st_size > 0 and "| claim |" in text
    # the summary (the README's table): pooled over the folds' held-out tasks, here fold 1's "all" rows
    pooled = {(r["policy"], r["demos"], r["n"]): r for r in report["summary"]["pooled"]}
    assert set(pooled) == cells
    for (policy, demos, n), row in pooled.items():
        (fold_row,) = [r for r in few_shot_heldout.pooled_test_rows(rows)
                       if (r["task"], r["policy"], r["demos"], r["n"]) == ("all", policy, demos, n)]  # fmt: skip
        assert (row["episodes"], row["success"]) == (fold_row.episodes, fold_row.success)
    table = few_shot_heldout.summary_table(report)
    assert "\n".join(table) in text and len(table) == 2 + 5  # header, rule, one row per policy
    own_vs_other = exploratory["dcrl_own1_beats_other3"]
    assert f"| {own_vs_other['verdict']} (p = {own_vs_other['p_value']:.2g};" in table[2]


def test_the_unrelated_task_control_is_three_derangements_each_decided_and_pooled_once(heldout):
    """other n = 3 under each derangement seed: a row per seed and task naming its partner, a claim against
    each seed, the deciding claim (holds only if it holds against all) and the strongest-partner one. The smoke
    fold's two held-out tasks have one derangement only, so the three seeds share one evaluation: no second
    directory, and its episodes are pooled once."""
    root, results = heldout
    report = json.loads(results.with_suffix(".json").read_text())
    other = [r for r in report["rows"] if r["split"] == "test" and r["demos"] == "other" and "step" not in r]
    for policy in ("dcrl", "dcbc_mt"):
        mine = [r for r in other if r["policy"] == policy and r["task"] != "all"]
        assert sorted({r["derangement"] for r in mine}) == list(few_shot_heldout.DERANGEMENT_SEEDS)
        assert len(mine) == 2 * len(few_shot_heldout.DERANGEMENT_SEEDS)
    claims = [Claim.from_json(c) for c in report["claims"]]
    per_seed = [find_claim(claims, f"dcrl_own1_beats_other3_derangement{d}").verdict
                for d in few_shot_heldout.DERANGEMENT_SEEDS]  # fmt: skip
    decided = find_claim(claims, "dcrl_own1_beats_other3")
    assert decided.verdict == (per_seed[0] if len(set(per_seed)) == 1 else "unresolved")
    assert find_claim(claims, "dcrl_own1_beats_other3_strongest_partner").verdict in (
        *VERDICTS,
        "not measured",
    )
    assert not list(root.glob("*/eval/few_shot_heldout/dcrl/test/other_n3_d*"))
    (pooled,) = [r for r in report["summary"]["pooled"] if (r["policy"], r["demos"]) == ("dcrl", "other")]
    assert pooled["episodes"] == 2 * 2  # two tasks x two episodes, not three times over


def test_every_row_carries_its_episodes_and_is_rederived_from_them(heldout):
    """A task's row stores its episodes (seed, success, returns, solved at the first step); the row's figures and
    its cell's pooled ``all`` row are what they give."""
    from lerobot_dcrl.evaluation.results import Measured, Outcomes

    _, results = heldout
    rows = json.loads(results.with_suffix(".json").read_text())["rows"]
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        key = tuple(r.get(k) for k in ("fold", "split", "policy", "demos", "n", "step", "derangement"))
        cells.setdefault(key, []).append(r)

    def same(measured: Measured, row: dict) -> bool:
        return (measured.episodes == row["episodes"] and measured.success == pytest.approx(row["success"])
                and measured.success_ci95 == pytest.approx(row["success_ci95"])
                and measured.floor == pytest.approx(row["floor"]))  # fmt: skip

    for key, cell in cells.items():
        tasks, (pooled,) = [r for r in cell if r["task"] != "all"], [r for r in cell if r["task"] == "all"]
        for r in tasks:
            assert r["outcomes"]["seed"] == list(range(1000, 1000 + r["episodes"])), key
            assert same(Measured.from_outcomes([Outcomes(r["outcomes"])]), r), key
        assert same(Measured.from_outcomes(Outcomes(r["outcomes"]) for r in tasks), pooled), key


def test_a_rerun_evaluates_no_finished_cell_again(heldout, monkeypatch):
    root, results = heldout
    from lerobot_dcrl.evaluation import protocol
    from lerobot_dcrl.experiments import stages

    monkeypatch.setattr(
        protocol, "run_protocol", lambda cfg: pytest.fail("a finished cell was evaluated again")
    )
    monkeypatch.setattr(stages, "run", lambda *a, **k: pytest.fail("a finished stage ran again"))
    before = results.with_suffix(".json").read_text()
    few_shot_heldout.main(["--folds=[1]", "--scale=smoke", f"--work_root={root}", f"--results={results}"])
    assert json.loads(results.with_suffix(".json").read_text()) == json.loads(before)


def test_a_lane_trains_and_evaluates_only_its_share_of_a_fold(heldout, monkeypatch):
    """``fold_cells(policies=...)``, how two lanes share fold 3 (``tools/heldout_lanes.py``): the no-demonstration
    policy's share neither trains nor reads the DCBC+MT and DCRL stages, and its cells are the result's."""
    root, results = heldout
    from lerobot_dcrl.experiments.cli import setting_for
    from lerobot_dcrl.experiments.suite import Setting

    bc, rl = Setting.bc, Setting.rl
    # the other share's stages (the no-demonstration policy's are no_demonstration_bc and no_demonstration)
    theirs = {"dcrl_bc", "dcrl"}
    monkeypatch.setattr(
        Setting, "bc", lambda s, name, *a: pytest.fail(name) if name in theirs else bc(s, name, *a)
    )
    monkeypatch.setattr(
        Setting, "rl", lambda s, name, *a: pytest.fail(name) if name in theirs else rl(s, name, *a)
    )
    s = setting_for("metaworld", 1, "smoke", root, "cpu")
    cells = few_shot_heldout.fold_cells(s, curve=False, policies=("no_demo",))
    assert [(c.policy, c.demos, c.n) for c in cells] == [("no_demo", "none", 0)]
    rows = json.loads(results.with_suffix(".json").read_text())["rows"]
    (pooled,) = [r for r in rows if (r["policy"], r["split"], r["task"]) == ("no_demo", "test", "all")]
    assert sum(t.successes for t in cells[0].per_task.values()) == round(
        pooled["success"] * pooled["episodes"]
    )


def test_a_share_naming_an_unknown_policy_is_refused_before_any_work(tmp_path):
    from lerobot_dcrl.experiments.cli import setting_for

    s = setting_for("metaworld", 1, "smoke", tmp_path, "cpu")
    with pytest.raises(ValueError, match=r"unknown policies \['no-demo'\]"):
        few_shot_heldout.fold_cells(s, curve=False, policies=("no-demo",))
    assert not any(tmp_path.iterdir())  # nothing exported or trained


def test_carried_work_resumes_on_a_new_machine_training_and_evaluating_nothing_again(
    heldout, tmp_path, monkeypatch
):
    """``carry``: the work directory packed without its datasets, restored into an empty work root (another
    machine's), reruns the experiment by exporting the datasets again and nothing else."""
    root, results = heldout
    from lerobot_dcrl.evaluation import protocol
    from lerobot_dcrl.experiments import stages
    from tests.cli import load_tool

    carry = load_tool("carry")

    runs, fresh, again = tmp_path / "runs", tmp_path / "fresh", tmp_path / "again"
    pack = [
        "--action=pack",
        f"--work_root={root}",
        "--settings=[metaworld_fold1_smoke]",
        f"--into={runs}",
        "--scale=smoke",
    ]
    carry.main(pack)
    carried = {p.relative_to(runs).as_posix() for p in runs.rglob("*") if p.is_file()}
    assert carried and not any("/data/" in p for p in carried)  # the datasets stay behind
    assert (
        "metaworld_fold1_smoke/train/dcbc_mt_budget/checkpoints/000004/pretrained_model/model.safetensors"
        in carried
    )
    carry.main(["--action=restore", f"--into={runs}", f"--work_root={fresh}"])
    assert (
        carry.restore(runs, fresh) == 0 and carry.pack(root, ["metaworld_fold1_smoke"], runs, [4]) == 0
    )  # nothing overwritten

    real_run = stages.run

    def export_only(command, log, *args, **kwargs):
        if not str(command[0]).endswith("lerobot-dcrl-export"):
            pytest.fail(f"a carried stage ran again: {command[0]}")
        return real_run(command, log, *args, **kwargs)

    monkeypatch.setattr(
        protocol, "run_protocol", lambda cfg: pytest.fail("a carried cell was evaluated again")
    )
    monkeypatch.setattr(stages, "run", export_only)
    few_shot_heldout.main(["--folds=[1]", "--scale=smoke", f"--work_root={fresh}", f"--results={again}"])
    assert json.loads(again.with_suffix(".json").read_text()) == json.loads(
        results.with_suffix(".json").read_text()
    )


def test_the_folds_share_one_export_of_the_fifty_tasks(tmp_path):
    """``share_export``: a later fold links the first fold's export of the 50 tasks; a fold's own is kept."""
    from lerobot_dcrl.experiments.cli import setting_for

    fold1, fold2, fold3 = (setting_for("metaworld", k, "cpu", tmp_path, "cpu") for k in (1, 2, 3))
    smoke1, smoke2 = (setting_for("metaworld", k, "smoke", tmp_path, "cpu") for k in (1, 2))
    (fold1.work / "data" / "plain").mkdir(parents=True)
    (fold3.work / "data" / "plain").mkdir(parents=True)  # fold 3 has its own: kept
    (smoke1.work / "data" / "plain").mkdir(parents=True)
    for first, s in ((fold1, fold2), (fold1, fold3), (smoke1, smoke2)):
        few_shot_heldout.share_export(first, s)
    assert not (smoke2.work / "data" / "plain").exists()  # the smoke folds keep different tasks: not shared
    assert (fold2.work / "data" / "plain").resolve() == (fold1.work / "data" / "plain").resolve()
    assert not (fold3.work / "data" / "plain").is_symlink()


def test_a_fold_run_alone_uses_another_folds_finished_export(tmp_path):
    """``exported_fold``: ``--folds='[4]'`` beside fold 1's complete export links it instead of exporting the 50
    tasks again (15-20 min); an export still in progress (no provenance file) is not taken."""
    from lerobot_dcrl.demos.dataset import PROVENANCE_FILE
    from lerobot_dcrl.experiments.cli import setting_for

    fold1, fold2, fold4 = (setting_for("metaworld", k, "cpu", tmp_path, "cpu") for k in (1, 2, 4))
    (fold2.work / "data" / "plain").mkdir(parents=True)  # fold 2's export stopped part-way
    assert few_shot_heldout.exported_fold(fold4).work == fold4.work  # none finished: its own
    (fold1.work / "data" / "plain" / PROVENANCE_FILE).parent.mkdir(parents=True)
    (fold1.work / "data" / "plain" / PROVENANCE_FILE).write_text("{}")
    first = few_shot_heldout.exported_fold(fold4)
    assert first.work == fold1.work
    few_shot_heldout.share_export(first, fold4)
    assert (fold4.work / "data" / "plain").resolve() == (fold1.work / "data" / "plain").resolve()


def test_rl_vs_bc_decides_the_registered_claims_from_paired_cells(heldout, tmp_path):
    """The equal-CPU comparison on the smoke stages: every arm's cells (the held-out experiment's own, cached),
    the four registered claims decided by the rule, B's per-update curve, and the figure."""
    from lerobot_dcrl.experiments.studies import rl_vs_bc

    root, _ = heldout
    results = tmp_path / "rl_vs_bc"
    rl_vs_bc.main(["--scale=smoke", f"--work_root={root}", f"--results={results}"])
    report = json.loads(results.with_suffix(".json").read_text())
    cells = {(r["arm"], r["split"]) for r in report["rows"]}
    assert cells == {(c[0], c[3]) for c in rl_vs_bc.STATIC_CELLS} | {(c[0], c[1]) for c in rl_vs_bc.RL_CELLS}
    registered = json.loads(rl_vs_bc.ROUNDS["1"].preregistered.read_text())
    decided = [c for c in report["claims"] if c["registered"]]
    assert [c["id"] for c in decided] == [c["id"] for c in registered["claims"]]
    assert all(c["verdict"] in ("holds", "contradicted", "unresolved") for c in decided)
    by_id = {c["id"]: c for c in decided}
    assert (
        by_id["b_rl_not_below_start_heldout"]["verdict"] != "unresolved"
    )  # "not below" holds or is contradicted
    train = next(r for r in report["rows"] if (r["arm"], r["split"]) == ("B", "train"))
    assert train["episodes"] == sum(len(t["outcomes"]["success"]) for t in train["per_task"].values())
    curve = report["curves"]["B"]
    assert [p["update"] for p in curve] == sorted(p["update"] for p in curve) and curve[-1]["seconds"] > 0
    assert results.with_suffix(".png").stat().st_size > 10_000
    assert "B beats its start on the 45 training tasks" in results.with_suffix(".md").read_text()
    # round 2: arm B and the no-demonstration RL again, with its recipe, in their own stages and cells
    rl_vs_bc.main(["--scale=smoke", "--round=2", f"--work_root={root}", f"--results={tmp_path / 'r2'}"])
    second = json.loads((tmp_path / "r2.json").read_text())
    assert second["rl_options"] == list(rl_vs_bc.ROUNDS["2"].rl_options) and second["round"] == "2"
    work = next(root.glob("metaworld_fold1_smoke"))
    trained = json.loads(
        (
            work / "train" / "dcrl_r2" / "checkpoints" / "last" / "pretrained_model" / "rl_config.json"
        ).read_text()
    )
    assert trained["ppo"]["actor_learning_rate"] == 1e-5 and trained["ppo"]["initial_log_std"] == -2.0
    assert (work / "eval" / "few_shot_heldout" / "dcrl_r2").is_dir()  # not round 1's cells
    assert [c["id"] for c in second["claims"] if c["registered"]] == [c["id"] for c in registered["claims"]]
    assert (
        "Arm B's recipe: the `smoke` scale's with `--ppo.initial_log_std=-2.0"
        in (tmp_path / "r2.md").read_text()
    )


def test_the_bc_policies_alone_are_evaluated_without_any_rl_stage(heldout, tmp_path, monkeypatch):
    """``--policies='[dcbc_mt,no_demo_bc]'``: the folds' BC policies evaluated while their RL stages wait (none is
    run), the claims on DCRL "not measured", the ones on DCBC+MT decided as in the whole result."""
    from lerobot_dcrl.experiments import stages

    root, whole = heldout
    monkeypatch.setattr(
        stages, "reinforcement_learning", lambda *a, **k: pytest.fail("an RL stage was reached")
    )
    results = tmp_path / "bc_only"
    few_shot_heldout.main(["--folds=[1]", "--scale=smoke", f"--work_root={root}", f"--results={results}",
                           "--policies=[dcbc_mt,no_demo_bc]"])  # fmt: skip
    report = json.loads(results.with_suffix(".json").read_text())
    assert {r["policy"] for r in report["rows"]} == {"dcbc_mt", "no_demo_bc"}
    claims = [Claim.from_json(c) for c in report["claims"] if c["registered"]]
    everything = [Claim.from_json(c) for c in json.loads(whole.with_suffix(".json").read_text())["claims"]]
    decided = {
        (c.id, c.details["scope"], c.details.get("policy")): c.verdict for c in everything if c.registered
    }
    for c in claims:
        key = (c.id, c.details["scope"], c.details.get("policy"))
        if c.details.get("policy") == "dcbc_mt" and c.id.startswith("own1_"):
            assert c.verdict == decided[key]
        if c.details.get("policy") == "dcrl" or c.id.startswith("dcrl_"):
            assert c.verdict == "not measured", key
    with pytest.raises(SystemExit):
        few_shot_heldout.main(["--policies=[dcbc]"])


def test_arm_b_at_a_cpu_is_its_last_kept_checkpoint_within_a_seconds(tmp_path):
    """B at A's CPU: of an RL stage's kept checkpoints (every 10th update and its last), the last one whose rollouts
    and updates took no more wall seconds than arm A's extra BC; none while the stage has not run that long."""
    import dataclasses
    from types import SimpleNamespace

    from lerobot_dcrl.experiments.studies import rl_vs_bc
    from lerobot_dcrl.rl.checkpoint import UpdateMetrics, append_metrics

    s, out = SimpleNamespace(work=tmp_path), tmp_path / "train" / "dcrl_r2"
    required = [f.name for f in dataclasses.fields(UpdateMetrics) if f.default is dataclasses.MISSING]
    a = rl_vs_bc.ARM_A_SECONDS
    out.mkdir(parents=True)
    # 30 updates of a / 20 seconds each (whole seconds: exact sums): update 20 ends exactly at A's seconds
    for update in range(1, 31):
        append_metrics(out, UpdateMetrics(**{**dict.fromkeys(required, 0), "update": update, "frames": 100 * update,
                                             "rollout_s": a / 40, "update_s": a / 40}))  # fmt: skip
        if update in (10, 30):
            (out / "checkpoints" / f"{update:06d}" / "pretrained_model").mkdir(parents=True)
    point = rl_vs_bc.equal_cpu_checkpoint(s, "dcrl_r2")
    assert (point["update"], point["frames"], point["seconds"]) == (10, 1000, a / 2)
    assert point["checkpoint"] == out / "checkpoints" / "000010" / "pretrained_model"
    (out / "checkpoints" / "000020" / "pretrained_model").mkdir(parents=True)  # kept at exactly A's seconds
    assert rl_vs_bc.equal_cpu_checkpoint(s, "dcrl_r2")["update"] == 20
    short = tmp_path / "train" / "short"  # a stage that has not yet spent A's seconds
    short.mkdir()
    append_metrics(short, UpdateMetrics(**{**dict.fromkeys(required, 0), "update": 1, "rollout_s": a}))
    assert rl_vs_bc.equal_cpu_checkpoint(s, "short") is None
    assert rl_vs_bc.equal_cpu_checkpoint(s, "never_started") is None


def test_the_registered_claims_are_decided_each_by_its_id_and_scope(heldout):
    """Every claim of results/preregistered/ten_folds.json is in the result under its id, over all the folds
    evaluated and over folds 4-10 alone (none here: not measured), the ones on dcbc_mt again with the second BC
    seed; the budget claim is fold 2 and 3's (not evaluated here: not measured); the earlier claims follow,
    unregistered, and the Markdown keeps the two apart."""
    _, results = heldout
    report = json.loads(results.with_suffix(".json").read_text())
    registration = json.loads((Path(__file__).parent.parent / few_shot_heldout.REGISTRATION).read_text())
    ours = [c for c in report["claims"] if c.get("registered")]
    assert {c["id"] for c in registration["claims"]} <= {c["id"] for c in ours}
    by_scope = {(c["id"], c["scope"], c.get("policy")): c for c in ours}
    measured = by_scope[("own1_beats_other3_pooled", "all folds", "dcrl")]
    assert (
        measured["verdict"] in VERDICTS and measured["verdict"] != "not measured" and measured["tasks"] == 2
    )
    assert by_scope[("own1_beats_other3_pooled", "folds 4-10", "dcrl")]["verdict"] == "not measured"
    assert by_scope[("bc_2400_beats_1200", "folds 2 and 3", None)]["verdict"] == "not measured"
    assert by_scope[("dcrl_beats_no_demo", "all folds", None)]["verdict"] != "not measured"
    assert ("own1_beats_other3_pooled", "folds 1-3, BC seed 2000", "dcbc_mt") in by_scope
    assert [d["fold"] for d in report["summary"]["seed_differences"]] == [1]
    assert all(c["verdict"] in (*VERDICTS, "not measured") for c in ours)
    text = results.with_suffix(".md").read_text()
    assert text.index("Registered claims") < text.index("before the registration (exploratory)")
