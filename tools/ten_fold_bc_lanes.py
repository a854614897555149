"""The ten-fold experiment's behaviour-cloning stages on two cores (issue "Few-shot imitation over the paper's ten
folds"): two processes, each training its share of the folds' cached BC stages, one export of the 50 tasks for all.

    OMP_NUM_THREADS=1 nohup nice .venv/bin/python tools/ten_fold_bc_lanes.py --lane=A > laneA.log 2>&1 &
    OMP_NUM_THREADS=1 nohup nice .venv/bin/python tools/ten_fold_bc_lanes.py --lane=B > laneB.log 2>&1 &

Nothing here evaluates: the claims of the ten-fold result are registered (``results/preregistered/ten_folds.json``)
before any held-out evaluation of folds 4-10. Each stage is a ``suite.Setting`` stage (cached, resumable, locked),
so a rerun of the same command resumes where a kill left it and trains nothing twice; the RL stages follow once the
RL recipe is fixed. Per fold (``<work_root>/metaworld_fold<k>_<scale>/train/``):

- ``dcrl_bc``: DCBC+MT, the start of DCRL (folds 4-10; folds 1-3 are committed under ``pretrained/``);
- ``no_demonstration_bc``: the no-demonstration policy's BC (``--policy.max_demos=0``), every fold;
- ``dcrl_bc_seed<S>``: DCBC+MT with lerobot-train's ``--seed=S`` (the second training seed; folds 1-3);
- ``dcbc_mt_budget``: ``dcrl_bc`` continued to twice its steps (``few_shot_heldout.continued_bc``; folds 2 and 3,
  the registered budget claim; fold 1's is done).

The lanes take the folds in turn (A: 4, 6, 8, 10, ...; B: 5, 7, 9, ...), each fold's DCBC+MT first, so the two
cores spend about the same time; lane B waits for lane A's export.
"""

import time
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.demos.dataset import PROVENANCE_FILE
from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.studies.few_shot_heldout import continued_bc, share_export

BUDGET = "dcbc_mt_budget"  # the continued run's directory (few_shot_heldout.continued_bc)
SECOND_SEED = 2000  # lerobot-train's default seed is 1000: the committed folds 1-3 checkpoints used it


@dataclass
class LanesConfig:
    # Which lane this process is: A (the export, then its share) or B (waits for the export).
    lane: str = "A"
    # The scale of every stage (smoke for a try-out; cpu is the experiment's).
    scale: str = "cpu"
    # Where each fold's work directory goes.
    work_root: Path = Path("outputs/experiments")
    # The folds whose DCBC+MT (dcrl_bc) and no-demonstration BC this trains, in this order.
    new_folds: list[int] = field(default_factory=lambda: [4, 5, 6, 7, 8, 9, 10])
    # The folds that get the second BC seed of DCBC+MT and the no-demonstration BC (their first DCBC+MT is committed).
    seed_folds: list[int] = field(default_factory=lambda: [1, 2, 3])
    # The folds whose DCBC+MT is continued to twice its steps (the budget claim of results/preregistered/ten_folds.json).
    budget_folds: list[int] = field(default_factory=lambda: [2, 3])

    def __post_init__(self):
        if self.lane not in ("A", "B"):
            raise ValueError(f"--lane is A or B, got {self.lane!r}")
        for name, folds in (("new_folds", self.new_folds), ("seed_folds", self.seed_folds),
                            ("budget_folds", self.budget_folds)):  # fmt: skip
            if len(set(folds)) != len(folds) or not all(1 <= k <= 10 for k in folds):
                raise ValueError(f"--{name} must be distinct folds 1..10, got {folds}")


def jobs(config: LanesConfig) -> list[tuple[int, str, tuple[str, ...]]]:
    """(fold, stage name, lerobot-train options) in the order both lanes share; a lane takes every other one."""
    ordered = [(k, "dcrl_bc", ()) for k in config.new_folds]
    ordered += [(k, "no_demonstration_bc", ("--policy.max_demos=0",)) for k in config.new_folds]
    ordered += [(k, f"dcrl_bc_seed{SECOND_SEED}", (f"--seed={SECOND_SEED}",)) for k in config.seed_folds]
    ordered += [(k, "no_demonstration_bc", ("--policy.max_demos=0",)) for k in config.seed_folds]
    ordered += [(k, BUDGET, ()) for k in config.budget_folds]
    return ordered[0 if config.lane == "A" else 1 :: 2]


@one_line_errors("tools/ten_fold_bc_lanes.py")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(LanesConfig, argv, "tools/ten_fold_bc_lanes.py")
    folds = sorted({*config.new_folds, *config.seed_folds, *config.budget_folds})
    settings = {k: setting_for("metaworld", k, config.scale, config.work_root, "cpu") for k in folds}
    first = settings[folds[0]]
    if config.lane == "A":
        first.demos()  # the export of the 50 tasks (one worker per core), shared by every fold
    else:
        while not (first.work / "data" / "plain" / PROVENANCE_FILE).is_file():
            time.sleep(30)
    for k, name, options in jobs(config):
        s = settings[k]
        share_export(first, s)
        print(time.ctime(), f"fold {k}: {name}", flush=True)
        if name == BUDGET:
            start = s.bc("dcrl_bc", s.train_demos())  # <run>/checkpoints/last/pretrained_model
            continued_bc(s, start.parent.parent.parent, 2 * s.scale.bc.steps)
        else:
            s.bc(name, s.train_demos(), *options)
        print(time.ctime(), f"fold {k}: {name} done", flush=True)


if __name__ == "__main__":
    main()
