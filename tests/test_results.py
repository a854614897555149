"""The typed results (``lerobot_dcrl.evaluation.results``): they read what the protocol writes and what is
committed under ``results/``, and one pooling serves every table."""

import json
from pathlib import Path

import numpy as np
import pytest

from lerobot_dcrl.evaluation.protocol import across_tasks, success_interval, task_summary
from lerobot_dcrl.evaluation.results import Measured, ProtocolResult, ResultRow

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
    assert reach.outcomes["seed"] == [1000, 1001, 1002, 1003]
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


@pytest.mark.parametrize("name", ["demos_matter", "maze_reward_scaling"])
def test_the_committed_result_rows_are_consistent(name):
    """Every row of a committed results table reads as a ``ResultRow`` whose interval is the Wilson interval of
    its own successes and whose floor (episodes solved at their first step, all successes) is at most its
    success rate."""
    stored = json.loads((REPO / "results" / f"{name}.json").read_text())
    rows = stored["rows"] if "rows" in stored else list(stored["evaluation"].values())
    assert rows
    for row in map(ResultRow.from_json, rows):
        assert row.episodes > 0 and 0 <= row.success <= 1
        np.testing.assert_allclose(row.success_ci95, success_interval(row.successes, row.episodes), atol=1e-9)
        assert row.floor is not None and row.floor <= row.success + 1e-9, row
