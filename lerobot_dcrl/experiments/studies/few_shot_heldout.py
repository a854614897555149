"""Few-shot imitation of held-out Meta-World tasks, measured so that it cannot fool us.

For each fold (default 1, 2 and 3: 15 held-out tasks), from the fold's cached stages (``suite.Setting``, shared
with the few-shot experiment and demos_matter):

    dcbc_mt   behaviour cloning on the fold's 45 training tasks (``lerobot-train``)
    dcrl      the RL stage from it (``lerobot-dcrl-rl``, the experiments' RL settings)
    no_demo   the no-demonstration policy: the same architecture and budgets, no demonstration input
              (supplementary 4.7), after its RL stage
    no_demo_bc  its BC checkpoint (the same, before the RL stage)
    dcbc_mt_seed2000  dcbc_mt trained again with lerobot-train's --seed=2000 (folds 1-3: training variance)

evaluated by the protocol on the fold's 5 held-out tasks under ``own`` n = 1, ``own`` n = 3, ``other`` n = 3
(demonstrations of a task of ANOTHER FAMILY of the split: ``--env.demos_of=other``, a fixed derangement whose
mapping the result records) and ``none`` (n = 0); the no-demonstration policy under ``none``. On fold 1
also its 45 training tasks with dcbc_mt under own n = 1, other n = 1 and none (the in-distribution reference),
and a budget curve: the dcbc_mt run continued to twice the scale's steps, its checkpoints at 1/4, 1/2, 1 and 2
of them evaluated on the held-out tasks under own n = 1 and other n = 3; on folds 2 and 3 the continued run's
last checkpoint (twice the steps) under own n = 1 (the registered budget claim).

The claims registered before folds 4-10 were evaluated (``results/preregistered/ten_folds.json``) are decided by
``registered_claims`` over every fold given, again over folds 4-10 alone, and with the second BC seed; the
earlier claims (found on folds 1-3 before the registration) are reported apart, as exploratory.

Every condition runs on the protocol's seeds (1000 + i), so conditions and policies pair episode by episode:
the claims are exact McNemar tests pooled over tasks and sign tests across tasks (``paired``), and their
verdicts follow the one rule written there (p < 0.01). Every stage and evaluation is cached; a rerun evaluates
only the (policy, task, condition) cells not yet done. The folds share one export of the 50 tasks
(``share_export``); ``tools/heldout_lanes.py`` runs the folds in two processes, one per core.

    python -m lerobot_dcrl.experiments.studies.few_shot_heldout --folds='[1,2,3]' --scale=cpu --results=results/few_shot_metaworld

Writes ``<results>.json`` (``rows``, ``claims``, ``summary``, ``derangements``, ``budgets``), ``<results>.md`` and
``<results>.png`` (per-task bars of own n = 1, other n = 3 and none with their intervals; the budget curve).
"""

import json
import shutil
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from lerobot_dcrl.atomic import building, write_text
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.demos.dataset import PROVENANCE_FILE
from lerobot_dcrl.envs.benchmarks import family_derangement
from lerobot_dcrl.evaluation import paired
from lerobot_dcrl.evaluation.paired import RULE, Claim, find_claim, verdict
from lerobot_dcrl.evaluation.protocol import success_interval
from lerobot_dcrl.evaluation.results import Measured, ResultRow, TaskResult
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.scales import ASSUMED_PAPER_BC_STEPS, get_scale
from lerobot_dcrl.experiments.suite import Setting, no_demonstration_policy
from lerobot_dcrl.extras import pyplot
from lerobot_dcrl.lerobot_compat import LEROBOT_VERSION
from lerobot_dcrl.reporting.tables import (
    markdown_table,
    row_errors,
    row_success,
    save_figure,
    success_bars,
    write_result,
)

TEST_CONDITIONS = (("own", 1), ("own", 3), ("other", 3), ("none", 0))
TRAIN_CONDITIONS = (("own", 1), ("other", 1), ("none", 0))
CURVE_CONDITIONS = (("own", 1), ("other", 3))
CURVE_FRACTIONS = (0.25, 0.5, 1.0, 2.0)  # of the scale's BC steps
CURVE_FOLD = 1  # the fold that also gets its training tasks evaluated and the budget curve
SUMMARY_CELLS = [(p, d, n) for p in ("dcrl", "dcbc_mt", "dcbc_mt_seed2000") for d, n in TEST_CONDITIONS] + [
    ("no_demo", "none", 0),
    ("no_demo_bc", "none", 0),
]  # (a column of a result only where its rows are)
POLICY_NAMES = {"dcrl": "DCRL", "dcbc_mt": "DCBC+MT", "no_demo": "no demonstration",
                "no_demo_bc": "no demonstration (BC)", "dcbc_mt_seed2000": "DCBC+MT, BC seed 2000"}  # fmt: skip
NO_DEMONSTRATION = ("no_demo", "no_demo_bc")  # evaluated under none only
SECOND_SEED, SEED_FOLDS = 2000, (1, 2, 3)  # the second BC seed and the folds that get it
BUDGET_FOLDS = (2, 3)  # where the registered budget claim is tested (fold 1's curve is where it was found)
NEW_FOLDS = tuple(range(4, 11))  # the folds no result had seen when the claims were registered
REGISTRATION = Path("results/preregistered/ten_folds.json")
EPISODES = {"smoke": (2, 1), "cpu": (50, 5), "paper": (300, 5)}  # per task: held-out tasks, training tasks
PAPER = {  # supplementary 4.6 and 4.7: Meta-World v1, 10 folds; per-task values only in Figures 3 and 16 (plots)
    "dcrl_own_n1_mean": 0.48,
    "no_demo_mean": 0.45,
    "source": "supplementary 4.6 (DCRL, one demonstration: 48%) and 4.7 (no-demonstration policy: 45%), "
    "Meta-World v1, 10 folds; the per-task values are plotted only (Figures 3 and 16)",
}
TARGET_OWN_MEAN = 0.40
# the unrelated-task control on the held-out tasks: other n = 3 under each of these derangement seeds (three
# partners per task where the fold has them; a seed whose mapping an earlier one already gave reuses its cell)
DERANGEMENT_SEEDS = (0, 1, 2)


@dataclass(frozen=True)
class Cell:
    """One evaluated (fold, split, policy, condition): the protocol's per-task results."""

    fold: int | None  # the Meta-World fold (None: a split of no fold, ML45's: studies.ml45)
    split: str  # "test" | "train"
    policy: str  # "dcbc_mt" | "dcrl" | "no_demo"
    demos: str  # "own" | "other" | "none"
    n: int
    per_task: dict[str, TaskResult]  # task -> the protocol's result (with per-episode outcomes)
    budget: dict
    step: int | None = None  # the budget curve's checkpoint step (None: the policy's final checkpoint)
    derangement: int | None = None  # the derangement seed of an ``other`` cell (None: not an ``other`` cell)


def evaluate_cell(
    s: Setting, policy: str, checkpoint: Path, split: str, demos: str, n: int, name: str, derangement: int = 0
) -> dict:
    """The protocol's per-task results of one cell (cached under ``eval/few_shot_heldout/<name>``); ``other``
    cells under the derangement seed ``derangement`` (seed 0's keep their first directory, ``other_n3``)."""
    tasks = s.test_tasks if split == "test" else s.train_tasks
    test_episodes, train_episodes = EPISODES[s.scale.name]
    episodes = test_episodes if split == "test" else train_episodes
    options = (
        ("--env.demos_of=other", f"--env.demo_derangement_seed={derangement}") if demos == "other" else ()
    )
    suffix = f"_d{derangement}" if demos == "other" and derangement else ""
    out = s.work / "eval" / "few_shot_heldout" / name / split / f"{demos}_n{n}{suffix}"
    budget = stages.EvalBudget(episodes=episodes, batch_size=min(5, episodes))
    results = stages.protocol(s.bench, checkpoint, s.demos() if n else None, tasks, [n], out, budget,
                              *s.scale.env_options, *options, in_process=True)  # fmt: skip
    return results.at(n).per_task


def continued_bc(s: Setting, source: Path, steps: int) -> Path:
    """The dcbc_mt run continued to ``steps`` (the budget curve), in its own directory: a copy of the finished
    run, resumed by ``lerobot-train`` (the learning rate is constant, Table 3, so the copy's checkpoints are
    the curve's first points)."""
    out = s.work / "train" / "dcbc_mt_budget"
    with stages.stage_lock(out):
        _continue_bc(source, out, steps)
    return out


def _continue_bc(source: Path, out: Path, steps: int) -> None:
    if not (out / "done").is_file():
        if not (out / "checkpoints").is_dir():  # copied whole or not at all (a kill leaves no partial copy)
            with building(out) as staging:
                shutil.copytree(source, staging, symlinks=True, ignore=shutil.ignore_patterns("done"))
        config = out / "checkpoints" / "last" / stages.PRETRAINED / "train_config.json"
        train_config = json.loads(config.read_text())
        train_config["steps"], train_config["output_dir"] = steps, str(out)
        write_text(config, json.dumps(train_config, indent=4))
        stages.run([stages.BIN / "lerobot-train", f"--config_path={config}", "--resume=true"],
                   out.with_name(out.name + ".log"))  # fmt: skip
        (out / "done").write_text("")


def curve_steps(steps: int, save_freq: int) -> list[int]:
    """The budget curve's checkpoints: ``CURVE_FRACTIONS`` of the scale's steps, those the run saved (a multiple
    of its ``save_freq``; the ``cpu`` scale saves every quarter, ``smoke`` keeps 1 and 2)."""
    wanted = [round(fraction * steps) for fraction in CURVE_FRACTIONS]
    return [step for step in wanted if step > 0 and step % save_freq == 0]


def same_tasks(first: Setting, s: Setting) -> bool:
    """Whether the two settings export the same tasks (every Meta-World fold's 45 + 5, and ML45's, are the same 50;
    not at ``smoke``, which keeps two of each)."""
    return {*first.train_tasks, *first.test_tasks} == {*s.train_tasks, *s.test_tasks}


def share_export(first: Setting, s: Setting) -> None:
    """Every Meta-World fold exports the same 50 tasks (its 45 training and 5 test tasks) at the same settings:
    fold ``s`` uses ``first``'s export (a link in its work directory) instead of exporting them again; its
    training subset is its own. A scale that keeps fewer tasks (``smoke``) exports each fold's own."""
    ours, theirs = s.work / "data" / "plain", first.work / "data" / "plain"
    if s.work != first.work and same_tasks(first, s) and not (ours.exists() or ours.is_symlink()):
        ours.parent.mkdir(parents=True, exist_ok=True)
        ours.symlink_to(theirs.resolve())


def exported_fold(s: Setting) -> Setting:
    """A fold beside ``s`` (the same work root and scale) whose export of the 50 tasks is complete, to share
    (``share_export``): a run of one fold uses another's export instead of exporting again; ``s`` if none has."""
    for k in range(1, s.bench.n_folds + 1):
        other = setting_for(s.benchmark, k, s.scale.name, s.work.parent, s.device, s.tracking)
        if (other.work / "data" / "plain" / PROVENANCE_FILE).is_file() and same_tasks(other, s):
            return other
    return s


def trained_policies(
    s: Setting, train: Path, bc_budget: dict, policies: tuple[str, ...] = tuple(POLICY_NAMES)
):
    """(policy, checkpoint, budget) of the fold's ``policies``, each trained (cached) when it is reached."""
    if "dcbc_mt" in policies:
        yield "dcbc_mt", s.bc("dcrl_bc", train), bc_budget
    if "dcrl" in policies:
        checkpoint, frames = s.dcrl("dcrl", train)
        yield "dcrl", checkpoint, {**bc_budget, **frames}
    if "no_demo_bc" in policies:
        yield "no_demo_bc", s.bc("no_demonstration_bc", train, "--policy.max_demos=0"), bc_budget
    if "no_demo" in policies:
        checkpoint, frames = no_demonstration_policy(s)
        yield "no_demo", checkpoint, {**bc_budget, **frames}
    if "dcbc_mt_seed2000" in policies and s.fold in SEED_FOLDS:
        yield (
            "dcbc_mt_seed2000",
            s.bc(f"dcrl_bc_seed{SECOND_SEED}", train, f"--seed={SECOND_SEED}"),
            bc_budget,
        )


def fold_cells(s: Setting, curve: bool, policies: tuple[str, ...] = tuple(POLICY_NAMES)) -> list[Cell]:
    """Train (cached) and evaluate (cached) the fold's ``policies`` (all three unless told) under their
    conditions, each policy's evaluations as soon as it is trained (a stopped run has measured the earlier
    policies); ``curve``: also the training tasks and the budget curve. Two processes may share a fold's
    policies (``tools/heldout_lanes.py``): their stages differ."""
    if unknown := sorted(set(policies) - set(POLICY_NAMES)):
        raise ValueError(f"unknown policies {unknown}: the held-out experiment's are {list(POLICY_NAMES)}")
    train = s.train_demos()
    bc_budget = {"bc_steps": s.scale.bc.steps, "bc_batch_size": s.scale.bc.batch_size}
    cells = []
    for policy, checkpoint, budget in trained_policies(s, train, bc_budget, policies):
        for demos, n in TEST_CONDITIONS if policy not in NO_DEMONSTRATION else (("none", 0),):
            if demos != "other":
                per_task = evaluate_cell(s, policy, checkpoint, "test", demos, n, s.cells_name(policy))
                cells.append(Cell(s.fold, "test", policy, demos, n, per_task, budget))
                continue
            evaluated: dict[tuple, dict] = {}  # a mapping already evaluated under an earlier seed: its cell
            for d in DERANGEMENT_SEEDS:
                mapping = tuple(sorted(family_derangement(s.test_tasks, s.bench.task_family, d).items()))
                if mapping not in evaluated:
                    evaluated[mapping] = evaluate_cell(
                        s, policy, checkpoint, "test", demos, n, s.cells_name(policy), d
                    )
                cells.append(
                    Cell(s.fold, "test", policy, demos, n, evaluated[mapping], budget, derangement=d)
                )
    if s.fold in BUDGET_FOLDS and "dcbc_mt" in policies and not curve:
        dcbc_mt = s.bc("dcrl_bc", train)
        steps = 2 * s.scale.bc.steps
        extended = continued_bc(s, dcbc_mt.parent.parent.parent, steps)
        checkpoint = extended / "checkpoints" / f"{steps:06d}" / stages.PRETRAINED
        per_task = evaluate_cell(s, "dcbc_mt", checkpoint, "test", "own", 1, f"dcbc_mt_step{steps}")
        cells.append(
            Cell(s.fold, "test", "dcbc_mt", "own", 1, per_task, {**bc_budget, "bc_steps": steps}, steps)
        )
    if curve:
        dcbc_mt = s.bc("dcrl_bc", train)
        for demos, n in TRAIN_CONDITIONS:
            per_task = evaluate_cell(s, "dcbc_mt", dcbc_mt, "train", demos, n, "dcbc_mt")
            d = 0 if demos == "other" else None
            cells.append(Cell(s.fold, "train", "dcbc_mt", demos, n, per_task, bc_budget, derangement=d))
        steps, every = s.scale.bc.steps, s.scale.bc.save_freq
        extended = continued_bc(s, dcbc_mt.parent.parent.parent, 2 * steps)
        for step in curve_steps(steps, every):
            # the copy's checkpoint at the scale's own budget is dcbc_mt's (the same file): its cells serve
            checkpoint, name = (dcbc_mt, "dcbc_mt") if step == steps else (
                extended / "checkpoints" / f"{step:06d}" / stages.PRETRAINED, f"dcbc_mt_step{step}")  # fmt: skip
            for demos, n in CURVE_CONDITIONS:
                per_task = evaluate_cell(s, "dcbc_mt", checkpoint, "test", demos, n, name)
                d = 0 if demos == "other" else None
                cells.append(
                    Cell(
                        s.fold,
                        "test",
                        "dcbc_mt",
                        demos,
                        n,
                        per_task,
                        {**bc_budget, "bc_steps": step},
                        step,
                        d,
                    )
                )
    return cells


# -- rows, claims and the summary ---------------------------------------------------------------------------
def partners_of(s: Setting, cell: Cell) -> dict[str, str]:
    """The unrelated-task mapping of ``cell``'s split under its derangement seed (seed 0's for a cell that is not
    an ``other`` cell): each task's partner, which the cell's rows name (``rows_of``)."""
    tasks = s.test_tasks if cell.split == "test" else s.train_tasks
    return family_derangement(tasks, s.bench.task_family, cell.derangement or 0)


def rows_of(cell: Cell, derangement: dict[str, str]) -> list[dict]:
    """One row per task of the cell and one ``task: all`` row pooling them; ``derangement``: the mapping of the
    cell's derangement seed (an ``other`` cell's rows name it and each task's partner)."""
    rows = []
    for task, summary in [*cell.per_task.items(), ("all", None)]:
        measured = Measured.pooled(cell.per_task.values() if summary is None else [summary])
        row = {"fold": cell.fold, "split": cell.split, "task": task, "policy": cell.policy, "demos": cell.demos,
               "n": cell.n, **measured.row(), "budget": cell.budget}  # fmt: skip
        if cell.step is not None:
            row["step"] = cell.step
        if cell.derangement is not None:
            row["derangement"] = cell.derangement
        if cell.demos == "other" and task != "all":
            row["demo_task"] = derangement[task]
        if summary is not None and summary.outcomes is not None:
            row["outcomes"] = (
                summary.outcomes.columns
            )  # every episode: seed, success, returns, solved at step 0
        rows.append(row)
    return rows


def distinct(cells: list[Cell]) -> list[Cell]:
    """The cells with distinct evaluations: a derangement seed that gave an earlier seed's mapping shares its
    evaluation, whose episodes are pooled once."""
    seen: set[int] = set()
    return [c for c in cells if not (id(c.per_task) in seen or seen.add(id(c.per_task)))]


def _find(cells: list[Cell], **keys) -> list[Cell]:
    return [c for c in cells if all(getattr(c, k) == v for k, v in keys.items()) and c.step is None]


def paired_claim(claim_id: str, sentence: str, a: list[Cell], b: list[Cell]) -> Claim:
    """ "A beats B" over the cells' tasks (``paired.paired_claim``)."""
    return paired.paired_claim(claim_id, sentence, [c.per_task for c in a], [c.per_task for c in b])


def against_other(policy: str, own1: list[Cell], cells: list[Cell]) -> list[Claim]:
    """ "own n=1 beats other n=3" against each derangement seed's cells (one per fold), and the deciding claim:
    holds when it holds against every derangement, contradicted when it is contradicted against any, unresolved
    otherwise; its task-level sign test compares each task's own n=1 success with its other n=3 success averaged
    over the derangements. Also reported (not deciding): against each task's strongest partner (the derangement
    under which the task's other n=3 success is highest)."""
    test = {"split": "test", "demos": "other", "n": 3}
    seeds = sorted({c.derangement for c in _find(cells, policy=policy, **test)})
    per_seed = [paired_claim(f"{policy}_own1_beats_other3_derangement{d}",
                             f"{policy}: own n=1 beats other n=3, derangement {d} (held out)", own1,
                             _find(cells, policy=policy, derangement=d, **test)) for d in seeds]  # fmt: skip
    if not per_seed:
        return [
            paired_claim(
                f"{policy}_own1_beats_other3", f"{policy}: own n=1 beats other n=3 (held out)", own1, []
            )
        ]
    verdicts = {c.verdict for c in per_seed}
    if "contradicted" in verdicts:
        decided = "contradicted"
    elif len(verdicts) == 1:  # holds against every one (or not measured against any)
        decided = verdicts.pop()
    else:
        decided = "unresolved"
    averaged_rates, own_rates = [], []
    for own in own1:
        others = [c for c in _find(cells, policy=policy, **test) if c.fold == own.fold]
        for task, result in own.per_task.items():
            own_rates.append(result.success.mean)
            averaged_rates.append(float(np.mean([c.per_task[task].success.mean for c in others])))
    across = paired.sign_test(own_rates, averaged_rates)
    combined = Claim(f"{policy}_own1_beats_other3", f"{policy}: own n=1 beats other n=3 (held out)", decided,
                     test=f"exact McNemar against each of the derangements {seeds} (all must hold)",
                     a_ahead=sum(c.a_ahead or 0 for c in per_seed), b_ahead=sum(c.b_ahead or 0 for c in per_seed),
                     p_value=None if any(c.p_value is None for c in per_seed) else max(c.p_value for c in per_seed),
                     tasks=len(own_rates), tasks_a_ahead=across.a_ahead, tasks_b_ahead=across.b_ahead,
                     sign_test_p=across.p_value, sign_test_verdict=across.verdict, details={"derangements": seeds})  # fmt: skip
    strongest = []
    for own in own1:
        others = [c for c in _find(cells, policy=policy, **test) if c.fold == own.fold]
        best = {
            task: max((c.per_task[task] for c in others), key=lambda r: r.success.mean)
            for task in own.per_task
        }
        strongest.append(Cell(own.fold, "test", policy, "other", 3, best, own.budget))
    reported = paired_claim(f"{policy}_own1_beats_other3_strongest_partner", f"{policy}: own n=1 beats other n=3 of "
                            "each task's strongest partner (held out; reported, not deciding)", own1, strongest)  # fmt: skip
    return [combined, *per_seed, reported]


def level_claim(claim_id: str, sentence: str, cells: list[Cell], level: float) -> Claim:
    """ "The pooled success is at least ``level``": a two-sided binomial test against it, the same rule
    (``not measured`` without cells)."""
    from scipy.stats import binomtest

    if not cells:
        return Claim(claim_id, sentence, paired.NOT_MEASURED, test=f"binomial test against {level:.0%}")
    measured = Measured.pooled(t for c in cells for t in c.per_task.values())
    episodes, successes = measured.episodes, measured.successes
    p_value = float(binomtest(successes, episodes, level).pvalue)
    rate = successes / episodes
    return Claim(
        claim_id,
        sentence,
        verdict(p_value, int(np.sign(rate - level))),
        test=f"binomial test against {level:.0%}",
        success=rate,
        episodes=episodes,
        p_value=p_value,
    )


def curve_claim(cells: list[Cell]) -> Claim | None:
    """ "More BC buys more": the budget curve's last checkpoint against the scale's own budget (dcbc_mt's
    checkpoint), own n=1 on the curve fold's held-out tasks, paired; None without a curve."""
    own = {
        c.step: c
        for c in cells
        if c.step is not None and (c.demos, c.n) == ("own", 1) and c.fold == CURVE_FOLD
    }
    budget = next((c.budget["bc_steps"] for c in _find(cells, policy="dcbc_mt")), None)
    if budget not in own or max(own) == budget:
        return None
    top = max(own)
    return paired_claim("dcbc_mt_curve_top_beats_budget",
                        f"dcbc_mt: own n=1 after {top} BC steps beats after {budget} (fold {CURVE_FOLD}, held out)",
                        [own[top]], [own[budget]])  # fmt: skip


def registered(claim_id: str, scope: str, claim: Claim, **extra) -> Claim:
    """``claim`` under its registered id (``REGISTRATION``), with its scope and ``extra`` (policy, deciding)."""
    return replace(claim, id=claim_id, registered=True, details={"scope": scope, **claim.details, **extra})


def not_below(claim_id: str, sentence: str, beats: Claim) -> Claim:
    """ "A is not below B": holds unless "A beats B" is contradicted (not measured when it is)."""
    decided = beats.verdict if beats.verdict in ("contradicted", paired.NOT_MEASURED) else "holds"
    return replace(beats, id=claim_id, sentence=sentence, verdict=decided,
                   test=f"{beats.test} (not below: holds unless A beats B is contradicted)")  # fmt: skip


def registered_claims(cells: list[Cell]) -> list[Claim]:
    """The claims of ``REGISTRATION`` (their ids), decided over the folds evaluated (``folds 1-10`` once all
    are), again over folds 4-10 alone, and the ones involving dcbc_mt again with its second BC seed (folds 1-3);
    a claim whose cells are missing reads ``not measured``."""
    claims = []
    scopes = [("all folds", cells), ("folds 4-10", [c for c in cells if c.fold in NEW_FOLDS])]
    for scope, these in scopes:
        test = {"split": "test"}
        own1 = {p: _find(these, policy=p, demos="own", n=1, **test) for p in ("dcrl", "dcbc_mt")}
        for policy in ("dcrl", "dcbc_mt"):
            combined, *rest = against_other(policy, own1[policy], these)
            strongest = (
                rest[-1] if rest else replace(combined, sentence=f"{policy}: against the strongest partner")
            )
            claims.append(registered("own1_beats_other3_pooled", scope, combined, policy=policy))
            by_task = Claim(f"{policy}_own1_beats_other3_by_task", f"{policy}: own n=1 beats other n=3 task by task (held out)",
                            combined.sign_test_verdict or paired.NOT_MEASURED,
                            test="sign test over the tasks, other n=3 averaged over the derangements",
                            p_value=combined.sign_test_p, tasks=combined.tasks, tasks_a_ahead=combined.tasks_a_ahead,
                            tasks_b_ahead=combined.tasks_b_ahead)  # fmt: skip
            claims.append(registered("own1_beats_other3_by_task", scope, by_task, policy=policy))
            claims.append(registered("own1_beats_other3_pooled:strongest_partner", scope, strongest, policy=policy,
                                     deciding=False))  # fmt: skip
        no_demo = _find(these, policy="no_demo", demos="none", **test)
        claims.append(registered("dcrl_beats_no_demo", scope, paired_claim("dcrl_beats_no_demo",
            "dcrl: own n=1 beats the no-demonstration policy (held out)", own1["dcrl"], no_demo)))  # fmt: skip
        claims.append(registered("dcrl_beats_no_demo:bc", scope, paired_claim("dcrl_beats_no_demo:bc",
            "dcrl: own n=1 beats the no-demonstration BC checkpoint (held out)", own1["dcrl"],
            _find(these, policy="no_demo_bc", demos="none", **test)), deciding=False))  # fmt: skip
        beats = paired_claim("dcrl_beats_dcbc_mt_own1", "dcrl beats dcbc_mt with own n=1 (held out)", own1["dcrl"],
                             own1["dcbc_mt"])  # fmt: skip
        claims.append(registered("dcrl_not_below_dcbc_mt", scope, not_below(
            "dcrl_not_below_dcbc_mt", "dcrl is not below dcbc_mt with own n=1 (held out)", beats)))  # fmt: skip
        for policy in ("dcrl", "dcbc_mt"):
            text = f"{policy}: own n=1 succeeds at least {TARGET_OWN_MEAN:.0%} (held out)"
            level = level_claim("own1_mean_at_least_40", text, own1[policy], TARGET_OWN_MEAN)
            claims.append(registered("own1_mean_at_least_40", scope, level, policy=policy,
                                     deciding=policy == "dcrl"))  # fmt: skip
    steps = {c.step for c in cells if c.step is not None and c.fold in BUDGET_FOLDS}
    top = [c for c in cells if c.fold in BUDGET_FOLDS and c.step is not None and c.step == max(steps, default=None)
           and (c.demos, c.n) == ("own", 1)]  # fmt: skip
    base = [c for c in _find(cells, policy="dcbc_mt", split="test", demos="own", n=1)
            if c.fold in {t.fold for t in top}]  # fmt: skip
    claims.append(registered("bc_2400_beats_1200", "folds 2 and 3", paired_claim("bc_2400_beats_1200",
        "dcbc_mt: own n=1 after twice the BC steps beats after the scale's (folds 2 and 3, held out)",
        sorted(top, key=lambda c: c.fold), sorted(base, key=lambda c: c.fold)) if len(top) == len(BUDGET_FOLDS)
        else Claim("bc_2400_beats_1200", "dcbc_mt: own n=1 after twice the BC steps beats after the scale's",
                   paired.NOT_MEASURED)))  # fmt: skip
    second = [c for c in cells if c.policy == "dcbc_mt_seed2000"]
    if second:  # secondary: dcbc_mt's claims with the second BC seed in its place (folds 1-3)
        swapped = [replace(c, policy="dcbc_mt") for c in second] + [c for c in cells if c.fold in SEED_FOLDS
                                                                    and c.policy not in ("dcbc_mt", "dcbc_mt_seed2000")]  # fmt: skip
        own1 = _find(swapped, policy="dcbc_mt", split="test", demos="own", n=1)
        combined = against_other("dcbc_mt", own1, swapped)[0]
        claims.append(
            registered("own1_beats_other3_pooled", "folds 1-3, BC seed 2000", combined, policy="dcbc_mt")
        )
        claims.append(registered("dcrl_not_below_dcbc_mt", "folds 1-3, BC seed 2000", not_below(
            "dcrl_not_below_dcbc_mt", "dcrl is not below dcbc_mt (seed 2000) with own n=1 (held out)", paired_claim(
                "dcrl_beats_dcbc_mt_seed2000", "dcrl beats dcbc_mt (seed 2000)",
                _find(swapped, policy="dcrl", split="test", demos="own", n=1), own1))))  # fmt: skip
    return claims


def seed_differences(cells: list[Cell]) -> list[dict]:
    """Per fold with both BC seeds: own n=1 success of each and their paired comparison (training variance)."""
    out = []
    for fold in SEED_FOLDS:
        first = _find(cells, policy="dcbc_mt", split="test", demos="own", n=1, fold=fold)
        second = _find(cells, policy="dcbc_mt_seed2000", split="test", demos="own", n=1, fold=fold)
        if first and second:
            a, b = (Measured.pooled(c[0].per_task.values()) for c in (first, second))
            out.append({"fold": fold, "seed_1000": a.success, "seed_2000": b.success, "difference": b.success - a.success,
                        **{k: v for k, v in paired_claim(f"fold{fold}_seed2000_beats_seed1000", f"fold {fold}: seed 2000 beats "
                                                          "seed 1000", second, first).to_json().items()
                           if k in ("a_ahead", "b_ahead", "p_value", "verdict")}})  # fmt: skip
    return out


def claims_and_summary(cells: list[Cell], folds: list[int]) -> tuple[list[Claim], dict]:
    test = {"split": "test"}
    claims = []
    for policy in ("dcrl", "dcbc_mt"):
        own1 = _find(cells, policy=policy, demos="own", n=1, **test)
        none = _find(cells, policy=policy, demos="none", **test)
        claims += against_other(policy, own1, cells)
        claims.append(
            paired_claim(f"{policy}_own1_beats_none", f"{policy}: own n=1 beats none (held out)", own1, none)
        )
        claims.append(level_claim(f"{policy}_own1_at_least_{TARGET_OWN_MEAN * 100:.0f}",
                                  f"{policy}: own n=1 succeeds at least {TARGET_OWN_MEAN:.0%} (held out)", own1,
                                  TARGET_OWN_MEAN))  # fmt: skip
    claims.append(paired_claim("dcrl_beats_dcbc_mt_own1", "dcrl beats dcbc_mt with own n=1 (held out)",
                               _find(cells, policy="dcrl", demos="own", n=1, **test),
                               _find(cells, policy="dcbc_mt", demos="own", n=1, **test)))  # fmt: skip
    if curve := curve_claim(cells):
        claims.append(curve)
    train = _find(cells, split="train", policy="dcbc_mt", demos="own", n=1)
    if train:
        claims.append(paired_claim("dcbc_mt_train_own1_beats_other1", "dcbc_mt: own n=1 beats other n=1 (training tasks)", train,
                                   _find(cells, split="train", policy="dcbc_mt", demos="other", n=1)))  # fmt: skip

    def mean(policy: str, demos: str, n: int) -> float | None:  # None: the policy was not evaluated
        rates = [t.success.mean for c in _find(cells, policy=policy, demos=demos, n=n, **test)
                 for t in c.per_task.values()]  # fmt: skip
        return float(np.mean(rates)) if rates else None

    own_vs_other = find_claim(claims, "dcrl_own1_beats_other3")
    heldout_tasks = len({(c.fold, task) for c in _find(cells, **test) for task in c.per_task})
    summary = {
        "folds": folds, "heldout_tasks": heldout_tasks, "policy": "dcrl",
        "own_n1_mean": mean("dcrl", "own", 1), "other_n3_mean": mean("dcrl", "other", 3),
        "none_mean": mean("dcrl", "none", 0), "no_demo_mean": mean("no_demo", "none", 0),
        "tasks_own_beats_other": own_vs_other.tasks_a_ahead, "p_own_vs_other": own_vs_other.p_value,
        "p_dcrl_vs_dcbc_mt": find_claim(claims, "dcrl_beats_dcbc_mt_own1").p_value,
        "dcbc_mt_own_n1_mean": mean("dcbc_mt", "own", 1), "paper": PAPER,
        "pooled": [{"policy": policy, "demos": demos, "n": n, **Measured.pooled(
                        t for c in distinct(_find(cells, policy=policy, demos=demos, n=n, **test)) for t in c.per_task.values()).row()}
                   for policy, demos, n in SUMMARY_CELLS if _find(cells, policy=policy, demos=demos, n=n, **test)],
    }  # fmt: skip
    return claims, summary


def summary_table(report: dict) -> list[str]:
    """The result in one table (the README's): each policy's success pooled over the held-out tasks of every
    fold, with its 95% interval, and the paired verdicts of own n=1 against other n=3 and against none."""
    summary, claims = report["summary"], [Claim.from_json(c) for c in report["claims"]]
    pooled = {(r["policy"], r["demos"], r["n"]): r for r in map(ResultRow.from_json, summary["pooled"])}

    def verdict_cell(claim_id: str) -> str:
        c = find_claim(claims, claim_id, required=False)
        return "" if c is None else (f"{c.verdict} (p = {c.p_value:.2g}; ahead on {c.tasks_a_ahead}, "
                                     f"behind on {c.tasks_b_ahead} of {c.tasks} tasks)")  # fmt: skip

    columns = [(d, n) for p, d, n in SUMMARY_CELLS if p == "dcrl"]
    table = []
    for policy in POLICY_NAMES:
        found = [pooled.get((policy, d, n)) for d, n in columns]
        if not any(found):
            continue
        floor = max(r.floor for r in found if r)
        table.append([f"{summary['heldout_tasks']} ({folds_text(summary['folds'])})", POLICY_NAMES[policy],
                      f"{floor:.1%}", *(row_success(r) for r in found),
                      verdict_cell(f"{policy}_own1_beats_other3"), verdict_cell(f"{policy}_own1_beats_none")])  # fmt: skip
    return markdown_table(["held-out tasks", "policy", "floor", *(f"{d} n={n}" if n else d for d, n in columns),
                           "own n=1 vs other n=3 (paired)", "own n=1 vs none (paired)"], table)  # fmt: skip


# -- writing ------------------------------------------------------------------------------------------------
def folds_text(folds: list[int]) -> str:
    """``fold 2``, ``folds 1, 2 and 3``."""
    if len(folds) == 1:
        return f"fold {folds[0]}"
    return f"folds {', '.join(map(str, folds[:-1]))} and {folds[-1]}"


def pooled_test_rows(rows: list[dict]) -> list[ResultRow]:
    """The held-out rows of the final checkpoints, with each task's ``other`` rows (one per derangement seed)
    pooled into one over its distinct partners (a partner two seeds share counts once) and each fold's ``all``
    row over those; older results, with one ``other`` row a task, come back as they are."""
    test = [dict(r) for r in rows if r["split"] == "test" and "step" not in r]
    out, partners = [], {}
    for r in test:
        key = (r["fold"], r["task"], r["policy"], r["n"])
        if r["demos"] != "other" or "derangement" not in r:
            out.append(r)
            continue
        if key not in partners:
            out.append(r)  # stands for the pooled row
        partners.setdefault(key, {}).setdefault(r.get("demo_task"), r)

    def pool(row: dict, parts: list[dict]) -> None:
        parts = [ResultRow.from_json(p) for p in parts]
        episodes = sum(p.episodes for p in parts)
        successes = round(sum(p.success * p.episodes for p in parts))
        row.update(episodes=episodes, success=successes / episodes, success_ci95=success_interval(successes, episodes),
                   floor=max(p.floor for p in parts))  # fmt: skip

    for r in out:
        if r["demos"] == "other" and "derangement" in r and r["task"] != "all":
            parts = list(partners[(r["fold"], r["task"], r["policy"], r["n"])].values())
            pool(r, parts)
            r["demo_task"] = ", ".join(p["demo_task"] for p in parts)
    for r in out:
        if r["demos"] == "other" and "derangement" in r and r["task"] == "all":
            pool(r, [t for t in out if t["demos"] == "other" and t["task"] != "all"
                     and (t["fold"], t["policy"], t["n"]) == (r["fold"], r["policy"], r["n"])])  # fmt: skip
    return [ResultRow.from_json(r) for r in out]


def partners_table(rows: list[dict]) -> list[str]:
    """Every held-out task's ``other`` n = 3 success with each derangement seed's partner (the 3-partner
    control); empty for older results (one partner a task)."""
    other = [ResultRow.from_json(r) for r in rows if r["split"] == "test" and r["demos"] == "other"
             and r["task"] != "all" and "step" not in r and "derangement" in r]  # fmt: skip
    seeds = sorted({r["derangement"] for r in other})
    cells: dict[tuple, dict[int, dict]] = {}
    for r in other:
        cells.setdefault((r["fold"], r["task"], r["policy"]), {})[r["derangement"]] = r
    table = [[fold, task, POLICY_NAMES[policy], *(f"{by_seed[d]['demo_task'].removesuffix('-v3')}: "
              f"{by_seed[d].success:.0%}" if d in by_seed else "" for d in seeds)]
             for (fold, task, policy), by_seed in cells.items()]  # fmt: skip
    return (
        markdown_table(["fold", "task", "policy", *(f"partner, derangement {d}" for d in seeds)], table)
        if table
        else []
    )


# the columns of claim_cells in the claims tables
CLAIM_HEADER = (
    "claim",
    "test",
    "A ahead",
    "B ahead",
    "p",
    "verdict",
    "tasks A ahead / B ahead (sign test p, verdict)",
)


def claim_cells(c: Claim) -> list:
    """A claim's cells in the claims tables: a paired claim's episodes ahead and task-level sign test, a level
    claim's success, or ``not measured``."""
    if c.a_ahead is not None:
        tasks = (f"{c.tasks_a_ahead} / {c.tasks_b_ahead} ({c.sign_test_p:.3g}, {c.sign_test_verdict})"
                 if c.sign_test_p is not None else "")  # fmt: skip
        return [c.sentence, c.test, c.a_ahead, c.b_ahead, f"{c.p_value:.3g}", c.verdict, tasks]
    if c.success is not None:
        return [c.sentence, c.test, f"{c.success:.1%} of {c.episodes}", "", f"{c.p_value:.3g}", c.verdict, ""]
    if c.tasks_a_ahead is not None and c.p_value is not None:  # a sign test only
        return [
            c.sentence,
            c.test,
            "",
            "",
            f"{c.p_value:.3g}",
            c.verdict,
            f"{c.tasks_a_ahead} / {c.tasks_b_ahead}",
        ]
    return [c.sentence, c.test or "", "", "", "", c.verdict, ""]


def markdown(report: dict) -> str:
    rows, summary = report["rows"], report["summary"]
    present = {(r["policy"], r["demos"], r["n"]) for r in rows}
    columns = [c for c in SUMMARY_CELLS if c in present]  # every policy under each of its conditions
    lines = [
        "# Few-shot imitation of held-out Meta-World tasks",
        "",
        f"{folds_text(summary['folds']).capitalize()} ({summary['heldout_tasks']} held-out tasks); scale "
        f"`{report['budgets']['scale']}`: BC {report['budgets']['bc']['steps']} x {report['budgets']['bc']['batch_size']} "
        f"({report['budgets']['paper_fraction_bc']:.1%} of the 100k x 256 we assume for the paper), RL "
        f"{report['budgets']['rl']['frames']:,} frames; {report['budgets']['episodes_per_task']} episodes per "
        "held-out task and condition, seeds 1000 + i in every condition (paired). Success with its 95% Wilson "
        "interval; floor: episodes solved at their first step. `other` shows demonstrations of a task of another "
        "family of the fold's held-out split (mapping below).",
        "",
        *summary_table(report),
        "",
        "Per fold and task:",
        "",
    ]
    test_rows = pooled_test_rows(rows)
    tasks = list(dict.fromkeys((r["fold"], r["task"]) for r in test_rows))
    table = []
    for fold, task in tasks:
        found = {
            (r["policy"], r["demos"], r["n"]): r for r in test_rows if (r["fold"], r["task"]) == (fold, task)
        }
        floor = max(r.floor for r in found.values())
        table.append([fold, task, f"{floor:.1%}", *(row_success(found.get(c)) for c in columns)])
    lines += markdown_table(["fold", "task", "floor", *(f"{p} {d} n={n}" for p, d, n in columns)], table)
    if partners := partners_table(rows):
        lines += ["", "The unrelated-task control's partners (other n = 3 under each derangement seed; pooled above over "
                  "the distinct partners):", "", *partners]  # fmt: skip
    header = list(CLAIM_HEADER)
    claims = [Claim.from_json(c) for c in report["claims"]]
    ours, earlier = [c for c in claims if c.registered], [c for c in claims if not c.registered]
    if ours:
        lines += ["", f"Registered claims ([{REGISTRATION}](../{REGISTRATION}), committed before any evaluation of "
                  f"folds 4-10; the project's rule: {RULE}; `deciding: no` rows are reported, not deciding):", ""]  # fmt: skip
        lines += markdown_table(["id", "scope", "deciding", *header],
                                [[c.id, c.details["scope"], "yes" if c.details.get("deciding", True) else "no",
                                  *claim_cells(c)] for c in ours])  # fmt: skip
        lines += ["", "Claims found on folds 1-3 before the registration (exploratory):", ""]
    else:
        lines += ["", f"Claims (the project's rule: {RULE}):", ""]
    lines += markdown_table(header, [claim_cells(c) for c in earlier])
    s = {
        k: ("not measured" if v is None else f"{v:.1%}") if k.endswith("_mean") else v
        for k, v in summary.items()
    }
    lines += ["", f"Mean over the {s['heldout_tasks']} held-out tasks (DCRL): own n=1 {s['own_n1_mean']}, other "
              f"n=3 {s['other_n3_mean']}, none {s['none_mean']}; the no-demonstration policy "
              f"{s['no_demo_mean']}; DCBC+MT own n=1 {s['dcbc_mt_own_n1_mean']}. The paper: "
              f"{PAPER['dcrl_own_n1_mean']:.0%} and {PAPER['no_demo_mean']:.0%} ({PAPER['source']}).", "",
              "The unrelated-task mapping (`other`), per fold: " + "; ".join(
                  f"fold {fold}: " + ", ".join(f"{a} <- {b}" for a, b in m.items())
                  for fold, m in report["derangements"].items())]  # fmt: skip
    curve = [
        ResultRow.from_json(r) for r in rows if "step" in r and r["task"] == "all" and r["fold"] == CURVE_FOLD
    ]
    if curve:
        lines += ["", "Budget curve (fold 1's DCBC+MT, held-out tasks): " + "; ".join(
            f"step {r['step']} {r['demos']} n={r['n']} {row_success(r)}" for r in sorted(curve, key=lambda r: (r["step"], r["demos"])))]  # fmt: skip
    return "\n".join(lines) + "\n"


def figure(report: dict, png: Path) -> Path:
    """Per held-out task, one panel per demonstration-conditioned policy: own n=1 vs other n=3 vs none; and fold
    1's budget curve beside the first."""
    plt = pyplot()
    rows = report["rows"]
    policies = ("dcrl", "dcbc_mt")
    test = [r for r in pooled_test_rows(rows) if r["task"] != "all"]
    folds = {r["task"]: r["fold"] for r in test if r["policy"] in policies}
    tasks = list(folds)
    no_demo = {r["task"]: (r.success, r.success_ci95) for r in test if r["policy"] == "no_demo"}
    curve = sorted(
        (
            ResultRow.from_json(r)
            for r in rows
            if "step" in r and r["task"] == "all" and r["fold"] == CURVE_FOLD
        ),
        key=lambda r: r["step"],
    )
    fig, axes = plt.subplots(len(policies), 2 if curve else 1, figsize=(14 if curve else 10, 4 * len(policies)),
                             squeeze=False, gridspec_kw={"width_ratios": [3, 1] if curve else [1]})  # fmt: skip
    for ax, policy in zip(axes[:, 0], policies, strict=True):
        series = {f"{POLICY_NAMES[policy]} {demos} n={n}": {r["task"]: (r.success, r.success_ci95)
                                                          for r in test if (r["policy"], r["demos"], r["n"]) == (policy, demos, n)}
                  for demos, n in (("own", 1), ("other", 3), ("none", 0))}  # fmt: skip
        if no_demo:  # the paper's comparison: a policy trained without demonstrations (supplementary 4.7)
            series["no-demonstration policy"] = no_demo
        success_bars(ax, tasks, series, [f"{folds[t]}: {t.removesuffix('-v3')}" for t in tasks], rotation=60)
        ax.set(title=f"{POLICY_NAMES[policy]}, held-out tasks (fold: task): own vs unrelated task vs none")
        ax.legend(fontsize=7)
    if curve:
        ax = axes[0][1]
        for demos, n in CURVE_CONDITIONS:
            points = [r for r in curve if (r["demos"], r["n"]) == (demos, n)]
            ax.errorbar([r["step"] for r in points], [r.success for r in points], fmt="-o", capsize=3,
                        yerr=row_errors(points), label=f"DCBC+MT {demos} n={n}")  # fmt: skip
        ax.set(xlabel="BC steps (batch 256)", ylabel="success", ylim=(0, 1), title="fold 1: budget curve")
        ax.legend(fontsize=7)
        for ax in axes[1:, 1]:
            ax.axis("off")
    return save_figure(fig, png, dpi=120)


def write_results(
    settings: list[Setting], results: Path, policies: tuple[str, ...] = tuple(POLICY_NAMES)
) -> dict:
    """Train (cached) and evaluate (cached) every fold's ``policies``, decide the claims (a claim whose cells are
    missing reads "not measured"), write ``<results>.json``, ``.md`` and ``.png``."""
    first = exported_fold(settings[0])
    for s in settings:
        share_export(first, s)
    cells = [cell for s in settings for cell in fold_cells(s, curve=s.fold == CURVE_FOLD, policies=policies)]
    derangements = {s.fold: family_derangement(s.test_tasks, s.bench.task_family, 0) for s in settings}
    if cells and any(c.split == "train" for c in cells):
        s = settings[0]
        derangements[f"{s.fold}-train"] = family_derangement(s.train_tasks, s.bench.task_family, 0)
    rows, by_fold = [], {s.fold: s for s in settings}
    for cell in cells:  # each other cell's rows name its own derangement's partners
        rows += rows_of(cell, partners_of(by_fold[cell.fold], cell))
    claims, summary = claims_and_summary(cells, [s.fold for s in settings])
    claims = [c.to_json() for c in (*registered_claims(cells), *claims)]
    summary["seed_differences"] = seed_differences(cells)
    s = settings[0]
    budgets = {"scale": s.scale.name, "bc": asdict(s.scale.bc), "rl": asdict(s.scale.rl),
               "episodes_per_task": EPISODES[s.scale.name][0], "train_episodes_per_task": EPISODES[s.scale.name][1],
               "paper_fraction_bc": s.bc_samples() / (ASSUMED_PAPER_BC_STEPS * 256)}  # fmt: skip
    report = {"rows": rows, "claims": claims, "summary": summary,
              "derangements": {str(k): v for k, v in derangements.items()}, "budgets": budgets, "lerobot_version": str(LEROBOT_VERSION)}  # fmt: skip
    write_result(results, report, markdown(report), figure)
    return report


@dataclass
class FewShotHeldoutConfig:
    """``python -m lerobot_dcrl.experiments.studies.few_shot_heldout``: run (or resume) the experiment and write its result."""

    # Meta-World folds, as a list: --folds='[1,2,3]' (fold 1 also gets its training tasks and the budget curve).
    folds: list[int] = field(default_factory=lambda: [1, 2, 3])
    # The budgets: smoke, cpu or paper (lerobot_dcrl.experiments.scales).
    scale: str = "cpu"
    # Where the folds' work directories go (those of lerobot-dcrl-experiment run --fold=k: the stages are shared).
    work_root: Path = Path("outputs/experiments")
    # The result's path without its suffix: <results>.json, .md and .png.
    results: Path = Path("results/few_shot_metaworld")
    # The policies trained and evaluated (all by default): e.g. --policies='[dcbc_mt,no_demo_bc]' evaluates the BC
    # policies of folds whose RL stages have not run (their claims read "not measured"; nothing RL is trained).
    policies: list[str] = field(default_factory=lambda: list(POLICY_NAMES))

    def __post_init__(self):
        if unknown := sorted(set(self.policies) - set(POLICY_NAMES)):
            raise ValueError(
                f"unknown policies {unknown}: the held-out experiment's are {list(POLICY_NAMES)}"
            )
        if not self.folds:
            raise ValueError("--folds is empty: give Meta-World folds, e.g. --folds='[1,2,3]'")
        if repeated := sorted({k for k in self.folds if self.folds.count(k) > 1}):
            raise ValueError(f"--folds names fold(s) {repeated} more than once: each fold is evaluated once")
        get_scale(self.scale)  # an unknown scale fails here, in one line


@one_line_errors("few_shot_heldout")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(FewShotHeldoutConfig, argv, "lerobot_dcrl.experiments.studies.few_shot_heldout")
    # the work directories of `lerobot-dcrl-experiment run --fold=k`: their cached stages serve both
    settings = [
        setting_for("metaworld", fold, config.scale, config.work_root, "cpu") for fold in config.folds
    ]
    print(markdown(write_results(settings, config.results, tuple(config.policies))))


if __name__ == "__main__":
    main()
