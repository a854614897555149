"""Throughput of the RL stage against the simulator alone, in one run, on the same worker processes.

(a) raw env steps per second: the RL stage's training envs (``lerobot_dcrl.rl.envs``: ``--n_envs`` multi-task
    sub-envs in ``--n_workers`` processes) stepped with random actions, whole synchronous episodes;
(b) env frames per second of the full RL training loop (``lerobot_dcrl.rl.trainer.train``: rollout rounds
    with the policy acting for all sub-envs in one batched call per step through its cached demonstration
    encoding, plus PPO updates), with n = 5 demonstrations per episode and the full history.
(c) the PPO update's frames per second, new against old: the loop of (b) is run first with the update as it
    was before (``reference_update``: causal self-attention over whole histories, not chunks of 128 queries;
    boolean masks on every bucket; ``index_copy_`` in the slots' backward; the unfused AdamW), the old path
    kept here as the reference;
(d) the update's model FLOP/s (matmuls of its real steps, forward + backward, for the epochs it ran) over a
    same-shape ``torch.matmul``'s in the same run.
Prints the split of the loop's wall time (rollouts = policy inference + env steps, PPO updates) and, as its
last two lines, ``ppo update frames/s new/old X.XX (same run)`` and ``rl loop/raw X.XX (same run)``.
A scripted-expert dataset of the tasks is exported to a scratch directory unless --dataset.root is given.

    .venv/bin/python benchmarks/rl_throughput.py [--n_envs 16] [--n_workers 2] [--updates 3] [--dataset.root DATASET]
"""

import contextlib
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from model_flops import matmul_flops_per_s, network_flops

from datasets_build.export import DEFAULT_REPO_ID, ExportSettings, export_dataset
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import DatasetRootFlags, parse_config
from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.envs.configs import DcrlMetaworldEnvConfig
from lerobot_dcrl.envs.freeze import NEW_ROLLOUT_OPTION
from lerobot_dcrl.envs.metaworld_tasks import PAPER_STATE_INDICES
from lerobot_dcrl.network import ragged
from lerobot_dcrl.rl import trainer
from lerobot_dcrl.rl.checkpoint import read_metrics
from lerobot_dcrl.rl.configuration_rl import TABLE_2, PPOConfig, RLTrainConfig
from lerobot_dcrl.rl.envs import make_training_envs
from lerobot_dcrl.rl.trainer import pack_episodes, train

TASKS = ["reach-v3", "push-v3", "drawer-close-v3"]


def raw_steps_per_second(env_cfg: DcrlMetaworldEnvConfig, n_envs: int, n_workers: int, steps: int) -> float:
    """Random actions in the training envs, whole synchronous episodes as the RL loop runs them."""
    envs = make_training_envs(TASKS, env_cfg.env_factory(n_demos=0), n_envs, n_workers=n_workers)
    envs.reset(seed=list(range(n_envs)), options={NEW_ROLLOUT_OPTION: True})  # workers started, envs built
    done, start, round_index = 0, time.perf_counter(), 1
    while done < steps:
        envs.reset(seed=[round_index * n_envs + i for i in range(n_envs)], options={NEW_ROLLOUT_OPTION: True})
        active = np.ones(n_envs, dtype=bool)
        while active.any():
            _, _, terminated, truncated, _ = envs.step(envs.action_space.sample())
            done += int(active.sum())
            active &= ~(terminated | truncated)
        round_index += 1
    elapsed = time.perf_counter() - start
    envs.close()
    return done / elapsed


@contextlib.contextmanager
def reference_update():
    """The PPO update as it was before this speed-up: the packed layout's attention over whole causal histories,
    a boolean mask on every bucket, ``index_copy_`` in the backward of the slots, and PyTorch's default
    (unfused) AdamW."""
    bucket, chunk, backward = ragged.bucket, ragged.SELF_ATTENTION_CHUNK, ragged._SlotsToRows.backward

    def boolean_masks(*args, **kwargs):
        buckets = bucket(*args, **kwargs)
        for b in buckets.buckets:
            shape = (b.groups, 1, b.query_width, b.key_width)
            b.mask = torch.ones(shape, dtype=torch.bool) if b.mask is None else (b.mask == 0).expand(shape)
        return buckets

    def index_copy_backward(ctx, grad):
        (slot_of_row,) = ctx.saved_tensors
        return grad.new_zeros(ctx.n_slots, *grad.shape[1:]).index_copy_(0, slot_of_row, grad), None

    def unfused_adamw(parameters, lr, weight_decay):
        return torch.optim.AdamW(parameters, lr=lr, weight_decay=weight_decay)

    ragged.bucket, ragged.SELF_ATTENTION_CHUNK = boolean_masks, None
    ragged._SlotsToRows.backward = staticmethod(index_copy_backward)
    adamw, trainer.adamw = trainer.adamw, unfused_adamw
    try:
        yield
    finally:
        ragged.bucket, ragged.SELF_ATTENTION_CHUNK, ragged._SlotsToRows.backward = bucket, chunk, backward
        trainer.adamw = adamw


@contextlib.contextmanager
def counting_update_flops(counts: list[float]):
    """Record each PPO update's model FLOPs (every episode once per epoch it ran) while ``train`` runs."""
    update = trainer.ppo_update

    def counted(cfg, policy, optimizer, episodes, *args, **kwargs):
        losses = update(cfg, policy, optimizer, episodes, *args, **kwargs)
        sample, _ = pack_episodes(episodes, [e.rewards for e in episodes], [e.rewards for e in episodes])
        observation_dim = len(PAPER_STATE_INDICES)
        action_dim = sample.actions.shape[1]
        counts.append(
            losses["epochs"]
            * network_flops(sample, observation_dim + action_dim, observation_dim, action_dim)
        )
        return losses

    trainer.ppo_update = counted
    try:
        yield
    finally:
        trainer.ppo_update = update


def rl_loop(
    env_cfg: DcrlMetaworldEnvConfig, n_envs: int, n_workers: int, updates: int, output_dir: Path
) -> dict[str, float]:
    """Frames per second of ``train`` (first update excluded: worker start-up and env construction)."""
    # Table 2's PPO: every update a whole one (the recipe's value-only or early-stopped updates would flatter it)
    ppo = PPOConfig(**TABLE_2)
    cfg = RLTrainConfig(
        env=env_cfg, policy=DcrlConfig(device="cpu"), ppo=ppo, n_envs=n_envs, n_workers=n_workers, max_demos=5,
        fixed_n_demos=True, total_frames=(updates + 1) * ppo.n_steps * n_envs, output_dir=output_dir,
        save_freq=1000,
    )  # fmt: skip
    flops: list[float] = []
    with counting_update_flops(flops):
        train(cfg)
    rows = read_metrics(output_dir)[1:]
    totals = {
        key: sum(getattr(r, key) for r in rows)
        for key in ("update_frames", "rollout_s", "update_s", "inference_s", "env_s")
    }
    return {
        "fps": totals["update_frames"] / (totals["rollout_s"] + totals["update_s"]),
        "update_fps": totals["update_frames"] / totals["update_s"],
        "update_flops_per_s": sum(flops[1:]) / totals["update_s"],
        **totals,
    }


@dataclass
class RLThroughputConfig:
    """``python benchmarks/rl_throughput.py``: the RL stage's frames per second against the simulator's."""

    # Sub-envs, acted for in one batched call per step.
    n_envs: int = 16
    # Worker processes the sub-envs are stepped in (one per core of the 2-core machines measured).
    n_workers: int = 2
    # Timed PPO updates (after one warm-up update).
    updates: int = 3
    # The demonstrations' dataset (--dataset.root).
    dataset: DatasetRootFlags = field(default_factory=DatasetRootFlags)

    def __post_init__(self):
        for flag in ("n_envs", "n_workers", "updates"):
            if getattr(self, flag) < 1:
                raise ValueError(f"--{flag} must be >= 1, got {getattr(self, flag)}")


@one_line_errors("rl_throughput")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(RLThroughputConfig, argv, "benchmarks/rl_throughput.py")
    with tempfile.TemporaryDirectory(prefix="rl_throughput_") as scratch:
        root = config.dataset.root or export_dataset(
            TASKS, Path(scratch) / "dataset", ExportSettings(episodes=6)
        )
        env_cfg = DcrlMetaworldEnvConfig(
            task=",".join(TASKS), demo_repo_id=DEFAULT_REPO_ID, demo_root=str(root), render_frames=False
        )
        with reference_update():
            old = rl_loop(env_cfg, config.n_envs, config.n_workers, config.updates, Path(scratch) / "rl_old")
        loop = rl_loop(env_cfg, config.n_envs, config.n_workers, config.updates, Path(scratch) / "rl")
        raw = raw_steps_per_second(env_cfg, config.n_envs, config.n_workers, steps=int(loop["update_frames"]))
    total_s = loop["rollout_s"] + loop["update_s"]
    other_s = loop["rollout_s"] - loop["inference_s"] - loop["env_s"]
    print(
        f"Meta-World {', '.join(TASKS)}; {config.n_envs} sub-envs in {config.n_workers} worker processes; "
        f"n = 5 demonstrations, full history; {config.updates} timed PPO updates"
    )
    print(f"  (a) raw env steps/s, random actions:        {raw:8.1f}")
    print(
        f"  (b) RL loop env frames/s (rollouts + PPO):   {loop['fps']:8.1f}  over {loop['update_frames']:.0f} frames"
    )
    print(
        f"  RL loop wall time {total_s:.1f} s: policy inference {loop['inference_s']:.1f} s "
        f"({100 * loop['inference_s'] / total_s:.0f}%), env steps {loop['env_s']:.1f} s "
        f"({100 * loop['env_s'] / total_s:.0f}%), other rollout {other_s:.1f} s, PPO updates "
        f"{loop['update_s']:.1f} s ({100 * loop['update_s'] / total_s:.0f}%)"
    )
    peak = matmul_flops_per_s(PPOConfig().batch_size * 2)
    print(
        f"  PPO update: new {loop['update_fps']:.0f} frames/s, old {old['update_fps']:.0f} frames/s; model FLOP/s "
        f"(new, matmuls of the real steps, forward + backward) {loop['update_flops_per_s'] / 1e9:.1f} GFLOP/s = "
        f"{loop['update_flops_per_s'] / peak:.2f} of torch.matmul of the feed-forward's shape here "
        f"({peak / 1e9:.1f} GFLOP/s)"
    )
    print(f"ppo update frames/s new/old {loop['update_fps'] / old['update_fps']:.2f} (same run)")
    print(f"rl loop/raw {loop['fps'] / raw:.2f} (same run)")


if __name__ == "__main__":
    main()
