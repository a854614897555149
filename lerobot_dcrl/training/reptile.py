"""DCBC+REPTILE (supplementary Table 4): meta-training a dcrl policy by REPTILE (Nichol, Achiam and Schulman,
2018) on the behaviour-cloning loss, the paper's meta-learning baseline.

Each outer update draws one training task, copies the weights theta, runs ``inner_updates`` AdamW steps of
behaviour cloning on that task's frames alone (samples as ``lerobot-train``'s: a frame of one of the task's
episodes, its history up to that frame, a collection of n ~ U{1..max_demos} other demonstrations of the task),
and moves theta toward the adapted weights: theta <- theta + meta_learning_rate * (theta' - theta). The inner optimizer
starts afresh at every outer update (our choice; the paper does not say). Every outer update's randomness comes
from (seed, outer update), so a run resumed from a checkpoint ends where an uninterrupted one does.

    lerobot-dcrl-reptile --dataset.root data/mw_fold3_train --output_dir outputs/reptile

Checkpoints ``<output-dir>/checkpoints/<outer:06d>/pretrained_model`` (what ``lerobot-eval --policy.path``
loads), each written under a temporary name and renamed; a rerun resumes from the newest.
"""

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_dcrl.atomic import building, remove_stale
from lerobot_dcrl.checks import readable_weights, require_finite_numbers
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import DatasetFlags, HubPushFlags, parse_config, required, settings_of
from lerobot_dcrl.demos.dataset import DemonstrationBank, read_provenance
from lerobot_dcrl.envs.benchmarks import get_benchmark
from lerobot_dcrl.hub import check_push, push_pretrained_model
from lerobot_dcrl.modeling_dcrl import DcrlPolicy
from lerobot_dcrl.optimizer import adamw
from lerobot_dcrl.rl.checkpoint import save_pretrained_model

STATE_FILE = "reptile_state.json"
RENAMED_SETTINGS = {
    "meta_lr": "meta_learning_rate",
    "lr": "learning_rate",
}  # a run saved before the rename resumes


@dataclass(frozen=True)
class ReptileSettings:
    """Table 4."""

    # REPTILE's outer (meta) step size (Table 4).
    meta_learning_rate: float = 1e-3
    # AdamW steps on one task per outer update (Table 4).
    inner_updates: int = 250
    # Outer updates (Table 4).
    outer_updates: int = 1000
    # The inner steps' learning rate (Table 4).
    learning_rate: float = 1e-4
    # The inner steps' AdamW weight decay (Table 4).
    weight_decay: float = 1e-2
    # Demonstration frames an inner step (Table 4).
    batch_size: int = 256
    # Outer updates between checkpoints (and at the end).
    save_every: int = 50
    # Seed of the tasks and batches drawn.
    seed: int = 0

    def __post_init__(self):
        require_finite_numbers(self)


def task_frames(
    bank: DemonstrationBank, task: str, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, ...]:
    """``n`` frames drawn uniformly among ``task``'s: (dataset episode indices, frame indices in the episode)."""
    rows = bank.episodes_of(task)
    lengths = bank.lengths[rows]
    chosen = rng.choice(rows, size=n, p=lengths / lengths.sum())
    return bank.episode_index[chosen], rng.integers(0, bank.lengths[chosen])


def adapt_to_task(policy: DcrlPolicy, bank: DemonstrationBank, task: str, s: ReptileSettings, rng) -> float:
    """The inner loop: ``inner_updates`` AdamW steps of behaviour cloning on one task; returns the last loss."""
    optimizer = adamw(policy.parameters(), lr=s.learning_rate, weight_decay=s.weight_decay)
    loss = torch.tensor(float("nan"))
    for _ in range(s.inner_updates):
        episodes, frames = task_frames(bank, task, s.batch_size, rng)
        batch = policy.training_sample(bank, episodes, frames, rng)
        loss = policy.behaviour_cloning_loss(batch)[0].mean()
        if not torch.isfinite(loss):
            raise FloatingPointError(f"the behaviour-cloning loss on {task!r} is {loss.item()}")
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return loss.item()


def outer_update(policy: DcrlPolicy, bank: DemonstrationBank, s: ReptileSettings, index: int) -> dict:
    """One REPTILE outer update (number ``index``), seeded by (seed, index)."""
    rng = np.random.default_rng([s.seed, index])
    torch.manual_seed(int(rng.integers(2**31)))
    task = str(rng.choice(bank.tasks))
    initial = {name: p.detach().clone() for name, p in policy.named_parameters()}
    loss = adapt_to_task(policy, bank, task, s, rng)
    with torch.no_grad():
        for name, parameter in policy.named_parameters():
            parameter.copy_(initial[name] + s.meta_learning_rate * (parameter - initial[name]))
    return {"outer_update": index + 1, "task": task, "inner_loss": loss}


def latest(output_dir: Path) -> Path | None:
    root = output_dir / "checkpoints"
    done = sorted(p for p in root.iterdir() if p.name.isdigit()) if root.is_dir() else []
    return done[-1] if done else None


def save(
    output_dir: Path,
    state: dict,
    policy,
    processors,
    settings: ReptileSettings,
    dataset_repo_id: str | None = None,
) -> Path:
    """Checkpoint after ``state['outer_update']`` outer updates, atomically."""
    final = output_dir / "checkpoints" / f"{state['outer_update']:06d}"
    remove_stale(final)
    training = (f"DCBC+REPTILE (supplementary Table 4): {state['outer_update']} outer updates of "
                f"{settings.inner_updates} inner behaviour-cloning updates at batch {settings.batch_size}.")  # fmt: skip
    with building(final) as staging:
        save_pretrained_model(staging / "pretrained_model", policy, *processors, training, dataset_repo_id)
        (staging / STATE_FILE).write_text(
            json.dumps({**state, "settings": dataclasses.asdict(settings)}, indent=2)
        )
    return final


def meta_train(
    policy: DcrlPolicy,
    processors,
    settings: ReptileSettings,
    output_dir: Path,
    dataset_repo_id: str | None = None,
) -> Path:
    """Run (or resume) the outer loop on the policy's training bank; returns the last checkpoint."""
    from safetensors.torch import load_model

    if policy.bank is None:
        raise ValueError("REPTILE needs the policy's training dataset: build it with dataset_meta")
    start, checkpoint = 0, latest(output_dir)
    if checkpoint is not None:
        stored = json.loads((checkpoint / STATE_FILE).read_text())
        stored_settings = {RENAMED_SETTINGS.get(k, k): v for k, v in stored["settings"].items()}
        if stored_settings != dataclasses.asdict(settings):
            raise ValueError(
                f"{output_dir} holds a REPTILE run with other settings; use another --output_dir"
            )
        weights = checkpoint / "pretrained_model" / "model.safetensors"
        with readable_weights(weights):
            load_model(policy, str(weights))
        start = stored["outer_update"]
    policy.train()
    bar = tqdm(range(start, settings.outer_updates), desc="reptile", unit="outer update", initial=start)
    for index in bar:
        state = outer_update(policy, policy.bank, settings, index)
        bar.set_postfix(task=state["task"], loss=f"{state['inner_loss']:.3f}")
        if (
            state["outer_update"] % settings.save_every == 0
            or state["outer_update"] == settings.outer_updates
        ):
            checkpoint = save(output_dir, state, policy, processors, settings, dataset_repo_id)
    policy.eval()
    return checkpoint


def build_policy(repo_id: str, root: Path, use_paper_state: bool | None = None):
    """A fresh dcrl policy and its processors for the dataset (as lerobot-train builds them;
    ``use_paper_state`` as ``--policy.use_paper_state``, unset: on for Meta-World's 39-dim states only)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    from lerobot_dcrl import DcrlConfig

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    config = DcrlConfig(device="cpu", use_paper_state=use_paper_state)
    return make_policy(config, ds_meta=meta), make_pre_post_processors(config, dataset_stats=meta.stats)


@dataclass
class ReptilePolicyFlags(HubPushFlags):
    # The paper's 13-dim Meta-World state (unset: exactly for 39-dim states, as lerobot-train).
    use_paper_state: bool | None = None


@dataclass(frozen=True)
class ReptileConfig(ReptileSettings):
    """``lerobot-dcrl-reptile``'s flags: Table 4's settings above, and the run's data and place."""

    dataset: DatasetFlags = dataclasses.field(default_factory=DatasetFlags)
    policy: ReptilePolicyFlags = dataclasses.field(default_factory=ReptilePolicyFlags)
    # Where the checkpoints are written (required; a rerun resumes there).
    output_dir: Path | None = None

    def settings(self) -> ReptileSettings:
        return settings_of(self, ReptileSettings)


@one_line_errors("lerobot-dcrl-reptile")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(ReptileConfig, argv, "lerobot-dcrl-reptile")
    dataset_root = required(
        config.dataset.root, "dataset.root", "the training tasks' demonstrations (lerobot-dcrl-export)"
    )
    output_dir = required(config.output_dir, "output_dir", "where the checkpoints are written")
    check_push(config.policy.push_to_hub, config.policy.repo_id)
    repo_id = (
        config.dataset.repo_id
        or get_benchmark(read_provenance(dataset_root).get("benchmark", "metaworld")).repo_id
    )
    policy, processors = build_policy(repo_id, dataset_root, config.policy.use_paper_state)
    checkpoint = meta_train(policy, processors, config.settings(), output_dir, repo_id)
    print(f"wrote {checkpoint}")
    if config.policy.push_to_hub:
        push_pretrained_model(checkpoint / "pretrained_model", config.policy.repo_id, config.policy.private)


if __name__ == "__main__":
    main()
