"""DCBC+MT on a GPU machine that has PyTorch and nothing of LeRobot: the project's own network, sampler and loss.

Reads a file written by ``python tools/gpu_path.py pack`` (states and actions in float16,
the episode table, the state statistics), and trains the paper's network (Table 1) by behaviour cloning
(Table 3: AdamW, lr 1e-4, weight decay 1e-2, batch 256) on samples drawn as ``lerobot-train`` draws them (a
frame uniform over the dataset, its whole episode as the history, a collection of n ~ Uniform{1..5} other
demonstrations of its task shared by up to ``--histories_per_collection`` histories of the task:
``lerobot_dcrl.demos.training.sample_training_batch``), in the packed layout, for ``--minutes`` of wall
time or ``--max_steps``. Writes ``weights.safetensors`` (the policy's ``inputs.*`` and ``network.*``),
``train_log.jsonl`` (a line every ``--log_every`` steps) and ``run.json``; turn them into a ``dcrl``
checkpoint with ``python tools/gpu_path.py checkpoint``.

Only torch, numpy, safetensors and draccus (the flags' parser, pure Python) are imported: the package's
plain-PyTorch modules and its flag helpers are loaded without its ``__init__`` (which registers the LeRobot
types and so imports LeRobot). A machine without draccus takes it along with its few small dependencies
(``pip install --target DIR draccus`` here, ``PYTHONPATH=DIR`` there).

    python tools/gpu_train_dcbc.py --demos demos.safetensors --minutes 8 --out gpu_run [--device cuda]
"""

import importlib.util
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent


def package_without_init() -> None:
    """``lerobot_dcrl`` importable without running its ``__init__.py`` (nothing if it is imported already)."""
    if "lerobot_dcrl" not in sys.modules:
        # a spec with the package's loader (so importlib.resources finds its data), but __init__ not run
        spec = importlib.util.spec_from_file_location(
            "lerobot_dcrl",
            ROOT / "lerobot_dcrl" / "__init__.py",
            submodule_search_locations=[str(ROOT / "lerobot_dcrl")],
        )
        sys.modules["lerobot_dcrl"] = importlib.util.module_from_spec(spec)


def import_plain_modules():
    """The package's LeRobot-free modules, without running ``lerobot_dcrl/__init__.py``."""
    package_without_init()
    from lerobot_dcrl import behaviour_cloning, optimizer
    from lerobot_dcrl.demos import dataset, training
    from lerobot_dcrl.envs import (
        metaworld_tasks,
    )  # the task table only; it imports neither Meta-World nor LeRobot
    from lerobot_dcrl.network import dcrl_network

    return behaviour_cloning, dataset, training, dcrl_network, metaworld_tasks, optimizer


def load_bank(path: Path, dataset):
    from safetensors import safe_open
    from safetensors.numpy import load_file

    with safe_open(str(path), framework="numpy") as f:
        metadata = f.metadata()
    if metadata.get("format") != "dcrl-packed-demonstrations-v1":
        raise SystemExit(f"error: {path} is not a packed demonstration file (gpu_path pack writes them)")
    t = load_file(str(path))
    bank = dataset.DemonstrationBank(
        states=t["states"].astype(np.float32), actions=t["actions"].astype(np.float32), starts=t["starts"],
        lengths=t["lengths"], episode_index=t["episode_index"], first_index=t["starts"], task_ids=t["task_ids"],
        tasks=json.loads(metadata["tasks"]), demo_content=metadata["demo_content"],
    )  # fmt: skip
    return bank, t["state_mean"], t["state_std"], json.loads(metadata["discrete_actions"])


@dataclass
class GpuTrainConfig:
    """``python tools/gpu_train_dcbc.py``: DCBC+MT on a packed demonstration file, for a wall time."""

    # The packed demonstration file (python tools/gpu_path.py pack writes it; required).
    demos: Path | None = None
    # The run's directory, new or empty: weights.safetensors, train_log.jsonl and run.json go there (required).
    out: Path | None = None
    # Wall-time budget of the training loop, in minutes.
    minutes: float = 8.0
    # Stop after this many steps as well (unset: the wall time alone).
    max_steps: int | None = None
    # Histories per batch (Table 3: 256).
    batch_size: int = 256
    # AdamW's learning rate (Table 3: 1e-4).
    lr: float = 1e-4
    # AdamW's weight decay (Table 3: 1e-2).
    weight_decay: float = 1e-2
    # The most demonstrations in a collection: n ~ Uniform{1..max_demos}.
    max_demos: int = 5
    # Histories of a task that share one encoded collection (unset: the policy's, training.HISTORIES_PER_COLLECTION).
    histories_per_collection: int | None = None
    # The torch device (cuda where there is one, else cpu).
    device: str = "cuda" if torch.cuda.is_available() else "cpu"
    # Seed of torch and of the sampler.
    seed: int = 0
    # A line of train_log.jsonl (and stdout) every this many steps, and at step 1; its loss is their mean.
    log_every: int = 50
    # Use every state coordinate, not the paper's Meta-World state (mazes): --no_paper_state=true.
    no_paper_state: bool = False

    def __post_init__(self):
        from lerobot_dcrl.cli_flags import required  # main loads the package without its __init__ first

        required(self.demos, "demos", "the packed demonstration file (gpu_path pack writes it)")
        required(self.out, "out", "the run's output directory")
        for flag in ("batch_size", "max_demos", "log_every"):
            if getattr(self, flag) < 1:
                raise ValueError(f"--{flag} must be >= 1, got {getattr(self, flag)}")
        if self.minutes <= 0:
            raise ValueError(f"--minutes must be > 0, got {self.minutes}")


def main(argv: list[str] | None = None) -> None:
    package_without_init()  # the flag helpers below, without LeRobot
    from lerobot_dcrl.cli_errors import one_line_errors
    from lerobot_dcrl.cli_flags import parse_config

    with one_line_errors("gpu_train_dcbc"):
        train(parse_config(GpuTrainConfig, argv, "tools/gpu_train_dcbc.py"))


def train(config: GpuTrainConfig) -> None:
    if config.out.exists() and any(config.out.iterdir()):
        raise SystemExit(f"error: {config.out} already holds files; choose another --out")
    behaviour_cloning, dataset, training, dcrl_network, state_indices, optimizer_module = (
        import_plain_modules()
    )
    bank, mean, std, discrete = load_bank(config.demos, dataset)
    training.check_trainable(bank)
    histories_per_collection = config.histories_per_collection
    if histories_per_collection is None:
        histories_per_collection = training.HISTORIES_PER_COLLECTION

    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    use_paper_state = not config.no_paper_state
    indices = state_indices.PAPER_STATE_INDICES if use_paper_state else range(bank.state_dim)
    action_dim = bank.actions.shape[1]
    inputs = behaviour_cloning.DcrlInputs(
        bank.state_dim, list(indices), action_dim, discrete, 4, bank.demo_content, 0.01
    )
    inputs.set_state_statistics(mean, std)
    network = dcrl_network.DcrlNetwork(
        dcrl_network.DcrlNetworkConfig(
            demo_dim=inputs.demo_dim, observation_dim=inputs.observation_dim,
            action_dim=4 if discrete else action_dim, discrete_actions=discrete,
        )
    )  # fmt: skip
    inputs.to(config.device)
    network.to(config.device).train()
    optimizer = optimizer_module.adamw(network.parameters(), lr=config.lr, weight_decay=config.weight_decay)

    config.out.mkdir(parents=True, exist_ok=True)
    log = open(config.out / "train_log.jsonl", "w")  # noqa: SIM115
    start, step, losses = time.perf_counter(), 0, []
    while time.perf_counter() - start < 60 * config.minutes and (
        config.max_steps is None or step < config.max_steps
    ):
        episodes, _ = training.uniform_frames(bank, config.batch_size, rng)
        sample = training.sample_training_batch(
            bank, episodes, config.max_demos, rng, histories_per_collection
        )
        loss = behaviour_cloning.behaviour_cloning_loss(network, inputs, sample, "packed").mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        step += 1
        losses.append(loss.item())
        if step % config.log_every == 0 or step == 1:
            elapsed = time.perf_counter() - start
            row = {"step": step, "loss": float(np.mean(losses[-config.log_every :])), "elapsed_s": round(elapsed, 1),
                   "samples_per_s": round(step * config.batch_size / elapsed, 1)}  # fmt: skip
            log.write(json.dumps(row) + "\n")
            log.flush()
            print(json.dumps(row), flush=True)
    log.close()
    elapsed = time.perf_counter() - start

    from safetensors.torch import save_file

    state = {f"network.{k}": v.detach().cpu().contiguous() for k, v in network.state_dict().items()}
    state |= {f"inputs.{k}": v.detach().cpu().contiguous() for k, v in inputs.state_dict().items()}
    save_file(state, config.out / "weights.safetensors")
    device_name = torch.cuda.get_device_name() if config.device.startswith("cuda") else "cpu"
    run = {"steps": step, "samples": step * config.batch_size, "batch_size": config.batch_size, "wall_s": round(elapsed, 1),
           "device": device_name, "final_loss": float(np.mean(losses[-config.log_every :])) if losses else None,
           "lr": config.lr, "weight_decay": config.weight_decay, "max_demos": config.max_demos,
           "use_paper_state": use_paper_state, "episodes": len(bank.lengths), "tasks": bank.tasks,
           "demos_file": str(config.demos)}  # fmt: skip
    (config.out / "run.json").write_text(json.dumps(run, indent=2))
    print(
        f"{step} steps ({step * config.batch_size:,} samples) in {elapsed:.0f} s on {device_name}: {config.out}"
    )


if __name__ == "__main__":
    main()
