"""The files of an RL run in its ``--output_dir``: checkpoints in LeRobot's layout (written so that a kill never
leaves a half-written one), the trainer's state, ``metrics.jsonl`` and the run's lock.

    checkpoints/<update:06d>/pretrained_model/   policy (config.json, model.safetensors), pre/post-processors,
                                                 rl_config.json: what ``lerobot-eval --policy.path`` loads
    checkpoints/<update:06d>/training_state/     optimizer and RNG states (LeRobot's
                                                 ``save_training_state``), rl_state.json (counters, trainer RNG)
    checkpoints/last -> <update:06d>

    metrics.jsonl                                one row per update (a resumed run first drops the rows it redoes):
                                                 an ``UpdateMetrics`` each, read back with ``read_metrics``
    .lock                                        the advisory lock: one lerobot-dcrl-rl writes the run at a time

A checkpoint is written under a hidden temporary name and renamed into place; resuming takes the newest
complete one. Only every ``save_freq``-th checkpoint and the newest are kept; one pruned is first renamed
away (``atomic.remove_directory``), so a checkpoint's name always holds the whole of it.
"""

import dataclasses
import json
from pathlib import Path
from typing import ClassVar

import draccus
from lerobot.common.train_utils import update_last_checkpoint
from lerobot.configs import PreTrainedConfig
from lerobot.optim.optimizers import load_optimizer_state, save_optimizer_state
from lerobot.utils.constants import PRETRAINED_MODEL_DIR, TRAINING_STATE_DIR
from lerobot.utils.random_utils import load_rng_state, save_rng_state

from lerobot_dcrl.atomic import building, remove_directory, remove_stale_in
from lerobot_dcrl.lerobot_compat import TRACKER
from lerobot_dcrl.rl.configuration_rl import RL_CONFIG_NAME, RLTrainConfig

RL_STATE_FILE = "rl_state.json"
METRICS_FILE = "metrics.jsonl"
RUN_LOCK_FILE = ".lock"  # the advisory lock of a run in its --output_dir


@dataclasses.dataclass
class TrainerState:
    """What a resumed run continues from: ``rl_state.json`` beside the optimizer's state."""

    update: int = 0  # PPO updates done
    frames: int = 0  # env frames of the updates done, all processes together
    rounds: int = 0  # rollout rounds of this process (its episodes' seeds continue after them)
    wall_s: float = 0.0  # seconds of rollouts and updates so far
    rng: dict | None = None  # the trainer's numpy bit generator state (minibatches, collections)
    return_stats: dict | None = (
        None  # the running return statistics that scale rewards (ppo.normalize_rewards)
    )

    @classmethod
    def from_json(cls, stored: dict) -> "TrainerState":
        """From ``rl_state.json`` (earlier runs wrote the same keys, ``return_stats`` only when used)."""
        return cls(**{f.name: stored[f.name] for f in dataclasses.fields(cls) if f.name in stored})


@dataclasses.dataclass(frozen=True)
class UpdateMetrics:
    """One row of ``metrics.jsonl``: one PPO update. The trainer writes it and ``read_metrics`` reads it back, both
    through ``from_json`` (an unknown or missing key is refused) and ``to_json`` (a None field is not written)."""

    update: int  # PPO updates done, this one included (1, 2, ...)
    frames: int  # env frames of the updates done, all processes together
    update_frames: int  # env frames of this update's episodes, this process
    success: float  # the fraction of this update's (sampled-action) training episodes that succeeded
    undiscounted_return: float  # their mean sum of rewards (the row's "return")
    discounted_return: float  # their mean discounted return (ppo.gamma)
    episode_length: float  # their mean length, env steps
    n_demos: float  # their mean number of demonstrations in context
    policy_loss: float  # the PPO clipped surrogate loss, mean over the update's minibatches
    value_loss: float  # half the value head's squared error to the returns, mean over minibatches
    entropy: float  # the policy's entropy, nats, mean over minibatches
    approx_kl: float  # the approximate KL of new to old policy, nats, mean over minibatches
    clip_fraction: float  # the fraction of steps whose probability ratio was clipped, mean over minibatches
    grad_norm: float  # the gradient's norm before clipping, mean over minibatches
    lr: float  # the learning rate of this update (after annealing)
    warm_up_value: bool  # a value-only update (ppo.value_warmup_updates): the actor did not move
    rollout_s: float  # seconds collecting this update's episodes
    update_s: float  # seconds of this update's PPO passes
    inference_s: float  # seconds of the rollout's policy calls
    env_s: float  # seconds of the rollout's env steps
    fps: float  # update_frames / (rollout_s + update_s), frames per second
    epochs: float | None = None  # passes over the episodes made (None: rows before 2026-12-17)
    bc_coef: float | None = None  # the BC term's weight this update (None: rows before 2026-12-22)
    bc_loss: float | None = None  # the BC term, mean over minibatches (None: no BC term this update)
    eval_success: float | None = None  # the held-out evaluation's success rate (None: not evaluated then)
    eval_return: float | None = None  # its mean sum of rewards (None: not evaluated then)

    JSON_KEYS: ClassVar[dict[str, str]] = {"undiscounted_return": "return"}  # field -> key, where they differ

    @classmethod
    def from_json(cls, row: dict) -> "UpdateMetrics":
        fields = {cls.JSON_KEYS.get(f.name, f.name): f for f in dataclasses.fields(cls)}
        for key in row:
            if key not in fields:
                raise ValueError(f"unknown key {key!r} in a metrics row")
        for key, field in fields.items():
            if key not in row and field.default is dataclasses.MISSING:
                raise ValueError(f"missing key {key!r} in a metrics row")
        return cls(**{field.name: row[key] for key, field in fields.items() if key in row})

    def to_json(self) -> dict:
        return {self.JSON_KEYS.get(f.name, f.name): value for f in dataclasses.fields(self)
                if (value := getattr(self, f.name)) is not None}  # fmt: skip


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
        from lerobot_dcrl.reporting.model_card import write_model_card

        write_model_card(directory, policy.config, dataset_repo_id, training)


def save_checkpoint(
    cfg: RLTrainConfig, state: TrainerState, policy, optimizer, preprocessor, postprocessor
) -> Path:
    """Write checkpoint ``state.update`` atomically, with the trainer's ``state``."""
    update = state.update
    root = checkpoints_dir(cfg.output_dir)
    final = root / f"{update:06d}"
    remove_stale_in(root)  # what a killed run was building or deleting (the run holds the lock)
    with building(final) as staging:
        pretrained = staging / PRETRAINED_MODEL_DIR
        training = (f"RL stage (`lerobot-dcrl-rl`, PPO with the settings of `rl_config.json`): {state.frames:,} "
                    f"frames on `--env.task={cfg.env.task}` ({cfg.env.type}), from `{cfg.policy.pretrained_path or 'scratch'}`.")  # fmt: skip
        save_pretrained_model(pretrained, policy, preprocessor, postprocessor, training, cfg.env.demo_repo_id)
        with open(pretrained / RL_CONFIG_NAME, "w") as f, draccus.config_type("json"):
            draccus.dump(cfg, f, indent=4)
        save_training_state(staging / TRAINING_STATE_DIR, optimizer)
        (staging / TRAINING_STATE_DIR / RL_STATE_FILE).write_text(
            json.dumps(dataclasses.asdict(state), indent=2)
        )
    update_last_checkpoint(final)
    for old in complete_checkpoints(cfg.output_dir)[:-1]:
        if int(old.name) % cfg.save_freq != 0:
            remove_directory(old)  # a kill never leaves a half-deleted checkpoint under its name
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


def save_training_state(training_state_dir: Path, optimizer) -> None:
    """The optimizer's state and the RNG states (torch, numpy, python), with LeRobot's own writers (the files
    ``lerobot-train`` writes; the update counter is in rl_state.json). LeRobot 0.7's ``save_training_state``
    wants a ``TrainPipelineConfig``; these two helpers are the same in 0.6.1 and 0.7."""
    training_state_dir.mkdir(parents=True, exist_ok=True)
    save_optimizer_state(optimizer, training_state_dir)
    save_rng_state(training_state_dir)


def load_training_state(training_state_dir: Path, optimizer) -> None:
    """Restore what ``save_training_state`` saved (also from checkpoints LeRobot 0.6.1's writer made)."""
    if not training_state_dir.is_dir():
        raise FileNotFoundError(f"the checkpoint has no training state at {training_state_dir}")
    load_optimizer_state(optimizer, training_state_dir)
    load_rng_state(training_state_dir)


def load_checkpoint_state(checkpoint: Path, optimizer) -> TrainerState:
    """Restore the optimizer and RNG states in place; returns the trainer's state (rl_state.json)."""
    load_training_state(checkpoint / TRAINING_STATE_DIR, optimizer)
    return TrainerState.from_json(json.loads((checkpoint / TRAINING_STATE_DIR / RL_STATE_FILE).read_text()))


def continue_tracked_run(cfg: RLTrainConfig, checkpoint: Path) -> None:
    """A resumed run logs to the same Trackio run (LeRobot 0.7): its name, which LeRobot's logger generated and the
    checkpoint's rl_config.json kept, unless --trackio.run_name names another. (W&B, on 0.6.1, finds its run id
    in --output_dir itself.)"""
    if TRACKER != "trackio" or cfg.trackio.run_name is not None:
        return
    saved = json.loads((checkpoint / PRETRAINED_MODEL_DIR / RL_CONFIG_NAME).read_text()).get("trackio") or {}
    cfg.trackio.run_name = saved.get("run_name")


def prepare_run(cfg: RLTrainConfig) -> Path | None:
    """The checkpoint to resume from (None for a new run); refuses to overwrite an existing run. ``--resume=true``
    on a run that stopped before its first checkpoint starts it again from the policy given (``--policy.path`` or
    ``--policy.type``; its metrics rows are dropped: every update is redone), or, without one, says so."""
    output_dir = Path(cfg.output_dir)
    if cfg.resume:
        # what a killed run left building or deleting (we hold the lock), even when it has nothing left to train
        if checkpoints_dir(output_dir).is_dir():
            remove_stale_in(checkpoints_dir(output_dir))
        if not complete_checkpoints(output_dir):
            if cfg.policy is None:
                raise FileNotFoundError(
                    f"--resume=true but {checkpoints_dir(output_dir)} holds no complete checkpoint (the run stopped "
                    "before its first): give the policy too (--policy.path or --policy.type), to start it again"
                )
            append_metrics(output_dir, None, keep_up_to=0)
            return None
        checkpoint = latest_checkpoint(output_dir)
        cfg.policy = PreTrainedConfig.from_pretrained(checkpoint / "pretrained_model")
        continue_tracked_run(cfg, checkpoint)
        cfg.policy.pretrained_path = checkpoint / "pretrained_model"
        cfg.validate()  # now that the policy is known (its max_demos)
        return checkpoint
    if output_dir.exists() and any(p.name != RUN_LOCK_FILE for p in output_dir.iterdir()):
        raise FileExistsError(f"{output_dir} already holds a run; pass --resume=true or another --output_dir")
    return None


def metrics_file(output_dir: Path) -> Path:
    """A run's ``metrics.jsonl``: read it with ``read_metrics``."""
    return Path(output_dir) / METRICS_FILE


def read_metrics(output_dir: Path) -> list[UpdateMetrics]:
    """The rows of a run's ``metrics.jsonl``, one per update, in order."""
    path = metrics_file(output_dir)
    rows = []
    for i, line in enumerate(path.read_text().splitlines()):
        if not line.strip():
            continue
        try:
            rows.append(UpdateMetrics.from_json(json.loads(line)))
        except json.JSONDecodeError:
            raise ValueError(f"{path}: line {i + 1} is not JSON") from None
        except ValueError as e:
            raise ValueError(f"{path}: line {i + 1}: {e}") from None
    return rows


def append_metrics(output_dir: Path, row: UpdateMetrics | None, keep_up_to: int | None = None) -> None:
    """Append a row to metrics.jsonl (``keep_up_to``: first drop rows of updates a resumed run redoes)."""
    path = metrics_file(output_dir)
    if keep_up_to is not None and path.is_file():
        lines = path.read_text().splitlines()
        rows = []
        for i, line in enumerate(lines):
            try:
                update = json.loads(line)["update"]
            except json.JSONDecodeError:
                if i == len(lines) - 1:  # a kill during the last write: the checkpoint is what counts
                    continue
                raise ValueError(
                    f"{path}: line {i + 1} is not JSON (only a torn last line is expected)"
                ) from None
            if update <= keep_up_to:
                rows.append(line)
        path.write_text("".join(f"{line}\n" for line in rows))
    if row is not None:
        with open(path, "a") as f:
            f.write(json.dumps(row.to_json()) + "\n")


def run_lock_file(output_dir: Path) -> Path:
    """The advisory lock of a run's ``--output_dir``: one ``lerobot-dcrl-rl`` writes it at a time."""
    return Path(output_dir) / RUN_LOCK_FILE
