"""Behaviour-cloning throughput of dcrl under the real lerobot-train: the new sample against the old one, and the
packed layout against the padded one.

Runs ``lerobot-train --policy.type=dcrl`` at batch 256 (the paper's) three times on the same dataset:
- ``new``: the defaults (whole-demonstration histories, ``histories_per_collection`` histories of a task per
  encoded collection, the packed layout);
- ``padded``: the same samples in the padded reference layout (``--policy.batch_layout=padded``);
- ``old``: the earlier sample, kept as the reference (``--policy.bc_history=prefix
  --policy.histories_per_collection=1``: the episode up to the drawn frame, a collection per history), packed.
It reads lerobot-train's own log (samples/s averaged over the last half of the steps). A sample is one
history; its supervised steps (one loss each) are its history's steps, so supervised steps/s = samples/s x
the mean history length of that run's sample (from batches drawn by the policy's own sampler). The dataset is
the committed PPO experts' episodes of all 45 training tasks of fold 1 (``--episodes`` per task, exported to
a scratch directory unless ``--dataset.root`` is given).

Also, on the drawn batches:
- the share of computed steps that are real: padded, the real demonstration and history steps over the
  positions of the padded arrays (B x max_demos x T_max and B x t_max); packed, the real steps over the
  attention query slots of its buckets (the only padded computation it keeps);
- the encoded demonstration steps per supervised step (what sharing a collection saves);
- the network's matmul FLOPs on the real steps (forward x 3 for forward + backward), divided by the new
  step time: the achieved model FLOP/s, against a ``torch.matmul`` of the feed-forward's shape measured here
  on the same threads.

    .venv/bin/python benchmarks/bc_throughput.py [--dataset.root DATASET] [--steps 6] [--batch_size 256]

Last line: ``bc supervised steps/s new/old X.XX (same run); encoded demo steps per supervised step new A.A old
B.B``.
"""

import os
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from model_flops import matmul_flops_per_s, network_flops

from datasets_build.export import DEFAULT_REPO_ID, ExportSettings, export_dataset
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import DatasetRootFlags, parse_config
from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.demos.training import TrainingBatch, sample_training_batch, uniform_frames
from lerobot_dcrl.envs.metaworld_tasks import PAPER_STATE_INDICES, fold_train_tasks
from lerobot_dcrl.lerobot_compat import tracking_off_flags
from lerobot_dcrl.network.ragged import PackedLayout

BIN = Path(sys.executable).parent
# run name -> lerobot-train policy flags
RUNS = {
    "new": (),
    "padded": ("--policy.batch_layout=padded",),
    "old": ("--policy.bc_history=prefix", "--policy.histories_per_collection=1"),
}


def last_log_values(log: str) -> dict[str, float]:
    lines = [line for line in log.splitlines() if "updt_s:" in line]
    if not lines:
        raise RuntimeError("lerobot-train printed no training log line:\n" + log[-3000:])
    pairs = re.findall(r"([\w/]+):([0-9.eE+-]+[KM]?)", lines[-1])
    scale = {"K": 1e3, "M": 1e6}
    return {k: float(v[:-1]) * scale[v[-1]] if v[-1] in scale else float(v) for k, v in pairs}


def train_log(root: Path, run: str, steps: int, batch_size: int, scratch: Path) -> dict[str, float]:
    command = [
        BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu", *RUNS[run],
        f"--dataset.repo_id={DEFAULT_REPO_ID}", f"--dataset.root={root}", f"--steps={steps}",
        f"--batch_size={batch_size}", "--num_workers=0", "--env_eval_freq=0", *tracking_off_flags(),
        "--save_checkpoint=false", f"--log_freq={steps // 2}", f"--output_dir={scratch / run}",
    ]  # fmt: skip
    result = subprocess.run(
        command, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}
    )
    return last_log_values(result.stdout + result.stderr)


def draw_batches(bank: DemonstrationBank, batch_size: int, count: int, run: str) -> list[TrainingBatch]:
    """Batches as lerobot-train draws them for ``run``: frames uniform over the dataset, then the policy's
    sampler with that run's settings."""
    rng = np.random.default_rng(0)
    config = DcrlConfig()
    old = run == "old"
    return [
        sample_training_batch(
            bank, episodes, config.max_demos, rng, 1 if old else config.histories_per_collection,
            frames if old else None,
        )
        for episodes, frames in (uniform_frames(bank, batch_size, rng) for _ in range(count))
    ]  # fmt: skip


def real_step_shares(batch: TrainingBatch) -> dict[str, float]:
    padded = batch.padded()
    real = len(batch.demo_steps) + len(batch.history)
    positions = padded.demos.shape[0] * np.prod(padded.demos.shape[1:3]) + np.prod(padded.history.shape[:2])
    layout = PackedLayout.build(
        torch.from_numpy(batch.demo_lengths), torch.from_numpy(batch.history_lengths),
        history_collection=torch.from_numpy(batch.collection_of_history),
    )  # fmt: skip
    return {"padded": real / positions, "packed": layout.real_step_share()}


@dataclass
class BCThroughputConfig:
    """``python benchmarks/bc_throughput.py``: dcrl's BC throughput under lerobot-train, new/old sample, packed/padded."""

    # The dataset lerobot-train trains on (--dataset.root).
    dataset: DatasetRootFlags = field(default_factory=DatasetRootFlags)
    # Episodes per task when exporting (without --dataset.root).
    episodes: int = 10
    # lerobot-train steps of each run; samples/s is averaged over the last half of them.
    steps: int = 6
    # lerobot-train's batch size (the paper's 256).
    batch_size: int = 256

    def __post_init__(self):
        if self.steps < 2:
            raise ValueError(f"--steps must be >= 2 (the figures average the last half), got {self.steps}")
        if self.episodes < 1 or self.batch_size < 1:
            raise ValueError(
                f"--episodes and --batch_size must be >= 1, got {self.episodes} and {self.batch_size}"
            )


@one_line_errors("bc_throughput")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(BCThroughputConfig, argv, "benchmarks/bc_throughput.py")
    with tempfile.TemporaryDirectory(prefix="bc_throughput_") as scratch:
        scratch = Path(scratch)
        root = config.dataset.root or export_dataset(
            fold_train_tasks(1), scratch / "dataset", ExportSettings(episodes=config.episodes)
        )
        logs = {run: train_log(root, run, config.steps, config.batch_size, scratch) for run in RUNS}
        bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, root)
    batches, sampling_s = {}, {}
    for run in ("new", "old"):  # the policy's sampler alone, in this process: what a step spends drawing
        start = time.perf_counter()
        batches[run] = draw_batches(bank, config.batch_size, 8, run)
        sampling_s[run] = (time.perf_counter() - start) / 8
    sampling_s["padded"] = sampling_s["new"]
    history = {run: np.mean([len(b.history) / b.size for b in batches[run]]) for run in batches}
    encoded = {
        run: sum(len(b.demo_steps) for b in bs) / sum(len(b.history) for b in bs)
        for run, bs in batches.items()
    }
    shares = {
        "new": np.mean([real_step_shares(b)["packed"] for b in batches["new"]]),
        "padded": np.mean([real_step_shares(b)["padded"] for b in batches["new"]]),
        "old": np.mean([real_step_shares(b)["packed"] for b in batches["old"]]),
    }
    supervised = {run: logs[run]["smp/s"] * history["old" if run == "old" else "new"] for run in RUNS}
    observation_dim = len(PAPER_STATE_INDICES)  # the policy's default input: the paper's 13-dim state
    action_dim = bank.actions.shape[1]
    flops = float(
        np.mean(
            [
                network_flops(b, observation_dim + action_dim, observation_dim, action_dim)
                for b in batches["new"]
            ]
        )
    )
    rows = int(np.mean([len(b.demo_steps) + len(b.history) for b in batches["new"]]))
    peak = matmul_flops_per_s(rows)
    print(
        f"lerobot-train, dcrl, batch {config.batch_size}, CPU ({torch.get_num_threads()} torch threads "
        f"by default, {os.cpu_count()} cores), fold 1's {len(bank.tasks)} training tasks, "
        f"{len(bank.lengths)} PPO-expert episodes (mean {bank.lengths.mean():.0f} steps, max {bank.lengths.max()}); "
        f"average of the last {config.steps // 2} of {config.steps} steps:"
    )
    for run in RUNS:
        v = logs[run]
        print(
            f"  {run:>6}: {v['smp/s']:6.1f} samples/s = {supervised[run]:7.0f} supervised steps/s, update "
            f"{v['updt_s']:.2f} s/step, data {v['data_s']:.3f} s, demonstration sampling {sampling_s[run]:.3f} s; "
            f"real steps {100 * shares[run]:.0f}%"
        )
    step_s = config.batch_size / logs["new"]["smp/s"]
    achieved = flops / step_s
    print(
        f"  model FLOP/s (new, matmuls of the real steps, forward + backward): {achieved / 1e9:.1f} GFLOP/s = "
        f"{achieved / peak:.2f} of torch.matmul of the feed-forward's shape here ({peak / 1e9:.1f} GFLOP/s)"
    )
    print(
        f"bc speed-up {logs['new']['smp/s'] / logs['padded']['smp/s']:.2f} (packed vs padded, same run, same samples)"
    )
    print(
        f"bc supervised steps/s new/old {supervised['new'] / supervised['old']:.2f} (same run); "
        f"encoded demo steps per supervised step new {encoded['new']:.1f} old {encoded['old']:.1f}"
    )


if __name__ == "__main__":
    main()
