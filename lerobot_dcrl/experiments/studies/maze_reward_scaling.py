"""Summarize scripts/maze_reward_scaling.sh: the maze RL stage from one BC checkpoint with and without reward
scaling (``--ppo.normalize_rewards``), per update (training success and return of the sampled policy, value
loss, entropy) and evaluated by the protocol on 10 training mazes with 3 of their own demonstrations.

    .venv/bin/python -m lerobot_dcrl.experiments.studies.maze_reward_scaling --work=outputs/maze_rl --out=results/maze_reward_scaling
"""

from dataclasses import dataclass
from pathlib import Path

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.evaluation.results import ProtocolResult, ResultRow
from lerobot_dcrl.extras import pyplot
from lerobot_dcrl.reporting.tables import markdown_table, row_errors, save_figure, write_result
from lerobot_dcrl.rl.checkpoint import read_metrics

RUNS = {
    "bc": "BC checkpoint (start)",
    "rl_norm_true": "RL, rewards scaled",
    "rl_norm_false": "RL, rewards as the env pays them",
}


@dataclass
class SummaryConfig:
    """``python -m lerobot_dcrl.experiments.studies.maze_reward_scaling``: the summary of scripts/maze_reward_scaling.sh's runs."""

    # The runs' directory (maze_reward_scaling.sh's W).
    work: Path = Path("outputs/maze_rl")
    # The result's path without its suffix: <out>.json, .md and .png.
    out: Path = Path("results/maze_reward_scaling")


@one_line_errors("lerobot_dcrl.experiments.studies.maze_reward_scaling")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(SummaryConfig, argv, "lerobot_dcrl.experiments.studies.maze_reward_scaling")
    work, out = config.work, config.out
    curves = {name: [row.to_json() for row in read_metrics(work / name)] for name in RUNS if name != "bc"}
    evaluations = {}
    for name in RUNS:
        across = ProtocolResult.load(work / f"eval_{name}" / "protocol.json").at(3).across_tasks
        evaluations[name] = {
            "success": across.success, "success_ci95": list(across.success_ci95), "return": across.undiscounted_return,
            "discounted_return": across.discounted_return, "floor": across.solved_at_first_step,
            "episodes": across.episodes,
        }  # fmt: skip
    report = {"evaluation": evaluations, "curves": curves}
    text = markdown(report)
    write_result(out, report, text, figure)
    print("\n".join(text.splitlines()[:12]))


def markdown(report: dict) -> str:
    evaluations = {name: ResultRow.from_json(e) for name, e in report["evaluation"].items()}
    curves = report["curves"]
    lines = ["# Maze RL from a BC checkpoint: reward scaling", "",
             "Training mazes MAP01-50 (20 PPO-expert episodes each), BC 400 x 256 (`lerobot-train`), then "
             "`lerobot-dcrl-rl` for 120k frames (16 sub-envs, 2 workers, lr 1e-4, 2 value warm-up updates), with "
             "and without `--ppo.normalize_rewards`. Evaluation: the protocol (LeRobot's eval loop, seeds 1000+) "
             "on MAP01, 05, ..., 45 with 3 of the maze's own demonstrations, deterministic actions.", "",
             ]  # fmt: skip
    lines += markdown_table(
        ["checkpoint", "episodes", "success", "95% CI", "floor (solved at step 0)", "return", "discounted return"],
        [[label, e.episodes, f"{e.success:.3f}", "[{:.3f}, {:.3f}]".format(*e.success_ci95),
          f"{e.floor:.3f}", f"{e.undiscounted_return:.1f}", f"{e.discounted_return:.1f}"]
         for label, e in ((RUNS[name], evaluations[name]) for name in RUNS)],
    )  # fmt: skip
    lines += ["", "Per update (the sampled policy on its training episodes):", ""]
    lines += markdown_table(
        ["run", "update", "frames", "success", "return", "value loss", "entropy"],
        [[RUNS[name], r["update"], r["frames"], f"{r['success']:.2f}", f"{r['return']:.1f}", f"{r['value_loss']:.3g}",
          f"{r['entropy']:.3f}"] for name, rows in curves.items() for r in rows],
    )  # fmt: skip
    return "\n".join(lines) + "\n"


def figure(report: dict, png: Path) -> Path:
    plt = pyplot()
    evaluations = {name: ResultRow.from_json(e) for name, e in report["evaluation"].items()}
    curves = report["curves"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for name, rows in curves.items():
        axes[0].plot([r["frames"] for r in rows], [r["success"] for r in rows], "-o", label=RUNS[name])
    axes[0].axhline(
        evaluations["bc"].success, color="grey", linestyle="--", label="BC checkpoint (evaluation)"
    )
    axes[0].set(xlabel="RL frames", ylabel="training success (sampled policy)", ylim=(0, 1))
    axes[0].legend(fontsize=8)
    names = list(RUNS)
    values = [evaluations[n].success for n in names]
    errors = row_errors([evaluations[n] for n in names])
    axes[1].bar(range(3), values, yerr=errors, capsize=4, color=["grey", "tab:blue", "tab:orange"])
    axes[1].set_xticks(range(3), [RUNS[n] for n in names], fontsize=7)
    axes[1].set(ylabel="success, 10 training mazes, n = 3 (95% CI)", ylim=(0, 1))
    return save_figure(fig, png, dpi=120)


if __name__ == "__main__":
    main()
