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

    lerobot-dcrl-finetune --policy-path <checkpoint>/pretrained_model \
        --dataset-root data/fewshot_k3 --task "Reach the goal" --output-dir outputs/finetuned/reach_k3

fine-tunes on all demonstrations of ``--task`` (a task string of the dataset) and writes
``<output-dir>/pretrained_model`` (what ``--policy.path`` loads) and ``finetune.json`` (losses, steps), both
renamed into place when complete; an existing result is kept.
"""

import argparse
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_dcrl.atomic import building, remove_stale
from lerobot_dcrl.demos.dataset import DemonstrationBank
from lerobot_dcrl.demos.training import sample_finetuning_batch
from lerobot_dcrl.modeling_dcrl import DcrlPolicy

SQUARED_ERROR_THRESHOLD = 0.05
CROSS_ENTROPY_THRESHOLD = 0.2


@dataclass(frozen=True)
class FinetuneSettings:
    batch_size: int = 256
    lr: float = 1e-4  # Table 3
    weight_decay: float = 1e-2  # Table 3
    loss_threshold: float | None = None  # None: by the action kind (0.05 squared error, 0.2 cross-entropy)
    max_steps: int = 2000
    seed: int = 0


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


def finetune(
    policy: DcrlPolicy, bank: DemonstrationBank, demo_rows: np.ndarray, settings: FinetuneSettings
) -> FinetuneResult:
    """Fine-tune ``policy`` in place on the bank rows ``demo_rows`` (the k demonstrations of one task)."""
    if len(demo_rows) == 0:
        raise ValueError("fine-tuning needs at least one demonstration of the task")
    threshold = loss_threshold(policy, settings)
    rng = np.random.default_rng(settings.seed)
    optimizer = torch.optim.AdamW(policy.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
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
    result = finetune(policy, bank, bank.episodes_of(task), settings)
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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="lerobot-dcrl-finetune", description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy-path", type=Path, required=True)
    parser.add_argument("--dataset-root", type=Path, required=True)
    parser.add_argument("--repo-id", default="local/dcrl_metaworld")
    parser.add_argument("--task", required=True, help="the task string of the demonstrations")
    parser.add_argument("--output-dir", type=Path, required=True)
    for field in dataclasses.fields(FinetuneSettings):
        kind = float if field.name == "loss_threshold" else type(field.default)
        parser.add_argument(f"--{field.name.replace('_', '-')}", type=kind, default=field.default)
    args = parser.parse_args(argv)
    settings = FinetuneSettings(
        **{f.name: getattr(args, f.name) for f in dataclasses.fields(FinetuneSettings)}
    )
    summary = finetune_checkpoint(
        args.policy_path, args.repo_id, args.dataset_root, args.task, settings, args.output_dir
    )
    print(f"{summary['updates']} updates, threshold reached: {summary['reached_threshold']}")


if __name__ == "__main__":
    main()
