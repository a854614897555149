"""The committed figures say what the committed result files hold: the README's demos_matter table and the
``Measured`` section of every card under ``pretrained/`` are the rows of ``results/demos_matter.json`` (or, for
a fold's policy of the held-out experiment, of ``results/few_shot_metaworld.json``; for a policy of the maze
study, of ``results/maze_few_shot.json``)."""

import json
import re
from pathlib import Path

import pytest

from lerobot_dcrl.experiments.pretrained import (
    heldout_measured_section,
    maze_measured_section,
    measured_section,
)

ROOT = Path(__file__).resolve().parent.parent
RESULTS = json.loads((ROOT / "results" / "demos_matter.json").read_text())
POLICY = {"DCBC+MT": "dcbc_mt", "DCRL": "dcrl", "no demonstration": "no_demo"}
SPLIT = {"training MAP01-50": ("maze", "train"), "held out MAP51-60": ("maze", "test"),
         "Meta-World fold 1's training tasks": ("metaworld", "train")}  # fmt: skip


def _row(benchmark: str, policy: str, split: str, demos: str, n: int) -> dict:
    (row,) = [r for r in RESULTS["rows"] if (r["benchmark"], r["policy"], r["split"], r["demos"], r["n"]) ==
              (benchmark, policy, split, demos, n)]  # fmt: skip
    return row


def _cell(row: dict) -> str:
    low, high = row["success_ci95"]
    return f"{row['success']:.1%} [{100 * low:.1f}, {100 * high:.1f}]"


def test_the_readme_table_is_the_result():
    readme = (ROOT / "README.md").read_text()
    head = next(line for line in readme.splitlines() if line.startswith("| tasks | policy | floor | none |"))
    columns = [c.strip() for c in head.strip("|").split("|")][3:]
    lines = [line for line in readme.splitlines() if any(line.startswith(f"| {split} |") for split in SPLIT)]
    assert {line.split(" | ")[0][2:] for line in lines} == set(SPLIT)  # both benchmarks
    for line in lines:
        split, policy, floor, *cells = [c.strip() for c in line.strip("|").split("|")]
        benchmark, split = SPLIT[split]
        none = _row(benchmark, POLICY[policy], split, "none", 0)
        assert floor == f"{none['floor']:.1%}", line
        for column, cell in zip(columns, cells, strict=True):
            if not cell:
                continue
            demos, n = (
                ("none", 0) if column == "none" else (column.split(" n=")[0], int(column.split("=")[1]))
            )
            assert cell == _cell(_row(benchmark, POLICY[policy], split, demos, n)), (line, column)


@pytest.mark.parametrize(
    "card", sorted((ROOT / "pretrained").glob("*/README.md")), ids=lambda p: p.parent.name
)
def test_every_pretrained_card_measures_its_rows_of_the_result(card):
    text = card.read_text()
    config = json.loads((card.parent / "config.json").read_text())
    benchmark = "maze" if config["discrete_actions"] else "metaworld"
    policy = (
        "no_demo"
        if config["max_demos"] == 0
        else "dcrl"
        if (card.parent / "rl_config.json").is_file()
        else "dcbc_mt"
    )
    if "`results/few_shot_metaworld.json`" in text:  # a fold's policy of the held-out experiment
        report = json.loads((ROOT / "results" / "few_shot_metaworld.json").read_text())
        fold = int(re.search(r"on fold (\d+)'s held-out tasks", text).group(1))
        rows = [r for r in report["rows"] if (r["fold"], r["policy"], r["split"]) == (fold, policy, "test")
                and "step" not in r]  # fmt: skip
        assert rows and heldout_measured_section(rows, fold) in text
        return
    if "`results/maze_few_shot.json`" in text:  # a policy of the maze study (one variant)
        report = json.loads((ROOT / "results" / "maze_few_shot.json").read_text())
        (variant,) = [v for v in report["variants"] if f"`{v}` variant" in text]
        assert maze_measured_section(report, variant, policy) in text
        measured = {r["action_selection"] for r in report["rows"] if (r["variant"], r["policy"], r["split"]) ==
                    (variant, policy, "test")}  # fmt: skip
        assert measured == {config["action_selection"]}  # the checkpoint acts as its rows were measured
        return
    rows = [r for r in RESULTS["rows"] if r["benchmark"] == benchmark and r["policy"] == policy]
    fold = None if benchmark == "maze" else int(re.search(r"fold (\d)", text).group(1))
    assert rows and measured_section(rows, fold) in text


def test_the_readme_heldout_table_is_the_result():
    """The README's table of the held-out experiment is ``summary_table`` of ``results/few_shot_metaworld.json``
    (15 held-out tasks: own, other, none, the no-demonstration policy, the paired verdicts), and its prose
    quotes the summary's means."""
    from lerobot_dcrl.experiments.studies.few_shot_heldout import summary_table

    report = json.loads((ROOT / "results" / "few_shot_metaworld.json").read_text())
    readme = (ROOT / "README.md").read_text()
    assert report["summary"]["heldout_tasks"] == 15 and report["summary"]["folds"] == [1, 2, 3]
    assert "\n".join(summary_table(report)) in readme
    for mean in ("own_n1_mean", "other_n3_mean", "no_demo_mean"):
        assert f"{report['summary'][mean]:.1%}" in readme, mean


def _rows_with_outcomes(node) -> list[dict]:
    """Every mapping in a result file that carries per-episode ``outcomes`` beside its figures."""
    if isinstance(node, dict):
        found = [node] if "outcomes" in node and "success" in node else []
        return found + [r for value in node.values() for r in _rows_with_outcomes(value)]
    if isinstance(node, list):
        return [r for value in node for r in _rows_with_outcomes(value)]
    return []


def test_every_committed_row_with_outcomes_is_rederived_from_them():
    """Each committed figure that stores its episodes (a task's row of a held-out or RL-vs-BC result, a maze
    baseline's task) is what those episodes give: episodes, success and its 95% interval, the floor; so every
    figure and claim can be re-derived from the repository alone."""
    from lerobot_dcrl.evaluation.results import Measured, Outcomes

    checked = 0
    for path in sorted((ROOT / "results").glob("*.json")):
        for row in _rows_with_outcomes(json.loads(path.read_text())):
            measured = Measured.from_outcomes([Outcomes(row["outcomes"])])
            success = row["success"]["mean"] if isinstance(row["success"], dict) else row["success"]
            interval = row["success"]["ci95"] if isinstance(row["success"], dict) else row["success_ci95"]
            floor = row["solved_at_first_step"]["mean"] if "solved_at_first_step" in row else row["floor"]
            assert measured.episodes == row["episodes"] and measured.success == pytest.approx(success), (
                path.name
            )
            assert measured.success_ci95 == pytest.approx(interval) and measured.floor == pytest.approx(floor)
            checked += 1
    assert checked >= 30  # the maze baselines alone: 3 baselines x 10 mazes
