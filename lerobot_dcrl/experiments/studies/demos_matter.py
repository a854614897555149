"""Do the policies read the task from their demonstrations? The few-shot checkpoints under demonstration conditions.

For each checkpoint of a benchmark split (the few-shot experiment's, trained by its cached stages, so the two
share them):

    mazes       dcbc_mt (``lerobot-train`` on MAP01-50), dcrl (``lerobot-dcrl-rl`` from it) and the
                no-demonstration policy (BC then RL with no demonstration, the same budgets; section 5.5),
                on (a) the training mazes with fresh seeds and (b) the test mazes MAP51-60
    Meta-World  dcbc_mt of fold k's few-shot experiment, on fold k's training tasks with fresh seeds (in
                distribution: the 39-dim state partly names the task through its objects)

and demonstration conditions ``none`` (n = 0), ``own`` (n = 1..5 demonstrations of the task played) and
``other`` (n = 3 demonstrations of a task of another family of the same split: ``--env.demos_of=other``); the
no-demonstration policy with ``none`` only. ``other`` is the control that matters: a policy trained with
demonstrations and shown none is off its training distribution, so beating ``none`` alone proves little;
beating ``other`` shows that the policy reads the task from the demonstrations.

Every evaluation is the protocol (LeRobot's eval loop, seeds 1000 + i, episodes spread evenly over the split's
tasks, at least the scale's ``condition_episodes`` per condition), cached per (checkpoint, split, condition).

    python -m lerobot_dcrl.experiments.studies.demos_matter --scale=cpu --fold=1 --results=results/demos_matter

or, with checkpoints already trained (committed ones: nothing is trained, only these are evaluated on their
benchmark), ``--checkpoints='{maze/dcrl: pretrained/dcrl_maze_cpu}'``.

Writes ``<results>.json`` (``{"rows": [...], "budgets": {...}, "commit": ...}``, one row per benchmark, policy,
split, condition and n), ``<results>.md`` (the table, the floor and the paper's claims checked) and
``<results>.png``.
"""

import dataclasses
import json
import math
import subprocess
from dataclasses import asdict, replace
from pathlib import Path

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.evaluation.paired import NOT_MEASURED, RULE, Claim, paired_claim
from lerobot_dcrl.evaluation.results import ProtocolResult, ResultRow, TaskResult
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.experiments.scales import ASSUMED_PAPER_BC_STEPS, get_scale
from lerobot_dcrl.experiments.suite import Setting, no_demonstration_policy
from lerobot_dcrl.extras import pyplot
from lerobot_dcrl.lerobot_compat import LEROBOT_VERSION
from lerobot_dcrl.reporting.tables import (
    markdown_table,
    row_errors,
    row_success,
    save_figure,
    write_result,
)
from lerobot_dcrl.rl.checkpoint import metrics_file, read_metrics

OTHER_N = 3  # demonstrations of another task in the `other` condition (fewer at a scale with fewer)


def condition_budget(s: Setting, tasks: list[str]) -> stages.EvalBudget:
    """Episodes per task so that a condition has at least the scale's ``condition_episodes`` in all."""
    per_task = max(1, math.ceil(s.scale.condition_episodes / len(tasks)))
    return replace(s.scale.evaluation, episodes=per_task)


def conditions(s: Setting, tasks: list[str], with_demos: bool) -> list[tuple[str, list[int]]]:
    """(kind, numbers of demonstrations) evaluated on a split: ``own`` n = 0 (``none``) and 1..5, and ``other``
    n = 3 where the split has another task; a checkpoint without demonstrations ``none`` only."""
    if not with_demos:
        return [("own", [0])]
    kinds = [("own", [0, *s.scale.n_demos])]
    if len(tasks) > 1:  # `other` needs another task in the split
        kinds.append(("other", [min(OTHER_N, max(s.scale.n_demos))]))
    return kinds


def evaluate_conditions(
    s: Setting, policy_name: str, checkpoint: Path, split: str, tasks: list[str], with_demos: bool,
    given: dict[str, Path] | None = None,
) -> list[dict]:  # fmt: skip
    """Rows of one checkpoint on one split under its ``conditions``."""
    budget = condition_budget(s, tasks)
    rows = []
    for kind, ns in conditions(s, tasks, with_demos):
        other = ("--env.demos_of=other",) if kind == "other" else ()
        results = stages.protocol(s.bench, checkpoint, s.demos() if with_demos else None, tasks, ns,
                                  condition_dir(s, policy_name, split, kind, given), budget, *s.scale.env_options, *other,
                                  in_process=True)  # fmt: skip
        rows += [_row(s, policy_name, split, "none" if n == 0 else kind, n, results) for n in ns]
    return rows


def _row(s: Setting, policy: str, split: str, demos: str, n: int, results: ProtocolResult) -> dict:
    across = results.at(n).across_tasks
    return {
        "benchmark": s.benchmark, "policy": policy, "split": split, "demos": demos, "n": n,
        "episodes": across.episodes, "success": across.success, "success_ci95": list(across.success_ci95),
        "return": across.undiscounted_return, "discounted_return": across.discounted_return,
        "floor": across.solved_at_first_step,
    }  # fmt: skip


def benchmark_rows(s: Setting, given: dict[str, Path] | None = None) -> list[dict]:
    """Train what is missing (the few-shot experiment's stages) and evaluate every condition; ``given``
    (policy -> checkpoint, from ``--checkpoints``): evaluate those checkpoints only, training nothing."""
    if given:
        return [row for policy, checkpoint in given.items() for split, tasks in splits(s)
                for row in evaluate_conditions(s, policy, checkpoint, split, tasks, WITH_DEMOS[policy], given)]  # fmt: skip
    train = s.train_demos()
    dcbc_mt = s.bc("dcrl_bc", train)  # the few-shot experiment's stages (the same names: cached once)
    rows = evaluate_conditions(s, "dcbc_mt", dcbc_mt, "train", s.train_tasks, True)
    if s.bench.n_folds:  # its held-out tasks are few_shot_heldout's
        return rows
    rows += evaluate_conditions(s, "dcbc_mt", dcbc_mt, "test", s.test_tasks, True)
    dcrl, _ = s.dcrl("dcrl", train)
    for split, tasks in (("train", s.train_tasks), ("test", s.test_tasks)):
        rows += evaluate_conditions(s, "dcrl", dcrl, split, tasks, True)
    # The suite's no-demonstration stages (the same names: cached once); a run stopped midway resumes them
    # (a `last` checkpoint of a stopped run is not the trained policy).
    no_demo_checkpoint, _ = no_demonstration_policy(s)
    for split, tasks in (("train", s.train_tasks), ("test", s.test_tasks)):
        rows += evaluate_conditions(s, "no_demo", no_demo_checkpoint, split, tasks, False)
    return rows


WITH_DEMOS = {"dcbc_mt": True, "dcrl": True, "no_demo": False}  # does the policy take demonstrations?
CHECKPOINTS = {
    "maze": ("dcbc_mt", "dcrl", "no_demo"),
    "metaworld": ("dcbc_mt",),
}  # trained, without --checkpoints


def splits(s: Setting) -> list[tuple[str, list[str]]]:
    """The splits evaluated: a benchmark with folds (Meta-World), its training tasks (in distribution; its held-out
    tasks are few_shot_heldout's); one without (the mazes), its training and test tasks."""
    if s.bench.n_folds:
        return [("train", s.train_tasks)]
    return [("train", s.train_tasks), ("test", s.test_tasks)]


def given_checkpoints(checkpoints: dict[str, Path], benchmark: str) -> dict[str, Path]:
    """The ``--checkpoints`` of one benchmark: policy -> checkpoint directory."""
    return {
        key.split("/", 1)[1]: path for key, path in checkpoints.items() if key.split("/", 1)[0] == benchmark
    }


def condition_dir(
    s: Setting, policy: str, split: str, kind: str, given: dict[str, Path] | None = None
) -> Path:
    """Where a checkpoint's evaluation under one condition is cached (``other``: the unrelated-task control,
    in a directory of its own, so that no cache of the earlier shift control is taken for it; a ``given``
    checkpoint's under ``<policy>@<its directory's name>``, never mistaken for the trained stage's)."""
    name = f"{policy}@{Path(given[policy]).resolve().name}" if given and policy in given else policy
    return s.work / "eval" / "demos_matter" / name / split / ("other_unrelated" if kind == "other" else kind)


def cached_rows(s: Setting, given: dict[str, Path] | None = None) -> tuple[list[dict], int]:
    """The rows whose evaluations are complete in the cache (every task of the split), in ``benchmark_rows``'
    order, without training or evaluating anything: what a run stopped midway has measured; and how many rows
    the finished run has. ``given``: the ``--checkpoints`` evaluated instead of the trained ``CHECKPOINTS``."""
    rows, expected = [], 0
    for policy in tuple(given or ()) or CHECKPOINTS[s.benchmark]:
        for split, tasks in splits(s):
            for kind, ns in conditions(s, tasks, WITH_DEMOS[policy]):
                path = condition_dir(s, policy, split, kind, given) / "protocol.json"
                results = ProtocolResult.load(path) if path.is_file() else ProtocolResult({})
                expected += len(ns)
                for n in ns:
                    if results.covers(n, tasks):
                        rows.append(_row(s, policy, split, "none" if n == 0 else kind, n, results))
    return rows, expected


def budgets(s: Setting, given: dict[str, Path] | None = None) -> dict:
    """The budgets of the setting's stages; with ``given`` checkpoints only the evaluation's (how each given
    checkpoint was trained is on its card, not this scale's budgets)."""
    if given:
        return {"scale": s.scale.name, "episodes_per_task": s.scale.episodes,
                "condition_episodes": s.scale.condition_episodes, "trained": "given checkpoints: see each card"}  # fmt: skip
    return {
        "scale": s.scale.name, "episodes_per_task": s.scale.episodes, "bc": asdict(s.scale.bc),
        "rl": asdict(s.scale.rl), "condition_episodes": s.scale.condition_episodes,
        "paper_fraction": {"bc_samples": s.bc_samples() / (ASSUMED_PAPER_BC_STEPS * 256), "rl_frames": s.scale.rl.frames / 250e6},
    }  # fmt: skip


def git_commit() -> str:
    result = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent
    )
    return result.stdout.strip() if result.returncode == 0 else "unknown"


# -- the claims, the table, the figure ----------------------------------------------------------------------
def _find(rows: list[ResultRow], **keys) -> ResultRow | None:
    return next((r for r in rows if all(r[k] == v for k, v in keys.items())), None)


def condition_results(
    s: Setting, policy: str, split: str, demos: str, n: int, given: dict[str, Path] | None = None
) -> dict[str, TaskResult] | None:
    """The cached per-task results of one (checkpoint, split, condition, n), with their per-episode outcomes;
    None while not evaluated on every task of the split."""
    tasks = s.train_tasks if split == "train" else s.test_tasks
    if given and policy not in given:  # only the given checkpoints are measured (no trained stage's cache)
        return None
    path = condition_dir(s, policy, split, "other" if demos == "other" else "own", given) / "protocol.json"
    if not path.is_file():
        return None
    result = ProtocolResult.load(path)
    return result.at(n).per_task if result.covers(n, tasks) else None


def claims(settings: list[Setting], checkpoints: dict[str, Path] | None = None) -> list[Claim]:
    """The paper's qualitative claims (supplementary 5.2.1 and 5.5, and in distribution on Meta-World), each a
    paired comparison on the same seeds with its verdict by the one rule (``paired``): holds, contradicted,
    unresolved, or not measured; exploratory, each under its id."""
    result = []

    def claim(claim_id: str, text: str, s: Setting, a: tuple, b: tuple) -> None:
        given = given_checkpoints(checkpoints or {}, s.benchmark)
        found = [condition_results(s, *a, given=given), condition_results(s, *b, given=given)]
        result.append(paired_claim(claim_id, text, *([f] if f is not None else [] for f in found)))

    for s in settings:
        if s.benchmark == "maze":
            for policy in ("dcbc_mt", "dcrl"):
                claim(
                    f"maze_{policy}_train_own3_beats_none",
                    f"maze {policy}, training mazes: own n=3 beats none",
                    s,
                    (policy, "train", "own", 3),
                    (policy, "train", "none", 0),
                )
                claim(
                    f"maze_{policy}_train_own3_beats_other{OTHER_N}",
                    f"maze {policy}, training mazes: own n=3 beats other n={OTHER_N}",
                    s,
                    (policy, "train", "own", 3),
                    (policy, "train", "other", OTHER_N),
                )
                claim(
                    f"maze_{policy}_test_own3_beats_other{OTHER_N}",
                    f"maze {policy}, test mazes: own n=3 beats other n={OTHER_N}",
                    s,
                    (policy, "test", "own", 3),
                    (policy, "test", "other", OTHER_N),
                )
                claim(
                    f"maze_{policy}_test_own5_beats_own1",
                    f"maze {policy}, test mazes: own n=5 beats own n=1 (success rises with n)",
                    s,
                    (policy, "test", "own", 5),
                    (policy, "test", "own", 1),
                )
            claim(
                "maze_dcrl_test_own5_beats_no_demo",
                "maze: dcrl own n=5 beats the no-demonstration policy (test mazes)",
                s,
                ("dcrl", "test", "own", 5),
                ("no_demo", "test", "none", 0),
            )
            claim(
                "maze_dcrl_beats_dcbc_mt_test_own5",
                "maze: dcrl beats dcbc_mt, own n=5 (test mazes)",
                s,
                ("dcrl", "test", "own", 5),
                ("dcbc_mt", "test", "own", 5),
            )
        else:
            claim(
                f"metaworld_fold{s.fold}_dcbc_mt_train_own3_beats_none",
                f"metaworld fold {s.fold} dcbc_mt, training tasks: own n=3 beats none",
                s,
                ("dcbc_mt", "train", "own", 3),
                ("dcbc_mt", "train", "none", 0),
            )
            claim(
                f"metaworld_fold{s.fold}_dcbc_mt_train_own3_beats_other{OTHER_N}",
                f"metaworld fold {s.fold} dcbc_mt, training tasks: own n=3 beats other n={OTHER_N}",
                s,
                ("dcbc_mt", "train", "own", 3),
                ("dcbc_mt", "train", "other", OTHER_N),
            )
    return result  # fmt: skip


def summary_lines(rows: list[ResultRow]) -> list[str]:
    """One line per (benchmark, policy, split): success (95% interval) under each condition, and the floor."""
    ns = sorted({r["n"] for r in rows if r["demos"] == "own"})
    head = ["benchmark", "policy", "split", "floor", "none", *[f"own n={n}" for n in ns], "other n=3"]
    table = []
    for key in dict.fromkeys((r["benchmark"], r["policy"], r["split"]) for r in rows):
        mine = [r for r in rows if (r["benchmark"], r["policy"], r["split"]) == key]
        floor = max(r.floor for r in mine)
        own = [row_success(_find(mine, demos="own", n=n)) for n in ns]
        table.append([*key, f"{floor:.1%}", row_success(_find(mine, demos="none")), *own,
                      row_success(_find(mine, demos="other"))])  # fmt: skip
    return markdown_table(head, table)


def markdown(report: dict) -> str:
    rows = [ResultRow.from_json(r) for r in report["rows"]]
    lines = ["# Do the policies read the task from their demonstrations?", "",
             f"Code: commit `{report['commit']}`"
             + (f" (the stages were run by: {report['measured_with']})"
                if report.get("measured_with") else "")
             + ". Budgets: " + json.dumps(report["budgets"]), "",
             *(["Checkpoints evaluated (instead of the trained stages): "
                + ", ".join(f"{k} = `{v}`" for k, v in report["checkpoints"].items()) + " (how each was trained: its card); the claims of the "
                "benchmark's other policies read `not measured`.", ""] if report.get("checkpoints") else []),
             *(["**Partial**: the run has not finished; these are the conditions measured so far (the claims "
                f"that need the others read `{NOT_MEASURED}`).", ""] if report.get("partial") else []),
             "Success is the mean over the split's tasks (episodes spread evenly over them), with its 95% Wilson "
             "interval; `floor` is the share of episodes that succeed at their first step (a start within the "
             "goal radius), which any policy gets. `other`: 3 demonstrations of an unrelated task of the split (a "
             "Meta-World task of another family, another maze; a fixed derangement, `--env.demos_of=other`).", "",
             *summary_lines(rows), "",
             "Every row:", ""]  # fmt: skip
    every_row = [[r["benchmark"], r["policy"], r["split"], r["demos"], r["n"], r.episodes, f"{r.success:.3f}",
                  "[{:.3f}, {:.3f}]".format(*r.success_ci95), f"{r.floor:.3f}",
                  f"{r.undiscounted_return:.2f}", f"{r.discounted_return:.2f}"] for r in rows]  # fmt: skip
    lines += markdown_table(["benchmark", "policy", "split", "demos", "n", "episodes", "success", "95% CI", "floor",
                             "return", "discounted return"], every_row)  # fmt: skip
    lines += ["", "## The paper's claims, paired", "",
              "Each claim compares two conditions on the same seeds (exact McNemar test over the split's episodes "
              f"pooled; the sign test across its tasks beside it). THE RULE: {RULE}; not measured when a condition "
              "is not evaluated (or lacks per-episode outcomes).", ""]  # fmt: skip
    claims = [[c.sentence, "", "", "", NOT_MEASURED, ""] if c.verdict == NOT_MEASURED else
              [c.sentence, c.a_ahead, c.b_ahead, f"{c.p_value:.3g}", c.verdict, f"{c.tasks_a_ahead} / {c.tasks_b_ahead}"]
              for c in map(Claim.from_json, report.get("claims", []))]  # fmt: skip
    lines += markdown_table(["claim", "A ahead", "B ahead", "p", "verdict", "tasks A / B ahead"], claims)
    return "\n".join(lines) + "\n"


RL_STAGES = ("dcrl", "no_demonstration")  # the RL stages whose training curves the result shows


def rl_curves(s: Setting) -> dict[str, list[list[float]]]:
    """Stage -> [frames, success of the update's (sampled) episodes] per RL update, from its metrics.jsonl."""
    curves = {}
    for name in RL_STAGES:
        if metrics_file(s.work / "train" / s.rl_recipe_name(name)).is_file():
            curves[name] = [
                [r.frames, r.success] for r in read_metrics(s.work / "train" / s.rl_recipe_name(name))
            ]
    return curves


def figure(report: dict, png: Path) -> Path:
    """Success (95% interval) against n for every (benchmark, policy, split), none and other as markers; and
    per benchmark the RL stages' training success against frames (``rl_training``), beside the BC checkpoint's."""
    plt = pyplot()
    rows, curves = [ResultRow.from_json(r) for r in report["rows"]], report.get("rl_training")

    groups = sorted({(r["benchmark"], r["split"]) for r in rows})
    trained = {b: c for b, c in (curves or {}).items() if c}
    fig, axes = plt.subplots(
        1, len(groups) + len(trained), figsize=(5 * (len(groups) + len(trained)), 4), squeeze=False
    )
    for ax, (benchmark, split) in zip(axes[0][: len(groups)], groups, strict=True):
        for policy in dict.fromkeys(r["policy"] for r in rows if r["benchmark"] == benchmark):
            mine = [
                r for r in rows if (r["benchmark"], r["split"], r["policy"]) == (benchmark, split, policy)
            ]
            own = sorted((r for r in mine if r["demos"] == "own"), key=lambda r: r["n"])
            if own:
                ax.errorbar([r["n"] for r in own], [r.success for r in own], fmt="-o", capsize=3,
                            label=f"{policy} own", yerr=row_errors(own))  # fmt: skip
            for demos, marker in (("none", "s"), ("other", "x")):
                for r in (r for r in mine if r["demos"] == demos):
                    ax.errorbar([r["n"]], [r.success], fmt=marker, capsize=3, label=f"{policy} {demos}",
                                yerr=row_errors([r]))  # fmt: skip
        floor = [r.floor for r in rows if (r["benchmark"], r["split"]) == (benchmark, split)]
        ax.axhline(max(floor), color="grey", linestyle=":", label="floor (solved at step 0)")
        ax.set(title=f"{benchmark}, {split} tasks", xlabel="demonstrations n", ylabel="success", ylim=(0, 1))
        ax.legend(fontsize=7)
    for ax, (benchmark, stages_) in zip(axes[0][len(groups) :], trained.items(), strict=True):
        for name, points in stages_.items():
            ax.plot(
                [f for f, _ in points],
                [v for _, v in points],
                marker="o",
                label=f"{name}: RL training episodes",
            )
        for r in rows:
            if (r["benchmark"], r["policy"], r["split"], r["demos"], r["n"]) == (
                benchmark,
                "dcbc_mt",
                "train",
                "own",
                OTHER_N,
            ):
                ax.axhline(
                    r.success,
                    color="grey",
                    linestyle="--",
                    label=f"the BC checkpoint (own n={OTHER_N}, evaluated)",
                )
        ax.set(
            title=f"{benchmark}: RL from the BC checkpoint", xlabel="RL frames", ylabel="success", ylim=(0, 1)
        )
        ax.legend(fontsize=7)
    return save_figure(fig, png, dpi=120)


def write_results(
    settings: list[Setting], results: Path, cached_only: bool = False, measured_with: str | None = None,
    checkpoints: dict[str, Path] | None = None,
) -> dict:  # fmt: skip
    """Train and evaluate what is missing, then write the results; ``cached_only``: write what the cache
    holds (a run stopped midway, or one run from a frozen checkout), marked ``"partial": true`` where rows are
    missing; ``measured_with``: the commit of the code that trained and evaluated the cached stages, when it is
    not this one (a run from a frozen checkout); ``checkpoints`` ("benchmark/policy" -> directory): evaluate
    those instead of the benchmark's trained stages."""
    rows, missing = [], 0
    for s in settings:
        given = given_checkpoints(checkpoints or {}, s.benchmark)
        if cached_only:
            cached, expected = cached_rows(s, given)
            rows, missing = rows + cached, missing + expected - len(cached)
        else:
            rows += benchmark_rows(s, given)
    report = {"rows": rows, "claims": [c.to_json() for c in claims(settings, checkpoints)], "budgets": {s.benchmark: budgets(s, given_checkpoints(checkpoints or {}, s.benchmark)) for s in settings},
              "commit": git_commit(), "lerobot_version": str(LEROBOT_VERSION)}  # fmt: skip
    if checkpoints:
        report["checkpoints"] = {key: str(path) for key, path in checkpoints.items()}
    report["rl_training"] = {s.benchmark: rl_curves(s) for s in settings}
    if measured_with:
        report["measured_with"] = measured_with
    if missing:
        report["partial"] = True
    write_result(results, report, markdown(report), figure)
    return report


@dataclasses.dataclass
class DemosMatterConfig:
    """``python -m lerobot_dcrl.experiments.studies.demos_matter``: evaluate (or resume) the conditions, write the result."""

    # The budgets of the cached stages: smoke, cpu or paper (lerobot_dcrl.experiments.scales).
    scale: str = "cpu"
    # The Meta-World fold (its training tasks are the in-distribution check; its test tasks the held-out one).
    fold: int = 1
    # The benchmarks, as a list: --benchmarks='[maze,metaworld]'.
    benchmarks: list[str] = dataclasses.field(default_factory=lambda: ["maze", "metaworld"])
    # Where the settings' work directories are (those of lerobot-dcrl-experiment run).
    work_root: Path = Path("outputs/experiments")
    # The result's path without its suffix: <results>.json, .md and .png.
    results: Path = Path("results/demos_matter")
    # Write what is measured so far (a run stopped midway), training and evaluating nothing.
    cached_only: bool = False
    # What code ran the cached stages (a run from a frozen checkout: its commit).
    measured_with: str | None = None
    # Checkpoints to evaluate instead of a benchmark's trained stages ("benchmark/policy": directory; policies:
    # dcbc_mt, dcrl, no_demo), e.g. --checkpoints='{maze/dcrl: pretrained/dcrl_maze_cpu}'; a benchmark named
    # here has only these evaluated, and nothing trained.
    checkpoints: dict[str, Path] = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        get_scale(self.scale)  # an unknown scale fails here, in one line
        unknown = sorted(set(self.benchmarks) - {"maze", "metaworld"})
        if unknown or not self.benchmarks:
            raise ValueError(f"--benchmarks takes maze and/or metaworld, got {self.benchmarks}")
        for key, path in self.checkpoints.items():
            benchmark, _, policy = key.partition("/")
            if benchmark not in self.benchmarks or policy not in WITH_DEMOS:
                raise ValueError(f"--checkpoints: {key!r} is not <benchmark>/<policy> with a benchmark of "
                                 f"--benchmarks and a policy of {sorted(WITH_DEMOS)}")  # fmt: skip
            if not (Path(path) / "config.json").is_file():
                raise ValueError(f"--checkpoints: {key} = {path} is not a checkpoint (no config.json)")


@one_line_errors("demos_matter")
def main(argv: list[str] | None = None) -> None:
    from lerobot_dcrl.experiments.cli import setting_for

    config = parse_config(DemosMatterConfig, argv, "lerobot_dcrl.experiments.studies.demos_matter")
    settings = [
        setting_for(b, config.fold if b == "metaworld" else None, config.scale, config.work_root, "cpu")
        for b in config.benchmarks
    ]
    report = write_results(
        settings, config.results, config.cached_only, config.measured_with, config.checkpoints
    )
    print(markdown(report))


if __name__ == "__main__":
    main()
