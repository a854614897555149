"""A GPU path for the paper's behaviour-cloning budget, for GPU machines that carry nothing but PyTorch.

Such a machine may have no LeRobot, Meta-World, MuJoCo or gymnasium and reach no package registry, with room
for a few tens of MB of files (step 2 needs PyTorch, numpy, safetensors and draccus, the flags' parser: pure
Python, small enough to carry along). So the three steps are split by what they need:

    1. pack (here, with LeRobot)          a LeRobot demonstration dataset -> one compact safetensors file:
                                          states and actions in float16, the episode table, the state
                                          statistics and the task list (fold 1's 45 training tasks x 200
                                          PPO episodes: ~50 MB)
    2. tools/gpu_train_dcbc.py (GPU)    DCBC+MT at batch 256 on ``cuda`` for a wall time, with the
                                          project's plain-PyTorch network (``lerobot_dcrl.network``), its
                                          collection sampler (``lerobot_dcrl.demos.training``) and loss
                                          (``lerobot_dcrl.behaviour_cloning``), the packed layout; writes
                                          the weights and a training log
    3. checkpoint (here, with LeRobot)    those weights + the dataset -> a ``dcrl`` checkpoint that
                                          ``lerobot-eval --policy.path`` loads

    python tools/gpu_path.py pack --dataset.root data/mw_fold1_train --out demos.safetensors
    python tools/gpu_train_dcbc.py --demos demos.safetensors --minutes 8 --out gpu_run    # on the GPU
    python tools/gpu_path.py checkpoint --weights gpu_run --dataset.root data/mw_fold1_train \\
        --out pretrained/dcbc_mt_gpu

Each command's flags are a draccus config (``PackConfig``, ``CheckpointConfig``; ``gpu_path pack --help``).
"""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_dcrl.atomic import write_json
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config, required, split_command

PACKED_FORMAT = "dcrl-packed-demonstrations-v1"
WEIGHTS_FILE = "weights.safetensors"
RUN_FILE = "run.json"
LOG_FILE = "train_log.jsonl"
SIZE_LIMIT_BYTES = 60 * 2**20  # what travels to a GPU machine: keep a margin under 64 MiB


def pack(dataset_root: Path, out: Path, repo_id: str | None = None) -> Path:
    """Write the dataset's demonstrations (every episode) as one safetensors file (float16 steps)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from safetensors.numpy import save_file

    from lerobot_dcrl.demos.dataset import DemonstrationBank, check_dataset_root

    root = check_dataset_root(dataset_root)
    info = json.loads((root / "meta" / "info.json").read_text())
    repo_id = repo_id or info.get("repo_id") or "local/dcrl_metaworld"
    bank = DemonstrationBank.from_dataset(repo_id, root)
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    stats = meta.stats["observation.state"]
    tensors = {
        "states": bank.states.astype(np.float16),
        "actions": bank.actions.astype(np.float16),
        "starts": bank.starts,
        "lengths": bank.lengths,
        "episode_index": bank.episode_index,
        "task_ids": bank.task_ids,
        "state_mean": np.asarray(stats["mean"], np.float32).reshape(-1),
        "state_std": np.asarray(stats["std"], np.float32).reshape(-1),
    }
    if np.abs(bank.states).max() > np.finfo(np.float16).max:
        raise ValueError(f"{root}: states exceed float16's range; they cannot be packed")
    discrete = meta.features["action"]["dtype"].startswith("int")
    metadata = {
        "format": PACKED_FORMAT, "tasks": json.dumps(bank.tasks), "demo_content": bank.demo_content,
        "discrete_actions": json.dumps(discrete), "repo_id": repo_id, "dataset_root": str(root),
    }  # fmt: skip
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = out.with_name(out.name + ".tmp")
    save_file(tensors, staging, metadata=metadata)
    staging.replace(out)
    size = out.stat().st_size
    if size > SIZE_LIMIT_BYTES:
        print(f"warning: {out} is {size / 2**20:.1f} MiB, more than a GPU machine takes along (~60 MiB)")
    print(f"packed {len(bank.lengths)} episodes ({len(bank.states):,} frames, {len(bank.tasks)} tasks) into {out} "
          f"({size / 2**20:.1f} MiB)")  # fmt: skip
    return out


def checkpoint(weights: Path, dataset_root: Path, out: Path, repo_id: str | None = None) -> Path:
    """A ``dcrl`` checkpoint (config, weights, processors, a card) from a GPU run's weights and its dataset."""
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from safetensors.torch import load_file

    from lerobot_dcrl.configuration_dcrl import DcrlConfig
    from lerobot_dcrl.demos.dataset import check_dataset_root
    from lerobot_dcrl.rl.checkpoint import save_pretrained_model

    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out} already holds files; choose another --out")
    root = check_dataset_root(dataset_root)
    info = json.loads((root / "meta" / "info.json").read_text())
    repo_id = repo_id or info.get("repo_id") or "local/dcrl_metaworld"
    run = json.loads((Path(weights) / RUN_FILE).read_text())
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    config = DcrlConfig(device="cpu", use_paper_state=run["use_paper_state"])
    policy = make_policy(config, ds_meta=meta)
    state = load_file(Path(weights) / WEIGHTS_FILE)
    missing, unexpected = policy.load_state_dict(state, strict=False)
    if unexpected or [k for k in missing if not k.startswith("inputs.state_indices")]:
        raise ValueError(f"the weights do not fit a dcrl policy: missing {missing}, unexpected {unexpected}")
    with torch.no_grad():
        policy.inputs.set_state_statistics(state["inputs.state_mean"], state["inputs.state_std"])
    preprocessor, postprocessor = make_pre_post_processors(policy.config, dataset_stats=meta.stats)
    training = (f"DCBC+MT on a GPU (`tools/gpu_train_dcbc.py`, {run['device']}): {run['steps']} steps, "
                f"{run['samples']:,} samples; `gpu_run.json` has the run.")  # fmt: skip
    save_pretrained_model(out, policy, preprocessor, postprocessor, training, repo_id)
    write_json(out / "gpu_run.json", run)
    print(
        f"wrote the dcrl checkpoint {out} ({run['steps']} steps, {run['samples']:,} samples on {run['device']})"
    )
    return out


@dataclass
class PackedDatasetFlags:
    # The LeRobot demonstration dataset's directory (a dataset of lerobot-dcrl-export; required).
    root: Path | None = None
    # Its repo id (unset: the one in its meta/info.json, else local/dcrl_metaworld).
    repo_id: str | None = None


@dataclass
class PackConfig:
    """``python tools/gpu_path.py pack``: a LeRobot demonstration dataset -> one safetensors file."""

    # The dataset that is packed (--dataset.root, --dataset.repo_id).
    dataset: PackedDatasetFlags = field(default_factory=PackedDatasetFlags)
    # The packed file to write, e.g. demos.safetensors (required).
    out: Path | None = None

    def __post_init__(self):
        required(self.dataset.root, "dataset.root", "the demonstration dataset to pack")
        required(self.out, "out", "the packed file to write (e.g. demos.safetensors)")


@dataclass
class CheckpointConfig:
    """``python tools/gpu_path.py checkpoint``: a GPU run's weights -> a dcrl checkpoint."""

    # The GPU run's output directory (tools/gpu_train_dcbc.py --out; required).
    weights: Path | None = None
    # The dataset that was packed (--dataset.root, --dataset.repo_id): its features and statistics.
    dataset: PackedDatasetFlags = field(default_factory=PackedDatasetFlags)
    # The checkpoint's directory, new or empty (required).
    out: Path | None = None

    def __post_init__(self):
        required(self.weights, "weights", "the GPU run's output directory")
        required(self.dataset.root, "dataset.root", "the dataset that was packed")
        required(self.out, "out", "the checkpoint's directory")


COMMANDS = {"pack": PackConfig, "checkpoint": CheckpointConfig}
USAGE = (
    "python tools/gpu_path.py pack --dataset.root=DIR --out=FILE | "
    "python tools/gpu_path.py checkpoint --weights=DIR --dataset.root=DIR --out=DIR "
    "(--help after a command lists its flags)"
)


@one_line_errors("gpu_path")
def main(argv: list[str] | None = None) -> None:
    command, rest = split_command(COMMANDS, USAGE, __doc__, argv)
    if command is None:
        return
    config = parse_config(COMMANDS[command], rest, f"tools/gpu_path.py {command}")
    if command == "pack":
        pack(config.dataset.root, config.out, config.dataset.repo_id)
    else:
        checkpoint(config.weights, config.dataset.root, config.out, config.dataset.repo_id)


if __name__ == "__main__":
    main()
