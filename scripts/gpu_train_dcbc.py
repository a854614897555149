"""DCBC+MT on a GPU machine that has PyTorch and nothing of LeRobot: the project's own network, sampler and loss.

Reads a file written by ``python -m lerobot_dcrl.experiments.gpu_path pack`` (states and actions in float16,
the episode table, the state statistics), and trains the paper's network (Table 1) by behaviour cloning
(Table 3: AdamW, lr 1e-4, weight decay 1e-2, batch 256) on samples drawn as ``lerobot-train`` draws them (a
frame uniform over the dataset, its whole episode as the history, a collection of n ~ Uniform{1..5} other
demonstrations of its task shared by up to ``--histories_per_collection`` histories of the task:
``lerobot_dcrl.demos.training.sample_training_batch``), in the packed layout, for ``--minutes`` of wall
time or ``--max_steps``. Writes ``weights.safetensors`` (the policy's ``inputs.*`` and ``network.*``),
``train_log.jsonl`` (a line every ``--log_every`` steps) and ``run.json``; turn them into a ``dcrl``
checkpoint with ``python -m lerobot_dcrl.experiments.gpu_path checkpoint``.

Only torch, numpy and safetensors are imported: the package's plain-PyTorch modules are loaded without its
``__init__`` (which registers the LeRobot types and so imports LeRobot).

    python scripts/gpu_train_dcbc.py --demos demos.safetensors --minutes 8 --out gpu_run [--device cuda]
"""

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent


def import_plain_modules():
    """The package's LeRobot-free modules, without running ``lerobot_dcrl/__init__.py``."""
    if "lerobot_dcrl" not in sys.modules:
        # a spec with the package's loader (so importlib.resources finds its data), but __init__ not run
        spec = importlib.util.spec_from_file_location(
            "lerobot_dcrl",
            ROOT / "lerobot_dcrl" / "__init__.py",
            submodule_search_locations=[str(ROOT / "lerobot_dcrl")],
        )
        sys.modules["lerobot_dcrl"] = importlib.util.module_from_spec(spec)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--demos", type=Path, required=True, help="the packed demonstration file")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--minutes", type=float, default=8.0, help="wall-time budget of the training loop")
    parser.add_argument("--max_steps", type=int, default=None)
    parser.add_argument("--batch_size", type=int, default=256)
    parser.add_argument("--lr", type=float, default=1e-4)
    parser.add_argument("--weight_decay", type=float, default=1e-2)
    parser.add_argument("--max_demos", type=int, default=5)
    parser.add_argument("--histories_per_collection", type=int, default=None, help="(default: the policy's)")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--log_every", type=int, default=50)
    parser.add_argument("--no_paper_state", action="store_true", help="use every state coordinate (mazes)")
    args = parser.parse_args()
    if args.out.exists() and any(args.out.iterdir()):
        raise SystemExit(f"error: {args.out} already holds files; choose another --out")
    behaviour_cloning, dataset, training, dcrl_network, state_indices, optimizer_module = (
        import_plain_modules()
    )
    bank, mean, std, discrete = load_bank(args.demos, dataset)
    training.check_trainable(bank)
    if args.histories_per_collection is None:
        args.histories_per_collection = training.HISTORIES_PER_COLLECTION

    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    use_paper_state = not args.no_paper_state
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
    inputs.to(args.device)
    network.to(args.device).train()
    optimizer = optimizer_module.adamw(network.parameters(), lr=args.lr, weight_decay=args.weight_decay)

    args.out.mkdir(parents=True, exist_ok=True)
    log = open(args.out / "train_log.jsonl", "w")  # noqa: SIM115
    start, step, losses = time.perf_counter(), 0, []
    while time.perf_counter() - start < 60 * args.minutes and (
        args.max_steps is None or step < args.max_steps
    ):
        episodes, _ = training.uniform_frames(bank, args.batch_size, rng)
        sample = training.sample_training_batch(
            bank, episodes, args.max_demos, rng, args.histories_per_collection
        )
        loss = behaviour_cloning.behaviour_cloning_loss(network, inputs, sample, "packed").mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        step += 1
        losses.append(loss.item())
        if step % args.log_every == 0 or step == 1:
            elapsed = time.perf_counter() - start
            row = {"step": step, "loss": float(np.mean(losses[-args.log_every :])), "elapsed_s": round(elapsed, 1),
                   "samples_per_s": round(step * args.batch_size / elapsed, 1)}  # fmt: skip
            log.write(json.dumps(row) + "\n")
            log.flush()
            print(json.dumps(row), flush=True)
    log.close()
    elapsed = time.perf_counter() - start

    from safetensors.torch import save_file

    state = {f"network.{k}": v.detach().cpu().contiguous() for k, v in network.state_dict().items()}
    state |= {f"inputs.{k}": v.detach().cpu().contiguous() for k, v in inputs.state_dict().items()}
    save_file(state, args.out / "weights.safetensors")
    device_name = torch.cuda.get_device_name() if args.device.startswith("cuda") else "cpu"
    run = {"steps": step, "samples": step * args.batch_size, "batch_size": args.batch_size, "wall_s": round(elapsed, 1),
           "device": device_name, "final_loss": float(np.mean(losses[-args.log_every :])) if losses else None,
           "lr": args.lr, "weight_decay": args.weight_decay, "max_demos": args.max_demos,
           "use_paper_state": use_paper_state, "episodes": len(bank.lengths), "tasks": bank.tasks,
           "demos_file": str(args.demos)}  # fmt: skip
    (args.out / "run.json").write_text(json.dumps(run, indent=2))
    print(
        f"{step} steps ({step * args.batch_size:,} samples) in {elapsed:.0f} s on {device_name}: {args.out}"
    )


if __name__ == "__main__":
    main()
