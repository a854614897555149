"""Few-shot imitation on the navigation mazes, both variants (issue "Mazes where a policy is worth running and its
demonstrations matter"): train (cached, resumable), evaluate on the held-out mazes MAP51-60 beside the baselines,
decide the registered claims by the project's rule, write ``results/maze_few_shot.{json,md,png}``.

Variants (``VARIANTS``):

- ``paper``: the paper's navigation benchmark (supplementary 5.1): a task is a maze, the goal is in the state,
  demonstrations by the committed PPO experts (100 a maze), which show the maze's layout only;
- ``hidden_goal`` (ours, docs/envs.md): a task is a (maze, goal) pair ``MAP51:g3``, the goal is kept out of the
  state, demonstrations by the planner (20 a task: 250 training tasks, about the paper variant's 5,000 episodes)
  go to the same goal from other starts: only they say where to go.

Policies (every one reads ``--policy.state_features=maze_egocentric``, docs/deviations.md): ``dcbc_mt``
(whole-demonstration BC at the scale's budget), ``dcrl`` (the scale's RL recipe from it), ``no_demo_bc`` and
``no_demo`` (the same with ``--policy.max_demos=0``: trained without demonstrations, the paper's comparison,
section 5.5). A policy's action selection (``mode``: argmax, or ``sample``) is chosen on the TRAINING tasks
(own n = 3, ``CHOICE_EPISODES`` a task; the higher success, ties to ``mode``), then the held-out cells run with
it: own n = 1, 3, 5, other n = 3 (another maze: ``benchmarks.family_derangement``), on the hidden-goal variant
also other_goal n = 3 (the same maze's next goal), and none (n = 0: an input the demonstration-conditioned
policies never trained on); the no-demonstration policies none only. 20 episodes a maze on seeds 1000 + i
(the hidden-goal variant: 4 for each of a maze's 5 goals), the baselines' seeds (``datasets_build.maze_baselines``,
whose committed result each variant's rows sit beside), so that every comparison is paired.

    python -m lerobot_dcrl.experiments.studies.maze_few_shot --variants='[hidden_goal]' --policies='[dcbc_mt,no_demo_bc]'
    python -m lerobot_dcrl.experiments.studies.maze_few_shot --part=report     # only what has been evaluated
"""

import json
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.envs.benchmarks import MAZE, family_derangement
from lerobot_dcrl.envs.configs import next_goal_task
from lerobot_dcrl.envs.maze.generator import split_goal_task
from lerobot_dcrl.evaluation import paired
from lerobot_dcrl.evaluation.paired import RULE, Claim
from lerobot_dcrl.evaluation.protocol import task_summary
from lerobot_dcrl.evaluation.results import (
    Measured,
    Outcomes,
    ProtocolResult,
    ResultRow,
    TaskResult,
    per_task_results,
)
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.experiments.scales import get_scale
from lerobot_dcrl.experiments.suite import Setting
from lerobot_dcrl.extras import pyplot
from lerobot_dcrl.lerobot_compat import LEROBOT_VERSION
from lerobot_dcrl.reporting.tables import (
    markdown_table,
    row_success,
    save_figure,
    success_bars,
    write_result,
)

STATE_FEATURES = "--policy.state_features=maze_egocentric"
SELECTIONS = ("mode", "sample")  # --policy.action_selection
CHOICE_EPISODES = {"smoke": 1, "cpu": 2, "paper": 5}  # per training task, per selection
EPISODES_PER_MAZE = {"smoke": 2, "cpu": 20, "paper": 30}  # held out, per maze and condition
POLICY_NAMES = {"dcbc_mt": "DCBC+MT", "dcrl": "DCRL", "no_demo_bc": "no demonstration (BC)",
                "no_demo": "no demonstration (BC + RL)"}  # fmt: skip
NO_DEMO = ("no_demo_bc", "no_demo")


@dataclass(frozen=True)
class Variant:
    name: str
    split: tuple[str, str]  # the (training, test) task specs
    episodes: int | None  # demonstrations exported per task (None: the scale's)
    export_options: tuple[str, ...]  # the demonstrator
    controls: tuple[str, ...]  # the --env.demos_of of the unrelated-demonstration rows (n = 3)
    baselines: Path  # the committed baselines result on the same seeds

    def conditions(self) -> list[tuple[str, int]]:
        return [("own", 1), ("own", 3), ("own", 5), *((c, 3) for c in self.controls), ("none", 0)]


VARIANTS = {
    "paper": Variant("paper", ("train", "test"), None, (), ("other",), Path("results/maze_baselines.json")),
    "hidden_goal": Variant("hidden_goal", ("train_goals", "test_goals"), 20, ("--expert=planner",),
                           ("other", "other_goal"), Path("results/maze_baselines_hidden_goal.json")),
}  # fmt: skip


@dataclass(frozen=True)
class Cell:
    variant: str
    split: str  # "test" | "train"
    policy: str
    demos: str  # own | other | other_goal | none
    n: int
    selection: str  # mode | sample
    per_task: dict[str, TaskResult]


def setting(variant: Variant, scale: str, work_root: Path) -> Setting:
    name = f"maze_{variant.name}_{scale}" if variant.name != "paper" else f"maze_egocentric_{scale}"
    return Setting("maze", None, get_scale(scale), work_root / name, "cpu", split=variant.split,
                   episodes=variant.episodes, export_options=variant.export_options)  # fmt: skip


def episodes_per_task(s: Setting, variant: Variant) -> int:
    per_maze = EPISODES_PER_MAZE[s.scale.name]
    goals = len(s.test_tasks) // len({split_goal_task(t)[0] for t in s.test_tasks})
    return max(1, per_maze // goals)


def demonstrations(s: Setting, variant: Variant) -> Path:
    """The export of the training and test tasks and of every task a control shows (the same maze's next goal,
    which a scale that keeps few test tasks may have left out)."""
    tasks = [*s.train_tasks, *s.test_tasks]
    if "other_goal" in variant.controls:
        tasks += [next_goal_task(t) for t in s.test_tasks]
    return s.demos(tasks=list(dict.fromkeys(tasks)))


def trained(s: Setting, variant: Variant, policy: str) -> Path:
    """The checkpoint of ``policy`` (trained when first asked: cached, resumable)."""
    demonstrations(s, variant)  # (the training subset is cut from it)
    train = s.train_demos()
    if policy == "dcbc_mt":
        return s.bc("dcrl_bc", train, STATE_FEATURES)
    if policy == "no_demo_bc":
        return s.bc("no_demonstration_bc", train, STATE_FEATURES, "--policy.max_demos=0")
    start = trained(s, variant, "dcbc_mt" if policy == "dcrl" else "no_demo_bc")
    return s.rl(
        s.rl_recipe_name("dcrl" if policy == "dcrl" else "no_demonstration"), start, train, s.train_tasks
    )


def evaluate(s: Setting, variant: Variant, policy: str, checkpoint: Path, split: str, demos: str, n: int,
             selection: str) -> dict[str, TaskResult]:  # fmt: skip
    """One cell (cached under ``eval/maze_few_shot/<cells_name(policy)>/<split>/<selection>/<demos>_n<n>``)."""
    tasks = s.test_tasks if split == "test" else s.train_tasks
    episodes = episodes_per_task(s, variant) if split == "test" else CHOICE_EPISODES[s.scale.name]
    options = [f"--policy.action_selection={selection}"]
    if demos != "own" and n:
        options.append(f"--env.demos_of={demos}")
    out = s.work / "eval" / "maze_few_shot" / s.cells_name(policy) / split / selection / f"{demos}_n{n}"
    budget = stages.EvalBudget(episodes=episodes, batch_size=min(5, episodes))
    result = stages.protocol(s.bench, checkpoint, demonstrations(s, variant) if n else None, tasks, [n], out, budget,
                             *s.scale.env_options, *options, in_process=True)  # fmt: skip
    return result.at(n).per_task


def choose_selection(s: Setting, variant: Variant, policy: str, checkpoint: Path) -> tuple[str, list[Cell]]:
    """The action selection of ``policy``, chosen on the training tasks (own n = 3; none for the no-demonstration
    policies): the higher pooled success, ties to ``mode``; and the cells it was chosen on."""
    demos, n = ("none", 0) if policy in NO_DEMO else ("own", 3)
    cells = [Cell(variant.name, "train", policy, demos, n, sel, evaluate(s, variant, policy, checkpoint, "train", demos, n, sel))
             for sel in SELECTIONS]  # fmt: skip
    successes = [Measured.pooled(c.per_task.values()).successes for c in cells]
    return SELECTIONS[int(successes[1] > successes[0])], cells


def policy_cells(s: Setting, variant: Variant, policy: str) -> Iterator[Cell]:
    checkpoint = trained(s, variant, policy)
    selection, chosen_on = choose_selection(s, variant, policy, checkpoint)
    yield from chosen_on
    for demos, n in (("none", 0),) if policy in NO_DEMO else variant.conditions():
        per_task = evaluate(s, variant, policy, checkpoint, "test", demos, n, selection)
        yield Cell(variant.name, "test", policy, demos, n, selection, per_task)


# -- rows, claims --------------------------------------------------------------------------------------------
def by_maze(per_task: dict[str, TaskResult]) -> dict[str, TaskResult]:
    """The tasks' episodes pooled per maze (a hidden-goal maze's 5 goals together; a paper task is its maze)."""
    grouped: dict[str, list[TaskResult]] = {}
    for task, result in per_task.items():
        grouped.setdefault(split_goal_task(task)[0], []).append(result)
    if all(len(results) == 1 for results in grouped.values()):
        return {maze: results[0] for maze, results in grouped.items()}
    pooled = {}
    for maze, results in grouped.items():
        pooled[maze] = TaskResult.from_json(
            task_summary(Outcomes.concatenated([r.outcomes for r in results]).columns)
        )
    return pooled


def baseline_cells(variant: Variant) -> list[Cell]:
    """The committed baselines of the variant (``datasets_build.maze_baselines``), as cells on its test tasks."""
    if not variant.baselines.is_file():
        return []
    stored = json.loads(variant.baselines.read_text())
    return [Cell(variant.name, "test", f"baseline_{name}", "none", 0, "baseline", per_task_results(result))
            for name, result in stored["baselines"].items()]  # fmt: skip


def _find(cells: list[Cell], **keys) -> list[Cell]:
    return [c for c in cells if all(getattr(c, k) == v for k, v in keys.items())]


PREREGISTERED = Path("results/preregistered/maze_few_shot.json")  # the claims' ids, committed before the runs


def claim(claim_id: str, policy: str, text: str, a: list[Cell], b: list[Cell]) -> Claim:
    """ "A beats B" of ``policy`` under its registered id (``PREREGISTERED``: an id is registered for each of its
    policies): the exact McNemar test over the episodes paired by (task, seed) (a hidden-goal task is a (maze,
    goal): its goals' episodes share seeds, so they pair within their task, not within their maze), and the sign
    test over the mazes (each maze's success, its goals pooled)."""
    if a and b and set(a[0].per_task) != set(b[0].per_task):
        decided = Claim(claim_id, text, paired.NOT_MEASURED, test="exact McNemar")
    else:
        decided = paired.paired_claim(claim_id, text, [c.per_task for c in a], [c.per_task for c in b])
    decided = replace(decided, registered=True).with_details(policy=policy)
    if decided.verdict == paired.NOT_MEASURED:
        return decided
    mazes_a, mazes_b = [by_maze(c.per_task) for c in a], [by_maze(c.per_task) for c in b]
    across = paired.sign_test([g[m].success.mean for g in mazes_a for m in g],
                              [h[m].success.mean for g, h in zip(mazes_a, mazes_b, strict=True) for m in g])  # fmt: skip
    return replace(decided, tasks=sum(map(len, mazes_a)), tasks_a_ahead=across.a_ahead, tasks_b_ahead=across.b_ahead,
                   sign_test_p=across.p_value, sign_test_verdict=across.verdict)  # fmt: skip


def claims_of(variant: Variant, cells: list[Cell]) -> list[Claim]:
    """The issue's targets on the held-out mazes, by the project's rule."""
    test = {"variant": variant.name, "split": "test"}
    own = {n: _find(cells, policy="dcrl", demos="own", n=n, **test) for n in (1, 5)}
    bc_own = {n: _find(cells, policy="dcbc_mt", demos="own", n=n, **test) for n in (1, 5)}
    no_demo = _find(cells, policy="no_demo", **test) or _find(cells, policy="no_demo_bc", **test)
    if variant.name == "paper":
        greedy = _find(cells, policy="baseline_greedy", **test)
        return [claim("paper_own5_beats_greedy", "dcrl", "dcrl own n=5 beats the greedy controller", own[5], greedy),
                claim("paper_own5_beats_greedy", "dcbc_mt", "dcbc_mt own n=5 beats the greedy controller", bc_own[5],
                      greedy),
                claim("paper_own5_beats_no_demo", "dcrl", "dcrl own n=5 beats the no-demonstration policy", own[5],
                      no_demo),
                claim("paper_own5_beats_no_demo", "dcbc_mt", "dcbc_mt own n=5 beats the no-demonstration policy",
                      bc_own[5], no_demo)]  # fmt: skip
    claims = []
    for policy in ("dcrl", "dcbc_mt"):
        one = _find(cells, policy=policy, demos="own", n=1, **test)
        for control, n in (("other", 3), ("other_goal", 3), ("none", 0)):
            c = claim(f"hg_own1_beats_{control}{n or ''}", policy, f"{policy}: own n=1 beats {control} n={n}", one,
                      _find(cells, policy=policy, demos=control, n=n, **test))  # fmt: skip
            claims.append(c.with_details(target="p < 0.01 and ahead on at least 7 of the 10 mazes",
                                         target_met=None if c.verdict == paired.NOT_MEASURED else bool(  # None: not measured yet
                                             c.p_value < 0.01 and c.verdict == "holds" and c.tasks_a_ahead >= 7)))  # fmt: skip
        claims.append(claim("hg_own5_beats_own1", policy, f"{policy}: own n=5 beats own n=1",
                            _find(cells, policy=policy, demos="own", n=5, **test), one))  # fmt: skip
    claims.append(claim("hg_dcbc_mt_beats_no_demo_bc", "dcbc_mt", "dcbc_mt: own n=1 beats the no-demonstration BC policy",
                        _find(cells, policy="dcbc_mt", demos="own", n=1, **test),
                        _find(cells, policy="no_demo_bc", **test)))  # fmt: skip
    return claims


def rows_of(cell: Cell, derangement: dict[str, str]) -> list[dict]:
    rows = []
    for task, result in [*cell.per_task.items(), ("all", None)]:
        measured = Measured.pooled(cell.per_task.values() if result is None else [result])
        row = {"variant": cell.variant, "split": cell.split, "task": task, "policy": cell.policy,
               "demos": cell.demos, "n": cell.n, "action_selection": cell.selection, **measured.row()}  # fmt: skip
        if result is not None:
            if cell.demos == "other":
                row["demo_task"] = derangement[task]
            row["discounted_return"] = result.discounted_return.mean
            row["outcomes"] = result.outcomes.columns
        rows.append(row)
    return rows


# -- the report ----------------------------------------------------------------------------------------------
def markdown(report: dict) -> str:
    lines = ["# Few-shot imitation on held-out mazes (real VizDoom)", "", report["intro"], ""]
    for name in report["variants"]:
        rows = [
            r for r in map(ResultRow.from_json, report["rows"]) if r["variant"] == name and r["task"] == "all"
        ]
        lines += [f"## Variant `{name}`", ""]
        table = [[POLICY_NAMES.get(r["policy"], r["policy"].removeprefix("baseline_") + " (baseline)"), r["split"],
                  r["demos"], r["n"], r["action_selection"], f"{r.floor:.1%}", row_success(r), r.episodes]
                 for r in rows]  # fmt: skip
        lines += markdown_table(["policy", "split", "demonstrations", "n", "actions", "floor", "success [95% CI]",
                                 "episodes"], table)  # fmt: skip
        claims = [c for c in map(Claim.from_json, report["claims"]) if c.details["variant"] == name]
        if claims:
            lines += ["", f"Claims, registered in [`{PREREGISTERED}`](preregistered/maze_few_shot.json) before the "
                      f"held-out evaluations (the project's rule: {RULE}):", ""]  # fmt: skip
            table = [[c.id, c.sentence, "" if c.a_ahead is None else c.a_ahead, "" if c.b_ahead is None else c.b_ahead,
                      "" if c.p_value is None else f"{c.p_value:.3g}", c.verdict,
                      f"{c.tasks_a_ahead} / {c.tasks_b_ahead}" if c.tasks_a_ahead is not None else "",
                      {True: "met", False: "not met"}.get(c.details.get("target_met"), "")] for c in claims]  # fmt: skip
            lines += markdown_table(["id", "claim", "episodes A ahead", "B ahead", "p", "verdict", "mazes A / B ahead",
                                     "target"], table)  # fmt: skip
        lines.append("")
    return "\n".join(lines)


def figure(report: dict, png: Path) -> Path:
    plt = pyplot()
    variants = report["variants"]
    fig, axes = plt.subplots(len(variants), 1, figsize=(14, 4 * len(variants)), squeeze=False)
    panels = {}
    for name in variants:
        rows = [r for r in map(ResultRow.from_json, report["rows"])
                if r["variant"] == name and r["split"] == "test" and r["task"] != "all"]  # fmt: skip
        series = {}
        for r in rows:
            label = (
                f"{r['policy']} {r['demos']} n={r['n']}"
                if not r["policy"].startswith("baseline")
                else r["policy"]
            )
            series.setdefault(label, {}).setdefault(split_goal_task(r["task"])[0], []).append(r)
        panels[name] = (sorted({split_goal_task(r["task"])[0] for r in rows}), series)
    labels = list(dict.fromkeys(label for _, series in panels.values() for label in series))
    palette = plt.get_cmap("tab20").colors
    colors = {
        label: palette[i % len(palette)] for i, label in enumerate(labels)
    }  # one per label, every panel
    for ax, (name, (mazes, series)) in zip(axes[:, 0], panels.items(), strict=True):
        bars = {label: {m: (float(np.mean([r.success for r in by[m]])), _pooled_ci(by[m])) for m in by}
                for label, by in series.items()}  # fmt: skip
        success_bars(ax, mazes, bars, mazes, colors=colors)
        ax.set(title=f"variant {name}: held-out mazes", ylabel="success (95% interval)")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))  # beside the bars, not over them
    return save_figure(fig, png, dpi=110)


def _pooled_ci(rows: list[ResultRow]) -> list[float]:
    return Measured.from_outcomes([Outcomes(r["outcomes"]) for r in rows]).success_ci95


def write_results(variants: list[Variant], cells: list[Cell], scale: str, results: Path) -> dict:
    rows, claims = [], []
    for v in variants:
        ours = [c for c in cells if c.variant == v.name]
        tasks = next((list(c.per_task) for c in ours if c.split == "test"), [])
        derangement = family_derangement(tasks, MAZE.task_family, 0) if tasks else {}
        with_baselines = ours + [b for b in baseline_cells(v) if not tasks or set(b.per_task) == set(tasks)]
        for cell in with_baselines:
            rows += rows_of(cell, derangement)
        claims += [c.with_details(variant=v.name).to_json() for c in claims_of(v, with_baselines)]
    s = get_scale(scale)
    intro = (f"Held-out mazes MAP51-60 at the `{scale}` scale: BC {s.bc.steps} x {s.bc.batch_size}, RL "
             f"{s.rl.frames:,} frames; {EPISODES_PER_MAZE[scale]} episodes a maze and condition on seeds 1000 + i "
             "(the baselines' seeds: paired). Success with its 95% Wilson interval; floor: episodes solved at their "
             "first step. Action selection chosen on the training tasks (split `train`). `other`: another maze's "
             "demonstrations; `other_goal`: the same maze's next goal's; `none`: no demonstration.")  # fmt: skip
    report = {"intro": intro, "variants": [v.name for v in variants], "rows": rows, "claims": claims,
              "budgets": {"scale": scale, "bc": asdict(s.bc), "rl": asdict(s.rl)},
              "lerobot_version": str(LEROBOT_VERSION)}  # fmt: skip
    write_result(results, report, markdown(report), figure)
    return report


@dataclass
class MazeFewShotConfig:
    """``python -m lerobot_dcrl.experiments.studies.maze_few_shot``: train, evaluate, write the maze result."""

    # The variants, as a list: --variants='[paper,hidden_goal]'.
    variants: list[str] = field(default_factory=lambda: ["paper", "hidden_goal"])
    # The policies trained and evaluated, in this order (dcbc_mt, no_demo_bc, dcrl, no_demo).
    policies: list[str] = field(default_factory=lambda: ["dcbc_mt", "no_demo_bc", "dcrl", "no_demo"])
    # all: train what is missing, evaluate, write; report: write from the cells already evaluated.
    part: str = "all"
    # The budgets: smoke, cpu or paper.
    scale: str = "cpu"
    # Where each variant's work directory goes.
    work_root: Path = Path("outputs/experiments")
    # The result's path without its suffix.
    results: Path = Path("results/maze_few_shot")

    def __post_init__(self):
        if unknown := sorted(set(self.variants) - set(VARIANTS)):
            raise ValueError(f"unknown variants {unknown}; use some of {sorted(VARIANTS)}")
        if unknown := sorted(set(self.policies) - set(POLICY_NAMES)):
            raise ValueError(f"unknown policies {unknown}; use some of {list(POLICY_NAMES)}")
        if self.part not in ("all", "report"):
            raise ValueError(f"--part is all or report, got {self.part!r}")
        get_scale(self.scale)


def evaluated_cells(s: Setting, variant: Variant, policies: list[str]) -> list[Cell]:
    """The cells already evaluated (``--part=report``): nothing is trained or run."""
    cells = []
    for policy in policies:
        root = s.work / "eval" / "maze_few_shot" / s.cells_name(policy)
        for path in sorted(root.glob("*/*/*_n*/protocol.json")):
            split, selection, name = path.parts[-4:-1]
            demos, n = name.rsplit("_n", 1)
            result = ProtocolResult.load(path)
            if int(n) in result.per_n:
                cells.append(
                    Cell(variant.name, split, policy, demos, int(n), selection, result.at(int(n)).per_task)
                )
    return cells


@one_line_errors("maze_few_shot")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(MazeFewShotConfig, argv, "lerobot_dcrl.experiments.studies.maze_few_shot")
    variants = [VARIANTS[name] for name in config.variants]
    cells = []
    for v in variants:
        s = setting(v, config.scale, config.work_root)
        if config.part == "report":
            cells += evaluated_cells(s, v, config.policies)
        else:
            for policy in config.policies:
                cells += list(policy_cells(s, v, policy))
                write_results(variants, cells, config.scale, config.results)  # a stopped run has its figures
    print(markdown(write_results(variants, cells, config.scale, config.results)))


if __name__ == "__main__":
    main()
