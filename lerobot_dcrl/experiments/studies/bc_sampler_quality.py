"""The behaviour-cloning sample's quality check (docs/results.md): does the faster sample learn as much?

Two DCBC+MT checkpoints of Meta-World fold 1, trained for about the same wall time (the ``cpu`` scale's BC
time), one with the old sample (prefix histories, a collection each) and one with the new (whole histories,
4 to an encoded collection), evaluated by the protocol with ONE demonstration of the task's own, on the same
seeds: on the fold's 45 training tasks (``--train_episodes`` a task) and on its 5 held-out tasks
(``--test_episodes`` a task). Each evaluation caches its ``protocol.json`` under ``--work`` and resumes, so the
two checkpoints can be evaluated at different times (``--only old``). With both evaluated, writes
``<out>.json`` and ``<out>.md``: success with its 95% Wilson interval, the floor and the episodes per
checkpoint and split, and the exact McNemar test of new against old on the paired episodes, with its verdict
by the project's rule (``lerobot_dcrl.evaluation.paired``).

    python -m lerobot_dcrl.experiments.studies.bc_sampler_quality --old pretrained/dcbc_mt_metaworld_fold1_cpu \
        --new outputs/experiments/metaworld_fold1_cpu/train/dcrl_bc/checkpoints/last/pretrained_model \
        --demos outputs/experiments/metaworld_fold1_cpu/data/plain --work outputs/bc_sampler_quality \
        --old_label "..." --new_label "..." --out results/bc_sampler_quality
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config, required
from lerobot_dcrl.envs.benchmarks import get_benchmark
from lerobot_dcrl.envs.metaworld_tasks import N_FOLDS
from lerobot_dcrl.evaluation.paired import RULE, Claim, mcnemar, paired_outcomes
from lerobot_dcrl.evaluation.results import Measured, ResultRow, TaskResult
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.reporting.tables import markdown_table, row_success, write_result

SPLITS = {"train": "fold{fold}-train", "test": "fold{fold}"}


def evaluate_arm(arm: str, checkpoint: Path, config, split: str) -> dict:
    bench = get_benchmark("metaworld")
    tasks = bench.resolve_tasks(SPLITS[split].format(fold=config.fold))
    episodes = config.train_episodes if split == "train" else config.test_episodes
    budget = stages.EvalBudget(episodes=episodes, batch_size=5)
    out = config.work / arm / split
    return stages.protocol(bench, checkpoint, config.demos, tasks, [1], out, budget).at(1).per_task


def pooled(per_task: dict[str, TaskResult]) -> dict:
    return Measured.pooled(per_task.values()).row()


def compare(old: dict, new: dict, split: str) -> Claim:
    """New against old on the episodes of the same (task, seed) of a split, pooled over tasks (exploratory)."""
    pairs = [paired_outcomes(new[t].outcomes, old[t].outcomes) for t in sorted(new)]
    test = mcnemar(np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs]))
    return Claim(f"new_sample_beats_old_{split}", "the new sample beats the old", test.verdict, test=test.test,
                 a_ahead=test.a_ahead, b_ahead=test.b_ahead, sides=("new", "old"), p_value=test.p_value)  # fmt: skip


def markdown(result: dict) -> str:
    lines = [
        "# The behaviour-cloning sample's quality check (Meta-World fold 1, DCBC+MT, one demonstration of the task's own)",
        "",
        f"old: {result['labels']['old']}",
        f"new: {result['labels']['new']}",
        "",
        *markdown_table(["split", "sample", "episodes", "floor", "success [95% CI]"],
                        [[row["split"], row["sample"], row.episodes, f"{row.floor:.1%}", row_success(row)]
                         for row in map(ResultRow.from_json, result["rows"])]),
        "",
        *markdown_table(["split", "claim", "test", "new ahead", "old ahead", "p", "verdict"],
                        [[split, c.sentence, c.test, c.a_ahead, c.b_ahead, f"{c.p_value:.3g}", c.verdict]
                         for split, c in ((split, Claim.from_json(c)) for split, c in result["claims"].items())]),
        "",
        f"Verdicts follow the project's rule: {RULE}.",
    ]  # fmt: skip
    return "\n".join(lines) + "\n"


@dataclass
class BCSamplerQualityConfig:
    """``python -m lerobot_dcrl.experiments.studies.bc_sampler_quality``: the old and the new BC sample's checkpoints, evaluated and compared."""

    # The old sample's checkpoint (a dcrl pretrained_model directory; required).
    old: Path | None = None
    # The new sample's checkpoint (likewise; required).
    new: Path | None = None
    # The dataset of demonstrations of the fold's 50 tasks (required).
    demos: Path | None = None
    # Where each evaluation caches its protocol.json, and resumes (required).
    work: Path | None = None
    # The Meta-World fold (1..10): its 45 training and 5 held-out tasks.
    fold: int = 1
    # Episodes per training task.
    train_episodes: int = 5
    # Episodes per held-out task.
    test_episodes: int = 50
    # Evaluate one checkpoint only: old or new (its rows are printed, nothing written); unset, both and their comparison.
    only: str | None = None
    # The old checkpoint's label in the result.
    old_label: str = "old sample"
    # The new checkpoint's label in the result.
    new_label: str = "new sample"
    # The result's path without its suffix: <out>.json and <out>.md.
    out: Path = Path("results/bc_sampler_quality")

    def __post_init__(self):
        required(self.old, "old", "the old sample's checkpoint")
        required(self.new, "new", "the new sample's checkpoint")
        required(self.demos, "demos", "the dataset of demonstrations of the fold's 50 tasks")
        required(self.work, "work", "where each evaluation caches its results")
        if self.only not in (None, "old", "new"):
            raise ValueError(f"--only is old or new, got {self.only!r}")
        if not 1 <= self.fold <= N_FOLDS:
            raise ValueError(f"--fold must be 1..{N_FOLDS}, got {self.fold}")
        if self.train_episodes < 1 or self.test_episodes < 1:
            raise ValueError(
                f"--train_episodes and --test_episodes must be >= 1, got {self.train_episodes} and {self.test_episodes}"
            )


@one_line_errors("bc_sampler_quality")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(BCSamplerQualityConfig, argv, "lerobot_dcrl.experiments.studies.bc_sampler_quality")
    arms = {"old": config.old, "new": config.new}
    if config.only:
        arms = {config.only: arms[config.only]}
    per_task = {
        arm: {split: evaluate_arm(arm, path, config, split) for split in SPLITS} for arm, path in arms.items()
    }
    if config.only:
        print(json.dumps({split: pooled(tasks) for split, tasks in per_task[config.only].items()}, indent=1))
        return
    result = {
        "labels": {"old": config.old_label, "new": config.new_label},
        "checkpoints": {arm: str(path) for arm, path in arms.items()},
        "rows": [{"split": split, "sample": arm, **pooled(per_task[arm][split])} for split in SPLITS for arm in arms],
        "claims": {split: compare(per_task["old"][split], per_task["new"][split], split).to_json() for split in SPLITS},
        # per task: what a re-measurement of one task is checked against (tests/test_cli_end_to_end.py)
        "per_task": {split: {arm: {task: {"episodes": t.episodes, "successes": t.successes}
                                   for task, t in per_task[arm][split].items()} for arm in arms}
                     for split in SPLITS},
    }  # fmt: skip
    write_result(config.out, result, markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
