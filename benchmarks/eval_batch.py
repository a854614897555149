"""Evaluation throughput of the protocol against its batch size (vector-env width), in one run, same episodes.

The held-out experiment's cost is evaluation (50 episodes per task and condition). The protocol steps
``--eval.batch_size`` sub-envs in one vector env and runs the policy on the batch; an episode's seed does not
depend on the batch size, so a wider batch evaluates the same episodes with fewer, larger forward passes. This
runs the protocol in process (``protocol.protocol_config``) on one task, with each batch size in turn, and prints
episodes per second and their ratio to the first size's, and checks that every size saw the same outcomes.

    .venv/bin/python benchmarks/eval_batch.py [--policy pretrained/dcbc_mt_metaworld_fold1_cpu] [--task reach-v3] \\
        [--demos DATASET] [--episodes 20] [--sizes 5,10,20]

Without ``--demos``, 3 demonstrations of ``--task`` are exported first (its committed PPO expert).

Last line: ``protocol episodes/s batch <b>/<first> <ratio> (same run)`` for the widest batch.
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

import torch

from lerobot_dcrl.experiments.protocol import protocol_config, run_protocol


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", type=Path, default=Path("pretrained/dcbc_mt_metaworld_fold1_cpu"))
    parser.add_argument("--demos", type=Path, default=None, help="a dataset with demonstrations of --task")
    parser.add_argument(
        "--task", default="reach-v3", help="reach-v3 rarely ends early: every episode is 500 steps"
    )
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--n_demos", type=int, default=1)
    parser.add_argument(
        "--sizes", default="5,10,20", help="batch sizes, comma-separated (the first is the reference)"
    )
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the experiments' lanes use 1)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    sizes = [int(s) for s in args.sizes.split(",")]
    rates, outcomes = {}, {}
    with tempfile.TemporaryDirectory() as work:
        demos = args.demos
        if demos is None:
            from datasets_build.export import ExportSettings, export_dataset

            demos = export_dataset([args.task], Path(work) / "demos", ExportSettings(episodes=3))

        def evaluate(size: int, episodes: int, name: str) -> tuple[dict, float]:
            flags = ["--env.type=dcrl_metaworld", f"--env.task={args.task}", f"--env.demo_root={demos}",
                     "--env.render_frames=false", f"--n_demos=[{args.n_demos}]", f"--eval.n_episodes={episodes}",
                     f"--eval.batch_size={size}", f"--output_dir={Path(work) / name}"]  # fmt: skip
            start = time.perf_counter()
            result = run_protocol(protocol_config(args.policy, flags))
            return result["per_n"][str(args.n_demos)]["per_task"][args.task], time.perf_counter() - start

        evaluate(sizes[0], 1, "warm-up")  # imports, the simulator's and the policy's first use: not timed
        for i, size in enumerate(sizes):
            task, seconds = evaluate(size, args.episodes, f"run{i}_batch{size}")
            rates[size] = args.episodes / seconds
            outcomes[size] = json.dumps(task["outcomes"]["success"])
            print(f"batch {size}: {args.episodes} episodes in {seconds:.1f} s ({rates[size]:.2f} episodes/s), "
                  f"success {task['success']['mean']:.0%}")  # fmt: skip
    if len(set(outcomes.values())) != 1:
        print("warning: the batch sizes saw different outcomes (they should not)")
    first, widest = sizes[0], max(sizes)
    print(f"protocol episodes/s batch {widest}/{first} {rates[widest] / rates[first]:.2f} (same run)")


if __name__ == "__main__":
    main()
