"""Print a table (task, demonstrations, success rate, mean return) from lerobot-eval's ``eval_info.json`` files.

    python -m lerobot_dcrl.experiments.eval_table NAME=outputs/eval_1demo [NAME=...]

Each argument is ``label=directory``; the label (e.g. the number of demonstrations) fills the second column.
"""

import json
import sys
from pathlib import Path


def rows(label: str, eval_dir: Path) -> list[tuple[str, str, float, float, int]]:
    path = eval_dir / "eval_info.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: run lerobot-eval with --output_dir={eval_dir}")
    info = json.loads(path.read_text())
    result = []
    for task in info["per_task"]:
        metrics = task["metrics"]
        successes, returns = metrics["successes"], metrics["sum_rewards"]
        result.append(
            (
                task["task_group"],
                label,
                100 * sum(successes) / len(successes),
                sum(returns) / len(returns),
                len(returns),
            )
        )
    return result


def format_table(all_rows: list[tuple[str, str, float, float, int]]) -> str:
    """Per task and label, then per label over its tasks (success and return weighted by episodes)."""
    lines = [f"{'task':<24} {'demos':>5} {'success':>8} {'return':>8} {'episodes':>8}"]
    lines += [f"{t:<24} {d:>5} {s:>7.0f}% {r:>8.3f} {n:>8}" for t, d, s, r, n in sorted(all_rows)]
    for label in dict.fromkeys(d for _, d, _, _, _ in all_rows):
        mine = [(s, r, n) for _, d, s, r, n in all_rows if d == label]
        if len(mine) > 1:
            episodes = sum(n for _, _, n in mine)
            success = sum(s * n for s, _, n in mine) / episodes
            mean_return = sum(r * n for _, r, n in mine) / episodes
            lines.append(f"{'all tasks':<24} {label:>5} {success:>7.0f}% {mean_return:>8.3f} {episodes:>8}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    arguments = sys.argv[1:] if argv is None else argv
    all_rows = []
    for argument in arguments:
        label, _, directory = argument.partition("=")
        all_rows += rows(label, Path(directory))
    print(format_table(all_rows))


if __name__ == "__main__":
    main()
