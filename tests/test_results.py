"""The typed results (``lerobot_dcrl.evaluation.results``): they read what the protocol writes and what is
committed under ``results/``, and one pooling serves every table."""

import ast
import json
import re
from pathlib import Path

import numpy as np
import pytest

from lerobot_dcrl.evaluation.protocol import across_tasks, success_interval, task_summary
from lerobot_dcrl.evaluation.results import Measured, ProtocolResult, ResultRow
from lerobot_dcrl.experiments.suite_result import SuiteResult, setting_results
from lerobot_dcrl.rl.checkpoint import METRICS_FILE, UpdateMetrics, read_metrics
from tests.scans import code_files

REPO = Path(__file__).resolve().parent.parent


def _episodes(successes: list[float], floor: list[float]) -> dict[str, list[float]]:
    n = len(successes)
    return {"seed": list(range(1000, 1000 + n)), "success": successes, "discounted_return": [0.5 * s for s in successes],
            "return": [float(s) for s in successes], "solved_at_first_step": floor}  # fmt: skip


def test_a_protocol_result_reads_as_written_and_pools_its_episodes():
    per_task = {
        "reach-v3": task_summary(_episodes([1.0, 1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0])),
        "push-v3": task_summary(_episodes([0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0])),
    }
    stored = json.loads(
        json.dumps({"per_n": {"1": {"per_task": per_task, "across_tasks": across_tasks(per_task)}, "2": {}}})
    )
    result = ProtocolResult.from_json(stored)
    assert sorted(result.per_n) == [1]  # an n not evaluated yet is not there
    reach = result.at(1).per_task["reach-v3"]
    assert (reach.episodes, reach.successes, reach.success.mean) == (4, 3, 0.75)
    assert reach.success.ci95 == tuple(success_interval(3, 4))
    assert reach.outcomes.seeds == [1000, 1001, 1002, 1003]
    across = result.at(1).across_tasks
    assert (across.episodes, across.success) == (8, 0.5) and across.success_ci95 == tuple(
        success_interval(4, 8)
    )
    pooled = Measured.pooled(result.at(1).per_task.values())
    assert (pooled.episodes, pooled.successes, pooled.floor) == (8, 4, 1 / 8)
    assert pooled.row() == {
        "episodes": 8,
        "success": 0.5,
        "success_ci95": success_interval(4, 8),
        "floor": 1 / 8,
    }
    assert result.covers(1, ["reach-v3", "push-v3"]) and not result.covers(1, ["reach-v3", "door-open-v3"])
    with pytest.raises(KeyError, match=r"no result for n=3 demonstrations \(evaluated: \[1\]\)"):
        result.at(3)
    assert result.at(1).updates is None  # the protocol's; the fine-tuning experiment's carry their updates
    stored["per_n"]["1"]["updates"] = {"reach-v3": 7, "push-v3": 3}
    assert ProtocolResult.from_json(stored).at(1).updates == {"reach-v3": 7, "push-v3": 3}


COMMITTED_ROWS = sorted(
    p.stem for p in (REPO / "results").glob("*.json") if "rows" in json.loads(p.read_text())
)


def test_every_committed_result_with_rows_is_checked():
    assert {"demos_matter", "few_shot_metaworld", "rl_vs_bc", "bc_sampler_quality"} <= set(COMMITTED_ROWS)


@pytest.mark.parametrize("name", [*COMMITTED_ROWS, "maze_reward_scaling"])
def test_the_committed_result_rows_are_one_row_type_with_one_floor_key(name):
    """Every row of a committed results table (``rows``, a list) reads as a ``ResultRow`` (which refuses the floor
    under the protocol's per-episode name, ``solved_at_first_step``): its interval is the Wilson interval of its
    own successes and its floor (episodes solved at their first step, all successes) is at most its success rate."""
    stored = json.loads((REPO / "results" / f"{name}.json").read_text())
    rows = stored["rows"] if "rows" in stored else list(stored["evaluation"].values())
    assert isinstance(rows, list) and rows
    for row in map(ResultRow.from_json, rows):
        assert row.episodes > 0 and 0 <= row.success <= 1
        np.testing.assert_allclose(row.success_ci95, success_interval(row.successes, row.episodes), atol=1e-9)
        assert row.floor is not None and row.floor <= row.success + 1e-9, row


def test_a_row_with_the_floor_under_the_protocols_name_is_refused():
    with pytest.raises(ValueError, match="as 'floor'"):
        ResultRow.from_json(
            {"episodes": 4, "success": 0.5, "success_ci95": [0.1, 0.9], "solved_at_first_step": 0.0}
        )


# The protocol's own keys (``protocol.json``, lerobot-dcrl-eval): read through ``ProtocolResult`` only.
PROTOCOL_KEYS = re.compile(
    r"""\[\s*["'](per_n|per_task|across_tasks|mean_of_means|mean_of_stds)["']\s*\]|\.get\(\s*["'](per_n|per_task|across_tasks)["']"""
    # a task's or a cell's figure by string (``task.success.mean``, not ``task["success"]["mean"]``)
    r"""|\[\s*["'](success|discounted_return|return|solved_at_first_step)["']\s*\]\s*\[\s*["'](mean|std|ci95)["']"""
)
SCHEMA_HOMES = {
    "lerobot_dcrl/evaluation/results.py",
    "lerobot_dcrl/evaluation/protocol.py",
}  # the reader, the writer
# LeRobot's eval_info.json has a "per_task" list of its own (lerobot-eval's schema, not the protocol's)
LEROBOTS_SCHEMA = {"lerobot_dcrl/evaluation/eval_table.py"}


def protocol_key_lookups(paths) -> list[str]:
    return [f"{path.relative_to(REPO)}:{i}: {line.strip()}" for path in paths
            for i, line in enumerate(path.read_text().splitlines(), 1) if PROTOCOL_KEYS.search(line)]  # fmt: skip


# A results row's own figures (``ResultRow``: success_ci95, floor): read as its attributes, never by string.
ROW_KEYS = re.compile(r"""\[\s*["'](success_ci95|floor)["']\s*\]""")


def test_results_rows_are_read_through_result_row_only():
    """Outside ``evaluation/results.py`` no code reads a row's interval or floor by string (``row.floor``, not
    ``row["floor"]``; a ``ResultRow`` refuses it: a figure is not a label)."""
    paths = code_files(*SCHEMA_HOMES)
    found = [f"{p.relative_to(REPO)}:{i}" for p in paths for i, line in enumerate(p.read_text().splitlines(), 1)
             if ROW_KEYS.search(line)]  # fmt: skip
    assert found == []
    row = ResultRow.from_json(
        {"policy": "dcrl", "episodes": 4, "success": 0.5, "success_ci95": [0.1, 0.9], "floor": 0.0}
    )
    assert row["policy"] == "dcrl" and row.floor == 0.0 and dict(row) == {"policy": "dcrl"}
    with pytest.raises(KeyError):
        row["floor"]


def test_the_protocols_results_are_read_through_the_results_module_only():
    """Outside ``evaluation/results.py`` (and the protocol that writes them) no code walks ``protocol.json`` by
    string: ``ProtocolResult.load(path).at(n).per_task[task]``, not ``["per_n"][str(n)]["per_task"][task]``."""
    paths = code_files(*SCHEMA_HOMES, *LEROBOTS_SCHEMA)
    assert len(paths) > 100
    assert protocol_key_lookups(paths) == []
    planted = REPO / "lerobot_dcrl" / "evaluation" / "results.py"  # the scan sees what it looks for
    assert protocol_key_lookups([planted]) and protocol_key_lookups([REPO / next(iter(LEROBOTS_SCHEMA))])


# -- the suite's results (<work>/results/<experiment>.json): one type, ``SuiteResult``, in its one home
SUITE_HOME = "lerobot_dcrl/experiments/suite_result.py"  # the reader and the writer (the suite calls it)
# The keys only a suite result stores (no other result file has them: checked below on every committed one), so a
# lookup of one by string anywhere else walks a suite result by hand. Its other keys (benchmark, fold, scale, frames,
# protocol, demonstrators, checkpoint, ...) are shared with other files and left out.
SUITE_KEYS = ("experiment", "train_tasks", "test_tasks", "results", "tsne", "panels")
SUITE_KEY_LOOKUPS = re.compile(rf"""(\[|\.get\()\s*["']({"|".join(SUITE_KEYS)})["']""")


def suite_key_lookups(paths) -> list[str]:
    return [f"{path.relative_to(REPO)}:{i}: {line.strip()}" for path in paths
            for i, line in enumerate(path.read_text().splitlines(), 1) if SUITE_KEY_LOOKUPS.search(line)]  # fmt: skip


def _keys(stored) -> set[str]:
    if isinstance(stored, dict):
        return set(stored).union(*map(_keys, stored.values()))
    return set().union(*map(_keys, stored)) if isinstance(stored, list) else set()


def test_the_suites_results_are_read_through_suite_result_only():
    """Outside ``experiments/suite_result.py`` no code walks a suite result by string: the report reads
    ``results["few_shot"].entries["dcrl"].protocol``, not ``["results"]["dcrl"]["protocol"]``."""
    paths = code_files(SUITE_HOME)
    assert len(paths) > 100
    assert suite_key_lookups(paths) == []
    assert suite_key_lookups([REPO / SUITE_HOME])  # the scan sees what it looks for
    committed = [p for folder in ("results", "pretrained") for p in (REPO / folder).rglob("*.json")]
    assert committed and [p for p in committed if _keys(json.loads(p.read_text())) & set(SUITE_KEYS)] == []


def _suite_file(experiment: str, results: dict) -> dict:
    return {"experiment": experiment, "benchmark": "maze", "fold": None, "scale": {"name": "smoke", "finetune_max_steps": 3},
            "train_tasks": ["MAP01"], "test_tasks": ["MAP51"], "results": results}  # fmt: skip


def test_a_suite_result_reads_as_written_and_writes_back_the_same(tmp_path):
    summary = task_summary({"seed": [1000, 1001], "success": [1.0, 0.0], "discounted_return": [0.9, 0.0],
                            "return": [1.0, 0.0], "solved_at_first_step": [0.0, 0.0]})  # fmt: skip
    protocol = {
        "per_n": {"1": {"per_task": {"MAP51": summary}, "across_tasks": across_tasks({"MAP51": summary})}}
    }
    figures = {"MAP51": {"success": 0.5, "return": 1.0, "discounted_return": 0.5}}
    few_shot = _suite_file("few_shot", {
        "dcrl": {"protocol": protocol, "frames": {"bc_samples": 16, "rl_frames": 64}, "checkpoint": "/c"},
        "dcbc_mt": {"protocol": protocol, "frames": {"bc_samples": 16}, "demonstrators": figures},
    })  # fmt: skip
    analysis = _suite_file("analysis", {"checkpoint": "/c", "tsne": {"tasks": ["MAP51"], "panels": {"p": [[0.0, 1.0]]}},
                                        "attention": {"task": "MAP51", "demos": [[[0.0] * 6]], "weights": {"temporal": [[1.0]]}}})  # fmt: skip
    for stored in (few_shot, analysis):
        result = SuiteResult.from_json(stored)
        assert json.dumps(result.to_json()) == json.dumps(stored)  # the same keys in the same order
        assert SuiteResult.load(result.write(tmp_path)) == result
    result = SuiteResult.load(tmp_path / "results" / "few_shot.json")
    assert result.work == tmp_path and result.scale_name == "smoke" and result.finetune_max_steps == 3
    assert result.entries["dcrl"].protocol.at(1).across_tasks.success == 0.5
    assert result.entries["dcrl"].frames.total == 80 and result.entries["dcbc_mt"].frames.total == 16
    assert result.entries["dcbc_mt"].demonstrators["MAP51"].discounted_return == 0.5
    assert SuiteResult.load(tmp_path / "results" / "analysis.json").analysis.attention.task == "MAP51"


def test_a_file_that_is_not_a_suite_result_is_refused_in_one_line(tmp_path):
    with pytest.raises(ValueError, match=r"not a suite result \(no train_tasks, test_tasks\)"):
        SuiteResult.from_json({k: v for k, v in _suite_file("x", {}).items() if not k.endswith("_tasks")})
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "few_shot.json").write_text(
        json.dumps(_suite_file("few_shot", {"dcrl": {"frames": {}}}))
    )
    with pytest.raises(ValueError, match=r"few_shot.json: a suite result without the key 'protocol'"):
        setting_results(tmp_path)


# -- the RL trainer's per-update rows (metrics.jsonl): one type, ``UpdateMetrics``, one reader, ``read_metrics``


def test_every_committed_rl_metrics_row_reads_as_update_metrics():
    """The committed runs' ``metrics.jsonl`` and the rows committed results embed (``tools/rl_first_updates.py``'s
    ``metrics``, the maze study's ``curves``) read as ``UpdateMetrics``, and write back as they were."""
    runs = sorted((REPO / "runs").glob(f"*/train/*/{METRICS_FILE}"))
    assert runs
    for path in runs:
        written = [json.loads(line) for line in path.read_text().splitlines()]
        assert [row.to_json() for row in read_metrics(path.parent)] == written, path
    embedded = [
        json.loads(p.read_text())["metrics"] for p in (REPO / "results" / "rl_first_updates").glob("*.json")
    ]
    assert embedded
    embedded += json.loads((REPO / "results" / "maze_reward_scaling.json").read_text())["curves"].values()
    for row in (row for rows in embedded for row in rows):
        assert UpdateMetrics.from_json(row).to_json() == row


def test_a_metrics_row_with_an_unknown_or_missing_key_is_refused(tmp_path):
    row = read_metrics(REPO / "runs" / "metaworld_fold1_cpu" / "train" / "dcrl")[0].to_json()
    missing = {k: v for k, v in row.items() if k != "frames"}
    for bad, error in (({**row, "sucess": 1.0}, "unknown key 'sucess'"), (missing, "missing key 'frames'")):
        (tmp_path / METRICS_FILE).write_text(json.dumps(row) + "\n" + json.dumps(bad) + "\n")
        with pytest.raises(ValueError, match=f"metrics.jsonl: line 2: {error}"):
            read_metrics(tmp_path)


def metrics_file_reads(paths) -> list[str]:
    """Where code names the metrics file (a path literal ending ``metrics.jsonl``, ``METRICS_FILE``) or opens it
    through ``metrics_file(...)`` (anything but ``.is_file()``): each a ``path:line``."""
    found = []
    for path in paths:
        tree = ast.parse(path.read_text())
        parent = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
        for node in ast.walk(tree):
            text = node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else ""
            literal = text.endswith(METRICS_FILE) and not any(c.isspace() for c in text)  # a path, not prose
            named = getattr(node, "id", getattr(node, "attr", None)) == "METRICS_FILE"
            helper = isinstance(node, ast.Call) and getattr(node.func, "id", None) == "metrics_file"
            checked = isinstance(parent.get(node), ast.Attribute) and parent[node].attr == "is_file"
            if literal or named or (helper and not checked):
                found.append(f"{path.relative_to(REPO)}:{node.lineno}")
    return found


METRICS_HOME = "lerobot_dcrl/rl/checkpoint.py"  # the writer and the one reader
COPIED_AS_BYTES = {"tools/carry.py"}  # carries a stage's files to runs/ and back, never parses them


def test_rl_metrics_are_read_through_read_metrics_only():
    """Outside ``rl/checkpoint.py`` no code opens a run's ``metrics.jsonl`` and reads its rows by string
    (``read_metrics(run)[-1].frames``, not ``json.loads(line)["frames"]``): the reader refuses a key the
    trainer does not write, so a renamed figure fails loudly, not as a silent ``.get``."""
    paths = code_files(METRICS_HOME, *COPIED_AS_BYTES)
    assert len(paths) > 100
    assert metrics_file_reads(paths) == []
    assert metrics_file_reads([REPO / METRICS_HOME])  # the scan sees what it looks for
