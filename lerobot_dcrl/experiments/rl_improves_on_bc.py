"""Proof that the RL stage learns: RL from a behaviour-cloning checkpoint against that checkpoint, on a small set
of Meta-World training tasks with suboptimal (Gaussian-noise) demonstrations, with the real command-line tools.

    1. dcrl-export       demonstrations of ``--tasks`` by the committed PPO experts with action noise sigma,
                         failures kept (the demonstrators' mean return is then their true mean)
    2. lerobot-train     dcrl behaviour cloning on them (the imitation pipeline)
    3. lerobot-dcrl-rl   PPO from that checkpoint on the same tasks, ``--frames`` frames
    4. lerobot-eval      both checkpoints on the same tasks, seeds and number of demonstrations
Prints and writes (``--results``, markdown + PNG) the table of success and return per task: BC, RL and the
demonstrators (the paper's section 4.5 claim: DCRL improves on suboptimal demonstrations).

    .venv/bin/python -m lerobot_dcrl.experiments.rl_improves_on_bc --work-dir outputs/rl_proof \
        --results results/rl_improves_on_bc
Every stage is skipped when its output exists, so a killed run resumes.
"""

import argparse
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent
REPO_ID = "local/dcrl_rl_proof"


@dataclass(frozen=True)
class ProofSettings:
    tasks: str = "reach-v3,door-close-v3,faucet-open-v3"
    noise_std: float = 1.0
    episodes: int = 20
    bc_steps: int = 300
    bc_batch_size: int = 32
    frames: int = 60_000
    n_envs: int = 2
    eval_episodes: int = 20
    eval_n_demos: int = 3


def run(command: list, log: Path) -> None:
    """Run a stage, its output in ``log``; a failure shows the log's end."""
    with open(log, "w") as f:
        result = subprocess.run(
            command, stdout=f, stderr=subprocess.STDOUT, env={**os.environ, "HF_HUB_OFFLINE": "1"}
        )
    if result.returncode != 0:
        raise RuntimeError(
            f"{command[0]} failed (exit {result.returncode}); see {log}:\n{log.read_text()[-3000:]}"
        )


def stages(s: ProofSettings, work: Path) -> dict[str, Path]:
    """Run what is missing; returns the eval outputs of BC and RL."""
    work.mkdir(parents=True, exist_ok=True)
    data, bc, rl = work / "demos", work / "bc", work / "rl"
    if not (data / "meta" / "info.json").is_file():
        run([BIN / "dcrl-export", f"--tasks={s.tasks}", "--expert=ppo", f"--episodes={s.episodes}",
             f"--action-noise-std={s.noise_std}", "--keep-failures", f"--root={data}", f"--repo-id={REPO_ID}"],
            work / "export.log")  # fmt: skip
    bc_checkpoint = bc / "checkpoints" / "last" / "pretrained_model"
    if not bc_checkpoint.is_dir():
        run([BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu", f"--dataset.repo_id={REPO_ID}",
             f"--dataset.root={data}", f"--steps={s.bc_steps}", f"--batch_size={s.bc_batch_size}",
             "--num_workers=0", "--env_eval_freq=0", "--wandb.enable=false", f"--save_freq={s.bc_steps}",
             f"--output_dir={bc}"], work / "bc.log")  # fmt: skip
    rl_checkpoint = rl / "checkpoints" / "last" / "pretrained_model"
    rl_done = rl / "done"
    if not rl_done.is_file():
        resume = ["--resume=true"] if (rl / "checkpoints").is_dir() else [f"--policy.path={bc_checkpoint}"]
        run([BIN / "lerobot-dcrl-rl", *resume, "--env.type=dcrl_metaworld", f"--env.task={s.tasks}",
             f"--env.demo_repo_id={REPO_ID}", f"--env.demo_root={data}", "--env.render_frames=false",
             f"--n_envs={s.n_envs}", f"--total_frames={s.frames}", "--ppo.value_warmup_updates=2",
             "--ppo.initial_log_std=-1.0", f"--output_dir={rl}"], work / "rl.log")  # fmt: skip
        rl_done.write_text("")
    evals = {}
    for name, checkpoint in (("bc", bc_checkpoint), ("rl", rl_checkpoint)):
        out = work / f"eval_{name}"
        if not (out / "eval_info.json").is_file():
            run([BIN / "lerobot-eval", f"--policy.path={checkpoint}", "--env.type=dcrl_metaworld",
                 f"--env.task={s.tasks}", f"--env.n_demos={s.eval_n_demos}", f"--env.demo_repo_id={REPO_ID}",
                 f"--env.demo_root={data}", "--env.render_frames=false", f"--eval.n_episodes={s.eval_episodes}",
                 f"--eval.batch_size={min(s.eval_episodes, 10)}", f"--output_dir={out}"],
                work / f"eval_{name}.log")  # fmt: skip
        evals[name] = out / "eval_info.json"
    return {**evals, "data": data, "rl": rl}


def per_task(eval_info: Path) -> dict[str, tuple[float, float]]:
    """Task -> (success rate, mean return) from lerobot-eval's eval_info.json."""
    info = json.loads(eval_info.read_text())
    return {
        t["task_group"]: (
            float(np.mean(t["metrics"]["successes"])),
            float(np.mean(t["metrics"]["sum_rewards"])),
        )
        for t in info["per_task"]
    }


def demonstrators(data: Path) -> dict[str, tuple[float, float]]:
    """Task -> (success rate, mean return) of the noisy demonstrators (the dataset's provenance)."""
    tasks = json.loads((data / "meta" / "dcrl_provenance.json").read_text())["tasks"]
    return {
        t: (r["successes"] / r["attempted"], float(np.mean(r["episode_returns"]))) for t, r in tasks.items()
    }


def table(s: ProofSettings, bc: dict, rl: dict, demo: dict, rl_frames: int) -> str:
    tasks = list(bc)
    lines = [
        f"Meta-World training tasks, demonstrations by the PPO experts with action noise sigma = {s.noise_std} "
        f"({s.episodes} per task, failures kept); BC: {s.bc_steps} lerobot-train steps at batch {s.bc_batch_size}; "
        f"RL: {rl_frames} frames of lerobot-dcrl-rl from the BC checkpoint; evaluation: lerobot-eval, "
        f"{s.eval_episodes} episodes per task, {s.eval_n_demos} demonstrations, the same seeds for both.",
        "",
        "| task | demonstrators success | demonstrators return | BC success | BC return | RL success | RL return |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    rows = [(t, *demo[t], *bc[t], *rl[t]) for t in tasks]
    rows.append(("mean", *np.mean([r[1:] for r in rows], axis=0)))
    for t, ds, dr, bs, br, rs, rr in rows:
        lines.append(f"| {t} | {ds:.0%} | {dr:.1f} | {bs:.0%} | {br:.1f} | {rs:.0%} | {rr:.1f} |")
    return "\n".join(lines) + "\n"


def plot(bc: dict, rl: dict, demo: dict, metrics: Path, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(bc)
    fig, (bars, curve) = plt.subplots(1, 2, figsize=(12, 4))
    x = np.arange(len(tasks))
    for offset, (label, values) in zip(
        (-0.25, 0, 0.25), (("demonstrators", demo), ("BC", bc), ("RL", rl)), strict=True
    ):
        bars.bar(x + offset, [values[t][1] for t in tasks], width=0.25, label=label)
    bars.set_xticks(x, tasks, rotation=15)
    bars.set_ylabel("mean return (lerobot-eval)")
    bars.legend()
    rows = [json.loads(line) for line in metrics.read_text().splitlines()]
    curve.plot([r["frames"] for r in rows], [r["success"] for r in rows], label="training success")
    curve.set_xlabel("RL frames")
    curve.set_ylabel("success rate of the update's episodes")
    curve.legend()
    fig.tight_layout()
    fig.savefig(png, dpi=100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--work-dir", type=Path, default=Path("outputs/rl_proof"))
    parser.add_argument("--results", type=Path, default=None, help="write <results>.md and <results>.png")
    for field, default in ProofSettings.__dataclass_fields__.items():
        parser.add_argument(
            f"--{field.replace('_', '-')}", type=type(default.default), default=default.default
        )
    args = parser.parse_args()
    settings = ProofSettings(**{f: getattr(args, f) for f in ProofSettings.__dataclass_fields__})
    out = stages(settings, args.work_dir)
    bc, rl, demo = per_task(out["bc"]), per_task(out["rl"]), demonstrators(out["data"])
    metrics = out["rl"] / "metrics.jsonl"
    rl_frames = json.loads(metrics.read_text().splitlines()[-1])["frames"]
    text = table(settings, bc, rl, demo, rl_frames)
    print(text)
    if args.results:
        args.results.parent.mkdir(parents=True, exist_ok=True)
        args.results.with_suffix(".md").write_text(f"# RL from a BC checkpoint\n\n{text}")
        plot(bc, rl, demo, metrics, args.results.with_suffix(".png"))


if __name__ == "__main__":
    main()
