"""Supervised steps per second of behaviour cloning against ``histories_per_collection``, in one process.

On batches of 256 histories drawn by the policy's own sampler from a dataset of fold 1's 45 training tasks
(frames uniform over the dataset, as ``lerobot-train`` draws them), times one AdamW step (forward, backward,
update) of the paper's network in the packed layout for: the old sample (the episode up to the drawn frame,
a collection per history), then whole histories with k = 1, 2, 4, 8 histories of a task per encoded
collection. The runs alternate, step after step, so the machine's load falls on all of them alike; each
figure is the median over ``--steps`` steps. Prints, per k, supervised steps/s (one loss each) and its ratio
to the old sample's, and the encoded demonstration steps per supervised step.

    .venv/bin/python benchmarks/histories_per_collection.py --dataset.root DATASET [--steps 5]
"""

import time
from dataclasses import dataclass, field

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy

from datasets_build.export import DEFAULT_REPO_ID
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import DatasetRootFlags, parse_config, required
from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.demos.training import sample_training_batch, uniform_frames

RUNS = {"old": (True, 1), "k=1": (False, 1), "k=2": (False, 2), "k=4": (False, 4), "k=8": (False, 8)}


@dataclass
class HistoriesPerCollectionConfig:
    """``python benchmarks/histories_per_collection.py``: BC supervised steps/s against histories_per_collection."""

    # The dataset the batches are drawn from (--dataset.root).
    dataset: DatasetRootFlags = field(default_factory=DatasetRootFlags)
    # Timed steps of each run (after one warm-up step); each figure is their median.
    steps: int = 5
    # Histories per batch (the paper's 256).
    batch_size: int = 256

    def __post_init__(self):
        required(self.dataset.root, "dataset.root", "the dataset the batches are drawn from")
        if self.steps < 1 or self.batch_size < 1:
            raise ValueError(f"--steps and --batch_size must be >= 1, got {self.steps} and {self.batch_size}")


@one_line_errors("histories_per_collection")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(HistoriesPerCollectionConfig, argv, "benchmarks/histories_per_collection.py")
    meta = LeRobotDatasetMetadata(DEFAULT_REPO_ID, root=config.dataset.root)
    policy = make_policy(DcrlConfig(device="cpu"), ds_meta=meta).train()
    optimizer = torch.optim.AdamW(policy.parameters(), lr=1e-4)
    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, config.dataset.root)
    rng = np.random.default_rng(0)
    seconds = {run: [] for run in RUNS}
    supervised = {run: 0 for run in RUNS}
    encoded = {run: 0 for run in RUNS}
    for step in range(config.steps + 1):  # step 0 warms up
        for run, (prefix, k) in RUNS.items():
            episodes, frames = uniform_frames(bank, config.batch_size, rng)
            sample = sample_training_batch(bank, episodes, 5, rng, k, frames if prefix else None)
            start = time.perf_counter()
            loss = policy.behaviour_cloning_loss(sample)[0].mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            if step:
                seconds[run].append(time.perf_counter() - start)
                supervised[run] += len(sample.history)
                encoded[run] += len(sample.demo_steps)
    rate = {run: supervised[run] / config.steps / np.median(seconds[run]) for run in RUNS}
    print(
        f"dcrl BC step at batch {config.batch_size} on {len(bank.tasks)} tasks ({len(bank.lengths)} episodes, mean "
        f"{bank.lengths.mean():.0f} steps), {torch.get_num_threads()} torch threads, median of {config.steps} steps:"
    )
    for run in RUNS:
        print(
            f"  {run:>4}: {np.median(seconds[run]):.2f} s/step, {rate[run]:6.0f} supervised steps/s = "
            f"{rate[run] / rate['old']:.2f} x old; encoded demo steps per supervised step "
            f"{encoded[run] / supervised[run]:.1f}"
        )


if __name__ == "__main__":
    main()
