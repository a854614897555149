"""Throughput of the RL stage against the simulator alone, in one run, on the same worker processes.

(a) raw env steps per second: the RL stage's training envs (``lerobot_dcrl.rl.envs``, ``--n-envs`` worker
    processes, multi-task sub-envs) stepped with random actions;
(b) env frames per second of the full RL training loop (``lerobot_dcrl.rl.trainer.train``: rollout rounds
    with the policy acting through its cached demonstration encoding, plus PPO updates), with n = 5
    demonstrations per episode and the full history.
Prints (b)/(a) (target >= 0.3 on Meta-World on CPU) and the split of the loop's wall time between rollouts
and updates. A scripted-expert dataset of the tasks is exported to a scratch directory unless --root is given.

    .venv/bin/python benchmarks/rl_throughput.py [--n-envs 2] [--updates 3] [--root DATASET]
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
from lerobot.envs.utils import NEW_ROLLOUT_OPTION

from datasets_build.export import DEFAULT_REPO_ID, ExportSettings, export_dataset
from lerobot_dcrl.configuration_dcrl import DcrlConfig
from lerobot_dcrl.envs.configs import DcrlMetaworldEnvConfig
from lerobot_dcrl.rl.configuration_rl import PPOConfig, RLTrainConfig
from lerobot_dcrl.rl.envs import make_training_envs
from lerobot_dcrl.rl.trainer import METRICS_FILE, train

TASKS = ["reach-v3", "push-v3", "drawer-close-v3"]


def raw_steps_per_second(env_cfg: DcrlMetaworldEnvConfig, n_envs: int, steps: int) -> float:
    """Random actions in the training envs, whole synchronous episodes as the RL loop runs them."""
    envs = make_training_envs(TASKS, env_cfg.env_factory(n_demos=0), n_envs)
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


def rl_loop(env_cfg: DcrlMetaworldEnvConfig, n_envs: int, updates: int, output_dir: Path) -> dict[str, float]:
    """Frames per second of ``train`` (first update excluded: worker start-up and env construction)."""
    ppo = PPOConfig()
    cfg = RLTrainConfig(
        env=env_cfg, policy=DcrlConfig(device="cpu"), ppo=ppo, n_envs=n_envs, max_demos=5, fixed_n_demos=True,
        total_frames=(updates + 1) * ppo.steps_per_env * n_envs, output_dir=output_dir, save_freq=1000,
    )  # fmt: skip
    train(cfg)
    rows = [json.loads(line) for line in (output_dir / METRICS_FILE).read_text().splitlines()][1:]
    frames = sum(r["update_frames"] for r in rows)
    rollout_s, update_s = sum(r["rollout_s"] for r in rows), sum(r["update_s"] for r in rows)
    return {
        "fps": frames / (rollout_s + update_s),
        "rollout_s": rollout_s,
        "update_s": update_s,
        "frames": frames,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-envs", type=int, default=2, help="worker processes (default: the 2 cores)")
    parser.add_argument("--updates", type=int, default=3, help="timed PPO updates (after one warm-up)")
    parser.add_argument("--root", type=Path, default=None)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="rl_throughput_") as scratch:
        root = args.root or export_dataset(TASKS, Path(scratch) / "dataset", ExportSettings(episodes=6))
        env_cfg = DcrlMetaworldEnvConfig(
            task=",".join(TASKS), demo_repo_id=DEFAULT_REPO_ID, demo_root=str(root), render_frames=False
        )
        loop = rl_loop(env_cfg, args.n_envs, args.updates, Path(scratch) / "rl")
        raw = raw_steps_per_second(env_cfg, args.n_envs, steps=int(loop["frames"]))
    total_s = loop["rollout_s"] + loop["update_s"]
    print(
        f"Meta-World {', '.join(TASKS)}; {args.n_envs} worker processes; n = 5 demonstrations, full history"
    )
    print(f"  (a) raw env steps/s, random actions:   {raw:8.1f}")
    print(
        f"  (b) RL loop env frames/s (rollouts + PPO): {loop['fps']:8.1f}  over {loop['frames']:.0f} frames"
    )
    print(f"  (b)/(a) = {loop['fps'] / raw:.3f}  (target >= 0.3)")
    print(
        f"  RL loop wall time: rollouts {loop['rollout_s']:.1f} s ({100 * loop['rollout_s'] / total_s:.0f}%), "
        f"PPO updates {loop['update_s']:.1f} s ({100 * loop['update_s'] / total_s:.0f}%)"
    )


if __name__ == "__main__":
    main()
