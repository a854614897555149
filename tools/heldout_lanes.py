"""The held-out experiment (``lerobot_dcrl.experiments.studies.few_shot_heldout``) on two cores: two processes, each
training and evaluating its share of the folds' cached stages, one export of the 50 tasks for all folds.

    OMP_NUM_THREADS=1 nohup nice python tools/heldout_lanes.py --lane=A > laneA.log 2>&1 &   # the export, fold 1 (with its curve), fold 3's no-demonstration policy
    OMP_NUM_THREADS=1 nohup nice python tools/heldout_lanes.py --lane=B > laneB.log 2>&1 &   # waits for the export, then fold 2 and fold 3's DCBC+MT and DCRL

(the two shares take about the same CPU time: fold 1's curve and training-task cells against fold 3's
policies), then ``python -m lerobot_dcrl.experiments.studies.few_shot_heldout --folds='[1,2,3]' --scale=cpu`` writes the
result from the caches. On another machine, ``python tools/carry.py --action=restore`` first
(runs/).
"""

import time
from dataclasses import dataclass
from pathlib import Path

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config, required
from lerobot_dcrl.demos.dataset import PROVENANCE_FILE
from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.scales import get_scale
from lerobot_dcrl.experiments.studies.few_shot_heldout import (
    CURVE_FOLD,
    POLICY_NAMES,
    fold_cells,
    share_export,
)

LAST_FOLD = 3  # its policies are shared between the lanes


@dataclass
class HeldoutLanesConfig:
    """``python tools/heldout_lanes.py``: one of the held-out experiment's two lanes (see the module's doc)."""

    # The lane: A (the export, fold 1 with its curve, fold 3's no-demonstration policy) or B (waits for the
    # export, then fold 2 and fold 3's DCBC+MT and DCRL) (required).
    lane: str | None = None
    # The budgets: smoke, cpu or paper (lerobot_dcrl.experiments.scales).
    scale: str = "cpu"
    # The experiments' work root (lerobot-dcrl-experiment run --work_root).
    work_root: Path = Path("outputs/experiments")

    def __post_init__(self):
        if required(self.lane, "lane", "A or B") not in ("A", "B"):
            raise ValueError(f"--lane is A or B, got {self.lane!r}")
        get_scale(self.scale)  # an unknown scale fails here, in one line


@one_line_errors("heldout_lanes")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(HeldoutLanesConfig, argv, "tools/heldout_lanes.py")
    settings = {k: setting_for("metaworld", k, config.scale, config.work_root, "cpu") for k in (1, 2, 3)}
    first = settings[CURVE_FOLD]
    if config.lane == "A":
        first.demos()  # the export of the 50 tasks, in one worker per core
        shares = [(CURVE_FOLD, tuple(POLICY_NAMES)), (LAST_FOLD, ("no_demo",))]
    else:
        while not (first.work / "data" / "plain" / PROVENANCE_FILE).is_file():
            time.sleep(30)
        shares = [(2, tuple(POLICY_NAMES)), (LAST_FOLD, ("dcbc_mt", "dcrl"))]
    for k, policies in shares:
        share_export(first, settings[k])
        print(time.ctime(), f"fold {k}: {', '.join(policies)}", flush=True)
        fold_cells(settings[k], curve=k == CURVE_FOLD, policies=policies)
        print(time.ctime(), f"fold {k} done: {', '.join(policies)}", flush=True)


if __name__ == "__main__":
    main()
