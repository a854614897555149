"""The behaviour-cloning sample's quality check (docs/results.md): does the faster sample learn as much?

Two DCBC+MT checkpoints of Meta-World fold 1, trained for about the same wall time (the ``cpu`` scale's BC
time), one with the old sample (prefix histories, a collection each) and one with the new (whole histories,
4 to an encoded collection), evaluated by the protocol with ONE demonstration of the task's own, on the same
seeds: on the fold's 45 training tasks (``--train_episodes`` a task) and on its 5 held-out tasks
(``--test_episodes`` a task). Each evaluation caches its ``protocol.json`` under ``--work`` and resumes, so the
two checkpoints can be evaluated at different times (``--only old``). With both evaluated, writes
``<out>.json`` and ``<out>.md``: success with its 95% Wilson interval, the floor and the episodes per
checkpoint and split, and the exact McNemar test of new against old on the paired episodes, with its verdict
by the project's rule (``lerobot_dcrl.experiments.paired``).

    python scripts/bc_sampler_quality.py --old pretrained/dcbc_mt_metaworld_fold1_cpu \
        --new outputs/experiments/metaworld_fold1_cpu/train/dcrl_bc/checkpoints/last/pretrained_model \
        --demos outputs/experiments/metaworld_fold1_cpu/data/plain --work outputs/bc_sampler_quality \
        --old_label "..." --new_label "..." --out results/bc_sampler_quality
"""

import argparse
import json
from pathlib import Path

import numpy as np

from lerobot_dcrl.atomic import write_json
from lerobot_dcrl.envs.benchmarks import get_benchmark
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.experiments.paired import mcnemar, paired_outcomes
from lerobot_dcrl.experiments.results import Measured, ProtocolResult, TaskResult
from lerobot_dcrl.experiments.tables import RULE, markdown_table, row_success

SPLITS = {"train": "fold{fold}-train", "test": "fold{fold}"}


def evaluate_arm(arm: str, checkpoint: Path, args, split: str) -> dict:
    bench = get_benchmark("metaworld")
    tasks = bench.resolve_tasks(SPLITS[split].format(fold=args.fold))
    episodes = args.train_episodes if split == "train" else args.test_episodes
    budget = stages.EvalBudget(episodes=episodes, batch_size=5)
    out = args.work / arm / split
    return (
        ProtocolResult.from_json(stages.protocol(bench, checkpoint, args.demos, tasks, [1], out, budget))
        .at(1)
        .per_task
    )


def pooled(per_task: dict[str, TaskResult]) -> dict:
    return Measured.pooled(per_task.values()).row()


def compare(old: dict, new: dict) -> dict:
    """New against old on the episodes of the same (task, seed), pooled over tasks."""
    pairs = [paired_outcomes(new[t].outcomes, old[t].outcomes) for t in sorted(new)]
    test = mcnemar(np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs]))
    return {"claim": "the new sample beats the old", "test": test.test, "new_ahead": test.a_ahead,
            "old_ahead": test.b_ahead, "p_value": test.p_value, "verdict": test.verdict}  # fmt: skip


def markdown(result: dict) -> str:
    lines = [
        "# The behaviour-cloning sample's quality check (Meta-World fold 1, DCBC+MT, one demonstration of the task's own)",
        "",
        f"old: {result['labels']['old']}",
        f"new: {result['labels']['new']}",
        "",
        *markdown_table(["split", "sample", "episodes", "floor", "success [95% CI]"],
                        [[split, arm, row["episodes"], f"{row['floor']:.1%}", row_success(row)]
                         for split, rows in result["rows"].items() for arm, row in rows.items()]),
        "",
        *markdown_table(["split", "claim", "test", "new ahead", "old ahead", "p", "verdict"],
                        [[split, c["claim"], c["test"], c["new_ahead"], c["old_ahead"], f"{c['p_value']:.3g}", c["verdict"]]
                         for split, c in result["claims"].items()]),
        "",
        f"Verdicts follow the project's rule: {RULE}.",
    ]  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--old", type=Path, required=True, help="the old sample's checkpoint")
    parser.add_argument("--new", type=Path, required=True, help="the new sample's checkpoint")
    parser.add_argument("--demos", type=Path, required=True, help="demonstrations of fold 1's 50 tasks")
    parser.add_argument("--work", type=Path, required=True, help="where each evaluation caches its results")
    parser.add_argument("--fold", type=int, default=1)
    parser.add_argument("--train_episodes", type=int, default=5)
    parser.add_argument("--test_episodes", type=int, default=50)
    parser.add_argument("--only", choices=("old", "new"), default=None, help="evaluate one checkpoint only")
    parser.add_argument("--old_label", default="old sample")
    parser.add_argument("--new_label", default="new sample")
    parser.add_argument("--out", type=Path, default=Path("results/bc_sampler_quality"))
    args = parser.parse_args()
    arms = {"old": args.old, "new": args.new}
    if args.only:
        arms = {args.only: arms[args.only]}
    per_task = {
        arm: {split: evaluate_arm(arm, path, args, split) for split in SPLITS} for arm, path in arms.items()
    }
    if args.only:
        print(json.dumps({split: pooled(tasks) for split, tasks in per_task[args.only].items()}, indent=1))
        return
    result = {
        "labels": {"old": args.old_label, "new": args.new_label},
        "checkpoints": {arm: str(path) for arm, path in arms.items()},
        "rows": {split: {arm: pooled(per_task[arm][split]) for arm in arms} for split in SPLITS},
        "claims": {split: compare(per_task["old"][split], per_task["new"][split]) for split in SPLITS},
        # per task: what a re-measurement of one task is checked against (tests/test_cli_end_to_end.py)
        "per_task": {split: {arm: {task: {"episodes": t.episodes, "successes": t.successes}
                                   for task, t in per_task[arm][split].items()} for arm in arms}
                     for split in SPLITS},
    }  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out.with_suffix(".json"), result)
    args.out.with_suffix(".md").write_text(markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
