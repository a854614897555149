"""``lerobot-dcrl-experiment``: run the paper's experiments at a scale, and write their report.

    lerobot-dcrl-experiment run few_shot --benchmark metaworld --fold 3 --scale cpu
    lerobot-dcrl-experiment run all --benchmark maze --scale smoke
    lerobot-dcrl-experiment report --work_dirs='[outputs/experiments/metaworld_fold3_cpu,outputs/experiments/maze_cpu]' \
        --out reports/cpu

``run`` works in ``<work-root>/<benchmark>[_fold<k>]_<scale>`` (default work root ``outputs/experiments``);
every stage there is cached, so rerunning the same command resumes a killed run and reruns nothing done.
Experiments: few_shot, finetuning, n_train_tasks, suboptimal, domain_shift, dropout, no_demonstration,
no_history, state_only (``all``: every one the benchmark has, few-shot first). Each command's flags are a draccus
config (``RunConfig``, ``ReportConfig``; ``lerobot-dcrl-experiment run --help``).
"""

import dataclasses
from pathlib import Path

from tqdm import tqdm

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config, required, split_command
from lerobot_dcrl.envs.benchmarks import get_benchmark
from lerobot_dcrl.experiments.scales import get_scale
from lerobot_dcrl.experiments.suite import (
    CONTINUOUS_ACTIONS_ONLY,
    EXPERIMENTS,
    Setting,
    check_experiment,
    run_experiment,
)
from lerobot_dcrl.lerobot_compat import TRACKER, TrackingConfig, tracking_config


def setting_for(
    benchmark: str, fold: int | None, scale: str, work_root: Path, device: str, tracking: tuple[str, ...] = ()
) -> Setting:
    get_benchmark(benchmark).split(fold)  # a one-line error for a fold the benchmark does not have
    name = f"{benchmark}{'' if fold is None else f'_fold{fold}'}_{scale}"
    return Setting(benchmark, fold, get_scale(scale), work_root / name, device, tracking)


def experiments_for(name: str, benchmark: str) -> list[str]:
    if name != "all":
        return [name]
    continuous = not get_benchmark(benchmark).discrete_actions
    return [e for e in EXPERIMENTS if continuous or e not in CONTINUOUS_ACTIONS_ONLY]


@dataclasses.dataclass
class RunConfig:
    """``lerobot-dcrl-experiment run <experiment>``: run (or resume) experiments."""

    # The benchmark: metaworld or maze.
    benchmark: str = "metaworld"
    # Meta-World fold 1..10 (its 5 tasks are the test set); the mazes have one split (MAP01-50 / MAP51-60).
    fold: int | None = None
    # The budgets: smoke, cpu or paper (lerobot_dcrl.experiments.scales).
    scale: str = "smoke"
    # Where each setting's work directory (datasets, checkpoints, results) goes.
    work_root: Path = Path("outputs/experiments")
    # Torch device of the behaviour-cloning stages.
    device: str = "cpu"
    # Experiment tracking of every training stage (lerobot-train, lerobot-dcrl-rl), as lerobot-train's: with
    # LeRobot 0.7 --trackio.* (Trackio), with 0.6.1 --wandb.* (W&B); off unless --<tracker>.enable=true.
    if TRACKER == "trackio":
        trackio: TrackingConfig = dataclasses.field(default_factory=lambda: TrackingConfig(enable=False))
    else:
        wandb: TrackingConfig = dataclasses.field(default_factory=lambda: TrackingConfig(enable=False))

    def __post_init__(self):
        if self.benchmark not in ("metaworld", "maze"):
            raise ValueError(f"--benchmark is metaworld or maze, got {self.benchmark!r}")
        get_scale(self.scale)  # an unknown scale fails here, in one line

    def tracking_flags(self) -> tuple[str, ...]:
        """The ``--trackio.*`` (or ``--wandb.*``) flags the training stages get: ``enable``, and the fields set
        away from LeRobot's defaults."""
        default, ours = TrackingConfig(), tracking_config(self)
        flags = []
        for f in dataclasses.fields(TrackingConfig):
            value = getattr(ours, f.name)
            if f.name == "enable" or value != getattr(default, f.name):
                flags.append(
                    f"--{TRACKER}.{f.name}={str(value).lower() if isinstance(value, bool) else value}"
                )
        return tuple(flags)


@dataclasses.dataclass
class ReportConfig:
    """``lerobot-dcrl-experiment report``: write the Markdown report with its figures."""

    # The settings' work directories, as a list: --work_dirs='[outputs/experiments/maze_cpu,...]' (required).
    work_dirs: list[Path] = dataclasses.field(default_factory=list)
    # The report's directory: report.md and its PNGs (required).
    out: Path | None = None
    # demos_matter's Markdown result to link from the report with its paired claims (e.g. results/demos_matter.md).
    demos_matter: Path | None = None
    # The held-out experiment's Markdown result, likewise (e.g. results/few_shot_metaworld.md).
    heldout: Path | None = None
    # Rewrite only the head of the report at --out (its linked results and their claims), keeping its sections:
    # for results measured again once the work directories are gone (--work_dirs is then not needed).
    relink: bool = False


COMMANDS = {"run": RunConfig, "report": ReportConfig}
USAGE = (
    "lerobot-dcrl-experiment run <experiment|all> [--benchmark=...] [--fold=...] [--scale=...] | "
    "lerobot-dcrl-experiment report --work_dirs='[DIR,...]' --out=DIR (--help after a command lists its flags)"
)


@one_line_errors("lerobot-dcrl-experiment")
def main(argv: list[str] | None = None) -> None:
    command, rest = split_command(COMMANDS, USAGE, __doc__, argv)
    if command is None:
        return
    if command == "report":
        config = parse_config(ReportConfig, rest, "lerobot-dcrl-experiment report")
        from lerobot_dcrl.experiments.report import relink_report, write_report

        out = required(config.out, "out", "the report's directory")
        for name, linked in (("demos_matter", config.demos_matter), ("heldout", config.heldout)):
            if linked is not None and not linked.is_file():
                raise FileNotFoundError(f"no {name} result at {linked}")
        if config.relink:
            print(f"wrote {relink_report(out, config.demos_matter, config.heldout)}")
            return
        if not config.work_dirs:
            raise ValueError("--work_dirs is required: the settings' work directories, as '[DIR,...]'")
        print(f"wrote {write_report(config.work_dirs, out, config.demos_matter, config.heldout)}")
        return
    if rest[:1] in (["-h"], ["--help"]):
        parse_config(RunConfig, rest, "lerobot-dcrl-experiment run <experiment>")
    choices = [*EXPERIMENTS, "all"]
    if not rest or rest[0] not in choices:
        raise ValueError(
            f"run needs the experiment first: one of {', '.join(choices)}; got {' '.join(rest[:1]) or 'none'}"
        )
    experiment, rest = rest[0], rest[1:]
    config = parse_config(RunConfig, rest, f"lerobot-dcrl-experiment run {experiment}")
    setting = setting_for(
        config.benchmark, config.fold, config.scale, config.work_root, config.device, config.tracking_flags()
    )
    names = experiments_for(experiment, config.benchmark)
    for name in names:  # refused before the bar is drawn: a bad one prints its one line alone
        check_experiment(name, setting)
    with tqdm(names, desc=f"[{setting.label}] experiments", unit="experiment") as bar:
        for name in bar:  # below it: the running stage (its name, log and own progress bar)
            bar.set_postfix_str(name)
            tqdm.write(f"[{setting.label}] {name}: wrote {run_experiment(name, setting)}")


if __name__ == "__main__":
    main()
