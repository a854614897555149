"""Behaviour-cloning throughput of dcrl under the real lerobot-train, and the share of demonstration preparation.

Runs ``lerobot-train --policy.type=dcrl`` at batch 256 (the paper's) on a scripted-expert dataset (exported
to a scratch directory if --root is not given) and reads lerobot-train's own log: samples/s, the update
time per step (forward, backward, optimizer), the data-loading time, and the policy's ``demo_prep_s`` (time
drawing demonstration collections and histories from its bank, inside the forward). Target: demo
preparation < 20% of the step time.

    .venv/bin/python benchmarks/bc_throughput.py [--root DATASET] [--steps 8] [--batch-size 256]
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from datasets_build.export import DEFAULT_REPO_ID, ExportSettings, export_dataset

BIN = Path(sys.executable).parent
TASKS = ["button-press-v3", "drawer-close-v3", "door-close-v3", "window-open-v3"]


def last_log_values(log: str) -> dict[str, float]:
    lines = [line for line in log.splitlines() if "demo_prep_s:" in line]
    if not lines:
        raise RuntimeError("lerobot-train printed no training log line:\n" + log[-3000:])
    pairs = re.findall(r"([\w/]+):([0-9.eE+-]+[KM]?)", lines[-1])
    scale = {"K": 1e3, "M": 1e6}
    return {k: float(v[:-1]) * scale[v[-1]] if v[-1] in scale else float(v) for k, v in pairs}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, default=None)
    parser.add_argument("--steps", type=int, default=8)
    parser.add_argument("--batch-size", type=int, default=256)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bc_throughput_") as scratch:
        root = args.root or export_dataset(TASKS, Path(scratch) / "dataset", ExportSettings(episodes=10))
        command = [
            BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu",
            f"--dataset.repo_id={DEFAULT_REPO_ID}", f"--dataset.root={root}", f"--steps={args.steps}",
            f"--batch_size={args.batch_size}", "--num_workers=0", "--env_eval_freq=0", "--wandb.enable=false",
            "--save_checkpoint=false", f"--log_freq={args.steps // 2}", f"--output_dir={Path(scratch) / 'train'}",
        ]  # fmt: skip
        result = subprocess.run(
            command, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}
        )
        values = last_log_values(result.stdout + result.stderr)
    step_s = values["updt_s"] + values["data_s"]
    print(f"lerobot-train, dcrl, batch {args.batch_size}, CPU, average of the last {args.steps // 2} steps:")
    print(
        f"  {values['smp/s']:.0f} samples/s; step {step_s:.2f} s = update {values['updt_s']:.2f} s + data {values['data_s']:.3f} s"
    )
    print(
        f"  demonstration preparation {values['demo_prep_s']:.3f} s = {100 * values['demo_prep_s'] / step_s:.1f}% of the step (target < 20%)"
    )


if __name__ == "__main__":
    main()
