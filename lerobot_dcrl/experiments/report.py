"""The experiment report: Markdown tables and PNG figures from the results of ``lerobot-dcrl-experiment run``.

    lerobot-dcrl-experiment report --work_dirs='[outputs/experiments/metaworld_fold3_cpu,outputs/experiments/maze_cpu]' \
        --out reports/cpu

For each setting (benchmark split at a scale): per-task bars of success and discounted return for each method
and number of demonstrations (the paper's Figures 2, 3, 7, 8, 19, 20), the same after fine-tuning, the mean
over tasks against n, the suboptimal-demonstrator curve (Figure 12: DCRL's return against the
demonstrators'), dropout, number of training tasks and the ablations, t-SNE of time-averaged demonstrations
and of random and learned embeddings (Figures 6, 21, 22), and on the mazes the encoder's attention drawn on
the maze (Figure 26). Then the comparison with the figures the paper states.
"""

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from lerobot_dcrl.atomic import write_text
from lerobot_dcrl.evaluation.paired import RULE, Claim
from lerobot_dcrl.evaluation.protocol import METRICS
from lerobot_dcrl.evaluation.results import NResult
from lerobot_dcrl.experiments.suite_result import (
    ANALYSIS,
    Analysis,
    Demonstrated,
    SuiteEntry,
    SuiteResult,
    demonstrated_per_task,
    setting_results,
)
from lerobot_dcrl.extras import pyplot
from lerobot_dcrl.reporting.tables import markdown_table, save_figure

PAPER_ROWS = [
    # (what, paper's figure, how to read ours: experiment, method, n, benchmark, statistic)
    ("Meta-World few-shot, 1 demonstration: success (DCRL)", "48%", ("few_shot", "dcrl", 1, "metaworld", "mean")),
    ("Meta-World fine-tuned, 5 demonstrations: success (DCRL)", "90%",
     ("finetuning", "dcrl", 5, "metaworld", "mean")),
    ("Meta-World no-demonstration policy: success", "45%",
     ("no_demonstration", "no_demonstration", 0, "metaworld", "mean")),
    ("Navigation no-demonstration policy: success", "71%",
     ("no_demonstration", "no_demonstration", 0, "maze", "mean")),
    ("Meta-World, 66% demonstration dropout: lowest success over n = 1..5 (DCRL)", "above 40%",
     ("dropout", "0.66", None, "metaworld", "min")),
]  # fmt: skip


# -- reading results (typed: ``suite_result``) ----------------------------------------------------------------
Results = dict[str, SuiteResult]  # one setting's: experiment name -> its result (``setting_results``)


def setting_id(results: Results) -> str:
    first = next(iter(results.values()))
    fold = f"_fold{first.fold}" if first.fold is not None else ""
    return f"{first.benchmark}{fold}_{first.scale_name}"


def entries_of(results: Results, experiment: str) -> dict[str, SuiteEntry]:
    """An experiment's entries (label -> its result); none when the setting did not run it."""
    return dict(results[experiment].entries) if experiment in results else {}


def analysis_of(results: Results) -> Analysis | None:
    """What the report draws of the setting's DCRL checkpoint (``analysis.json``); None when not written."""
    return results[ANALYSIS].analysis if ANALYSIS in results else None


def per_n(entry: SuiteEntry) -> dict[int, NResult]:
    """An experiment entry's protocol result per number of demonstrations."""
    return entry.protocol.per_n


def overall(entry: SuiteEntry, n: int, metric: str = "success") -> float:
    return per_n(entry)[n].across_tasks.mean(metric)


def reference_curves(results: Results) -> dict[str, SuiteEntry]:
    """Label -> result entry, for the curves over n: the few-shot methods, ablations and variants."""
    curves = entries_of(results, "few_shot")
    for name in ("no_history", "state_only"):
        curves.update(entries_of(results, name))
    for p, entry in entries_of(results, "dropout").items():
        curves[f"dcrl, {float(p):.0%} dropout"] = entry
    if "domain_shift" in results:
        curves["dcrl, domain-shifted demonstrations"] = results["domain_shift"].entries["shifted"]
    return curves


# -- figures ------------------------------------------------------------------------------------------------
def task_bars(entries: dict[str, SuiteEntry], png: Path, title: str, n_label: str = "n") -> Path:
    """Per task, bars of each method's mean success and discounted return, one column per n; a method
    evaluated at n = 0 only (the no-demonstration policy) appears in every column."""
    plt = pyplot()
    ns = sorted({n for e in entries.values() for n in per_n(e) if n != 0} or {0})
    tasks = list(dict.fromkeys(t for e in entries.values() for p in per_n(e).values() for t in p.per_task))
    fig, axes = plt.subplots(2, len(ns), figsize=(max(4.0, 0.5 * len(tasks) * len(entries)) * len(ns), 7),
                             squeeze=False)  # fmt: skip
    width = 0.8 / len(entries)
    x = np.arange(len(tasks))
    for column, n in enumerate(ns):
        for row, metric in enumerate(("success", "discounted_return")):
            ax = axes[row][column]
            for i, (method, entry) in enumerate(entries.items()):
                results = per_n(entry)
                at_n = results.get(n if list(results) != [0] else 0)
                summary = at_n.per_task if at_n is not None else {}
                means = [summary[t].metric(metric).mean if t in summary else np.nan for t in tasks]
                stds = [summary[t].metric(metric).std if t in summary else 0.0 for t in tasks]
                ax.bar(
                    x + (i - (len(entries) - 1) / 2) * width, means, width, yerr=stds, label=method, capsize=2
                )
            ax.set_xticks(x, tasks, rotation=60, ha="right", fontsize=7)
            ax.set_title(f"{n_label} = {n}")
            ax.set_ylabel(metric.replace("_", " "))
            if metric == "success":
                ax.set_ylim(0, 1.05)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title)
    return save_figure(fig, png)


def _bar(entry: SuiteEntry, n: int, metric: str) -> tuple[float, float]:
    """The error bar's (low, high): success's 95% interval, else the mean of the per-task stds."""
    across = per_n(entry)[n].across_tasks
    if metric == "success":
        return across.success_ci95
    return across.mean(metric) - across.mean_of_stds[metric], across.mean(metric) + across.mean_of_stds[
        metric
    ]


def curves_over_n(entries: dict[str, SuiteEntry], png: Path, title: str, metric: str = "success") -> Path:
    """Mean over tasks of ``metric`` against the number of demonstrations, one line per entry; an entry
    evaluated at a single n (the no-demonstration policy, n = 0) is a horizontal line."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    all_ns = sorted({n for e in entries.values() for n in per_n(e) if n != 0})
    for label, entry in entries.items():
        ns = sorted(per_n(entry))
        if ns == [0]:
            ax.axhline(overall(entry, 0, metric), linestyle="--", color="grey", label=label)
            continue
        means = [overall(entry, n, metric) for n in ns]
        ax.errorbar(ns, means, yerr=np.abs(np.array([_bar(entry, n, metric) for n in ns]).T - means),
                    marker="o", capsize=3, label=label)  # fmt: skip
    ax.set_xticks(all_ns or [0])
    ax.set_xlabel("demonstrations n")
    bars = "95% Wilson interval" if metric == "success" else "mean of std"
    ax.set_ylabel(f"{metric.replace('_', ' ')} (mean over tasks; bars: {bars})")
    ax.set_title(title)
    ax.legend(fontsize=7)
    return save_figure(fig, png)


def sigma_curve(results: Results, png: Path, title: str) -> Path:
    """DCRL's discounted return against its demonstrators', one point per sigma (Figure 12)."""
    plt = pyplot()
    points = sigma_points(results)
    fig, ax = plt.subplots(figsize=(5.5, 5))
    xs, ys = [p[1] for p in points], [p[2] for p in points]
    ax.plot(xs, ys, marker="o")
    for sigma, x, y in points:
        ax.annotate(f"sigma={sigma:g}", (x, y), fontsize=8)
    low, high = min(xs + ys), max(xs + ys)
    ax.plot([low, high], [low, high], color="grey", linestyle=":", label="equal to the demonstrators")
    ax.set_xlabel("demonstrators' discounted return (mean over test tasks)")
    ax.set_ylabel("DCRL's discounted return (largest n)")
    ax.set_title(title)
    ax.legend(fontsize=7)
    return save_figure(fig, png)


def sigma_points(results: Results) -> list[tuple[float, float, float]]:
    """(sigma, demonstrators' mean discounted return, DCRL's) on the test tasks; sigma 0 from few-shot."""
    entries = entries_of(results, "suboptimal")
    if "few_shot" in results:
        entries["0.0"] = dataclasses.replace(results["few_shot"].entries["dcrl"], demonstrators=None)
    points = []
    for sigma, entry in sorted(entries.items(), key=lambda item: float(item[0])):
        n = max(per_n(entry))
        demonstrators = entry.demonstrators
        if demonstrators is None:
            demonstrators = clean_demonstrators(results)
        x = float(np.mean([d.discounted_return for d in demonstrators.values()]))
        points.append((float(sigma), x, overall(entry, n, "discounted_return")))
    return points


def clean_demonstrators(results: Results) -> dict[str, Demonstrated]:
    """The noise-free experts' figures on the test tasks (from the few-shot experiment's dataset)."""
    from lerobot_dcrl.demos.dataset import demonstrator_figures

    few = results["few_shot"]
    return demonstrated_per_task(demonstrator_figures(few.work / "data" / "plain", list(few.test_tasks)))


def n_train_tasks_curve(results: Results, png: Path, title: str) -> Path:
    plt = pyplot()
    entries = entries_of(results, "n_train_tasks")
    if "few_shot" in results:
        entries[str(len(results["few_shot"].train_tasks))] = results["few_shot"].entries["dcrl"]
    counts = sorted(entries, key=int)
    fig, ax = plt.subplots(figsize=(6, 4))
    for n in sorted({n for e in entries.values() for n in per_n(e)}):
        ax.plot(
            [int(c) for c in counts], [overall(entries[c], n) for c in counts], marker="o", label=f"n = {n}"
        )
    ax.set_xlabel("training tasks")
    ax.set_ylabel("success (mean over test tasks)")
    ax.set_title(title)
    ax.legend(fontsize=7)
    return save_figure(fig, png)


def tsne_figure(results: Results, png: Path, title: str) -> Path | None:
    """t-SNE of the test tasks' time-averaged demonstration collections and of the random and learned
    embeddings of the same collections, coloured by task (points from ``analysis.json``)."""
    analysis = analysis_of(results)
    tsne = analysis.tsne if analysis is not None else None
    if tsne is None:
        return None
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 5))
    names = list(dict.fromkeys(tsne.tasks))
    colours = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")
    for ax, (name, points) in zip(axes, tsne.panels.items(), strict=True):
        xy = np.asarray(points)
        for i, task in enumerate(names):
            chosen = np.array([label == task for label in tsne.tasks])
            ax.scatter(xy[chosen, 0], xy[chosen, 1], s=12, color=colours(i % colours.N), label=task)
        ax.set_title(name)
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0].legend(fontsize=6)
    fig.suptitle(title)
    return save_figure(fig, png)


def attention_figure(results: Results, png: Path, title: str) -> Path | None:
    """Navigation: the attention each demonstration step receives in the first temporal and the first
    cross-demonstration encoder layer, drawn on the maze of the first test task (Figure 26; from
    ``analysis.json``)."""
    from lerobot_dcrl.envs.maze.generator import mazes
    from lerobot_dcrl.envs.maze.render import draw_maze

    analysis = analysis_of(results)
    attention = analysis.attention if analysis is not None else None
    if attention is None:
        return None
    plt = pyplot()
    demos = [np.asarray(d, dtype=np.float32) for d in attention.demos]
    goal = tuple(demos[0][0, 4:6])
    fig, axes = plt.subplots(1, 2, figsize=(10, 5.2))
    for ax, (name, weights) in zip(axes, attention.weights.items(), strict=True):
        image = draw_maze(mazes()[attention.task], size=384, goal=goal, demonstrations=demos,
                          weights=[np.asarray(w) for w in weights])  # fmt: skip
        ax.imshow(image)
        ax.set_title(f"first {name.replace('_', '-')} layer")
        ax.axis("off")
    fig.suptitle(f"{title}: {attention.task}, {len(demos)} demonstrations")
    return save_figure(fig, png)


# -- tables ---------------------------------------------------------------------------------------------------
def summary_table(entries: dict[str, SuiteEntry], n_label: str = "n") -> str:
    """Per entry and n: mean of means (mean of standard deviations) over tasks of each metric, the 95%
    interval of success, the episodes behind it, frames used. ``solved at first step`` is the floor: episodes
    any policy succeeds in (a start within the goal radius)."""
    rows = []
    for label, entry in entries.items():
        for n, at_n in sorted(per_n(entry).items()):
            across = at_n.across_tasks
            cells = [f"{across.mean(m):.3f} ({across.mean_of_stds[m]:.3f})" for m in METRICS]
            low, high = across.success_ci95
            rows.append(
                [label, n, *cells, f"[{low:.3f}, {high:.3f}]", across.episodes, f"{entry.frames.total:,}"]
            )
    header = [
        "method",
        n_label,
        *(m.replace("_", " ") for m in METRICS),
        "success 95% CI",
        "episodes",
        "frames",
    ]
    return "\n".join(markdown_table(header, rows))


def finetuning_budget(finetuning: SuiteResult) -> str:
    """What the fine-tuning ran with: its methods, ks and update cap, and per task the updates it took."""
    lines = [f"Fine-tuned at most {finetuning.finetune_max_steps} updates (stopping at the loss threshold); "
             "updates per test task:", ""]  # fmt: skip
    for method, entry in finetuning.entries.items():
        for k, at_k in sorted(per_n(entry).items()):
            updates = ", ".join(f"{task} {n}" for task, n in (at_k.updates or {}).items())
            lines.append(f"- {method}, k = {k}: {updates}")
    return "\n".join(lines)


def ours(settings: dict[str, Results], key: tuple) -> tuple[str, str, str]:
    """(our figure, scales, frames) for a comparison row, averaged over the settings that ran it."""
    experiment, method, n, benchmark, statistic = key
    values, scales, frames = [], set(), set()
    for results in settings.values():
        entry = entries_of(results, experiment).get(method)
        if entry is None or results[experiment].benchmark != benchmark:
            continue
        available = per_n(entry)
        if statistic == "min":
            values.append(min(overall(entry, m) for m in available))
        elif n in available:
            values.append(overall(entry, n))
        else:
            continue
        scales.add(results[experiment].scale_name)
        frames.add(f"{entry.frames.total:,}")
    if not values:
        return "not run", "-", "-"
    return (
        f"{np.mean(values):.0%} ({len(values)} setting(s))",
        ", ".join(sorted(scales)),
        ", ".join(sorted(frames)),
    )


def comparison_table(settings: dict[str, Results]) -> str:
    rows = [[what, paper, *ours(settings, key)] for what, paper, key in PAPER_ROWS]
    return "\n".join(
        markdown_table(["result", "paper", "ours", "scale", "frames (BC samples + RL frames)"], rows)
    )


# -- the report -----------------------------------------------------------------------------------------------
def setting_section(results: Results, figures: Path) -> list[str]:
    sid = setting_id(results)
    label = sid.replace("_", " ")
    lines = [f"## {label}", ""]
    first = next(iter(results.values()))
    lines += [f"Training tasks ({len(first.train_tasks)}): {', '.join(first.train_tasks)}.",
              f"Test tasks ({len(first.test_tasks)}): {', '.join(first.test_tasks)}.",
              f"Scale `{first.scale_name}`: `{json.dumps(first.scale)}`.", ""]  # fmt: skip
    pictures: list[tuple[str, Path | None]] = []
    curves = reference_curves(results)
    if "few_shot" in results:
        methods = entries_of(results, "few_shot")
        methods.update(entries_of(results, "no_demonstration"))
        lines += ["### Few-shot imitation", "", summary_table(methods), ""]
        pictures.append(
            ("few-shot, per task", task_bars(methods, figures / f"{sid}_few_shot_tasks.png", label))
        )
    if "no_demonstration" in results:
        curves.update(entries_of(results, "no_demonstration"))
    if curves:
        pictures.append(
            ("mean over tasks against n", curves_over_n(curves, figures / f"{sid}_over_n.png", label))
        )
    for name, heading in (
        ("no_history", "No history (last 4 observations)"),
        ("state_only", "State-only demonstrations"),
    ):
        if name in results:
            lines += [f"### {heading}", "", summary_table(entries_of(results, name)), ""]
    if "finetuning" in results:
        tuned = entries_of(results, "finetuning")
        lines += ["### Few-shot imitation with fine-tuning (k demonstrations of the test task)", "",
                  finetuning_budget(results["finetuning"]), "", summary_table(tuned, "k"), ""]  # fmt: skip
        pictures.append(
            ("fine-tuned, per task", task_bars(tuned, figures / f"{sid}_finetuning_tasks.png", label, "k"))
        )
    if "dropout" in results:
        lines += ["### Demonstration dropout", "", summary_table(
            {f"{float(p):.0%} dropout": e for p, e in entries_of(results, "dropout").items()}), ""]  # fmt: skip
    if "domain_shift" in results:
        lines += [
            "### Domain-shifted demonstrations",
            "",
            summary_table(entries_of(results, "domain_shift")),
            "",
        ]
    if "suboptimal" in results:
        rows = [[f"{s:g}", f"{x:.3f}", f"{y:.3f}"] for s, x, y in sigma_points(results)]
        lines += ["### Suboptimal demonstrators", "",
                  *markdown_table(["sigma", "demonstrators' discounted return", "DCRL's"], rows), ""]  # fmt: skip
        pictures.append(
            ("suboptimal demonstrators", sigma_curve(results, figures / f"{sid}_sigma.png", label))
        )
    if "n_train_tasks" in results:
        lines += [
            "### Number of training tasks",
            "",
            summary_table(entries_of(results, "n_train_tasks"), "n"),
            "",
        ]
        pictures.append(
            ("training tasks", n_train_tasks_curve(results, figures / f"{sid}_n_train_tasks.png", label))
        )
    pictures.append(("t-SNE", tsne_figure(results, figures / f"{sid}_tsne.png", label)))
    pictures.append(("attention", attention_figure(results, figures / f"{sid}_attention.png", label)))
    lines += ["### Figures", ""]
    lines += [f"![{caption}](figures/{path.name})" for caption, path in pictures if path is not None]
    return [*lines, ""]


LINKED_RESULTS = {  # what a linked result answers, in the report's words
    "demos_matter": "Whether the policies read the task from their demonstrations (each checkpoint shown none, "
    "its task's own and an unrelated task's demonstrations, with the episodes, 95% intervals and floor of each)",
    "heldout": "Few-shot imitation of held-out Meta-World tasks (own, unrelated-task and no demonstrations, "
    "paired on the same seeds; the no-demonstration policy)",
}


def claims_paragraph(kind: str, result: Path, out: Path) -> list[str]:
    """A link from the report to a result's Markdown (``demos_matter``'s, the held-out experiment's) and, when
    its JSON is beside it, its claims with their paired tests and verdicts (the one rule: ``paired``)."""
    lines = [f"{LINKED_RESULTS[kind]}: [{result.name}]({os.path.relpath(result, out)}).", ""]
    stored = result.with_suffix(".json")
    claims = json.loads(stored.read_text()).get("claims", []) if stored.is_file() else []
    if claims:
        rows = [[c.sentence, "exact McNemar test, paired episodes" if c.test is None else c.test,
                 "" if c.p_value is None else f"{c.p_value:.3g}", c.verdict] for c in map(Claim.from_json, claims)]  # fmt: skip
        lines += [
            f"Its claims (THE RULE: {RULE}):",
            "",
            *markdown_table(["claim", "test", "p", "verdict"], rows),
            "",
        ]
    return lines


AGAINST_THE_PAPER = "## Against the paper"


def report_head(out: Path, demos_matter: Path | None = None, heldout: Path | None = None) -> list[str]:
    """The report's lines above its comparison with the paper: what the figures are, and the linked results."""
    return ["# DCRL experiments", "",
            "Generated by `lerobot-dcrl-experiment report`. Success and returns come from LeRobot's eval loop",
            "(`lerobot_dcrl.evaluation.protocol`); in tables, each cell is the mean over test tasks of the",
            "per-task means (in brackets, the mean of the per-task standard deviations); the discounted return",
            "uses gamma 0.99. Frames: behaviour-cloning samples (steps x batch) plus RL environment frames.",
            "Meta-World v3 redesigned v1's reward functions (the paper's), not only their scale: compare",
            "returns with the paper's only loosely; every departure from the paper is in docs/deviations.md.",
            "`solved at first step` is the floor: the share of episodes that start within the goal radius and",
            "succeed whatever the policy does; `success 95% CI` is the Wilson interval over the episodes.", "",
            *(claims_paragraph("demos_matter", demos_matter, out) if demos_matter is not None else []),
            *(claims_paragraph("heldout", heldout, out) if heldout is not None else [])]  # fmt: skip


def write_report(
    works: list[Path], out: Path, demos_matter: Path | None = None, heldout: Path | None = None
) -> Path:
    """``out/report.md`` and ``out/figures/*.png`` for the given settings' work directories; ``demos_matter``,
    ``heldout``: those experiments' Markdown results, linked from the report with their paired claims."""
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    settings = {}
    for work in works:
        results = setting_results(work)
        settings[setting_id(results)] = results
    lines = [*report_head(out, demos_matter, heldout), AGAINST_THE_PAPER, "", comparison_table(settings), ""]
    for results in settings.values():
        lines += setting_section(results, figures)
    report = out / "report.md"
    write_text(report, "\n".join(lines))
    return report


def relink_report(out: Path, demos_matter: Path | None = None, heldout: Path | None = None) -> Path:
    """Rewrite only the head of the report at ``out`` (``report_head``: the linked results and their claims),
    keeping its sections: for results measured again after the settings' work directories are gone."""
    report = out / "report.md"
    if not report.is_file():
        raise FileNotFoundError(f"no report at {report} to relink; write it with --work_dirs first")
    text = report.read_text()
    start = text.find(AGAINST_THE_PAPER)
    if start < 0:
        raise ValueError(f"{report} has no {AGAINST_THE_PAPER!r} section: not a report of this command")
    write_text(report, "\n".join(report_head(out, demos_matter, heldout)) + "\n" + text[start:])
    return report
