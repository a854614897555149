"""DCBC+MT of Meta-World fold 1 (the few-shot experiment's cached `cpu`-scale checkpoint) on fold 1's 5 held-out
test tasks: with n = 1..5 of each task's own demonstrations (the few-shot experiment's own evaluation, cached
under ``eval/few_shot/dcbc_mt`` so that the experiment reuses it), and the controls, no demonstration and 3 of
another test task's. The cpu scale's 10 episodes a task; ``Setting.evaluate`` (the protocol) throughout.

    HF_HUB_OFFLINE=1 .venv/bin/python scripts/metaworld_fold1_heldout.py   # ~15 min on 2 cores after the BC stage
"""

from pathlib import Path

from lerobot_dcrl.experiments.cli import setting_for
from lerobot_dcrl.experiments.results import ProtocolResult

s = setting_for("metaworld", 1, "cpu", Path("outputs/experiments"), "cpu")
checkpoint = s.bc("dcrl_bc", s.train_demos())  # cached (trains it where it is not)
for name, n_demos, options in (
    ("few_shot/dcbc_mt", None, ()),
    ("heldout_controls/dcbc_mt/none", [0], ()),
    ("heldout_controls/dcbc_mt/other_unrelated", [3], ("--env.demos_of=other",)),
):
    result = ProtocolResult.from_json(s.evaluate(name, checkpoint, s.demos(), n_demos, None, *options))
    for n, at_n in result.per_n.items():
        across = at_n.across_tasks
        low, high = across.success_ci95
        print(f"{name} n={n}: {across.success:.1%} [{low:.1%}, {high:.1%}], {across.episodes} episodes")
