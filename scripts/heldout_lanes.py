"""The held-out experiment (``lerobot_dcrl.experiments.few_shot_heldout``) on two cores: two processes, each
training and evaluating its share of the folds' cached stages, one export of the 50 tasks for all folds.

    OMP_NUM_THREADS=1 nohup nice python scripts/heldout_lanes.py --lane=A > laneA.log 2>&1 &   # the export, fold 1 (with its curve), fold 3's no-demonstration policy
    OMP_NUM_THREADS=1 nohup nice python scripts/heldout_lanes.py --lane=B > laneB.log 2>&1 &   # waits for the export, then fold 2 and fold 3's DCBC+MT and DCRL

(the two shares take about the same CPU time: fold 1's curve and training-task cells against fold 3's
policies), then ``python -m lerobot_dcrl.experiments.few_shot_heldout --folds='[1,2,3]' --scale=cpu`` writes the
result from the caches. On another machine, ``python -m lerobot_dcrl.experiments.carry --action=restore`` first
(runs/).
"""

import argparse
import time
from pathlib import Path

from lerobot_dcrl.demos.dataset import PROVENANCE_FILE
from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.few_shot_heldout import CURVE_FOLD, POLICY_NAMES, fold_cells, share_export

LAST_FOLD = 3  # its policies are shared between the lanes


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--lane", choices=["A", "B"], required=True)
    parser.add_argument("--scale", default="cpu")
    parser.add_argument("--work_root", type=Path, default=Path("outputs/experiments"))
    args = parser.parse_args()
    settings = {k: setting_for("metaworld", k, args.scale, args.work_root, "cpu") for k in (1, 2, 3)}
    first = settings[CURVE_FOLD]
    if args.lane == "A":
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
