"""Equal CPU, paired: does the RL stage earn its CPU against more behaviour cloning? (issue 38)

From fold 1's DCBC+MT checkpoint (the start: ``lerobot-train``, 1,200 x 256 at the ``cpu`` scale):

    A       behaviour cloning continued to 2,400 steps (the held-out experiment's budget curve, ``dcbc_mt_budget``)
    B       the ``cpu`` scale's RL stage from the start (``lerobot-dcrl-rl``; fold 1's ``dcrl``), its frames chosen
            to cost about the CPU seconds of A's 1,200 extra steps
    and the no-demonstration policy: its BC checkpoint and its continuation by the same RL stage.
    B at A's CPU (reported, not registered): B's last kept checkpoint whose rollouts and updates took no more wall
    seconds than A's extra steps (``equal_cpu_checkpoint``): B's frames are fixed by the registration, and a
    recipe whose updates run more minibatches spends more CPU on them than A.

Every cell is the held-out experiment's own (``few_shot_heldout.evaluate_cell``: deterministic actions, seeds
1000 + i, so cells pair episode by episode, and cached where that experiment reads them): own n = 1 on the 45
training tasks (5 episodes each) and the 5 held-out tasks (50 each); the no-demonstration policy under none on the
training tasks. The claims were registered before arm B ran (``results/preregistered/rl_vs_bc.json``) and are
decided by the project's rule (``paired``).

    python -m lerobot_dcrl.experiments.studies.rl_vs_bc --part=static   # A, the start and the no-demonstration BC cells
    python -m lerobot_dcrl.experiments.studies.rl_vs_bc --part=rl       # B and the no-demonstration RL, then their cells
    python -m lerobot_dcrl.experiments.studies.rl_vs_bc                 # everything (cached), then the result

Writes ``<results>.json`` (``cells``, ``claims``, ``curves``, ``budgets``), ``.md`` and ``.png`` (both arms'
training-task success against wall seconds; the paired cells).
"""

from dataclasses import asdict, dataclass, replace
from pathlib import Path

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.demos.dataset import read_provenance
from lerobot_dcrl.evaluation import paired
from lerobot_dcrl.evaluation.paired import RULE, Claim
from lerobot_dcrl.evaluation.results import Measured, ResultRow
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.scales import get_scale
from lerobot_dcrl.experiments.studies.few_shot_heldout import evaluate_cell
from lerobot_dcrl.experiments.suite import Setting
from lerobot_dcrl.extras import pyplot
from lerobot_dcrl.lerobot_compat import LEROBOT_VERSION
from lerobot_dcrl.reporting.tables import markdown_table, row_errors, row_success, save_figure, write_result
from lerobot_dcrl.rl.checkpoint import metrics_file, read_metrics

FOLD = 1


@dataclass(frozen=True)
class Round:
    """One registered run of the comparison: arm B's RL recipe (the scale's, plus ``rl_options``), where its
    two RL stages and their cells live, and its registration, committed before its arm B ran."""

    name: str
    rl_options: tuple[str, ...]  # lerobot-dcrl-rl flags beyond the scale's recipe (the last of a flag wins)
    stages: dict[str, str]  # the RL arms' stages: arm -> train/<stage>
    cells: dict[str, str]  # the RL arms' evaluation names (eval/few_shot_heldout/<name>)
    preregistered: Path
    results: Path
    # the scale recipe (RLBudget.recipe) that rl_options turn into the round's; at a scale of another recipe
    # (smoke's) the round adds nothing to it. None: rl_options apply at every scale
    relative_to: str | None = None

    def options(self, s: Setting) -> tuple[str, ...]:
        """The flags arm B's recipe adds to the scale's at the setting ``s``."""
        return self.rl_options if self.relative_to in (None, s.scale.rl.recipe) else ()


ROUNDS = {
    # the cpu scale's recipe of 2026-12-23: since the scale took round 2's (2026-12-24), the flags that undo it
    "1": Round("1", ("--ppo.initial_log_std=-1.0", "--ppo.bc_coef=5.0", "--ppo.bc_coef_decay=0.95",
                     "--ppo.actor_learning_rate=0.0001"),
               {"B": "dcrl", "no_demo_rl": "no_demonstration"}, {"B": "dcrl", "no_demo_rl": "no_demo"},
               Path("results/preregistered/rl_vs_bc.json"), Path("results/rl_vs_bc"), relative_to="r2"),
    # chosen on fold 1's training rollouts (docs/rl.md, "The next candidates": candidate 4)
    "2": Round("2", ("--ppo.initial_log_std=-2.0", "--ppo.bc_coef=2.0", "--ppo.bc_coef_decay=1.0",
                     "--ppo.actor_learning_rate=1e-5"),
               {"B": "dcrl_r2", "no_demo_rl": "no_demonstration_r2"}, {"B": "dcrl_r2", "no_demo_rl": "no_demo_r2"},
               Path("results/preregistered/rl_vs_bc_r2.json"), Path("results/rl_vs_bc_r2")),
}  # fmt: skip
# Arm A's 1,200 extra BC steps: wall time of one niced lane beside a second lane (the held-out experiment's budget
# curve, 2026-12-21, LeRobot 0.6.1; docs/results.md). Its lerobot-train log stayed on that machine.
ARM_A_SECONDS = 86 * 60
# (cell name, policy, checkpoint key, split, demos, n): the cells of each part
STATIC_CELLS = (
    ("start", "dcbc_mt", "start", "train", "own", 1),
    ("start", "dcbc_mt", "start", "test", "own", 1),
    ("A", "dcbc_mt_step2400", "A", "train", "own", 1),
    ("A", "dcbc_mt_step2400", "A", "test", "own", 1),
    ("no_demo_bc", "no_demo_bc", "no_demo_bc", "train", "none", 0),
)
RL_CELLS = (  # (arm, split, demos, n): their names are the round's
    ("B", "train", "own", 1),
    ("B", "test", "own", 1),
    ("no_demo_rl", "train", "none", 0),
)
CLAIMS = (  # (registered id, claim, A arm, B arm, split, kind)
    ("a_rl_beats_start_train", "B beats its start on the 45 training tasks (own n=1)", "B", "start", "train", "beats"),
    ("b_rl_not_below_start_heldout", "B is not below its start on the 5 held-out tasks (own n=1)", "B", "start",
     "test", "not_below"),
    ("c_rl_beats_more_bc_heldout", "B beats A on the 5 held-out tasks (own n=1)", "B", "A", "test", "beats"),
    ("d_no_demo_rl_beats_bc_train", "the no-demonstration policy after RL beats its BC checkpoint on the 45 "
     "training tasks (none)", "no_demo_rl", "no_demo_bc", "train", "beats"),
)  # fmt: skip
ALSO_REPORTED = (  # (id, claim, A arm, B arm, split): exploratory
    (
        "rl_at_a_cpu_beats_start_train",
        "B at A's CPU beats its start on the 45 training tasks (own n=1)",
        "B_at_A_cpu",
        "start",
        "train",
    ),
    (
        "rl_at_a_cpu_beats_more_bc_heldout",
        "B at A's CPU beats A on the 5 held-out tasks (own n=1)",
        "B_at_A_cpu",
        "A",
        "test",
    ),
    (
        "more_bc_beats_rl_at_a_cpu_train",
        "A beats B at A's CPU on the 45 training tasks (own n=1)",
        "A",
        "B_at_A_cpu",
        "train",
    ),
    (
        "more_bc_beats_start_train",
        "A beats its start on the 45 training tasks (own n=1)",
        "A",
        "start",
        "train",
    ),
    ("rl_beats_more_bc_train", "B beats A on the 45 training tasks (own n=1)", "B", "A", "train"),
    (
        "more_bc_beats_start_heldout",
        "A beats its start on the 5 held-out tasks (own n=1)",
        "A",
        "start",
        "test",
    ),
)


def trainers(s: Setting, rnd: Round) -> dict:
    """Each arm's checkpoint, trained (cached) when first asked for: the start, A and the no-demonstration BC are
    finished runs; B and the no-demonstration RL are the round's two RL stages."""
    train = s.train_demos()

    def rl_arm(arm: str, start: Path) -> Path:
        return s.rl(rnd.stages[arm], start, train, list(read_provenance(train)["tasks"]), *rnd.options(s))

    def arm_a() -> Path:
        budget = s.work / "train" / "dcbc_mt_budget"
        if not (budget / "done").is_file():
            raise FileNotFoundError(
                f"{budget} is not finished: run the held-out experiment's fold {FOLD} budget curve"
            )
        return budget / "checkpoints" / f"{2 * s.scale.bc.steps:06d}" / stages.PRETRAINED

    return {
        "start": lambda: s.bc("dcrl_bc", train),
        "A": arm_a,
        "no_demo_bc": lambda: s.bc("no_demonstration_bc", train, "--policy.max_demos=0"),
        "B": lambda: rl_arm("B", s.bc("dcrl_bc", train)),
        "no_demo_rl": lambda: rl_arm(
            "no_demo_rl", s.bc("no_demonstration_bc", train, "--policy.max_demos=0")
        ),
    }


def equal_cpu_checkpoint(s: Setting, stage: str) -> dict | None:
    """Arm B at arm A's CPU: the kept checkpoint (every ``save_freq``-th update) of the most RL whose rollouts and
    updates took no more wall seconds than A's extra BC (``ARM_A_SECONDS``), as {update, frames, seconds,
    checkpoint}; None until the stage has run past A's seconds. A check of the registered comparison's premise
    (arm B's 1.6 M frames can cost more than A: round 2's updates run more minibatches), reported, not
    registered."""
    out = s.work / "train" / stage
    curve = rl_curve(s, stage) if metrics_file(out).is_file() else []
    if not curve or curve[-1]["seconds"] <= ARM_A_SECONDS:
        return None
    kept = stages.kept_checkpoints(out)
    within = [p for p in curve if p["seconds"] <= ARM_A_SECONDS and p["update"] in kept]
    if not within:
        return None
    point = within[-1]
    return {"update": point["update"], "frames": point["frames"], "seconds": point["seconds"],
            "checkpoint": kept[point["update"]]}  # fmt: skip


def evaluate_equal_cpu(s: Setting, rnd: Round, point: dict | None) -> dict[tuple[str, str], dict]:
    """The cells of arm B at A's CPU (``point``: ``equal_cpu_checkpoint``), on both splits; none before B has run
    that long."""
    if point is None:
        return {}
    name = f"{rnd.cells['B']}_at_a_cpu"
    return {("B_at_A_cpu", split): evaluate_cell(s, name, point["checkpoint"], split, "own", 1, name)
            for split in ("train", "test")}  # fmt: skip


def evaluate(s: Setting, part: str, rnd: Round, finished_only: bool = False) -> dict[tuple[str, str], dict]:
    """(arm, split) -> the cell's per-task results, for the part's cells (cached by the held-out experiment), each
    arm evaluated as soon as it is trained (a stopped run keeps B's cells while the no-demonstration RL runs).
    ``finished_only``: leave out the RL arms whose stage has not finished (trains nothing)."""
    train, paths, cells = trainers(s, rnd), {}, {}
    rl_cells = [(arm, rnd.cells[arm], arm, split, demos, n) for arm, split, demos, n in RL_CELLS]
    for arm, name, key, split, demos, n in STATIC_CELLS if part == "static" else rl_cells:
        stage = rnd.stages.get(key)
        if finished_only and stage and not (s.work / "train" / stage / "done").is_file():
            continue
        if key not in paths:
            paths[key] = train[key]()
        cells[(arm, split)] = evaluate_cell(s, name, paths[key], split, demos, n, name)
    return cells


def rl_curve(s: Setting, name: str) -> list[dict]:
    """Per update of an RL stage: its frames, wall seconds so far (rollouts + updates), training-rollout success
    and return (sampled actions), and the BC term's weight."""
    rows, seconds = [], 0.0
    for m in read_metrics(s.work / "train" / name):
        seconds += m.rollout_s + m.update_s
        rows.append({"update": m.update, "frames": m.frames, "seconds": seconds, "success": m.success,
                     "return": m.undiscounted_return, "bc_coef": 0.0 if m.bc_coef is None else m.bc_coef})  # fmt: skip
    return rows


def claims(cells: dict[tuple[str, str], dict]) -> list[Claim]:
    decided = []
    for claim_id, text, a, b, split, kind in CLAIMS:
        if (a, split) not in cells or (b, split) not in cells:  # an arm still training: said so, not dropped
            decided.append(Claim(claim_id, text, paired.NOT_MEASURED, registered=True))
            continue
        c = paired.paired_claim(claim_id, text, [cells[(a, split)]], [cells[(b, split)]])
        if kind == "not_below":  # holds unless "A beats B" is contradicted
            c = replace(c, verdict="contradicted" if c.verdict == "contradicted" else "holds")
        decided.append(replace(c, registered=True))
    for claim_id, text, a, b, split in ALSO_REPORTED:
        if (a, split) in cells and (b, split) in cells:
            decided.append(paired.paired_claim(claim_id, text, [cells[(a, split)]], [cells[(b, split)]]))
    return decided


def write_results(s: Setting, results: Path, rnd: Round, finished_only: bool = False) -> dict:
    """Run (or resume) every arm and cell of the round, then write the result; ``finished_only``: the result of
    what has finished so far (an RL arm still training is left out, its claim "not measured")."""
    cells = {
        **evaluate(s, "static", rnd),
        **evaluate(s, "rl", rnd, finished_only),
        **evaluate_equal_cpu(s, rnd, equal_cpu := equal_cpu_checkpoint(s, rnd.stages["B"])),
    }
    rows = [{"arm": arm, "split": split, **Measured.pooled(per_task.values()).row(),
             "per_task": {t: {**Measured.pooled([r]).row(), "outcomes": r.outcomes.columns} for t, r in per_task.items()}}
            for (arm, split), per_task in cells.items()]  # fmt: skip
    curves = {arm: rl_curve(s, stage) for arm, stage in rnd.stages.items()
              if metrics_file(s.work / "train" / stage).is_file()}  # fmt: skip
    seconds = {arm: curve[-1]["seconds"] if curve else None for arm, curve in curves.items()}
    report = {
        "preregistered": str(rnd.preregistered), "fold": FOLD, **({"round": rnd.name, "rl_options": list(rnd.options(s))} if rnd.options(s) else {}), "rows": rows, "claims": [c.to_json() for c in claims(cells)], "curves": curves,
        "budgets": {"scale": s.scale.name, "bc": asdict(s.scale.bc), "rl_frames": s.scale.rl.frames,
                    "arm_b_ppo": stages.trained_ppo(s.work / "train" / rnd.stages["B"]),
                    "arm_a_extra_bc_steps": s.scale.bc.steps, "arm_a_seconds": ARM_A_SECONDS,
                    "arm_b_frames": curves["B"][-1]["frames"], "arm_b_seconds": seconds["B"],
                    "arm_b_finished": ("B", "train") in cells, "no_demo_rl_seconds": seconds.get("no_demo_rl"),
                    "no_demo_rl_finished": ("no_demo_rl", "train") in cells,
                    "arm_b_at_a_cpu": None if equal_cpu is None else
                    {**equal_cpu, "checkpoint": str(equal_cpu["checkpoint"].relative_to(s.work))}},
        "lerobot_version": str(LEROBOT_VERSION),
    }  # fmt: skip
    write_result(results, report, markdown(report), figure)
    return report


ARM_NAMES = {"start": "start: DCBC+MT, 1,200 BC steps", "A": "A: BC to 2,400 steps", "B": "B: + the RL stage",
             "B_at_A_cpu": "B at A's CPU: its kept checkpoint within A's seconds",
             "no_demo_bc": "no-demonstration BC", "no_demo_rl": "no-demonstration BC + the RL stage"}  # fmt: skip


def markdown(report: dict) -> str:
    b = report["budgets"]
    table = [[ARM_NAMES[r["arm"]], "training (45 x 5)" if r["split"] == "train" else "held out (5 x 50)",
              f"{r.floor:.1%}", row_success(r), r.episodes] for r in map(ResultRow.from_json, report["rows"])]  # fmt: skip
    lines = [
        "# Equal CPU: the RL stage against more behaviour cloning (fold 1"
        + (f", round {report['round']})" if "round" in report else ")"),
        "",
        f"Claims registered before arm B ran: [`{report['preregistered']}`](preregistered/{Path(report['preregistered']).name}). "
        + (
            f"Arm B's recipe: the `{b['scale']}` scale's with `{' '.join(report['rl_options'])}` (the later of a "
            "flag wins; every PPO setting it ran with: the JSON's `budgets.arm_b_ppo`). "
            if "rl_options" in report
            else ""
        )
        + f"Arm A: {b['arm_a_extra_bc_steps']:,} more BC steps x {b['bc']['batch_size']} "
        f"({b['arm_a_seconds'] / 60:.0f} min beside another lane); arm B: {b['arm_b_frames']:,} RL frames "
        f"({b['arm_b_seconds'] / 60:.0f} min of rollouts and updates beside another lane). Deterministic actions, "
        f"seeds 1000 + i in every cell (paired); success with its 95% Wilson interval; floor: episodes solved at "
        f"their first step. LeRobot {report['lerobot_version']}."
        + (
            f" B at A's CPU (not registered: a check of the comparison's premise): B's checkpoint after update "
            f"{e['update']} ({e['frames']:,} frames, {e['seconds'] / 60:.0f} min), the last kept one within A's "
            f"{b['arm_a_seconds'] / 60:.0f} min."
            if (e := b.get("arm_b_at_a_cpu"))
            else ""
        ),
        "",
        *markdown_table(["arm", "tasks", "floor", "success [95% CI]", "episodes"], table),
        "",
        f"Claims (the project's rule: {RULE}):",
        "",
    ]
    claim_rows = [[c.sentence + ("" if c.registered else " (not registered: reported)"),
                   "" if c.a_ahead is None else c.a_ahead, "" if c.b_ahead is None else c.b_ahead,
                   "" if c.p_value is None else f"{c.p_value:.3g}", c.verdict,
                   f"{c.tasks_a_ahead} / {c.tasks_b_ahead}" if c.tasks_a_ahead is not None else ""]
                  for c in map(Claim.from_json, report["claims"])]  # fmt: skip
    lines += markdown_table(
        ["claim", "A ahead", "B ahead", "p", "verdict", "tasks A ahead / B ahead"], claim_rows
    )
    return "\n".join(lines) + "\n"


def figure(report: dict, png: Path) -> Path:
    """Left: arm B's (and the no-demonstration policy's) training-rollout success per update against wall seconds,
    with the evaluated cells at their seconds; right: the evaluated cells with their intervals."""
    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.5), gridspec_kw={"width_ratios": [3, 2]})
    rows = [ResultRow.from_json(r) for r in report["rows"]]
    cell = {(r["arm"], r["split"]): r for r in rows}
    for name, label in (("B", "B: RL rollouts (sampled)"), ("no_demo_rl", "no-demonstration RL rollouts")):
        curve = report["curves"].get(name, [])
        left.plot(
            [p["seconds"] / 60 for p in curve], [p["success"] for p in curve], "-", alpha=0.7, label=label
        )
    b = report["budgets"]
    equal_cpu = b.get("arm_b_at_a_cpu") or {"seconds": 0}
    minutes = {"start": 0, "A": b["arm_a_seconds"] / 60, "B": (b["arm_b_seconds"] or 0) / 60, "no_demo_bc": 0,
               "no_demo_rl": (b["no_demo_rl_seconds"] or 0) / 60, "B_at_A_cpu": equal_cpu["seconds"] / 60}  # fmt: skip
    for arm, marker in (
        ("start", "ks"),
        ("A", "bo"),
        ("B", "r^"),
        ("B_at_A_cpu", "m^"),
        ("no_demo_bc", "gs"),
        ("no_demo_rl", "gv"),
    ):
        x = minutes[arm]
        if (arm, "train") in cell:
            r = cell[(arm, "train")]
            left.errorbar([x], [r.success], yerr=row_errors([r]), fmt=marker, capsize=3,
                          label=f"{ARM_NAMES[arm]}, evaluated")  # fmt: skip
    left.set(xlabel="wall minutes beyond the start (one lane beside another)", ylabel="success, training tasks",
             ylim=(0, 1), title="fold 1's 45 training tasks")  # fmt: skip
    left.legend(fontsize=7)
    rows = [r for r in rows if r["split"] == "test"]
    right.bar(range(len(rows)), [r.success for r in rows], color="tab:blue")
    right.errorbar(
        range(len(rows)), [r.success for r in rows], fmt="none", ecolor="k", capsize=3, yerr=row_errors(rows)
    )
    right.set_xticks(range(len(rows)), [r["arm"] for r in rows])
    right.set(ylabel="success, own n=1", ylim=(0, 1), title="fold 1's 5 held-out tasks (250 episodes)")
    return save_figure(fig, png, dpi=110)


@dataclass
class RLvsBCConfig:
    """``python -m lerobot_dcrl.experiments.studies.rl_vs_bc``: run (or resume) the comparison and write its result."""

    # static (A, the start and the no-demonstration BC: evaluations only), rl (the two RL stages and their cells),
    # all (both, then the result) or report (the result of what has finished: an RL arm still training is left
    # out and its claim "not measured"; trains nothing).
    part: str = "all"
    # The budgets: smoke, cpu or paper (lerobot_dcrl.experiments.scales).
    scale: str = "cpu"
    # Where fold 1's work directory goes (that of the held-out experiment: the stages and cells are shared).
    work_root: Path = Path("outputs/experiments")
    # Which registered round: 1 (the cpu scale's recipe of 2026-12-23) or 2 (its arm B with the recipe chosen
    # after it; results/preregistered/rl_vs_bc_r2.json).
    round: str = "1"
    # The result's path without its suffix: <results>.json, .md and .png (default: the round's,
    # results/rl_vs_bc or results/rl_vs_bc_r2).
    results: Path | None = None

    def __post_init__(self):
        if self.part not in ("static", "rl", "all", "report"):
            raise ValueError(f"--part is static, rl, all or report, got {self.part!r}")
        if self.round not in ROUNDS:
            raise ValueError(f"--round is one of {', '.join(ROUNDS)}, got {self.round!r}")
        get_scale(self.scale)


@one_line_errors("rl_vs_bc")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(RLvsBCConfig, argv, "lerobot_dcrl.experiments.studies.rl_vs_bc")
    s, rnd = setting_for("metaworld", FOLD, config.scale, config.work_root, "cpu"), ROUNDS[config.round]
    if config.part in ("static", "rl"):
        for (arm, split), per_task in evaluate(s, config.part, rnd).items():
            print(arm, split, row_success(Measured.pooled(per_task.values())))
        return
    results = config.results or rnd.results
    print(markdown(write_results(s, results, rnd, finished_only=config.part == "report")))


if __name__ == "__main__":
    main()
