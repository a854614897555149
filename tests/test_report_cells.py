"""The report's "ours" cells (issue: tests that fail when a feature breaks): computed here from hand-built results
and compared with what ``comparison_table`` prints, instead of checking only the paper's constants."""

from lerobot_dcrl.evaluation.protocol import across_tasks, task_summary
from lerobot_dcrl.experiments import report
from lerobot_dcrl.experiments.suite_result import SuiteResult


def _entry(success_by_n: dict[int, list[float]], frames: dict) -> dict:
    per_n = {}
    for n, successes in success_by_n.items():
        k = len(successes)
        per_task = {"reach-v3": task_summary({"seed": list(range(1000, 1000 + k)), "success": successes,
                                              "discounted_return": successes, "return": successes,
                                              "solved_at_first_step": [0.0] * k})}  # fmt: skip
        per_n[str(n)] = {"per_task": per_task, "across_tasks": across_tasks(per_task)}
    return {"protocol": {"per_n": per_n}, "frames": frames}


def _setting(benchmark: str, experiments: dict[str, dict[str, dict]]) -> dict[str, SuiteResult]:
    """Experiment -> its result as the suite stores it (``<work>/results/<experiment>.json``), read back typed."""
    return {name: SuiteResult.from_json({"experiment": name, "benchmark": benchmark, "fold": None,
                                         "scale": {"name": "cpu"}, "train_tasks": [], "test_tasks": ["reach-v3"],
                                         "results": results})
            for name, results in experiments.items()}  # fmt: skip


def test_the_ours_cells_are_the_results_means_over_their_settings():
    frames = {"bc_samples": 1000, "rl_frames": 500}
    fold_a = _setting("metaworld", {
        "few_shot": {"dcrl": _entry({1: [1.0, 1.0, 0.0, 0.0], 2: [1.0] * 4}, frames)},
        "dropout": {"0.66": _entry({1: [1.0, 0.0, 0.0, 0.0], 2: [1.0, 1.0, 1.0, 0.0]}, frames)},
    })  # fmt: skip
    fold_b = _setting("metaworld", {"few_shot": {"dcrl": _entry({1: [1.0, 1.0, 1.0, 1.0]}, frames)}})
    maze = _setting(
        "maze", {"no_demonstration": {"no_demonstration": _entry({0: [0.0, 0.0, 1.0, 1.0]}, frames)}}
    )
    settings = {"a": fold_a, "b": fold_b, "maze": maze}
    # few-shot n=1: (0.5 + 1.0) / 2 over the two folds; dropout: the lowest over n of the one setting; maze no-demo 0.5
    assert report.ours(settings, ("few_shot", "dcrl", 1, "metaworld", "mean")) == (
        "75% (2 setting(s))",
        "cpu",
        "1,500",
    )
    assert report.ours(settings, ("dropout", "0.66", None, "metaworld", "min"))[0] == "25% (1 setting(s))"
    assert (
        report.ours(settings, ("no_demonstration", "no_demonstration", 0, "maze", "mean"))[0]
        == "50% (1 setting(s))"
    )
    assert report.ours(settings, ("finetuning", "dcrl", 5, "metaworld", "mean")) == ("not run", "-", "-")
    table = report.comparison_table(settings)
    assert (
        "| Meta-World few-shot, 1 demonstration: success (DCRL) | 48% | 75% (2 setting(s)) | cpu | 1,500 |"
        in table
    )
    assert "| Navigation no-demonstration policy: success | 71% | 50% (1 setting(s)) | cpu | 1,500 |" in table
    assert "| Meta-World no-demonstration policy: success | 45% | not run | - | - |" in table
