"""Behaviour-cloning throughput of dcrl under the real lerobot-train: the packed layout against the padded one.

Runs ``lerobot-train --policy.type=dcrl`` at batch 256 (the paper's) twice on the same dataset, once with
``--policy.batch_layout=packed`` (the default) and once with ``--policy.batch_layout=padded`` (the reference),
and reads lerobot-train's own log (samples/s averaged over the last half of the steps). The dataset is the
committed PPO experts' episodes of all 45 training tasks of fold 1 (``--episodes`` per task, exported to a
scratch directory unless ``--dataset.root`` is given).

Also, on batches drawn by the policy's own sampler from the same dataset:
- the share of computed steps that are real: padded, the real demonstration and history steps over the
  positions of the padded arrays (B x max_demos x T_max and B x t_max); packed, the real steps over the
  attention query slots of its buckets (the only padded computation it keeps; its position-wise layers
  compute exactly the real steps);
- the network's matmul FLOPs on the real steps (forward x 3 for forward + backward), divided by the packed
  step time: the achieved model FLOP/s, against a ``torch.matmul`` of the feed-forward's shape measured here
  on the same threads.

    .venv/bin/python benchmarks/bc_throughput.py [--dataset.root DATASET] [--steps 6] [--batch_size 256]

Last line: ``bc speed-up X.XX (new vs padded, same run); real steps new NN% padded NN%``.
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from datasets_build.export import DEFAULT_REPO_ID, ExportSettings, export_dataset
from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.demos.training import TrainingBatch, sample_training_batch, uniform_frames
from lerobot_dcrl.envs.metaworld_tasks import PAPER_STATE_INDICES, fold_train_tasks
from lerobot_dcrl.network.ragged import PackedLayout

BIN = Path(sys.executable).parent
LAYOUTS = ("packed", "padded")


def last_log_values(log: str) -> dict[str, float]:
    lines = [line for line in log.splitlines() if "demo_prep_s:" in line]
    if not lines:
        raise RuntimeError("lerobot-train printed no training log line:\n" + log[-3000:])
    pairs = re.findall(r"([\w/]+):([0-9.eE+-]+[KM]?)", lines[-1])
    scale = {"K": 1e3, "M": 1e6}
    return {k: float(v[:-1]) * scale[v[-1]] if v[-1] in scale else float(v) for k, v in pairs}


def train_log(root: Path, layout: str, steps: int, batch_size: int, scratch: Path) -> dict[str, float]:
    command = [
        BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu", f"--policy.batch_layout={layout}",
        f"--dataset.repo_id={DEFAULT_REPO_ID}", f"--dataset.root={root}", f"--steps={steps}",
        f"--batch_size={batch_size}", "--num_workers=0", "--env_eval_freq=0", "--wandb.enable=false",
        "--save_checkpoint=false", f"--log_freq={steps // 2}", f"--output_dir={scratch / layout}",
    ]  # fmt: skip
    result = subprocess.run(
        command, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1"}
    )
    return last_log_values(result.stdout + result.stderr)


def draw_batches(bank: DemonstrationBank, batch_size: int, count: int) -> list[TrainingBatch]:
    """Batches as lerobot-train draws them: frames uniform over the dataset, then the policy's sampler."""
    rng = np.random.default_rng(0)
    return [
        sample_training_batch(bank, *uniform_frames(bank, batch_size, rng), DcrlConfig.max_demos, rng)
        for _ in range(count)
    ]


def real_step_shares(batch: TrainingBatch) -> dict[str, float]:
    padded = batch.padded()
    real = len(batch.demo_steps) + len(batch.history)
    positions = padded.demos.shape[0] * np.prod(padded.demos.shape[1:3]) + np.prod(padded.history.shape[:2])
    layout = PackedLayout.build(torch.from_numpy(batch.demo_lengths), torch.from_numpy(batch.history_lengths))
    return {"padded": real / positions, "packed": layout.real_step_share()}


def network_flops(batch: TrainingBatch, demo_dim: int, observation_dim: int, action_dim: int) -> float:
    """Matmul FLOPs of one BC step (forward + backward = 3 x forward) on the batch's real steps, with the
    paper's network (Table 1): 2 temporal + 2 cross-demonstration encoder layers, 2 decoder layers."""
    cfg = DcrlConfig()
    h, f = cfg.hidden_dim, cfg.feedforward_dim
    lengths = batch.demo_lengths
    n_demo_steps, n_history = int(lengths.sum()), int(batch.history_lengths.sum())
    per_layer = 4 * 2 * h * h + 2 * 2 * h * f  # q, k, v, out projections and the feed-forward, per step
    temporal_keys = float((lengths.astype(np.float64) ** 2).sum())  # each step attends its demonstration
    steps = np.arange(lengths.max())
    present = (steps < lengths[..., None]).sum(1)  # (B, T): demonstrations present at each time
    cross_keys = float((present.astype(np.float64) ** 2).sum())
    history = batch.history_lengths.astype(np.float64)
    self_keys = float((history * (history + 1) / 2).sum())
    memory_keys = float((history * lengths.sum(1)).sum())
    encoder = 2 * (n_demo_steps * per_layer + 2 * 2 * temporal_keys * h)
    encoder += 2 * (n_demo_steps * per_layer + 2 * 2 * cross_keys * h)
    decoder = cfg.n_decoder_layers * (
        n_history * (per_layer + 2 * 2 * h * h)  # self-attention block, cross-attention q and out
        + n_demo_steps * 2 * 2 * h * h  # cross-attention keys and values of the demonstrations
        + 2 * 2 * (self_keys + memory_keys) * h
    )
    embeddings = 2 * h * (n_demo_steps * demo_dim + n_history * observation_dim)
    head = n_history * 2 * (h * 64 + 64 * 64 + 64 * action_dim)
    return 3.0 * (encoder + decoder + embeddings + head)


def matmul_flops_per_s(rows: int) -> float:
    """FLOP/s of the feed-forward's two matmuls, (rows, 64) @ (64, 512) and (rows, 512) @ (512, 64)."""
    cfg = DcrlConfig()
    a, b = torch.randn(rows, cfg.hidden_dim), torch.randn(cfg.hidden_dim, cfg.feedforward_dim)
    c, d = torch.randn(rows, cfg.feedforward_dim), b.T.contiguous()
    for _ in range(2):
        a @ b, c @ d
    start = time.perf_counter()
    for _ in range(5):
        a @ b, c @ d
    return 5 * 2 * 2 * rows * cfg.hidden_dim * cfg.feedforward_dim / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--dataset.root", dest="root", type=Path, default=None, help="a dataset of fold 1's training tasks"
    )
    parser.add_argument("--episodes", type=int, default=10, help="episodes per task when exporting")
    parser.add_argument("--steps", type=int, default=6)
    parser.add_argument("--batch_size", type=int, default=256)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bc_throughput_") as scratch:
        scratch = Path(scratch)
        root = args.root or export_dataset(
            fold_train_tasks(1), scratch / "dataset", ExportSettings(episodes=args.episodes)
        )
        logs = {layout: train_log(root, layout, args.steps, args.batch_size, scratch) for layout in LAYOUTS}
        bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, root)
    batches = draw_batches(bank, args.batch_size, 8)
    shares = {k: float(np.mean([real_step_shares(b)[k] for b in batches])) for k in LAYOUTS}
    observation_dim = len(PAPER_STATE_INDICES)  # the policy's default input: the paper's 13-dim state
    action_dim = bank.actions.shape[1]
    flops = float(
        np.mean(
            [network_flops(b, observation_dim + action_dim, observation_dim, action_dim) for b in batches]
        )
    )
    rows = int(np.mean([len(b.demo_steps) for b in batches]))
    peak = matmul_flops_per_s(rows)
    episodes = len(bank.lengths)
    print(
        f"lerobot-train, dcrl, batch {args.batch_size}, CPU ({logs['packed']['torch_threads']:.0f} torch threads "
        f"in lerobot-train, {os.cpu_count()} cores), fold 1's "
        f"{len(bank.tasks)} training tasks, {episodes} PPO-expert episodes (mean {bank.lengths.mean():.0f} steps, "
        f"max {bank.lengths.max()}); average of the last {args.steps // 2} of {args.steps} steps:"
    )
    for layout in LAYOUTS:
        v = logs[layout]
        print(
            f"  {layout:>6}: {v['smp/s']:6.1f} samples/s, update {v['updt_s']:.2f} s/step, "
            f"data {v['data_s']:.3f} s, demonstration sampling {v['demo_prep_s']:.3f} s; "
            f"real steps {100 * shares[layout]:.0f}%"
        )
    step_s = args.batch_size / logs["packed"]["smp/s"]
    achieved = flops / step_s
    print(
        f"  model FLOP/s (packed, matmuls of the real steps, forward + backward): {achieved / 1e9:.1f} GFLOP/s = "
        f"{100 * achieved / peak:.0f}% of torch.matmul of the feed-forward's shape here ({peak / 1e9:.1f} GFLOP/s)"
    )
    speed_up = logs["packed"]["smp/s"] / logs["padded"]["smp/s"]
    print(
        f"bc speed-up {speed_up:.2f} (new vs padded, same run); "
        f"real steps new {100 * shares['packed']:.0f}% padded {100 * shares['padded']:.0f}%"
    )


if __name__ == "__main__":
    main()
