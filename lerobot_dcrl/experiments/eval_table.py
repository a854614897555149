"""Print a table (task, demonstrations, success rate, mean return) from lerobot-eval's ``eval_info.json`` files.

    python -m lerobot_dcrl.experiments.eval_table [--benchmark maze|metaworld] NAME=outputs/eval_1demo [NAME=...]

Each argument is ``label=directory``; the label (e.g. the number of demonstrations) fills the second column.
``lerobot-eval`` reports tasks as (group, index in the group): a group of one task (``--env.task=reach-v3``) is
named by the group; a group of several (``--env.task=test``) needs ``--benchmark`` to name its tasks
(``MAP51``, ...), and is otherwise printed as ``group #index``.
"""

import argparse
import json
from pathlib import Path

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.envs.benchmarks import BENCHMARKS, Benchmark
from lerobot_dcrl.experiments.protocol import success_interval


def task_name(group: str, task_id: int, benchmark: Benchmark | None) -> str:
    """The task of ``lerobot-eval``'s (``task_group``, ``task_id``): what ``--env.task``'s item ``group`` resolves to
    on ``benchmark``, at ``task_id`` (``group #task_id`` without a benchmark)."""
    if benchmark is not None:
        tasks = benchmark.resolve_task_groups(group)[group]
        if not 0 <= task_id < len(tasks):
            raise ValueError(
                f"task {task_id} of group {group!r}: {benchmark.name}'s {group!r} has {len(tasks)} tasks"
            )
        return tasks[task_id]
    return f"{group} #{task_id}"


def rows(
    label: str, eval_dir: Path, benchmark: Benchmark | None = None
) -> list[tuple[str, str, float, float, int]]:
    path = eval_dir / "eval_info.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: run lerobot-eval with --output_dir={eval_dir}")
    info = json.loads(path.read_text())
    groups_of_several = {t["task_group"] for t in info["per_task"] if t.get("task_id", 0) > 0}
    result = []
    for task in info["per_task"]:
        metrics = task["metrics"]
        successes, returns = metrics["successes"], metrics["sum_rewards"]
        group, task_id = task["task_group"], task.get("task_id", 0)
        name = task_name(group, task_id, benchmark) if group in groups_of_several or benchmark else group
        result.append(
            (name, label, 100 * sum(successes) / len(successes), sum(returns) / len(returns), len(returns))
        )
    return result


def format_table(all_rows: list[tuple[str, str, float, float, int]]) -> str:
    """Per task and label, then per label over its tasks (success and return weighted by episodes); success with
    its 95% Wilson interval (``protocol.success_interval``)."""
    width = max([5] + [len(d) for _, d, _, _, _ in all_rows])

    def line(task: str, label: str, success: float, mean_return: float, episodes: int) -> str:
        low, high = success_interval(round(success * episodes / 100), episodes)
        interval = f"[{100 * low:.1f}, {100 * high:.1f}]"
        return (
            f"{task:<24} {label:>{width}} {success:>7.0f}% {interval:>14} {mean_return:>9.3f} {episodes:>8}"
        )

    lines = [
        f"{'task':<24} {'demos':>{width}} {'success':>8} {'95% interval':>14} {'return':>9} {'episodes':>8}"
    ]
    lines += [line(*row) for row in sorted(all_rows)]
    for label in dict.fromkeys(d for _, d, _, _, _ in all_rows):
        mine = [(s, r, n) for _, d, s, r, n in all_rows if d == label]
        if len(mine) > 1:
            episodes = sum(n for _, _, n in mine)
            success = sum(s * n for s, _, n in mine) / episodes
            mean_return = sum(r * n for _, r, n in mine) / episodes
            lines.append(line("all tasks", label, success, mean_return, episodes))
    return "\n".join(lines)


@one_line_errors("eval_table")
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--benchmark", choices=sorted(BENCHMARKS), help="names the tasks of multi-task groups"
    )
    parser.add_argument(
        "evals", nargs="+", metavar="LABEL=DIR", help="a label and a lerobot-eval output directory"
    )
    arguments = parser.parse_args(argv)
    benchmark = BENCHMARKS[arguments.benchmark] if arguments.benchmark else None
    all_rows = []
    for argument in arguments.evals:
        label, separator, directory = argument.partition("=")
        if not separator or not label or not directory:
            parser.error(f"{argument!r} is not LABEL=DIR (e.g. 3=outputs/eval_3demo)")
        all_rows += rows(label, Path(directory), benchmark)
    print(format_table(all_rows))


if __name__ == "__main__":
    main()
