"""Publish a checkpoint of ``demos_matter`` or of ``few_shot_heldout`` under ``pretrained/``: its files, and a model
card that says how it was trained (the budgets and the code recorded in the result) and what it measured (its rows
of the result: demos_matter's splits and conditions, or one fold's held-out tasks).

    python -m lerobot_dcrl.experiments.pretrained --policy.path=outputs/experiments/maze_cpu/train/dcrl/checkpoints/last/pretrained_model \\
        --benchmark=maze --policy.name=dcrl --results=results/demos_matter.json --output_dir=pretrained/dcrl_maze_cpu

and, once a published checkpoint is evaluated again (``demos_matter --checkpoints``), ``--remeasure=true
--policy.name=dcrl --benchmark=maze --output_dir=pretrained/dcrl_maze_cpu`` rewrites its card's Measured section.

The card is the plugin's model card (``lerobot_dcrl.reporting.model_card``) with a ``Measured`` section: one line per
(split, demonstration condition) of the result, with its episodes, 95% interval and floor. An existing
``--output_dir`` is replaced only with ``--overwrite=true``; the new one is built beside it and renamed into place.
"""

import dataclasses
import json
import shutil
from pathlib import Path

from lerobot_dcrl.atomic import building, write_text
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config, required
from lerobot_dcrl.envs.benchmarks import get_benchmark
from lerobot_dcrl.evaluation.results import ResultRow
from lerobot_dcrl.reporting.model_card import CARD_FILE, write_model_card
from lerobot_dcrl.reporting.tables import markdown_table, row_success

POLICIES = {  # demos_matter's policy names: how each was trained
    "dcbc_mt": "DCBC+MT (behaviour cloning with `lerobot-train --policy.type=dcrl`)",
    "dcrl": "DCBC+MT then DCRL (`lerobot-dcrl-rl` from that checkpoint)",
    "no_demo": "the no-demonstration policy (`--policy.max_demos=0`: behaviour cloning then `lerobot-dcrl-rl`)",
    "no_demo_bc": "the no-demonstration policy's behaviour cloning (`--policy.max_demos=0`)",
}
MEASURED_HEADING = "## Measured\n"
SPLITS = {"maze": {"train": "training MAP01-50", "test": "held out MAP51-60"},
          "metaworld": {"train": "fold {fold}'s training tasks", "test": "fold {fold}'s test tasks"}}  # fmt: skip


def _demos(row: dict) -> str:
    unit = "maze" if row["benchmark"] == "maze" else "task"
    return {
        "none": "none",
        "own": f"{row['n']} of the {unit}'s own",
        "other": f"{row['n']} of another {unit}",
    }[row["demos"]]


# Results written before they recorded it were measured on LeRobot 0.6.1, the project's only stack until 2026-12-22.
LEROBOT_OF_OLDER_RESULTS = "0.6.1"


def measured_with(report: dict) -> str:
    """The sentence a card's Measured section ends with: the LeRobot version the result was measured with."""
    return f"Measured with LeRobot {report.get('lerobot_version', LEROBOT_OF_OLDER_RESULTS)}."


def measured_section(rows: list[dict], fold: int | None = None) -> str:
    """The card's ``Measured`` section: success with its 95% interval and the floor, per split and condition."""
    rows = [ResultRow.from_json(r) for r in rows]
    unit = "mazes" if rows[0]["benchmark"] == "maze" else "tasks"
    unrelated = "another maze" if unit == "mazes" else "a task of another family"
    lines = [f"The evaluation protocol (LeRobot's eval loop, seeds 1000 + i, deterministic actions), episodes spread "
             f"evenly over the split's {unit}; floor = episodes solved at their first step, which any policy gets; "
             f"`another` = demonstrations of {unrelated} of the split (a fixed derangement, `--env.demos_of=other`: "
             "the control). From "
             "`results/demos_matter.json`:", ""]  # fmt: skip
    lines += markdown_table(
        [unit, "demonstrations", "episodes", "success [95% CI]", "floor"],
        [[SPLITS[r["benchmark"]][r["split"]].format(fold=fold), _demos(r), r.episodes, row_success(r),
          f"{r.floor:.1%}"] for r in rows],
    )  # fmt: skip
    return "\n".join(lines)


def training_text(
    report: dict, benchmark: str, policy: str, fold: int | None, code: str | None = None,
    checkpoint: Path | None = None,
) -> str:  # fmt: skip
    """How ``policy`` was trained, from the budgets and training curves the result records (and an RL checkpoint's
    PPO settings: ``rl_settings_text``); ``code``: which code trained and evaluated it (default: the result's
    ``measured_with``, or its commit)."""
    budget = report["budgets"][benchmark]
    if "bc" not in budget:
        raise ValueError(f"the result evaluated given {benchmark} checkpoints (--checkpoints): it does not say how "
                         "they were trained; publish from the run that trained them")  # fmt: skip
    bc, rl, paper = budget["bc"], budget["rl"], budget["paper_fraction"]
    fold_text = "" if fold is None else f" fold {fold}"
    tasks = "training maze MAP01-50" if benchmark == "maze" else f"training task of Meta-World{fold_text}"
    text = (f"{POLICIES[policy]} at the `{budget['scale']}` scale (`python -m lerobot_dcrl.experiments.studies.demos_matter "
            f"--scale {budget['scale']}`): {budget['episodes_per_task']} PPO-expert episodes of each "
            f"{tasks} (`lerobot-dcrl-export --benchmark {benchmark}`); behaviour cloning {bc['steps']} steps at batch "
            f"{bc['batch_size']} = {bc['steps'] * bc['batch_size']:,} samples ({paper['bc_samples']:.1%} of the "
            "100k x 256 we assume for the paper, whose Table 3 gives no step count)")  # fmt: skip
    if policy != "dcbc_mt":
        stage = "dcrl" if policy == "dcrl" else "no_demonstration"
        curve = report.get("rl_training", {}).get(benchmark, {}).get(stage)
        frames = curve[-1][0] if curve else rl["frames"]
        text += (f"; then `lerobot-dcrl-rl`, {frames:,} frames ({frames / rl['frames'] * paper['rl_frames']:.2%} of the paper's) in "
                 f"{rl['n_envs']} sub-envs, learning rate {rl['learning_rate']:g}, {rl['value_warmup_updates']} "
                 f"value warm-up updates{rl_settings_text(checkpoint) or ' (`rl_config.json` has every RL setting)'}")  # fmt: skip
    code = code or report.get("measured_with") or f"the plugin of commit `{report['commit'][:7]}`"
    return f"{text}. Code: {code}."


def rl_settings_text(checkpoint: Path | None) -> str:
    """The PPO settings an RL checkpoint was trained with where a recipe may differ from Table 2 (its
    ``rl_config.json``: ``stages.checkpoint_ppo``), as the card's clause; empty for a BC checkpoint."""
    from lerobot_dcrl.experiments.stages import checkpoint_ppo
    from lerobot_dcrl.rl.configuration_rl import TABLE_2, ppo_flags

    ppo = None if checkpoint is None else checkpoint_ppo(checkpoint)
    if ppo is None:
        return ""
    recipe = {name: ppo[name] for name in (*TABLE_2, "normalize_rewards")}
    return f" (its PPO settings where a recipe may differ from Table 2's: `{' '.join(ppo_flags(recipe))}`; `rl_config.json` has every RL setting)"


def _source_and_destination(checkpoint: Path, output_dir: Path, overwrite: bool) -> tuple[Path, Path]:
    """A publisher's checked paths: a dcrl checkpoint to copy, and a destination it may write (an existing one
    only with ``overwrite``)."""
    checkpoint, output_dir = Path(checkpoint), Path(output_dir)
    if not (checkpoint / "config.json").is_file():
        raise FileNotFoundError(f"no dcrl checkpoint at {checkpoint} (config.json is missing)")
    if output_dir.exists() and not overwrite:
        raise FileExistsError(f"{output_dir} exists; pass --overwrite=true to replace it")
    return checkpoint, output_dir


def _copy_checkpoint(checkpoint: Path, staging: Path) -> None:
    """The checkpoint's files into the staging directory, less its old card and its training config."""
    shutil.copytree(checkpoint, staging, ignore=shutil.ignore_patterns(CARD_FILE, "train_config.json"))


def publish(checkpoint: Path, output_dir: Path, report: dict, benchmark: str, policy: str, fold: int | None,
            overwrite: bool = False, code: str | None = None) -> Path:  # fmt: skip
    """Copy ``checkpoint``'s files to ``output_dir`` and write its card there."""
    from lerobot_dcrl.configuration_dcrl import DcrlConfig

    checkpoint, output_dir = _source_and_destination(checkpoint, output_dir, overwrite)
    rows = [r for r in report["rows"] if r["benchmark"] == benchmark and r["policy"] == policy]
    if not rows:
        raise ValueError(f"the result has no rows of {benchmark}/{policy}; run demos_matter for them first")
    config = DcrlConfig.from_pretrained(checkpoint)
    with building(output_dir) as staging:
        _copy_checkpoint(checkpoint, staging)
        write_model_card(staging, config, get_benchmark(benchmark).repo_id,
                         training_text(report, benchmark, policy, fold, code, checkpoint),
                         f"{measured_section(rows, fold)}\n\n{measured_with(report)}",
                         eval_task=None if fold is None else f"fold{fold}", benchmark=benchmark)  # fmt: skip
    return output_dir


def remeasure(output_dir: Path, report: dict, benchmark: str, policy: str, fold: int | None) -> Path:
    """Replace the ``Measured`` section of the card of a checkpoint published at ``output_dir`` with its rows of
    ``report`` (the same checkpoint evaluated again, e.g. by ``demos_matter --checkpoints`` under a new control);
    its files and the rest of its card, how it was trained, are kept."""
    card = Path(output_dir) / CARD_FILE
    if not card.is_file():
        raise FileNotFoundError(f"no published checkpoint at {output_dir} ({CARD_FILE} is missing)")
    rows = [r for r in report["rows"] if r["benchmark"] == benchmark and r["policy"] == policy]
    if not rows:
        raise ValueError(f"the result has no rows of {benchmark}/{policy}; run demos_matter for them first")
    text = card.read_text()
    start = text.find(MEASURED_HEADING)
    if start < 0:
        raise ValueError(f"{card} has no {MEASURED_HEADING.strip()} section to replace")
    end = text.find("\n## ", start + len(MEASURED_HEADING))
    new = (
        f"{text[:start]}{MEASURED_HEADING}\n{measured_section(rows, fold)}\n\n{measured_with(report)}\n"
        f"{text[end:] if end >= 0 else ''}"
    )
    write_text(card, new)  # a reader sees the old card or the new one
    return card


def heldout_measured_section(rows: list[dict], fold: int) -> str:
    """The card's ``Measured`` section from ``few_shot_heldout``'s rows of one fold and policy: per held-out task
    (and all of them pooled) and demonstration condition, success with its 95% interval and the floor."""
    lines = ["The evaluation protocol (LeRobot's eval loop, seeds 1000 + i in every condition, deterministic actions) on "
             f"fold {fold}'s held-out tasks, never trained on; `other` = demonstrations of a task of another family "
             "(`--env.demos_of=other`); floor = episodes solved at their first step. From "
             "`results/few_shot_metaworld.json`:", ""]  # fmt: skip
    rows = sorted(
        map(ResultRow.from_json, rows), key=lambda r: (r["task"] == "all", r["task"], r["demos"], r["n"])
    )
    lines += markdown_table(
        ["task", "demonstrations", "episodes", "success [95% CI]", "floor"],
        [[r["task"], "none" if r["demos"] == "none" else f"{r['n']} of {'its own' if r['demos'] == 'own' else r.get('demo_task', 'another family')}",
          r.episodes, row_success(r), f"{r.floor:.1%}"] for r in rows],
    )  # fmt: skip
    return "\n".join(lines)


def heldout_training_text(
    report: dict, policy: str, fold: int, code: str, checkpoint: Path | None = None
) -> str:
    """How a policy of ``few_shot_heldout`` was trained, from the budgets its result records (and an RL
    checkpoint's PPO settings: ``rl_settings_text``)."""
    budgets = report["budgets"]
    bc, rl = budgets["bc"], budgets["rl"]
    text = (f"{POLICIES[policy]} at the `{budgets['scale']}` scale (`python -m "
            f"lerobot_dcrl.experiments.studies.few_shot_heldout --folds='[{fold}]' --scale={budgets['scale']}`) on fold {fold}'s 45 "
            f"training tasks of Meta-World: behaviour cloning {bc['steps']} steps at batch {bc['batch_size']} "
            f"({budgets['paper_fraction_bc']:.1%} of the 100k x 256 we assume for the paper, whose Table 3 gives no "
            "step count)")  # fmt: skip
    if policy != "dcbc_mt":
        text += f"; then `lerobot-dcrl-rl`, {rl['frames']:,} frames in {rl['n_envs']} sub-envs{rl_settings_text(checkpoint)}"
    return f"{text}. Code: {code}."


def publish_heldout(checkpoint: Path, output_dir: Path, report: dict, policy: str, fold: int, code: str,
                    overwrite: bool = False) -> Path:  # fmt: skip
    """Publish a policy of ``few_shot_heldout`` (one fold's) with a card measured on its held-out tasks."""
    from lerobot_dcrl.configuration_dcrl import DcrlConfig

    checkpoint, output_dir = _source_and_destination(checkpoint, output_dir, overwrite)
    rows = [r for r in report["rows"] if r["fold"] == fold and r["policy"] == policy and r["split"] == "test" and "step" not in r]  # fmt: skip
    if not rows:
        raise ValueError(
            f"the result has no held-out rows of fold {fold}'s {policy}; run few_shot_heldout first"
        )
    config = DcrlConfig.from_pretrained(checkpoint)
    with building(output_dir) as staging:
        _copy_checkpoint(checkpoint, staging)
        write_model_card(staging, config, get_benchmark("metaworld").repo_id,
                         heldout_training_text(report, policy, fold, code, checkpoint),
                         f"{heldout_measured_section(rows, fold)}\n\n{measured_with(report)}",
                         eval_task=f"fold{fold}", benchmark="metaworld")  # fmt: skip
    return output_dir


MAZE_TEST_TASKS = {"paper": "test", "hidden_goal": "test_goals"}  # the example evaluation's --env.task


def maze_measured_section(report: dict, variant: str, policy: str) -> str:
    """The card's ``Measured`` section from ``maze_few_shot``'s rows of one variant and policy: the held-out mazes
    pooled per demonstration condition, beside the baselines on the same seeds, and the training-task cells the
    action selection was chosen on; the claims are left to the result's Markdown."""
    rows = [ResultRow.from_json(r) for r in report["rows"] if r["variant"] == variant and r["task"] == "all"]
    ours = [r for r in rows if r["policy"] == policy]
    if not ours:
        raise ValueError(f"the result has no {variant} rows of {policy}; run maze_few_shot for them first")
    baselines = [r for r in rows if r["action_selection"] == "baseline"]
    lines = ["The evaluation protocol (LeRobot's eval loop, seeds 1000 + i, the same in every condition and baseline) "
             "on the held-out mazes MAP51-60, never trained on; the action selection (`mode` or `sample`, "
             "`--policy.action_selection`, set in this checkpoint's config) was chosen on the training tasks first. "
             "`other` = another maze's demonstrations, `other_goal` = the same maze's next goal's, `none` = no "
             "demonstration; floor = episodes solved at their first step. From `results/maze_few_shot.json`:", ""]  # fmt: skip
    lines += markdown_table(
        ["split", "policy", "demonstrations", "n", "actions", "episodes", "success [95% CI]", "floor"],
        [[r["split"], r["policy"], r["demos"], r["n"], r["action_selection"], r.episodes, row_success(r),
          f"{r.floor:.1%}"] for r in sorted(ours, key=lambda r: (r["split"] != "test", r["demos"], r["n"])) + baselines],
    )  # fmt: skip
    lines += [
        "",
        "The registered claims and their verdicts (the project's rule) are in `results/maze_few_shot.md`.",
    ]
    return "\n".join(lines)


def maze_training_text(
    report: dict, variant: str, policy: str, code: str, checkpoint: Path | None = None
) -> str:
    """How a policy of ``maze_few_shot`` was trained, from the budgets its result records (and an RL checkpoint's
    PPO settings: ``rl_settings_text``)."""
    bc = report["budgets"]["bc"]
    data = {"hidden_goal": "20 planner episodes of each of the 250 training (maze, goal) tasks of MAP01-50 "
                           "(`lerobot-dcrl-export --benchmark maze --expert planner --tasks train_goals`; the goal is "
                           "not in the state: docs/envs.md, the hidden-goal variant)",
            "paper": "the PPO experts' episodes of the training mazes MAP01-50"}[variant]  # fmt: skip
    text = (f"{POLICIES[policy]} on the maze study's `{variant}` variant at the `{report['budgets']['scale']}` scale "
            f"(`python -m lerobot_dcrl.experiments.studies.maze_few_shot --variants='[{variant}]'`): {data}; "
            f"behaviour cloning {bc['steps']} steps at batch {bc['batch_size']} with the egocentric input "
            "(`--policy.state_features=maze_egocentric`: heading as (cos, sin), the goal offset in the agent's frame; "
            "docs/deviations.md)")  # fmt: skip
    if policy not in ("dcbc_mt", "no_demo_bc"):
        text += f"; then `lerobot-dcrl-rl`, {report['budgets']['rl']['frames']:,} frames{rl_settings_text(checkpoint)}"
    return f"{text}. Code: {code}."


def publish_maze(checkpoint: Path, output_dir: Path, report: dict, policy: str, code: str,
                 overwrite: bool = False, variant: str | None = None) -> Path:  # fmt: skip
    """Publish a policy of ``maze_few_shot``'s ``variant`` (needed when the result holds several) with the action
    selection it was measured with and a card of its held-out rows."""
    from lerobot_dcrl.configuration_dcrl import DcrlConfig

    if variant is None and len(report["variants"]) != 1:
        raise ValueError(f"the result holds the variants {report['variants']}: give --variant (one of them)")
    variant = variant or report["variants"][0]
    if variant not in report["variants"]:
        raise ValueError(f"--variant={variant} is not in the result, which holds {report['variants']}")
    checkpoint, output_dir = _source_and_destination(checkpoint, output_dir, overwrite)
    selections = {r["action_selection"] for r in report["rows"]
                  if r["policy"] == policy and r["split"] == "test" and r["variant"] == variant}  # fmt: skip
    if len(selections) != 1:
        raise ValueError(f"the result has no held-out rows of {variant}/{policy} with one action selection")
    measured = maze_measured_section(report, variant, policy)
    config = DcrlConfig.from_pretrained(checkpoint)
    with building(output_dir) as staging:
        _copy_checkpoint(checkpoint, staging)
        saved = json.loads((staging / "config.json").read_text())
        saved["action_selection"] = selections.pop()  # what the card's rows measured
        write_text(staging / "config.json", json.dumps(saved, indent=4) + "\n")
        write_model_card(staging, config, get_benchmark("maze").repo_id, maze_training_text(report, variant, policy, code, checkpoint),
                         f"{measured}\n\n{measured_with(report)}", eval_task=MAZE_TEST_TASKS[variant], benchmark="maze")  # fmt: skip
    return output_dir


@dataclasses.dataclass
class PublishedPolicy:
    # The checkpoint's pretrained_model directory (required).
    path: Path | None = None
    # Its name in the result's rows: dcbc_mt, dcrl or no_demo (required).
    name: str | None = None


@dataclasses.dataclass
class PublishConfig:
    """``python -m lerobot_dcrl.experiments.pretrained``: publish a measured checkpoint with its model card."""

    # --policy.path (the checkpoint) and --policy.name (its name in the result's rows).
    policy: PublishedPolicy = dataclasses.field(default_factory=PublishedPolicy)
    # Its benchmark: maze or metaworld (required).
    benchmark: str | None = None
    # Its Meta-World fold (the card names it).
    fold: int | None = None
    # The result that measured it: demos_matter's, few_shot_heldout's (results/few_shot_metaworld.json) or
    # maze_few_shot's (results/maze_few_shot.json; --benchmark=maze).
    results: Path = Path("results/demos_matter.json")
    # Where to publish it: pretrained/<name> (required).
    output_dir: Path | None = None
    # The maze result's variant the checkpoint belongs to (paper or hidden_goal); needed when the result holds both.
    variant: str | None = None
    # Which code trained and evaluated the checkpoint (default: the result's measured_with or commit).
    code: str | None = None
    # Replace an existing --output_dir.
    overwrite: bool = False
    # Only replace the Measured section of the card at --output_dir with the result's rows (the published
    # checkpoint evaluated again, e.g. by demos_matter --checkpoints); its files and training text are kept.
    remeasure: bool = False

    def __post_init__(self):
        if not self.remeasure:
            required(self.policy.path, "policy.path", "the checkpoint's pretrained_model directory")
        required(self.policy.name, "policy.name", f"its name in the result's rows ({', '.join(POLICIES)})")
        if self.policy.name not in POLICIES:
            raise ValueError(f"--policy.name is one of {', '.join(POLICIES)}, got {self.policy.name!r}")
        get_benchmark(
            required(self.benchmark, "benchmark", "maze or metaworld")
        )  # a one-line error if unknown
        required(self.output_dir, "output_dir", "where to publish it (pretrained/<name>)")


@one_line_errors("lerobot_dcrl.experiments.pretrained")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(PublishConfig, argv, "lerobot_dcrl.experiments.pretrained")
    checkpoint, policy = config.policy.path, config.policy.name
    if not config.results.is_file():
        raise FileNotFoundError(
            f"no result at {config.results}; run lerobot_dcrl.experiments.studies.demos_matter first"
        )
    report = json.loads(config.results.read_text())
    if config.remeasure:
        card = remeasure(config.output_dir, report, config.benchmark, policy, config.fold)
        print(f"wrote the measured rows of {config.results} into {card}")
        return
    if config.variant is not None and "variants" not in report:
        raise ValueError(f"--variant is a maze_few_shot result's; {config.results} is not one")
    if "variants" in report:  # maze_few_shot's: held-out mazes of one variant or several
        if config.benchmark != "maze":
            raise ValueError("a maze_few_shot result is the mazes': give --benchmark=maze")
        code = config.code or f"the code that wrote {config.results}"
        out = publish_maze(
            checkpoint, config.output_dir, report, policy, code, config.overwrite, config.variant
        )
    elif "summary" in report and "derangements" in report:  # few_shot_heldout's: held-out tasks of a fold
        if config.benchmark != "metaworld" or config.fold is None:
            raise ValueError(
                "a few_shot_heldout result is Meta-World's: give --benchmark=metaworld --fold=<k>"
            )
        code = config.code or f"the code that wrote {config.results}"
        out = publish_heldout(
            checkpoint, config.output_dir, report, policy, config.fold, code, config.overwrite
        )
    else:
        out = publish(checkpoint, config.output_dir, report, config.benchmark, policy, config.fold,
                      config.overwrite, config.code)  # fmt: skip
    print(f"published {checkpoint} to {out} with its card")


if __name__ == "__main__":
    main()
