"""Few-shot imitation with fine-tuning (supplementary 3.3): behaviour cloning on the k demonstrations of a test
task, from a trained dcrl policy (DCRL, DCBC+MT or DCBC+REPTILE), until the training loss first goes below a
threshold.

- Samples (``lerobot_dcrl.demos.training.sample_finetuning_batch``): collections of ``n ~ Uniform{1..k}``
  distinct demonstrations of the k, each with one of the k, drawn uniformly, as its history.
- Optimisation: the behaviour-cloning loss the policy is trained with (squared error of the action mean,
  summed over action dimensions; cross-entropy for discrete actions), AdamW with Table 3's learning rate and
  weight decay, the training batch size.
- Stopping: at the first step whose batch loss is below ``loss_threshold`` (0.05 for squared error, 0.2 for
  cross-entropy), before that step's update; ``max_steps`` caps a run that never gets there (the paper has no
  cap; the result records whether the threshold was reached).

    lerobot-dcrl-finetune --policy.path <checkpoint>/pretrained_model \
        --dataset.root data/fewshot_k3 --task reach-v3 --output_dir outputs/finetuned/reach_k3

fine-tunes on all demonstrations of ``--task`` (a task name: ``reach-v3``, ``MAP51``) and writes
``<output_dir>/pretrained_model`` (what ``--policy.path`` loads) and ``finetune.json`` (losses, steps), both
renamed into place when complete; an existing result is kept.
"""

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_dcrl.atomic import building, remove_stale
from lerobot_dcrl.checks import require_finite_numbers
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import DatasetFlags, HubPushFlags, parse_config, required, settings_of
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.demos.training import sample_finetuning_batch
from lerobot_dcrl.envs.benchmarks import benchmark_of_task
from lerobot_dcrl.hub import check_push, push_pretrained_model
from lerobot_dcrl.modeling_dcrl import DcrlPolicy
from lerobot_dcrl.optimizer import adamw

SQUARED_ERROR_THRESHOLD = 0.05
CROSS_ENTROPY_THRESHOLD = 0.2


@dataclass(frozen=True)
class FinetuneSettings:
    # Demonstration frames a step.
    batch_size: int = 256
    # AdamW learning rate (Table 3).
    learning_rate: float = 1e-4
    # AdamW weight decay (Table 3).
    weight_decay: float = 1e-2
    # Stop when the training loss first goes below it (unset: by the action kind, 0.05 squared error, 0.2
    # cross-entropy).
    loss_threshold: float | None = None
    # Stop after this many steps at the latest (the paper has no cap).
    max_steps: int = 2000
    # Seed of the batches.
    seed: int = 0

    def __post_init__(self):
        require_finite_numbers(self)


@dataclass
class FinetuneResult:
    losses: list[float]  # the batch loss of every step, the last one the stopping step's when reached
    reached_threshold: bool

    @property
    def updates(self) -> int:
        return len(self.losses) - 1 if self.reached_threshold else len(self.losses)


def loss_threshold(policy: DcrlPolicy, settings: FinetuneSettings) -> float:
    if settings.loss_threshold is not None:
        return settings.loss_threshold
    return CROSS_ENTROPY_THRESHOLD if policy.config.discrete_actions else SQUARED_ERROR_THRESHOLD


def finetune_policy(
    policy: DcrlPolicy, bank: DemonstrationBank, demo_rows: np.ndarray, settings: FinetuneSettings
) -> FinetuneResult:
    """Fine-tune ``policy`` in place on the bank rows ``demo_rows`` (the k demonstrations of one task)."""
    if len(demo_rows) == 0:
        raise ValueError("fine-tuning needs at least one demonstration of the task")
    threshold = loss_threshold(policy, settings)
    rng = np.random.default_rng(settings.seed)
    optimizer = adamw(policy.parameters(), lr=settings.learning_rate, weight_decay=settings.weight_decay)
    policy.train()
    losses: list[float] = []
    bar = tqdm(total=settings.max_steps, desc="fine-tuning", unit="step")
    while len(losses) < settings.max_steps:
        batch = sample_finetuning_batch(bank, demo_rows, settings.batch_size, rng)
        per_sample, _ = policy.behaviour_cloning_loss(batch)
        loss = per_sample.mean()
        if not torch.isfinite(loss):
            raise FloatingPointError(f"the fine-tuning loss is {loss.item()} after {len(losses)} updates")
        losses.append(loss.item())
        bar.update()
        bar.set_postfix(loss=f"{loss.item():.3f}", threshold=threshold)
        if loss.item() < threshold:
            break
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    bar.close()
    policy.eval()
    return FinetuneResult(losses, reached_threshold=losses[-1] < threshold)


RESULT_FILE = "finetune.json"


def finetune_checkpoint(
    policy_path: Path,
    repo_id: str,
    dataset_root: Path,
    task: str,
    settings: FinetuneSettings,
    output_dir: Path,
) -> dict:
    """Fine-tune the checkpoint at ``policy_path`` on ``task``'s demonstrations; save it with its processors."""
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_dcrl.rl.checkpoint import save_pretrained_model

    if (output_dir / RESULT_FILE).is_file():
        return json.loads((output_dir / RESULT_FILE).read_text())
    policy = DcrlPolicy.from_pretrained(policy_path)
    processors = make_pre_post_processors(policy.config, pretrained_path=str(policy_path))
    bank = DemonstrationBank.from_dataset(repo_id, dataset_root, [task])
    result = finetune_policy(policy, bank, bank.episodes_of(task), settings)
    summary = {
        "task": task, "k": len(bank.episodes_of(task)), "updates": result.updates,
        "reached_threshold": result.reached_threshold, "threshold": loss_threshold(policy, settings),
        "losses": result.losses, "settings": dataclasses.asdict(settings),
    }  # fmt: skip
    remove_stale(output_dir)
    with building(output_dir) as staging:
        training = (f"Few-shot fine-tuning (supplementary 3.3) of `{policy_path}` on the {summary['k']} "
                    f"demonstrations of {task!r}: {result.updates} updates.")  # fmt: skip
        save_pretrained_model(staging / "pretrained_model", policy, *processors, training, repo_id)
        (staging / RESULT_FILE).write_text(json.dumps(summary, indent=2))
    return summary


@dataclass
class FinetunePolicyFlags(HubPushFlags):
    # The dcrl checkpoint to fine-tune (<run>/checkpoints/last/pretrained_model; required).
    path: Path | None = None


@dataclass(frozen=True)
class FinetuneConfig(FinetuneSettings):
    """``lerobot-dcrl-finetune``'s flags: the settings above, and what to fine-tune on what."""

    policy: FinetunePolicyFlags = dataclasses.field(default_factory=FinetunePolicyFlags)
    dataset: DatasetFlags = dataclasses.field(default_factory=DatasetFlags)
    # The task, by name: reach-v3, MAP51, ... (required).
    task: str | None = None
    # Where the fine-tuned checkpoint is written (required).
    output_dir: Path | None = None

    def settings(self) -> FinetuneSettings:
        return settings_of(self, FinetuneSettings)


@one_line_errors("lerobot-dcrl-finetune")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(FinetuneConfig, argv, "lerobot-dcrl-finetune")
    policy_path = required(config.policy.path, "policy.path", "the dcrl checkpoint to fine-tune")
    dataset_root = required(
        config.dataset.root, "dataset.root", "the dataset holding the task's demonstrations"
    )
    task = required(config.task, "task", "the task to fine-tune on, by name (reach-v3, MAP51, ...)")
    output_dir = required(config.output_dir, "output_dir", "where the fine-tuned checkpoint is written")
    check_push(config.policy.push_to_hub, config.policy.repo_id)
    bench = benchmark_of_task(task)
    summary = finetune_checkpoint(
        policy_path, config.dataset.repo_id or bench.repo_id, dataset_root, bench.task_description(task),
        config.settings(), output_dir,
    )  # fmt: skip
    print(f"{summary['updates']} updates, threshold reached: {summary['reached_threshold']}")
    if config.policy.push_to_hub:
        push_pretrained_model(output_dir / "pretrained_model", config.policy.repo_id, config.policy.private)


if __name__ == "__main__":
    main()
