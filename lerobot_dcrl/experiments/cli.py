"""``lerobot-dcrl-experiment``: run the paper's experiments at a scale, and write their report.

    lerobot-dcrl-experiment run few_shot --benchmark metaworld --fold 3 --scale cpu
    lerobot-dcrl-experiment run all --benchmark maze --scale smoke
    lerobot-dcrl-experiment report --work_dir outputs/experiments/metaworld_fold3_cpu outputs/experiments/maze_cpu \
        --out reports/cpu

``run`` works in ``<work-root>/<benchmark>[_fold<k>]_<scale>`` (default work root ``outputs/experiments``);
every stage there is cached, so rerunning the same command resumes a killed run and reruns nothing done.
Experiments: few_shot, finetuning, n_train_tasks, suboptimal, domain_shift, dropout, no_demonstration,
no_history, state_only (``all``: every one the benchmark has, few-shot first).
"""

import argparse
from pathlib import Path

from tqdm import tqdm

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.experiments.scales import SCALES, get_scale
from lerobot_dcrl.experiments.suite import (
    EXPERIMENTS,
    METAWORLD_ONLY,
    Setting,
    check_experiment,
    run_experiment,
)

N_FOLDS = 10


def setting_for(
    benchmark: str, fold: int | None, scale: str, work_root: Path, device: str, wandb: tuple[str, ...] = ()
) -> Setting:
    if benchmark == "metaworld":
        if fold is None or not 1 <= fold <= N_FOLDS:
            raise ValueError(f"Meta-World experiments need --fold 1..{N_FOLDS}, got {fold}")
    elif fold is not None:
        raise ValueError("--fold is for Meta-World; the mazes have one split (MAP01-50 / MAP51-60)")
    name = f"{benchmark}{'' if fold is None else f'_fold{fold}'}_{scale}"
    return Setting(benchmark, fold, get_scale(scale), work_root / name, device, wandb)


def experiments_for(name: str, benchmark: str) -> list[str]:
    if name != "all":
        return [name]
    return [e for e in EXPERIMENTS if benchmark == "metaworld" or e not in METAWORLD_ONLY]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="lerobot-dcrl-experiment", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("run", help="run (or resume) experiments")
    run.add_argument(
        "experiment", choices=[*EXPERIMENTS, "all"], help="the experiment (all: every one the benchmark has)"
    )
    run.add_argument("--benchmark", choices=["metaworld", "maze"], default="metaworld", help="the benchmark")
    run.add_argument(
        "--fold", type=int, default=None, help="Meta-World fold 1..10 (its 5 tasks are the test set)"
    )
    run.add_argument(
        "--scale",
        choices=sorted(SCALES),
        default="smoke",
        help="the budgets (lerobot_dcrl.experiments.scales)",
    )
    run.add_argument("--work_root", type=Path, default=Path("outputs/experiments"),
                     help="where each setting's work directory (datasets, checkpoints, results) goes")  # fmt: skip
    run.add_argument("--device", default="cpu", help="torch device of the behaviour-cloning stages")
    run.add_argument(
        "--wandb.*", dest="_wandb_help", default=None, metavar="VALUE",
        help="W&B flags passed to every training stage (lerobot-train, lerobot-dcrl-rl), e.g. --wandb.enable=true "
        "--wandb.project=dcrl (default: W&B off)",
    )  # fmt: skip
    report = commands.add_parser("report", help="write the Markdown report with its figures")
    report.add_argument("--work_dir", type=Path, nargs="+", required=True, help="settings' work directories")
    report.add_argument(
        "--out", type=Path, required=True, help="the report's directory (report.md and its PNGs)"
    )
    report.add_argument("--demos_matter", type=Path, default=None,
                        help="demos_matter's Markdown result to link from the report (e.g. results/demos_matter.md)")  # fmt: skip
    return parser


@one_line_errors("lerobot-dcrl-experiment")
def main(argv: list[str] | None = None) -> None:
    args, extra = build_parser().parse_known_args(argv)
    wandb = tuple(a for a in extra if a.startswith("--wandb."))
    if len(wandb) != len(extra) or (wandb and args.command != "run"):
        raise ValueError(
            f"unrecognized arguments: {' '.join(a for a in extra if a not in wandb or args.command != 'run')}"
        )
    if args.command == "report":
        from lerobot_dcrl.experiments.report import write_report

        if args.demos_matter is not None and not args.demos_matter.is_file():
            raise FileNotFoundError(f"no demos_matter result at {args.demos_matter}")
        print(f"wrote {write_report(args.work_dir, args.out, args.demos_matter)}")
        return
    setting = setting_for(args.benchmark, args.fold, args.scale, args.work_root, args.device, wandb)
    names = experiments_for(args.experiment, args.benchmark)
    for name in names:  # refused before the bar is drawn: a bad one prints its one line alone
        check_experiment(name, setting)
    with tqdm(names, desc=f"[{setting.label}] experiments", unit="experiment") as bar:
        for name in bar:  # below it: the running stage (its name, log and own progress bar)
            bar.set_postfix_str(name)
            tqdm.write(f"[{setting.label}] {name}: wrote {run_experiment(name, setting)}")


if __name__ == "__main__":
    main()
