"""Proof that the RL stage learns: RL from a behaviour-cloning checkpoint against that checkpoint, on a small set
of Meta-World training tasks with suboptimal (Gaussian-noise) demonstrations, with the real command-line tools.

    1. lerobot-dcrl-export       demonstrations of ``--tasks`` by the committed PPO experts with action noise sigma,
                         failures kept (the demonstrators' figures are then their true ones)
    2. lerobot-train     dcrl behaviour cloning on them (the imitation pipeline)
    3. lerobot-dcrl-rl   PPO from that checkpoint on the same tasks, ``--frames`` frames
    4. evaluation        both checkpoints through the evaluation protocol (LeRobot's eval loop) on the same
                         seeded episodes: success, return and the paper's discounted return
Prints and writes (``--results``: markdown + PNG) the table per task: demonstrators, BC and RL (the paper's
section 4.5 claim: DCRL improves on suboptimal demonstrations).

    .venv/bin/python -m lerobot_dcrl.experiments.studies.rl_improves_on_bc --work_dir=outputs/rl_proof \
        --results=results/rl_improves_on_bc
Every stage is skipped when its output exists, so a killed run resumes.
"""

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lerobot_dcrl.checks import require_finite_numbers
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.demos.dataset import demonstrator_figures
from lerobot_dcrl.envs.benchmarks import METAWORLD
from lerobot_dcrl.experiments import stages
from lerobot_dcrl.experiments.stages import BIN, run
from lerobot_dcrl.extras import pyplot
from lerobot_dcrl.lerobot_compat import tracking_off_flags
from lerobot_dcrl.reporting.tables import markdown_table, save_figure, write_result
from lerobot_dcrl.rl.checkpoint import read_metrics
from lerobot_dcrl.rl.configuration_rl import TABLE_2_FLAGS

REPO_ID = "local/dcrl_rl_proof"
METRICS = ("success", "return", "discounted_return")


@dataclass
class ProofSettings:
    """``python -m lerobot_dcrl.experiments.studies.rl_improves_on_bc``: the proof's stages and where they go."""

    # The Meta-World training tasks, comma-separated.
    tasks: str = "reach-v3,door-close-v3,faucet-open-v3"
    # The demonstrators' Gaussian action noise sigma (suboptimal demonstrations, failures kept).
    noise_std: float = 1.0
    # Demonstrations per task.
    episodes: int = 20
    # Behaviour-cloning steps (lerobot-train) and their batch size.
    bc_steps: int = 300
    bc_batch_size: int = 32
    # RL frames (lerobot-dcrl-rl) from the BC checkpoint.
    frames: int = 120_000
    # The RL learning rate: fine-tuning a BC checkpoint (a run at Table 2's 3e-4 degraded it; docs/results.md).
    learning_rate: float = 1e-4
    # --ppo.bc_coef: the behaviour-cloning term beside PPO's.
    bc_coef: float = 0.0
    # --ppo.initial_log_std: the Gaussian head's log-std before RL.
    initial_log_std: float = -1.0
    # RL sub-envs.
    n_envs: int = 2
    # Evaluation episodes per task and the demonstrations each is shown.
    eval_episodes: int = 20
    eval_n_demos: int = 3
    # The stages' directory (every stage is skipped when its output exists).
    work_dir: Path = Path("outputs/rl_proof")
    # Write <results>.md, .json and .png (default: print only).
    results: Path | None = None

    def __post_init__(self):
        require_finite_numbers(self)


def train_stages(s: ProofSettings, work: Path) -> dict[str, Path]:
    """Export, behaviour cloning, RL (what is missing); returns the dataset and both checkpoints."""
    work.mkdir(parents=True, exist_ok=True)
    data, bc, rl = (
        work / "demos",
        work / "bc",
        work / f"rl_{s.frames}_lr{s.learning_rate}_bc{s.bc_coef}_std{s.initial_log_std}",
    )
    if not (data / "meta" / "info.json").is_file():
        run([BIN / "lerobot-dcrl-export", f"--tasks={s.tasks}", "--expert=ppo", f"--episodes={s.episodes}",
             f"--action_noise_std={s.noise_std}", "--keep_failures=true", f"--dataset.root={data}", f"--dataset.repo_id={REPO_ID}"],
            work / "export.log")  # fmt: skip
    bc_checkpoint = bc / "checkpoints" / "last" / "pretrained_model"
    if not bc_checkpoint.is_dir():
        run([BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu", f"--dataset.repo_id={REPO_ID}",
             f"--dataset.root={data}", f"--steps={s.bc_steps}", f"--batch_size={s.bc_batch_size}",
             "--num_workers=0", "--env_eval_freq=0", *tracking_off_flags(), f"--save_freq={s.bc_steps}",
             f"--output_dir={bc}"], work / "bc.log")  # fmt: skip
    if not (rl / "done").is_file():
        start = ["--resume=true"] if (rl / "checkpoints").is_dir() else [f"--policy.path={bc_checkpoint}"]
        run([BIN / "lerobot-dcrl-rl", *start, "--env.type=dcrl_metaworld", f"--env.task={s.tasks}",
             f"--env.demo_repo_id={REPO_ID}", f"--env.demo_root={data}", "--env.render_frames=false",
             f"--n_envs={s.n_envs}", *TABLE_2_FLAGS,  # the PPO it was measured with, then its own settings
             f"--total_frames={s.frames}", f"--ppo.learning_rate={s.learning_rate}", f"--ppo.bc_coef={s.bc_coef}",
             "--ppo.value_warmup_updates=2", f"--ppo.initial_log_std={s.initial_log_std}", f"--output_dir={rl}"],
            work / f"{rl.name}.log")  # fmt: skip
        (rl / "done").write_text("")
    return {
        "data": data,
        "bc": bc_checkpoint,
        "rl": rl / "checkpoints" / "last" / "pretrained_model",
        "rl_dir": rl,
    }


def evaluate_proof(s: ProofSettings, paths: dict[str, Path], work: Path) -> dict[str, dict]:
    """Both checkpoints through the evaluation protocol (LeRobot's eval loop): the same seeded episodes
    (1000 + i) with ``eval_n_demos`` demonstrations; task -> success, return, discounted return."""
    tasks = s.tasks.split(",")
    results = {}
    for name in ("bc", "rl"):
        protocol = stages.protocol(
            METAWORLD, paths[name], paths["data"], tasks, [s.eval_n_demos], work / "eval" / name,
            stages.EvalBudget(episodes=s.eval_episodes, batch_size=s.n_envs), in_process=True,
        )  # fmt: skip
        per_task = protocol.at(s.eval_n_demos).per_task
        results[name] = {t: {"success": per_task[t].success.mean, "return": per_task[t].undiscounted_return.mean,
                             "discounted_return": per_task[t].discounted_return.mean} for t in tasks}  # fmt: skip
    return results


def markdown(report: dict) -> str:
    """The result's Markdown, from its stored report alone: the settings it ran with, the frames, one row per task."""
    columns, results, s = ("demonstrators", "bc", "rl"), report, report["settings"]
    lines = [
        "# RL from a BC checkpoint",
        "",
        f"Settings: {json.dumps(s)}. RL ran {report['rl_frames']} frames. Demonstrators: the committed PPO experts "
        f"with action noise sigma = {s['noise_std']}, every episode kept; BC and RL: {report['evaluation']}, the same "
        f"{s['eval_episodes']} seeded episodes per task with {s['eval_n_demos']} demonstrations; discounted return "
        "with gamma = 0.99 (the quantity PPO maximises; the modified reward's undiscounted return barely "
        "depends on speed).",
        "",
    ]
    tasks = list(results["bc"])
    table = []
    for task in [*tasks, "mean"]:
        cells = []
        for c in columns:
            for m in METRICS:
                value = np.mean([results[c][t][m] for t in tasks]) if task == "mean" else results[c][task][m]
                cells.append(f"{value:.0%}" if m == "success" else f"{value:.2f}")
        table.append([task, *cells])
    lines += markdown_table(
        ["task", *(f"{c} {m.replace('_', ' ')}" for c in columns for m in METRICS)], table
    )
    return "\n".join(lines) + "\n"


def figure(results: dict, png: Path) -> Path:
    """Success and discounted return per task of the three, and the RL stage's curve (``rl_curve``)."""
    plt = pyplot()

    tasks = list(results["bc"])
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    x = np.arange(len(tasks))
    for ax, m in zip(axes[:2], ("success", "discounted_return"), strict=True):
        for offset, c in zip((-0.25, 0, 0.25), ("demonstrators", "bc", "rl"), strict=True):
            ax.bar(x + offset, [results[c][t][m] for t in tasks], width=0.25, label=c)
        ax.set_xticks(x, tasks, rotation=15)
        ax.set_ylabel(m.replace("_", " "))
        ax.legend()
    rows = results.get("rl_curve", [])  # not stored by the first run (the committed one): an empty panel
    axes[2].plot([r["frames"] for r in rows], [r["discounted_return"] for r in rows])
    axes[2].set_xlabel("RL frames")
    axes[2].set_ylabel("discounted return of the update's episodes")
    return save_figure(fig, png, dpi=100)


@one_line_errors("lerobot_dcrl.experiments.studies.rl_improves_on_bc")
def main(argv: list[str] | None = None) -> None:
    settings = parse_config(ProofSettings, argv, "lerobot_dcrl.experiments.studies.rl_improves_on_bc")
    paths = train_stages(settings, settings.work_dir)
    results = {
        "demonstrators": demonstrator_figures(paths["data"]),
        **evaluate_proof(settings, paths, settings.work_dir),
    }
    curve = read_metrics(paths["rl_dir"])
    report = {
        "settings": {
            k: v for k, v in asdict(settings).items() if k not in ("work_dir", "results")
        },  # the stages'
        "rl_frames": curve[-1].frames,
        "evaluation": "the evaluation protocol (LeRobot's eval loop)",  # how BC and RL were evaluated
        "rl_curve": [{"frames": r.frames, "discounted_return": r.discounted_return} for r in curve],
        **results,
    }
    text = markdown(report)
    print(text)
    if settings.results:
        write_result(settings.results, report, text, figure)


if __name__ == "__main__":
    main()
