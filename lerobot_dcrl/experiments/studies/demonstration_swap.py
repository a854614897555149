"""What does a policy do with another task's demonstrations? One Meta-World task played with the demonstrations
of each of several tasks (its own among them), through LeRobot's ``rollout`` on the protocol's seeds (1000 + i,
deterministic actions), recording per episode the success and the floor (the protocol's ``rollout_metrics``),
how the task's object moved (its distance to the goal at the start and after the last step) and where the hand
went (its closest approach to the object, its distance to the goal at the end); Meta-World's state: the hand at
[0:3], the object at [4:7], the goal at [36:39]. Prints and writes the means per demonstration task.

    .venv/bin/python -m lerobot_dcrl.experiments.studies.demonstration_swap \\
        --policy pretrained/dcbc_mt_metaworld_fold3_heldout_cpu --task door-close-v3 \\
        --demo_tasks='[door-close-v3,faucet-open-v3,door-open-v3]' --demos outputs/experiments/metaworld_fold1_cpu/data/plain

Written for fold 3's door-close (docs/results.md): it succeeds with faucet-open's demonstrations and not with its own.
"""

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config, required
from lerobot_dcrl.evaluation.results import ResultRow
from lerobot_dcrl.reporting.tables import markdown_table, row_success, write_result

HAND, OBJECT, GOAL = slice(0, 3), slice(4, 7), slice(36, 39)  # Meta-World v3's 39-dim state


@dataclass
class DemonstrationSwapConfig:
    """``python -m lerobot_dcrl.experiments.studies.demonstration_swap``: one task played with each of several tasks' demonstrations."""

    # The dcrl checkpoint (a pretrained_model directory; required).
    policy: Path | None = None
    # The Meta-World task that is played, e.g. door-close-v3 (required).
    task: str | None = None
    # The tasks whose demonstrations it is given, one after the other, as a list:
    # --demo_tasks='[door-close-v3,faucet-open-v3]' (required).
    demo_tasks: list[str] = field(default_factory=list)
    # The LeRobot dataset of demonstrations (of every task of --demo_tasks; required).
    demos: Path | None = None
    # Demonstrations per episode.
    n_demos: int = 1
    # Episodes per demonstration task (on the protocol's seeds 1000 + i).
    episodes: int = 20
    # Sub-envs stepped together (the vector env's width).
    batch_size: int = 5
    # Where the figures per demonstration task go: <out>.json and <out>.md (a .json suffix is dropped; unset:
    # they are only printed).
    out: Path | None = None

    def __post_init__(self):
        required(self.policy, "policy", "the dcrl checkpoint")
        required(self.task, "task", "the Meta-World task that is played")
        required(self.demos, "demos", "the LeRobot dataset of demonstrations")
        if not self.demo_tasks:
            raise ValueError("--demo_tasks is required: the demonstrations' tasks, as '[TASK,...]'")
        for flag in ("n_demos", "episodes", "batch_size"):
            if getattr(self, flag) < 1:
                raise ValueError(f"--{flag} must be >= 1, got {getattr(self, flag)}")


@one_line_errors("demonstration_swap")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(
        DemonstrationSwapConfig, argv, "lerobot_dcrl.experiments.studies.demonstration_swap"
    )

    from lerobot.scripts.lerobot_eval import rollout

    from lerobot_dcrl.envs.configs import check_demonstrations, make_task_env
    from lerobot_dcrl.evaluation.protocol import (
        episode_ends,
        load_protocol_policy,
        protocol_config,
        rollout_metrics,
        success_interval,
    )

    flags = ["--env.type=dcrl_metaworld", f"--env.task={config.task}", f"--env.demo_root={config.demos}",
             "--env.render_frames=false", f"--env.n_demos={config.n_demos}", f"--n_demos=[{config.n_demos}]",
             f"--eval.n_episodes={config.episodes}", f"--eval.batch_size={config.batch_size}"]  # fmt: skip
    with (
        tempfile.TemporaryDirectory() as unused
    ):  # the protocol's config wants an output_dir; nothing goes there
        cfg = protocol_config(config.policy, [*flags, f"--output_dir={unused}"])
    check_demonstrations(config.demo_tasks, cfg.env, config.n_demos)
    policy, processors, env_processors = load_protocol_policy(cfg)
    report = {}
    for demo_task in config.demo_tasks:
        env = make_task_env(cfg.env, config.task, config.batch_size, demo_task)
        success, floor, start, end, reach, hand_end = [], [], [], [], [], []
        try:
            for first in range(0, config.episodes, config.batch_size):
                seeds = list(range(cfg.seed + first, cfg.seed + first + config.batch_size))
                with torch.no_grad():
                    data = rollout(
                        env, policy, *env_processors, *processors, seeds=seeds, return_observations=True
                    )
                metrics = rollout_metrics(data, cfg.gamma)
                success += metrics["success"].tolist()
                floor += metrics["solved_at_first_step"].tolist()
                state = data["observation"]["observation.state"].numpy()  # (batch, steps + 1, 39)
                after = episode_ends(data["done"].numpy().astype(bool)) + 1  # the state after its last step
                episode = np.arange(state.shape[1])[None, :] <= after[:, None]  # the episode's own states
                distance = np.linalg.norm(state[..., OBJECT] - state[..., GOAL], axis=-1)
                to_object = np.linalg.norm(state[..., HAND] - state[..., OBJECT], axis=-1)
                to_goal = np.linalg.norm(state[..., HAND] - state[..., GOAL], axis=-1)
                rows = np.arange(len(after))
                start += distance[:, 0].tolist()
                end += distance[rows, after].tolist()
                reach += np.where(episode, to_object, np.inf).min(axis=1).tolist()
                hand_end += to_goal[rows, after].tolist()
        finally:
            env.close()
        n = len(success)
        report[demo_task] = {"episodes": n, "success": float(np.mean(success)),
                             "success_ci95": success_interval(int(np.sum(success)), n),
                             "object_goal_distance_start": float(np.mean(start)),
                             "object_goal_distance_end": float(np.mean(end)),
                             "floor": float(np.mean(floor)),
                             "hand_object_closest": float(np.mean(reach)), "hand_goal_distance_end": float(np.mean(hand_end))}  # fmt: skip
        r = ResultRow.from_json(report[demo_task])
        print(f"{config.task} with {config.n_demos} of {demo_task}: success {r.success:.0%} of {n} "
              f"[{r.success_ci95[0]:.0%}, {r.success_ci95[1]:.0%}], object-goal distance "
              f"{r['object_goal_distance_start']:.3f} -> {r['object_goal_distance_end']:.3f} m, floor "
              f"{r.floor:.0%}; hand: closest to the object {r['hand_object_closest']:.3f} m, "
              f"to the goal at the end {r['hand_goal_distance_end']:.3f} m", flush=True)  # fmt: skip
    if config.out is not None:
        stored = {"policy": str(config.policy), "task": config.task, "n_demos": config.n_demos,
                  "seeds": f"{cfg.seed} + i", "by_demo_task": report}  # fmt: skip
        write_result(config.out, stored, markdown(stored))


def markdown(report: dict) -> str:
    """One row per demonstration task: success with its interval, the floor, how the object and the hand moved."""
    rows = [[task, r.episodes, row_success(r), f"{r.floor:.0%}",
             f"{r['object_goal_distance_start']:.3f} -> {r['object_goal_distance_end']:.3f}",
             f"{r['hand_object_closest']:.3f}", f"{r['hand_goal_distance_end']:.3f}"]
            for task, r in ((task, ResultRow.from_json(r)) for task, r in report["by_demo_task"].items())]  # fmt: skip
    lines = [f"# {report['task']} with {report['n_demos']} demonstration(s) of each task", "",
             f"Policy `{report['policy']}`, LeRobot's rollout on seeds {report['seeds']} (deterministic actions). "
             "Distances in metres: the object to the goal at the start and after the last step, the hand's closest "
             "approach to the object, the hand to the goal at the end.", "",
             *markdown_table(["demonstrations of", "episodes", "success [95% CI]", "floor", "object-goal distance",
                              "hand-object closest", "hand-goal at the end"], rows)]  # fmt: skip
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
