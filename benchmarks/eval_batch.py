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

import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import torch

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.evaluation.protocol import protocol_config, run_protocol
from lerobot_dcrl.evaluation.results import ProtocolResult, TaskResult


@dataclass
class EvalBatchConfig:
    """``python benchmarks/eval_batch.py``: the protocol's episodes per second against its batch size."""

    # The dcrl checkpoint (pretrained_model directory) that is evaluated.
    policy: Path = Path("pretrained/dcbc_mt_metaworld_fold1_cpu")
    # A dataset with demonstrations of --task; unset, 3 are exported first (by the task's committed PPO expert).
    demos: Path | None = None
    # The Meta-World task; reach-v3 rarely ends early: every episode is 500 steps.
    task: str = "reach-v3"
    # Timed episodes per batch size (after one untimed warm-up episode).
    episodes: int = 20
    # Demonstrations of the task per episode (the protocol's n).
    n_demos: int = 1
    # Batch sizes (sub-envs of the vector env), comma-separated: 5,10,20; the first is the reference.
    sizes: str = "5,10,20"
    # Torch threads (the experiments' lanes use 1).
    threads: int = 1

    def __post_init__(self):
        try:
            sizes = [int(s) for s in self.sizes.split(",")]
        except ValueError:
            raise ValueError(
                f"--sizes is comma-separated batch sizes (5,10,20), got {self.sizes!r}"
            ) from None
        if min(sizes) < 1:
            raise ValueError(f"--sizes must be >= 1 each, got {self.sizes}")
        if self.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {self.episodes}")


@one_line_errors("eval_batch")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(EvalBatchConfig, argv, "benchmarks/eval_batch.py")
    torch.set_num_threads(config.threads)
    sizes = [int(s) for s in config.sizes.split(",")]
    rates, outcomes = {}, {}
    with tempfile.TemporaryDirectory() as work:
        demos = config.demos
        if demos is None:
            from datasets_build.export import ExportSettings, export_dataset

            demos = export_dataset([config.task], Path(work) / "demos", ExportSettings(episodes=3))

        def evaluate(size: int, episodes: int, name: str) -> tuple[TaskResult, float]:
            flags = ["--env.type=dcrl_metaworld", f"--env.task={config.task}", f"--env.demo_root={demos}",
                     "--env.render_frames=false", f"--n_demos=[{config.n_demos}]", f"--eval.n_episodes={episodes}",
                     f"--eval.batch_size={size}", f"--output_dir={Path(work) / name}"]  # fmt: skip
            start = time.perf_counter()
            result = run_protocol(protocol_config(config.policy, flags))
            task = ProtocolResult.from_json(result).at(config.n_demos).per_task[config.task]
            return task, time.perf_counter() - start

        evaluate(sizes[0], 1, "warm-up")  # imports, the simulator's and the policy's first use: not timed
        for i, size in enumerate(sizes):
            task, seconds = evaluate(size, config.episodes, f"run{i}_batch{size}")
            rates[size] = config.episodes / seconds
            outcomes[size] = json.dumps(task.outcomes.columns["success"])
            print(f"batch {size}: {config.episodes} episodes in {seconds:.1f} s ({rates[size]:.2f} episodes/s), "
                  f"success {task.success.mean:.0%}")  # fmt: skip
    if len(set(outcomes.values())) != 1:
        print("warning: the batch sizes saw different outcomes (they should not)")
    first, widest = sizes[0], max(sizes)
    print(f"protocol episodes/s batch {widest}/{first} {rates[widest] / rates[first]:.2f} (same run)")


if __name__ == "__main__":
    main()
