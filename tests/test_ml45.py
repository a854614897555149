"""Meta-World's ML45 split as the eleventh setting (``lerobot_dcrl.experiments.studies.ml45``): the expert-normalised
return on known numbers, the random policy's reference on its seeds, the report of hand-built cells (each ``other``
row naming its own derangement's partner, a partner two seeds share pooled once), the config's one-line error, and
the study end to end at the smoke scale (slow)."""

import json
import math

import numpy as np
import pytest

from lerobot_dcrl.envs.benchmarks import METAWORLD, family_derangement
from lerobot_dcrl.evaluation.normalised import expert_normalised, random_policy_returns
from lerobot_dcrl.evaluation.protocol import task_summary
from lerobot_dcrl.evaluation.results import TaskResult
from lerobot_dcrl.experiments.studies import few_shot_heldout, ml45

ML45_TEST = ["bin-picking-v3", "box-close-v3", "door-lock-v3", "door-unlock-v3", "hand-insert-v3"]


def test_the_expert_normalised_return_on_known_numbers():
    assert expert_normalised(5.0, expert=9.0, random=1.0) == 0.5
    assert expert_normalised(1.0, expert=9.0, random=1.0) == 0.0  # the random policy's own return
    assert expert_normalised(9.0, expert=9.0, random=1.0) == 1.0  # the expert's
    assert expert_normalised(-1.0, expert=3.0, random=1.0) == -1.0  # below the random policy
    assert expert_normalised(0.0, expert=-2.0, random=-4.0) == 2.0  # above the expert; negative references
    with pytest.raises(ValueError, match="undefined"):
        expert_normalised(1.0, expert=2.0, random=2.0)
    with pytest.raises(ValueError, match="finite"):
        expert_normalised(float("nan"), expert=2.0, random=0.0)


def test_the_random_policys_reference_replays_on_its_seeds():
    """The random policy's return of a seed is the same in every run (the env reset and the actions both seeded
    by it) and another seed's differs."""
    first = random_policy_returns(METAWORLD, "bin-picking-v3", [1000, 1001], 10, render_frames=False)
    again = random_policy_returns(METAWORLD, "bin-picking-v3", [1000, 1001], 10, render_frames=False)
    assert first == again and first[0] != first[1] and all(map(math.isfinite, first))


def test_the_random_policys_episode_starts_where_the_protocols_episode_of_its_seed_does(exported_root):
    """R_random's episode of seed s and the protocol's (the env with its demonstrations, reset with s) start from
    the same state: the demonstrations are drawn after the env's own reset; another seed starts elsewhere."""
    from lerobot_dcrl.demos.source import DEMOS
    from lerobot_dcrl.envs.demonstrations import make_env_with_demonstrations

    protocol = make_env_with_demonstrations(METAWORLD, "reach-v3", n_demos=1, demo_repo_id=METAWORLD.repo_id,
                                            demo_root=str(exported_root), render_frames=False)  # fmt: skip
    reference = METAWORLD.make_env("reach-v3", render_frames=False)  # what random_policy_returns resets
    try:
        for seed in (1000, 1001):
            with_demos, _ = protocol.reset(seed=seed)
            alone, _ = reference.reset(seed=seed)
            assert with_demos[DEMOS].any()  # a demonstration came with it
            np.testing.assert_array_equal(with_demos["agent_pos"], alone["agent_pos"])
        assert not np.array_equal(protocol.reset(seed=1000)[0]["agent_pos"], alone["agent_pos"])
    finally:
        protocol.close()
        reference.close()


def test_a_bad_scale_is_one_line(capsys):
    with pytest.raises(SystemExit) as exit_:
        ml45.main(["--scale=huge"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "ml45: error: unknown scale 'huge'; use one of ['cpu', 'paper', 'smoke']"
    ]


def test_ml45_links_the_ten_folds_export_where_the_scale_keeps_the_fifty_tasks(tmp_path):
    """At the cpu scale ML45's 45 + 5 tasks are fold 1's 50: its work directory links fold 1's export (here a
    finished one, so nothing is exported); the smoke scale keeps two of each, other tasks: nothing linked."""
    fold1 = tmp_path / "metaworld_fold1_cpu" / "data" / "plain"
    (fold1 / "meta").mkdir(parents=True)
    (fold1 / "meta" / "dcrl_provenance.json").write_text(json.dumps({"policy_inputs": {}, "tasks": {}}))
    for scale in ("cpu", "smoke"):
        ml45.shared_export(ml45.setting(scale, tmp_path), tmp_path)
    assert (tmp_path / "metaworld_ml45_cpu" / "data" / "plain").resolve() == fold1.resolve()
    assert not (tmp_path / "metaworld_ml45_smoke" / "data" / "plain").exists()


def _result(successes: list[int], returns: list[float]) -> TaskResult:
    episodes = len(successes)
    return TaskResult.from_json(task_summary({"seed": list(range(1000, 1000 + episodes)), "success": successes,
                                              "discounted_return": returns, "return": returns,
                                              "solved_at_first_step": [0] * episodes}))  # fmt: skip


def test_the_report_of_hand_built_cells(tmp_path):
    """ML45's test tasks at the cpu scale (three distinct derangements, which share a partner on three tasks):
    every ``other`` row names its own derangement's partner; the pooled ``other`` counts a shared partner once;
    the normalised return is each task's (R - R_random) / (R_expert - R_random), averaged over the tasks; the
    Markdown holds every policy and condition, the published figures and the exploratory claim; the figure draws."""
    s = ml45.setting("cpu", tmp_path)
    assert s.test_tasks == ML45_TEST and len(s.train_tasks) == 45
    mappings = {
        d: family_derangement(ML45_TEST, METAWORLD.task_family, d) for d in few_shot_heldout.DERANGEMENT_SEEDS
    }
    shared = {t for t in ML45_TEST if len({m[t] for m in mappings.values()}) < 3}
    assert shared  # the case the pooling must count once
    refs = {t: ml45.Reference(expert=10.0, expert_episodes=100, expert_success=1.0, random=2.0, random_episodes=4)
            for t in ML45_TEST}  # fmt: skip
    cells = []
    for policy, demos, n in ml45.CELLS:
        seeds = few_shot_heldout.DERANGEMENT_SEEDS if demos == "other" else (None,)
        for d in seeds:
            value = 2.0 + n + (d or 0)  # a return that tells the conditions and the seeds apart
            per_task = {t: _result([1, 0, 0, n > 0], [value] * 4) for t in ML45_TEST}
            cells.append(few_shot_heldout.Cell(None, "test", policy, demos, n, per_task, {}, derangement=d))
    report = ml45.report_of(s, cells, refs)
    for r in report["rows"]:
        if r["demos"] == "other" and r["task"] != "all":
            assert r["demo_task"] == mappings[r["derangement"]][r["task"]]
        assert math.isfinite(r["normalised_return"])
    pooled = {(r["policy"], r["demos"], r["n"]): r for r in report["summary"]["pooled"]}
    assert set(pooled) == set(ml45.CELLS)
    other = pooled[("dcrl", "other", 3)]
    distinct = {t: list(dict.fromkeys(mappings[d][t] for d in mappings)) for t in ML45_TEST}
    assert other["episodes"] == 4 * sum(len(p) for p in distinct.values()) < 4 * 3 * 5
    expected = []
    for t in ML45_TEST:  # each distinct partner's first seed's return, equally weighted
        firsts = [next(d for d in mappings if mappings[d][t] == partner) for partner in distinct[t]]
        expected.append((np.mean([2.0 + 3 + d for d in firsts]) - 2.0) / 8.0)
    assert other["normalised_return"] == pytest.approx(np.mean(expected))
    assert pooled[("dcbc_mt", "own", 1)]["normalised_return"] == pytest.approx((3.0 - 2.0) / 8.0)
    assert (
        pooled[("no_demo", "none", 0)]["normalised_return"] == 0.0
        and pooled[("no_demo", "none", 0)]["success"] == 0.25
    )
    text = ml45.markdown(report)
    for policy, demos, n in ml45.CELLS:
        assert f"| {few_shot_heldout.POLICY_NAMES[policy]} | {ml45.condition(demos, n)} |" in text
    assert all(f"| {name} | ~{rate:.0%} |" in text for name, rate in ml45.PUBLISHED["methods"].items())
    assert "without rewards" in text and "Meta-World v3" in text and "exploratory: not registered" in text
    assert "| dcrl_own1_beats_other3 |" in text
    assert ml45.figure(report, tmp_path / "ml45.png").stat().st_size > 0


@pytest.mark.slow
def test_the_ml45_study_runs_end_to_end_at_the_smoke_scale(tmp_path, monkeypatch):
    """``ml45`` at the smoke scale in its own work root (2 training and 2 test tasks: its own export): every policy
    under each of its conditions, a row per test task and one pooling them, each with its episodes on the
    protocol's seeds; the references cached; a finite normalised return everywhere; a rerun runs nothing again."""
    from lerobot_dcrl.experiments import stages

    results = tmp_path / "few_shot_ml45"
    args = ["--scale=smoke", f"--work_root={tmp_path / 'work'}", f"--results={results}"]
    ml45.main(args)
    report = json.loads(results.with_suffix(".json").read_text())
    tasks = ML45_TEST[:2]  # the smoke scale keeps two, of two families
    cells = {(r["policy"], r["demos"], r["n"]) for r in report["rows"]}
    assert cells == set(ml45.CELLS)
    for cell in cells:
        mine = [r for r in report["rows"] if (r["policy"], r["demos"], r["n"]) == cell]
        assert {r["task"] for r in mine} == {*tasks, "all"}
        assert all(r["outcomes"]["seed"] == [1000, 1001] for r in mine if r["task"] != "all")
    assert all(math.isfinite(r["normalised_return"]) for r in [*report["rows"], *report["summary"]["pooled"]])
    assert {(r["policy"], r["demos"], r["n"]) for r in report["summary"]["pooled"]} == set(ml45.CELLS)
    cached = json.loads((tmp_path / "work" / "metaworld_ml45_smoke" / ml45.RANDOM_RETURNS).read_text())
    assert cached["episode_length"] == 30 and {t: v["seeds"] for t, v in cached["tasks"].items()} == {
        t: [1000, 1001] for t in tasks
    }
    for t in tasks:
        ref = report["references"][t]
        assert (
            ref["random"] == pytest.approx(np.mean(cached["tasks"][t]["returns"]))
            and ref["expert_episodes"] == 3
        )
    assert {c["id"] for c in report["claims"]} >= {"dcrl_own1_beats_other3", "dcbc_mt_own1_beats_other3"}
    assert not any(c["registered"] for c in report["claims"])
    assert results.with_suffix(".md").read_text() == ml45.markdown(report)
    assert results.with_suffix(".png").stat().st_size > 0

    monkeypatch.setattr(stages, "run", lambda *a, **k: pytest.fail("trained or exported again"))
    monkeypatch.setattr(
        "lerobot_dcrl.evaluation.protocol.run_protocol", lambda *a: pytest.fail("evaluated again")
    )
    monkeypatch.setattr(ml45, "random_policy_returns", lambda *a, **k: pytest.fail("rolled out again"))
    ml45.main(args)
