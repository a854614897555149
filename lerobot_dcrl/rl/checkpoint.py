"""RL checkpoints in LeRobot's layout, written so that a kill never leaves a half-written one.

    checkpoints/<update:06d>/pretrained_model/   policy (config.json, model.safetensors), pre/post-processors,
                                                 rl_config.json: what ``lerobot-eval --policy.path`` loads
    checkpoints/<update:06d>/training_state/     optimizer and RNG states (LeRobot's
                                                 ``save_training_state``), rl_state.json (counters, trainer RNG)
    checkpoints/last -> <update:06d>

A checkpoint is written under a hidden temporary name and renamed into place; resuming takes the newest
complete one. Only every ``save_freq``-th checkpoint and the newest are kept.
"""

import json
import shutil
from pathlib import Path

import draccus
from lerobot.common.train_utils import load_training_state, save_training_state, update_last_checkpoint
from lerobot.utils.constants import PRETRAINED_MODEL_DIR, TRAINING_STATE_DIR

from lerobot_dcrl.atomic import building, remove_stale
from lerobot_dcrl.rl.configuration_rl import RL_CONFIG_NAME, RLTrainConfig

RL_STATE_FILE = "rl_state.json"


def checkpoints_dir(output_dir: Path) -> Path:
    return Path(output_dir) / "checkpoints"


def save_pretrained_model(
    directory: Path,
    policy,
    preprocessor,
    postprocessor,
    training: str | None = None,
    dataset_repo_id: str | None = None,
) -> None:
    """What ``--policy.path`` loads: the policy (config.json, model.safetensors) and its pre/post-processors;
    with ``training`` (how it was trained, on ``dataset_repo_id``), also its model card (``README.md``)."""
    policy.save_pretrained(directory)
    preprocessor.save_pretrained(directory)
    postprocessor.save_pretrained(directory)
    if training is not None:
        from lerobot_dcrl.model_card import write_model_card

        write_model_card(directory, policy.config, dataset_repo_id, training)


def save_checkpoint(
    cfg: RLTrainConfig, update: int, state: dict, policy, optimizer, preprocessor, postprocessor
) -> Path:
    """Write checkpoint ``update`` atomically; ``state`` (JSON) holds the trainer's counters and RNG."""
    root = checkpoints_dir(cfg.output_dir)
    final = root / f"{update:06d}"
    remove_stale(final)
    with building(final) as staging:
        pretrained = staging / PRETRAINED_MODEL_DIR
        training = (f"RL stage (`lerobot-dcrl-rl`, PPO with the settings of `rl_config.json`): {state['frames']:,} "
                    f"frames on `--env.task={cfg.env.task}` ({cfg.env.type}), from `{cfg.policy.pretrained_path or 'scratch'}`.")  # fmt: skip
        save_pretrained_model(pretrained, policy, preprocessor, postprocessor, training, cfg.env.demo_repo_id)
        with open(pretrained / RL_CONFIG_NAME, "w") as f, draccus.config_type("json"):
            draccus.dump(cfg, f, indent=4)
        save_training_state(staging, update, optimizer)
        (staging / TRAINING_STATE_DIR / RL_STATE_FILE).write_text(json.dumps(state, indent=2))
    update_last_checkpoint(final)
    for old in complete_checkpoints(cfg.output_dir)[:-1]:
        if int(old.name) % cfg.save_freq != 0:
            shutil.rmtree(old)
    return final


def complete_checkpoints(output_dir: Path) -> list[Path]:
    """Renamed-into-place checkpoints, oldest first."""
    root = checkpoints_dir(output_dir)
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if p.name.isdigit() and p.is_dir() and not p.is_symlink())


def latest_checkpoint(output_dir: Path) -> Path:
    checkpoints = complete_checkpoints(output_dir)
    if not checkpoints:
        raise FileNotFoundError(
            f"--resume=true but {checkpoints_dir(output_dir)} holds no complete checkpoint"
        )
    return checkpoints[-1]


def load_checkpoint_state(checkpoint: Path, optimizer) -> dict:
    """Restore the optimizer and RNG states in place; returns the trainer's state (rl_state.json)."""
    load_training_state(checkpoint, optimizer, None)
    return json.loads((checkpoint / TRAINING_STATE_DIR / RL_STATE_FILE).read_text())
