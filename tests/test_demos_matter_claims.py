"""demos_matter's claims (issue: tests that fail exactly when a feature breaks): hand-built cached evaluations
make a claim hold, be contradicted, be unresolved or not measured, by the one rule, and the markdown says so."""

import json
from pathlib import Path

from lerobot_dcrl.evaluation.protocol import across_tasks, task_summary
from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.studies import demos_matter


def _write(s, policy: str, split: str, demos: str, n: int, success_by_task: dict[str, list[float]]) -> None:
    """A cached protocol.json of one condition: each task's episodes on seeds 1000 + i."""
    per_task = {}
    for task, successes in success_by_task.items():
        k = len(successes)
        per_task[task] = task_summary({"seed": list(range(1000, 1000 + k)), "success": successes,
                                       "discounted_return": successes, "return": successes,
                                       "solved_at_first_step": [0.0] * k})  # fmt: skip
    path = (
        demos_matter.condition_dir(s, policy, split, "other" if demos == "other" else "own") / "protocol.json"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    stored = json.loads(path.read_text()) if path.is_file() else {"per_n": {}}
    stored["per_n"][str(n)] = {"per_task": per_task, "across_tasks": across_tasks(per_task)}
    path.write_text(json.dumps(stored))


def test_each_claim_follows_the_paired_rule(tmp_path: Path):
    s = setting_for("maze", None, "smoke", tmp_path, "cpu")
    tasks = s.train_tasks
    always, never = [1.0] * 30, [0.0] * 30
    half = [float(i % 2) for i in range(30)]
    # dcbc_mt, training mazes: own n=3 always succeeds where none never does -> holds
    _write(s, "dcbc_mt", "train", "own", 3, {t: always for t in tasks})
    _write(s, "dcbc_mt", "train", "none", 0, {t: never for t in tasks})
    # ... and where `other` always succeeds, own n=3 (always too) is level with it -> unresolved
    _write(s, "dcbc_mt", "train", "other", demos_matter.OTHER_N, {t: always for t in tasks})
    # dcrl, training mazes: own n=3 never succeeds where none always does -> contradicted
    _write(s, "dcrl", "train", "own", 3, {t: never for t in tasks})
    _write(s, "dcrl", "train", "none", 0, {t: always for t in tasks})
    # dcrl other: one task missing -> not measured
    _write(s, "dcrl", "train", "other", demos_matter.OTHER_N, {tasks[0]: half} if len(tasks) > 1 else {})
    claims = demos_matter.claims([s])
    verdicts = {c.id: c.verdict for c in claims}
    assert len(verdicts) == len(claims)  # one id a claim
    assert verdicts["maze_dcbc_mt_train_own3_beats_none"] == "holds"
    assert verdicts[f"maze_dcbc_mt_train_own3_beats_other{demos_matter.OTHER_N}"] == "unresolved"
    assert verdicts["maze_dcrl_train_own3_beats_none"] == "contradicted"
    assert verdicts[f"maze_dcrl_train_own3_beats_other{demos_matter.OTHER_N}"] == "not measured"
    assert verdicts["maze_dcrl_beats_dcbc_mt_test_own5"] == "not measured"
    holds = next(c for c in claims if c.verdict == "holds")
    assert (holds.a_ahead, holds.b_ahead, holds.tasks_a_ahead) == (30 * len(tasks), 0, len(tasks))
    assert not any(c.registered for c in claims)  # exploratory
    text = demos_matter.markdown(
        {"rows": [], "claims": [c.to_json() for c in claims], "budgets": {}, "commit": "x"}
    )
    assert f"| maze dcbc_mt, training mazes: own n=3 beats none | {30 * len(tasks)} | 0 |" in text
    assert "| maze dcrl, training mazes: own n=3 beats none | 0 |" in text and "| contradicted |" in text


def test_the_checkpoints_flag_names_a_benchmark_a_policy_and_a_checkpoint(tmp_path):
    """``--checkpoints``: "benchmark/policy" keys of the run's benchmarks and known policies, each a checkpoint
    directory; a benchmark's given checkpoints are looked up by policy."""
    import pytest

    committed = Path(__file__).resolve().parent.parent / "pretrained" / "dcrl_maze_cpu"
    config = demos_matter.DemosMatterConfig(benchmarks=["maze"], checkpoints={"maze/dcrl": committed})
    assert demos_matter.given_checkpoints(config.checkpoints, "maze") == {"dcrl": committed}
    assert demos_matter.given_checkpoints(config.checkpoints, "metaworld") == {}
    with pytest.raises(ValueError, match="is not <benchmark>/<policy>"):
        demos_matter.DemosMatterConfig(benchmarks=["maze"], checkpoints={"maze/expert": committed})
    with pytest.raises(ValueError, match="is not a checkpoint"):
        demos_matter.DemosMatterConfig(benchmarks=["maze"], checkpoints={"maze/dcrl": tmp_path})
