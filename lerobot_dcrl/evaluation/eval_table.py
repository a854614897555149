"""Print a table (task, demonstrations, success rate, mean return) from lerobot-eval's ``eval_info.json`` files,
and plot it (``--png``).

    python -m lerobot_dcrl.evaluation.eval_table --evals='[own:1=outputs/eval_own,none:0=outputs/eval_none]' \
        [--benchmark=maze|metaworld] [--png=outputs/table.png]

Each item of ``--evals`` is ``label=directory``; the label (e.g. the number of demonstrations) fills the second
column.
``lerobot-eval`` reports tasks as (group, index in the group): a group of one task (``--env.task=reach-v3``) is
named by the group; a group of several (``--env.task=test``) needs ``--benchmark`` to name its tasks
(``MAP51``, ...), and is otherwise printed as ``group #index``.
"""

import dataclasses
import json
from pathlib import Path

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.envs.benchmarks import BENCHMARKS, Benchmark
from lerobot_dcrl.evaluation.protocol import success_interval
from lerobot_dcrl.extras import pyplot
from lerobot_dcrl.reporting.tables import save_figure, success_bars


@dataclasses.dataclass
class EvalTableConfig:
    """``python -m lerobot_dcrl.evaluation.eval_table``: the table of lerobot-eval runs, and its figure."""

    # lerobot-eval output directories with their labels: --evals='[own:1=outputs/eval_own,none:0=outputs/eval_none]'.
    evals: list[str] = dataclasses.field(default_factory=list)
    # Names the tasks of a multi-task group (--env.task=test): maze or metaworld (default: the group and index).
    benchmark: str | None = None
    # Also draw the table as bars (success per task and label, with 95-percent Wilson intervals) to this PNG.
    png: Path | None = None

    def __post_init__(self):
        if not self.evals:
            raise ValueError(
                "--evals is empty: give label=directory items, e.g. --evals='[1=outputs/eval_1demo]'"
            )
        for item in self.evals:
            label, separator, directory = item.partition("=")
            if not separator or not label or not directory:
                raise ValueError(f"{item!r} is not LABEL=DIR (e.g. 3=outputs/eval_3demo)")
        if self.benchmark is not None and self.benchmark not in BENCHMARKS:
            raise ValueError(f"--benchmark is one of {sorted(BENCHMARKS)}, got {self.benchmark!r}")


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


def interval(success_percent: float, episodes: int) -> list[float]:
    """The 95% Wilson interval of a success rate given in percent over ``episodes``."""
    return success_interval(round(success_percent * episodes / 100), episodes)


def format_table(all_rows: list[tuple[str, str, float, float, int]]) -> str:
    """Per task and label, then per label over its tasks (success and return weighted by episodes); success with
    its 95% Wilson interval (``protocol.success_interval``)."""
    width = max([5] + [len(d) for _, d, _, _, _ in all_rows])

    def line(task: str, label: str, success: float, mean_return: float, episodes: int) -> str:
        low, high = interval(success, episodes)
        cell = f"[{100 * low:.1f}, {100 * high:.1f}]"
        return f"{task:<24} {label:>{width}} {success:>7.0f}% {cell:>14} {mean_return:>9.3f} {episodes:>8}"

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


def figure(all_rows: list[tuple[str, str, float, float, int]], png: Path) -> Path:
    """Bars of success per task (groups) and label (bars), each with its 95% Wilson interval."""
    plt = pyplot()
    tasks = sorted(dict.fromkeys(task for task, *_ in all_rows))
    labels = list(dict.fromkeys(label for _, label, *_ in all_rows))
    series = {label: {task: (success / 100, interval(success, episodes))
                      for task, lab, success, _, episodes in all_rows if lab == label} for label in labels}  # fmt: skip
    fig, ax = plt.subplots(figsize=(max(5.0, 1.6 * len(tasks) * len(labels) / 3 + 2), 3.6))
    success_bars(ax, tasks, series)
    ax.legend(title="demonstrations", fontsize=8)
    return save_figure(fig, png)


@one_line_errors("eval_table")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(EvalTableConfig, argv, "eval_table")
    benchmark = BENCHMARKS[config.benchmark] if config.benchmark else None
    all_rows = []
    for item in config.evals:
        label, _, directory = item.partition("=")
        all_rows += rows(label, Path(directory), benchmark)
    print(format_table(all_rows))
    if config.png is not None:
        print(f"figure: {figure(all_rows, config.png)}")


if __name__ == "__main__":
    main()
