"""Few-shot imitation on Meta-World's own ML45 split: the eleventh setting, after the ten folds (issue 40, item 6).

ML45 (``metaworld_tasks.ml45_tasks``: ``ml45-train``, its 45 training tasks; ``ml45``, its 5 test tasks:
bin-picking, box-close, door-lock, door-unlock, hand-insert) is the split of Meta-World's published meta-RL
figures. The setting follows the ten folds' recipe, reused from ``few_shot_heldout`` (its policies, budgets,
conditions and episodes), not copied:

    dcbc_mt     behaviour cloning on ML45's 45 training tasks (``lerobot-train``)
    dcrl        the RL stage from it (``lerobot-dcrl-rl``, the experiments' RL settings)
    no_demo_bc  the no-demonstration BC checkpoint (the same architecture and budgets, no demonstration input)
    no_demo     its RL stage (supplementary 4.7's no-demonstration policy)

evaluated by the protocol on the 5 test tasks under own n = 1, own n = 3, other n = 3 (demonstrations of a test
task of another family, under each of the derangement seeds ``DERANGEMENT_SEEDS``) and none (n = 0); the
no-demonstration policies under none. No second BC seed, no budget curve, no training-task cells. Every condition
runs on the protocol's seeds (1000 + i, ``few_shot_heldout.EPISODES`` a task), so they pair episode by episode.

Besides success: the expert-normalised return (``evaluation.normalised``, the measure REGENT and JAT report),
(R - R_random) / (R_expert - R_random) per task, pooled as the mean over the tasks, where

- R is the policy's mean undiscounted return over the cell's episodes (the protocol's ``return``);
- R_expert is the mean undiscounted return of the export's expert episodes of the task, as the exporter recorded
  them at export in the dataset's provenance (``meta/dcrl_provenance.json``, per task ``episode_returns``: the
  return of every exported episode, summed from its rewards; read through ``demos.dataset.demonstrator_figures``,
  not recomputed from the dataset's reward column). Without ``--keep_failures`` the export keeps the expert's
  successful episodes only, so R_expert is the return of its successful episodes;
- R_random is a uniformly random policy's mean undiscounted return on the same seeds and episode length in the
  real env (``get_benchmark("metaworld").make_env(task, ...)``), cached in
  ``<work>/eval/ml45/random_policy_returns.json``.

Beside ours, the published meta-RL test success on ML45 (``PUBLISHED``: Meta-World's paper, v1, read from its
figure): those methods adapt online, with the test tasks' rewards; ours imitate from demonstrations, without
rewards, and run on Meta-World v3. The paired claim own n = 1 beats other n = 3 (``few_shot_heldout.against_other``)
is exploratory: not registered.

The work directory is ``<work_root>/metaworld_ml45_<scale>``; it links the ten folds' export of the 50 tasks (fold
1's, ``few_shot_heldout.share_export``) where the scale keeps all 50 (not at ``smoke``, which keeps 2 training and
2 test tasks: its own export). Every stage and evaluation is cached; a rerun evaluates only what is missing.

    python -m lerobot_dcrl.experiments.studies.ml45 --scale=cpu --results=results/few_shot_ml45

Writes ``<results>.json`` (``rows``, ``claims``, ``summary``, ``references``, ``derangements``, ``budgets``),
``<results>.md`` and ``<results>.png`` (pooled success beside the published figures, the normalised return, per
task success).
"""

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lerobot_dcrl.atomic import write_json
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.demos.dataset import demonstrator_figures, read_provenance
from lerobot_dcrl.envs.benchmarks import family_derangement
from lerobot_dcrl.evaluation.normalised import expert_normalised, random_policy_returns
from lerobot_dcrl.evaluation.paired import RULE, Claim
from lerobot_dcrl.evaluation.results import Measured, ResultRow, TaskResult
from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.scales import ASSUMED_PAPER_BC_STEPS, get_scale
from lerobot_dcrl.experiments.studies.few_shot_heldout import (
    CLAIM_HEADER,
    DERANGEMENT_SEEDS,
    EPISODES,
    POLICY_NAMES,
    TEST_CONDITIONS,
    Cell,
    against_other,
    claim_cells,
    fold_cells,
    partners_of,
    pooled_test_rows,
    rows_of,
    same_tasks,
    share_export,
)
from lerobot_dcrl.experiments.suite import Setting
from lerobot_dcrl.extras import pyplot
from lerobot_dcrl.lerobot_compat import LEROBOT_VERSION
from lerobot_dcrl.reporting.tables import markdown_table, row_success, save_figure, success_bars, write_result

POLICIES = ("dcbc_mt", "dcrl", "no_demo_bc", "no_demo")  # the ten folds' policies, less the second BC seed
CELLS = [(p, d, n) for p in ("dcbc_mt", "dcrl") for d, n in TEST_CONDITIONS] + [
    (p, "none", 0) for p in ("no_demo_bc", "no_demo")
]  # (policy, demos, n), in the table's order
SPLIT = ("ml45-train", "ml45")  # the (training, test) task specs (metaworld_tasks)
SHARED_FOLD = 1  # the fold whose export of the 50 tasks ML45 links
RANDOM_RETURNS = Path("eval") / "ml45" / "random_policy_returns.json"  # under the setting's work directory
PUBLISHED = {  # ML45 test success of the meta-RL methods, Meta-World's paper (Yu et al., 2019): v1, from its figure
    "methods": {"RL2": 0.20, "MAML": 0.12, "PEARL": 0.10},
    "source": "Meta-World (Yu et al., 2019), ML45 meta-test success rates, Meta-World v1, read from its figure "
    "(approximate)",
    "caveat": "they adapt online with the test tasks' rewards (meta-RL); ours imitate from demonstrations "
    "without rewards, and run on Meta-World v3",
}


def setting(scale: str, work_root: Path) -> Setting:
    """ML45 at ``scale``, in ``<work_root>/metaworld_ml45_<scale>``."""
    return Setting(
        "metaworld", None, get_scale(scale), work_root / f"metaworld_ml45_{scale}", "cpu", split=SPLIT
    )


def shared_export(s: Setting, work_root: Path) -> None:
    """ML45's 45 + 5 tasks are every fold's 50: link fold ``SHARED_FOLD``'s export (made first if missing: the ten
    folds' lanes have made it), where the scale keeps them all."""
    first = setting_for("metaworld", SHARED_FOLD, s.scale.name, work_root, "cpu")
    if same_tasks(first, s):
        first.demos()
        share_export(first, s)


# -- the references of the normalised return -----------------------------------------------------------------
@dataclass(frozen=True)
class Reference:
    """A task's two reference returns (undiscounted, means over their episodes)."""

    expert: float  # the export's expert episodes (its provenance)
    expert_episodes: int
    expert_success: float  # the expert's success over the episodes it attempted
    random: float  # a uniformly random policy on the protocol's seeds
    random_episodes: int

    def normalised(self, value: float) -> float:
        return expert_normalised(value, self.expert, self.random)


def random_returns(s: Setting, seeds: dict[str, list[int]]) -> dict[str, list[float]]:
    """Per task, a uniformly random policy's returns on ``seeds[task]`` at the evaluation's episode length, from the
    setting's cache (``RANDOM_RETURNS``; a task whose seeds or length changed is rolled out again)."""
    path = s.work / RANDOM_RETURNS
    length = s.scale.episode_length or s.bench.episode_length
    cached = json.loads(path.read_text()) if path.is_file() else {"episode_length": length, "tasks": {}}
    stored = cached["tasks"] if cached["episode_length"] == length else {}
    out = {}
    for task, wanted in seeds.items():
        if stored.get(task, {}).get("seeds") != wanted:
            returns = random_policy_returns(s.bench, task, wanted, length, render_frames=False)
            stored[task] = {"seeds": wanted, "returns": returns}
            write_json(path, {"episode_length": length, "tasks": stored})
        out[task] = stored[task]["returns"]
    return out


def references(s: Setting, cells: list[Cell]) -> dict[str, Reference]:
    """Each test task's references: the export's expert episodes and the random policy on the seeds the cells'
    episodes ran on."""
    seeds = {
        task: sorted({seed for c in cells for seed in c.per_task[task].outcomes.seeds})
        for task in s.test_tasks
    }
    experts = demonstrator_figures(s.demos(), s.test_tasks)
    exported = read_provenance(s.demos())["tasks"]
    randoms = random_returns(s, seeds)
    return {task: Reference(experts[task]["return"], len(exported[task]["episode_returns"]),
                            experts[task]["success"], float(np.mean(randoms[task])), len(randoms[task]))
            for task in s.test_tasks}  # fmt: skip


# -- the report ----------------------------------------------------------------------------------------------
def mean_return(results: list[TaskResult]) -> float:
    """The mean undiscounted return over the episodes of ``results`` (one task's, under one or more partners)."""
    return sum(r.undiscounted_return.mean * r.episodes for r in results) / sum(r.episodes for r in results)


def pooled(cells: list[Cell], mappings: dict[int, dict[str, str]], refs: dict[str, Reference]) -> list[dict]:
    """Per (policy, demos, n): its episodes pooled over the tasks (an ``other`` task's over its distinct partners:
    a partner two derangement seeds share counts once, as ``few_shot_heldout.pooled_test_rows`` pools them), the
    mean return and the expert-normalised return over the tasks (each task's normalised mean return; their mean)."""
    out = []
    for policy, demos, n in CELLS:
        by_task: dict[str, dict[str, TaskResult]] = {}
        for c in cells:
            if (c.policy, c.demos, c.n) == (policy, demos, n):
                for task, result in c.per_task.items():
                    partner = mappings[c.derangement][task] if demos == "other" else task
                    by_task.setdefault(task, {}).setdefault(partner, result)
        if not by_task:
            continue
        returns = {task: mean_return(list(partners.values())) for task, partners in by_task.items()}
        normalised = {task: refs[task].normalised(value) for task, value in returns.items()}
        measured = Measured.pooled(r for partners in by_task.values() for r in partners.values())
        out.append({"policy": policy, "demos": demos, "n": n, **measured.row(),
                    "return": float(np.mean(list(returns.values()))),
                    "normalised_return": float(np.mean(list(normalised.values()))),
                    "per_task_normalised_return": normalised})  # fmt: skip
    return out


def report_of(s: Setting, cells: list[Cell], refs: dict[str, Reference]) -> dict:
    """The stored report of ML45's cells (rows with every episode, claims, the pooled summary, the references)."""
    mappings = {d: family_derangement(s.test_tasks, s.bench.task_family, d) for d in DERANGEMENT_SEEDS}
    rows = []
    for cell in cells:
        for row in rows_of(cell, partners_of(s, cell)):
            tasks = list(cell.per_task) if row["task"] == "all" else [row["task"]]
            returns = [cell.per_task[t].undiscounted_return.mean for t in tasks]
            row["return"] = float(np.mean(returns))
            row["normalised_return"] = float(
                np.mean([refs[t].normalised(r) for t, r in zip(tasks, returns, strict=True)])
            )
            rows.append(row)
    claims = []
    for policy in ("dcrl", "dcbc_mt"):
        own1 = [c for c in cells if (c.policy, c.demos, c.n) == (policy, "own", 1)]
        claims += against_other(policy, own1, cells) if own1 else []
    budgets = {"scale": s.scale.name, "bc": asdict(s.scale.bc), "rl": asdict(s.scale.rl),
               "episodes_per_task": EPISODES[s.scale.name][0],
               "paper_fraction_bc": s.bc_samples() / (ASSUMED_PAPER_BC_STEPS * 256)}  # fmt: skip
    return {"rows": rows, "claims": [c.to_json() for c in claims],
            "summary": {"split": list(SPLIT), "heldout": s.test_tasks, "trained_on": len(s.train_tasks),
                        "pooled": pooled(cells, mappings, refs), "published": PUBLISHED},
            "references": {task: asdict(r) for task, r in refs.items()},
            "derangements": {str(d): m for d, m in mappings.items()}, "budgets": budgets,
            "lerobot_version": str(LEROBOT_VERSION)}  # fmt: skip


def condition(demos: str, n: int) -> str:
    return f"{demos} n={n}" if n else demos


def markdown(report: dict) -> str:
    summary, budgets = report["summary"], report["budgets"]
    pooled_rows = [ResultRow.from_json(r) for r in summary["pooled"]]
    published = summary["published"]
    lines = [
        "# Few-shot imitation on Meta-World's ML45 split",
        "",
        f"Trained on ML45's {summary['trained_on']} training tasks, tested on its {len(summary['heldout'])} test "
        f"tasks ({', '.join(t.removesuffix('-v3') for t in summary['heldout'])}), by the ten folds' recipe; scale "
        f"`{budgets['scale']}`: BC {budgets['bc']['steps']} x {budgets['bc']['batch_size']} "
        f"({budgets['paper_fraction_bc']:.1%} of the 100k x 256 we assume for the paper), RL "
        f"{budgets['rl']['frames']:,} frames; {budgets['episodes_per_task']} episodes a test task and condition, "
        "seeds 1000 + i in every condition (paired). Success with its 95% Wilson interval; floor: episodes solved "
        "at their first step; `other`: demonstrations of a test task of another family (pooled over the "
        "derangement seeds' distinct partners, mappings below). Expert-normalised return (REGENT's and JAT's "
        "measure): (R - R_random) / (R_expert - R_random) of each task's mean undiscounted return, averaged over "
        "the tasks; R_expert: the export's expert episodes, R_random: a uniformly random policy on the same seeds.",
        "",
    ]
    lines += markdown_table(
        ["policy", "demonstrations", "success [95% CI]", "episodes", "floor", "expert-normalised return"],
        [[POLICY_NAMES[r["policy"]], condition(r["demos"], r["n"]), row_success(r), r.episodes, f"{r.floor:.1%}",
          f"{r.normalised_return:.3f}"] for r in pooled_rows],
    )  # fmt: skip
    lines += ["", f"Published meta-RL on ML45 ({published['source']}): {published['caveat']}.", ""]
    lines += markdown_table(["method", "ML45 test success", "learns the test task from"],
                            [[name, f"~{rate:.0%}", "online episodes with rewards"]
                             for name, rate in published["methods"].items()])  # fmt: skip
    refs = report["references"]
    lines += [
        "",
        "Per test task: the references of the normalised return, then success / normalised return:",
        "",
    ]
    by_task = {(r["task"], r["policy"], r["demos"], r["n"]): r for r in pooled_test_rows(report["rows"])}
    columns = [(r["policy"], r["demos"], r["n"]) for r in pooled_rows]
    normalised = {(r["policy"], r["demos"], r["n"]): r["per_task_normalised_return"] for r in pooled_rows}
    table = []
    for task in summary["heldout"]:
        ref = refs[task]
        cells = [by_task.get((task, *c)) for c in columns]
        table.append([task.removesuffix("-v3"), f"{ref['expert']:.2f} ({ref['expert_episodes']}, "
                      f"{ref['expert_success']:.0%} success)", f"{ref['random']:.2f} ({ref['random_episodes']})",
                      *("" if r is None else f"{r.success:.0%} / {normalised[c][task]:.2f}"
                        for r, c in zip(cells, columns, strict=True))])  # fmt: skip
    lines += markdown_table(["task", "R_expert (episodes, expert success)", "R_random (episodes)",
                             *(f"{p} {condition(d, n)}" for p, d, n in columns)], table)  # fmt: skip
    header = list(CLAIM_HEADER)
    claims = [Claim.from_json(c) for c in report["claims"]]
    lines += ["", f"Claims (exploratory: not registered; the project's rule: {RULE}):", ""]
    lines += markdown_table(["id", *header], [[c.id, *claim_cells(c)] for c in claims])
    lines += ["", "The unrelated-task mappings (`other`), per derangement seed: " + "; ".join(
        f"{d}: " + ", ".join(f"{a.removesuffix('-v3')} <- {b.removesuffix('-v3')}" for a, b in m.items())
        for d, m in report["derangements"].items())]  # fmt: skip
    return "\n".join(lines) + "\n"


def figure(report: dict, png: Path) -> Path:
    """Pooled success per policy and condition with the published meta-RL figures as lines; the expert-normalised
    return; per task success of the demonstration-conditioned policies."""
    plt = pyplot()
    pooled_rows = [ResultRow.from_json(r) for r in report["summary"]["pooled"]]
    labels = [f"{r['policy']}\n{condition(r['demos'], r['n'])}" for r in pooled_rows]
    fig, axes = plt.subplots(1, 3, figsize=(20, 4.5), gridspec_kw={"width_ratios": [2, 2, 3]})
    success_bars(axes[0], labels, {"ours (v3, from demonstrations)": {label: (r.success, r.success_ci95)
                                   for label, r in zip(labels, pooled_rows, strict=True)}}, rotation=60)  # fmt: skip
    for (name, rate), style in zip(
        report["summary"]["published"]["methods"].items(), ("--", ":", "-."), strict=False
    ):
        axes[0].axhline(rate, color="grey", linestyle=style, label=f"{name} (v1, meta-RL with rewards)")
    axes[0].set(title="ML45 test tasks: pooled success", ylabel="success", ylim=(0, 1))
    axes[0].legend(fontsize=7)
    axes[1].bar(range(len(labels)), [r.normalised_return for r in pooled_rows])
    axes[1].axhline(0, color="black", linewidth=0.8)
    axes[1].set_xticks(range(len(labels)), labels, rotation=60, fontsize=7)
    axes[1].set(title="expert-normalised return (0: random, 1: expert)")
    test = [r for r in pooled_test_rows(report["rows"]) if r["task"] != "all"]
    tasks = list(dict.fromkeys(r["task"] for r in test))
    series = {f"{p} {condition(d, n)}": {r["task"]: (r.success, r.success_ci95) for r in test
                                         if (r["policy"], r["demos"], r["n"]) == (p, d, n)}
              for p in ("dcrl", "dcbc_mt") for d, n in (("own", 1), ("other", 3), ("none", 0))}  # fmt: skip
    series = {label: measured for label, measured in series.items() if measured}
    if series:
        success_bars(axes[2], tasks, series, [t.removesuffix("-v3") for t in tasks])
    axes[2].set(title="per test task: own n=1 vs unrelated task vs none", ylabel="success")
    axes[2].legend(fontsize=7)
    return save_figure(fig, png, dpi=110)


def write_results(s: Setting, work_root: Path, results: Path, policies: tuple[str, ...] = POLICIES) -> dict:
    """Train (cached), evaluate (cached) and write ML45's result."""
    shared_export(s, work_root)
    cells = fold_cells(s, curve=False, policies=policies)  # (no fold: no second seed, no budget run)
    report = report_of(s, cells, references(s, [c for c in cells if c.split == "test"]))
    write_result(results, report, markdown(report), figure)
    return report


@dataclass
class ML45Config:
    """``python -m lerobot_dcrl.experiments.studies.ml45``: run (or resume) ML45's setting and write its result."""

    # The budgets: smoke, cpu or paper (lerobot_dcrl.experiments.scales).
    scale: str = "cpu"
    # The policies trained and evaluated, as a list (two processes may split them on the same caches; a last run
    # with all of them writes the whole result from the caches): dcbc_mt, dcrl, no_demo_bc, no_demo.
    policies: list[str] = field(default_factory=lambda: list(POLICIES))
    # Where the work directories go: ML45's (metaworld_ml45_<scale>) beside the folds' (whose export it links).
    work_root: Path = Path("outputs/experiments")
    # The result's path without its suffix: <results>.json, .md and .png.
    results: Path = Path("results/few_shot_ml45")

    def __post_init__(self):
        get_scale(self.scale)  # an unknown scale fails here, in one line
        if not self.policies or set(self.policies) - set(POLICIES):
            raise ValueError(
                f"--policies names none or unknown ones, got {self.policies}; use some of {list(POLICIES)}"
            )


@one_line_errors("ml45")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(ML45Config, argv, "lerobot_dcrl.experiments.studies.ml45")
    s = setting(config.scale, config.work_root)
    print(markdown(write_results(s, config.work_root, config.results, tuple(config.policies))))


if __name__ == "__main__":
    main()
