"""Early stopping of behaviour cloning (supplementary Tables 3 and 4: "Early stopping: yes" for DCBC+MT and
REPTILE) on a held-out share of each training task's demonstrations.

The paper does not say on what it stops; we hold out the last ``share`` of each task's episodes (at least one,
where a task has three or more, so that two stay to form collections), train on the rest, and keep the
checkpoint whose behaviour-cloning loss on the held-out episodes is lowest: the loss of their frames given
collections of other demonstrations of the same task, exactly the training loss on unseen episodes. Choosing
among the saved checkpoints after training is early stopping with the patience of the whole run; it needs no
hook inside ``lerobot-train``'s loop.
"""

import math
from pathlib import Path

import numpy as np
import torch

from lerobot_dcrl.demos.dataset import DemonstrationBank

VALIDATION_SEED = 0  # the same validation frames and collections for every checkpoint
VALIDATION_FRAMES = 2048
MIN_EPISODES = 3  # a task keeps at least two training episodes: one to imitate, one to condition on


def held_out_episodes(episodes_by_task: dict[str, list[int]], share: float) -> list[int]:
    """The episodes held out for validation: the last ``ceil(share * n)`` of each task's ``n`` episodes (in
    dataset order), for tasks with at least ``MIN_EPISODES``, leaving two or more to train on."""
    if not 0.0 <= share < 1.0:
        raise ValueError(f"the held-out share must be in [0, 1), got {share}")
    held_out = []
    for episodes in episodes_by_task.values():
        n = len(episodes)
        if share == 0.0 or n < MIN_EPISODES:
            continue
        k = min(max(1, math.ceil(share * n)), n - 2)
        held_out += sorted(episodes)[n - k :]
    return sorted(held_out)


@torch.no_grad()
def validation_loss(
    policy,
    bank: DemonstrationBank,
    episodes: list[int],
    frames: int = VALIDATION_FRAMES,
    batch_size: int = 256,
) -> float:
    """Mean behaviour-cloning loss of ``frames`` frames drawn uniformly from ``episodes`` (dataset episode
    indices, all in ``bank``), each with a collection of other demonstrations of its task from ``bank``;
    the same frames and collections on every call (``VALIDATION_SEED``)."""
    if not episodes:
        raise ValueError("no held-out episodes to validate on")
    rng = np.random.default_rng(VALIDATION_SEED)
    rows = bank.rows_of_episodes(np.asarray(episodes, dtype=np.int64))
    lengths = bank.lengths[rows]
    picks = rng.choice(len(rows), size=frames, p=lengths / lengths.sum())
    steps = rng.integers(lengths[picks])
    was_training = policy.training
    policy.eval()
    total = 0.0
    for start in range(0, frames, batch_size):
        chunk = slice(start, start + batch_size)
        sample = policy.training_sample(bank, bank.episode_index[rows[picks[chunk]]], steps[chunk], rng)
        per_sample, _ = policy.behaviour_cloning_loss(sample)
        total += float(per_sample.sum())
    policy.train(was_training)
    return total / frames


def select_checkpoint(
    checkpoints: dict[int, Path], bank: DemonstrationBank, episodes: list[int], load
) -> dict:
    """The checkpoint (step -> ``pretrained_model`` directory) of lowest validation loss on ``episodes``;
    ``load(path)`` returns the policy. Returns ``{"losses": {step: loss}, "selected_step": step}``."""
    if not checkpoints:
        raise ValueError("no checkpoint to select from")
    losses = {step: validation_loss(load(path), bank, episodes) for step, path in sorted(checkpoints.items())}
    return {"losses": losses, "selected_step": min(losses, key=lambda step: (losses[step], step))}
