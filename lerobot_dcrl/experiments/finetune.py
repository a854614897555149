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

import argparse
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
from lerobot_dcrl.cli_flags import add_push_flags, add_settings, settings_from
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
    batch_size: int = 256
    lr: float = 1e-4  # Table 3
    weight_decay: float = 1e-2  # Table 3
    loss_threshold: float | None = None  # None: by the action kind (0.05 squared error, 0.2 cross-entropy)
    max_steps: int = 2000
    seed: int = 0

    def __post_init__(self):
        require_finite_numbers(self)


SETTINGS_HELP = {
    "batch_size": "demonstration frames a step",
    "lr": "learning rate (Table 3)",
    "weight_decay": "AdamW weight decay (Table 3)",
    "loss_threshold": "stop when the training loss first goes below it (default by the action kind: 0.05 squared "
    "error, 0.2 cross-entropy)",
    "max_steps": "stop after this many steps at the latest",
    "seed": "seed of the batches",
}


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
    optimizer = adamw(policy.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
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


@one_line_errors("lerobot-dcrl-finetune")
def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="lerobot-dcrl-finetune", description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy.path", dest="policy_path", type=Path, required=True,
                        help="the dcrl checkpoint to fine-tune (<run>/checkpoints/last/pretrained_model)")  # fmt: skip
    parser.add_argument("--dataset.root", dest="dataset_root", type=Path, required=True,
                        help="the dataset holding the task's k demonstrations")  # fmt: skip
    parser.add_argument("--dataset.repo_id", dest="repo_id", default=None,
                        help="its id (default: the benchmark's, local/dcrl_metaworld or local/dcrl_maze)")  # fmt: skip
    parser.add_argument("--task", required=True, help="the task, by name: reach-v3, MAP51, ...")
    parser.add_argument(
        "--output_dir", type=Path, required=True, help="where the fine-tuned checkpoint is written"
    )
    add_settings(parser, FinetuneSettings, SETTINGS_HELP)
    add_push_flags(parser)
    args = parser.parse_args(argv)
    check_push(args.push_to_hub, args.hub_repo_id)
    bench = benchmark_of_task(args.task)
    summary = finetune_checkpoint(
        args.policy_path, args.repo_id or bench.repo_id, args.dataset_root, bench.task_description(args.task),
        settings_from(args, FinetuneSettings), args.output_dir,
    )  # fmt: skip
    print(f"{summary['updates']} updates, threshold reached: {summary['reached_threshold']}")
    if args.push_to_hub:
        push_pretrained_model(args.output_dir / "pretrained_model", args.hub_repo_id, args.private)


if __name__ == "__main__":
    main()
