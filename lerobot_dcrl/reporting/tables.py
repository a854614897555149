"""The experiments' one reporting layer: Markdown tables, success cells with their intervals, the rule's
sentence, PNG figures, and the result files. Every result writer (the report, demos_matter, the held-out and
maze studies, the RL proof, the quality check, the model cards' "Measured" sections, the dataset and expert
cards) formats through these, and every ``results/<name>.{json,md,png}`` is written by ``write_result``, each file
atomically (a kill leaves the old file or the new one, whole). A test fails on a Markdown table rule or a
``savefig`` anywhere else."""

import os
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

from lerobot_dcrl.atomic import write_json, write_text
from lerobot_dcrl.extras import pyplot


def markdown_table(header: Sequence[str], rows: Iterable[Sequence]) -> list[str]:
    """A Markdown table's lines: the header, its rule, one line per row (cells as given, str()'d)."""
    lines = ["| " + " | ".join(map(str, header)) + " |", "|" + " --- |" * len(header)]
    for row in rows:
        if len(row) != len(header):
            raise ValueError(f"a table row has {len(row)} cells for {len(header)} columns: {row}")
        lines.append("| " + " | ".join(map(str, row)) + " |")
    return lines


def success_cell(success: float, ci95: Sequence[float]) -> str:
    """``48.0% [34.8%, 61.5%]``: a success rate with its 95% interval."""
    low, high = ci95
    return f"{success:.1%} [{low:.1%}, {high:.1%}]"


def row_success(row) -> str:
    """The success cell of a results row (``evaluation.results.ResultRow`` or ``Measured``: its ``success`` and
    ``success_ci95``); empty for a missing row."""
    return "" if row is None else success_cell(row.success, row.success_ci95)


def interval_errors(rates: Sequence[float], intervals: Iterable[Sequence[float]]) -> list[list[float]]:
    """matplotlib's asymmetric ``yerr`` for success rates with their 95% intervals."""
    intervals = list(intervals)
    return [[rate - low for rate, (low, _) in zip(rates, intervals, strict=True)],
            [high - rate for rate, (_, high) in zip(rates, intervals, strict=True)]]  # fmt: skip


def row_errors(rows: Sequence) -> list[list[float]]:
    """``interval_errors`` of results rows (``ResultRow``s: their ``success`` and ``success_ci95``)."""
    return interval_errors([r.success for r in rows], [r.success_ci95 for r in rows])


def success_bars(ax, tasks: Sequence[str], series: Mapping[str, Mapping[str, tuple[float, Sequence[float]]]],
                 tick_labels: Sequence[str] | None = None, rotation: float = 20,
                 colors: Mapping[str, object] | None = None) -> None:  # fmt: skip
    """Grouped bars on ``ax``: per task, one bar per series (``label -> task -> (success, its 95% interval)``),
    each with its interval; a task a series did not measure is left empty. ``colors``: a colour per label (the
    same series in the same colour across panels; None: matplotlib's cycle)."""
    width = 0.8 / len(series)
    for i, (label, measured) in enumerate(series.items()):
        shown = [(j, task) for j, task in enumerate(tasks) if task in measured]
        rates = [measured[task][0] for _, task in shown]
        ax.bar([j + (i - (len(series) - 1) / 2) * width for j, _ in shown], rates, width, capsize=2, label=label,
               yerr=interval_errors(rates, [measured[task][1] for _, task in shown]),
               **({"color": colors[label]} if colors else {}))  # fmt: skip
    ax.set_xticks(range(len(tasks)), tick_labels or tasks, rotation=rotation, ha="right", fontsize=7)
    ax.set(ylabel="success (95% interval)", ylim=(0, 1.05))


def save_figure(fig, png: Path, dpi: int = 90) -> Path:
    """Lay out, write atomically (its folder made if needed) and close a figure: every figure of the experiments."""
    plt = pyplot()
    png = Path(png)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(
        dir=png.parent, prefix=f".{png.name}.", suffix=".png", delete=False
    ) as f:
        fig.savefig(f, dpi=dpi, format="png")
    os.replace(f.name, png)
    plt.close(fig)
    return png


def write_result(
    results: Path, report: Mapping, text: str, figure: Callable[[Mapping, Path], Path] | None = None
) -> dict[str, Path]:
    """``<results>.json`` (``report``), ``<results>.md`` (``text``) and, with ``figure``, ``<results>.png``
    (``figure(report, png)``), each written atomically; their paths."""
    results = Path(results)
    written = {"json": results.with_suffix(".json"), "md": results.with_suffix(".md")}
    write_json(written["json"], report)
    write_text(written["md"], text)
    if figure is not None:
        written["png"] = figure(report, results.with_suffix(".png"))
    return written
