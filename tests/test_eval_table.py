"""The quickstart's table (``lerobot_dcrl.evaluation.eval_table``) over a real lerobot-eval run of a task group."""

from pathlib import Path

import pytest

from lerobot_dcrl.envs.maze.generator import resolve_maps
from lerobot_dcrl.evaluation import eval_table
from tests.cli import lerobot_eval

PRETRAINED_MAZE = Path(__file__).resolve().parent.parent / "pretrained" / "dcrl_maze_cpu"


@pytest.mark.slow
def test_a_group_of_mazes_is_printed_maze_by_maze(tmp_path, capsys):
    """``--env.task=test`` is one lerobot-eval group of 10 mazes (task_id 0-9): with ``--benchmark maze`` each row
    names its maze, without it each row names its index in the group, never the group alone."""
    eval_dir = tmp_path / "eval"
    lerobot_eval(PRETRAINED_MAZE, eval_dir, "--env.type=dcrl_maze", "--env.task=test", "--env.n_demos=0",
                 "--env.episode_length=5", "--env.render_size=32")  # fmt: skip
    named = eval_table.rows("0", eval_dir, eval_table.BENCHMARKS["maze"])
    assert [name for name, *_ in named] == resolve_maps("test") == [f"MAP{i}" for i in range(51, 61)]
    assert all(episodes == 2 for *_, episodes in named)
    assert [name for name, *_ in eval_table.rows("0", eval_dir)] == [f"test #{i}" for i in range(10)]

    eval_table.main(
        ["--benchmark=maze", f"--evals=[pretrained:0={eval_dir}]", f"--png={tmp_path / 'table.png'}"]
    )
    lines = capsys.readouterr().out.splitlines()
    assert (
        lines.pop() == f"figure: {tmp_path / 'table.png'}" and (tmp_path / "table.png").stat().st_size > 5000
    )
    assert lines[1].split()[:2] == ["MAP51", "pretrained:0"] and lines[-1].split()[:3] == [
        "all",
        "tasks",
        "pretrained:0",
    ]
    assert lines[-1].split()[-1] == "20"
    from lerobot_dcrl.evaluation.protocol import success_interval

    cells = lines[-1].split()  # all tasks, label, success%, [low, high], return, episodes
    successes = round(float(cells[3].rstrip("%")) / 100 * 20)
    low, high = success_interval(successes, 20)
    assert cells[4:6] == [f"[{100 * low:.1f},", f"{100 * high:.1f}]"]  # the pooled episodes' 95% interval


def test_a_bad_argument_is_refused_in_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit):
        eval_table.main(["--evals=[outputs/eval_3demo]"])
    assert "'outputs/eval_3demo' is not LABEL=DIR" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        eval_table.main([f"--evals=[3={tmp_path}]"])
    assert f"eval_table: error: {tmp_path / 'eval_info.json'} is missing" in capsys.readouterr().err
