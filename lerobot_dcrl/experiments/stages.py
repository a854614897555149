"""The stages every experiment is built from: each runs one of the project's real command-line tools
(``lerobot-dcrl-export``, ``lerobot-train``, ``lerobot-dcrl-rl``, REPTILE, fine-tuning, the evaluation protocol) in a
subprocess, its log beside its output, and is skipped when its output is complete. A killed experiment thus
resumes at the stage it was in, and that stage resumes where its tool can (export parts, RL and REPTILE
checkpoints, the protocol's per-task results, ``lerobot-train`` from its last checkpoint).
"""

import json
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from tqdm import tqdm

from lerobot_dcrl.atomic import exclusive, write_json
from lerobot_dcrl.demos.dataset import PROVENANCE_FILE, read_provenance
from lerobot_dcrl.envs.benchmarks import Benchmark
from lerobot_dcrl.evaluation.protocol import policy_fingerprint, require_same_policy
from lerobot_dcrl.evaluation.results import ProtocolResult
from lerobot_dcrl.lerobot_compat import tracking_off_flags

BIN = Path(sys.executable).parent
PRETRAINED = "pretrained_model"
EARLY_STOPPING_FILE = "early_stopping.json"


def last_progress(log: Path, tail: int = 4096) -> str:
    """The running tool's latest progress-bar line in ``log`` (tqdm redraws with carriage returns), or ''."""
    with open(log, "rb") as f:
        f.seek(max(0, f.seek(0, os.SEEK_END) - tail))
        lines = re.split(r"[\r\n]+", f.read().decode(errors="replace"))
    # a bar is "desc: 10%|███ | 1/10 [00:01<00:09, 1.0it/s, postfix]"; a log line may follow it unbroken
    bars = (re.search(r"[^\r\n]*?\d+%\|[^|]*\|[^\[]*\[[^\]]*\]", line) for line in reversed(lines))
    return next((bar.group(0).strip() for bar in bars if bar), "")


def run(command: list, log: Path, poll_s: float = 2.0) -> None:
    """Run a stage's tool, its output in ``log``; while it runs, a status line shows the stage, its log and
    the tool's own progress bar; a failure shows the log's end."""
    log.parent.mkdir(parents=True, exist_ok=True)
    name = Path(command[0]).name
    with (
        open(log, "a") as f,
        tqdm(desc=f"{name} (log: {log})", bar_format="{desc} {postfix}", leave=False) as status,
    ):
        env = {**os.environ, "HF_HUB_OFFLINE": "1"}
        process = subprocess.Popen([str(c) for c in command], stdout=f, stderr=subprocess.STDOUT, env=env)
        try:
            while process.poll() is None:
                status.set_postfix_str(last_progress(log), refresh=True)
                time.sleep(poll_s)
            status.set_postfix_str(last_progress(log), refresh=True)  # its last bar, however short the run
        except BaseException:  # interrupted: the tool stops with us (as subprocess.run does)
            process.kill()
            process.wait()
            raise
    if process.returncode != 0:
        raise RuntimeError(
            f"{name} failed (exit {process.returncode}); see {log}:\n{log.read_text()[-3000:]}"
        )


# -- datasets -----------------------------------------------------------------------------------------------
def exported(root: Path) -> bool:
    """Whether ``root`` is a finished export that records what a policy reads (an older one is upgraded by
    re-running its export command, which adds ``policy_inputs`` and rolls nothing out again)."""
    path = root / PROVENANCE_FILE
    return path.is_file() and "policy_inputs" in json.loads(path.read_text())


def export(bench: Benchmark, tasks: list[str], episodes: int, root: Path, *options: str) -> Path:
    """``lerobot-dcrl-export`` of ``tasks`` (the committed PPO experts; ``options``: demonstrator variants)."""
    if not exported(root):
        run([BIN / "lerobot-dcrl-export", f"--benchmark={bench.name}", f"--tasks={','.join(tasks)}",
             f"--episodes={episodes}", f"--dataset.root={root}", f"--dataset.repo_id={bench.repo_id}", *options],
            root.with_name(root.name + ".log"))  # fmt: skip
    return root


def subset(bench: Benchmark, source: Path, tasks: list[str], root: Path, hold_out_share: float = 0.0) -> Path:
    """The episodes of ``tasks`` only (a fold's training set), cut from ``source`` (``lerobot-dcrl-export --subset_of``);
    ``hold_out_share``: without the last share of each task's episodes (held out for early stopping)."""
    if not exported(root):
        hold_out = [f"--hold_out_share={hold_out_share}"] if hold_out_share else []
        run([BIN / "lerobot-dcrl-export", f"--benchmark={bench.name}", f"--subset_of={source}",
             f"--tasks={','.join(tasks)}", f"--dataset.root={root}", f"--dataset.repo_id={bench.repo_id}", *hold_out],
            root.with_name(root.name + ".log"))  # fmt: skip
    return root


def fitting_set(bench: Benchmark, dataset: Path, share: float) -> Path:
    """What a stage with early stopping trains on: ``dataset`` without its held-out episodes (``dataset``
    itself when ``share`` is 0)."""
    if not share:
        return dataset
    tasks = list(read_provenance(dataset)["tasks"])
    return subset(bench, dataset, tasks, dataset.with_name(f"{dataset.name}_fit{share:g}"), share)


def early_stop(bench: Benchmark, dataset: Path, out: Path, share: float) -> Path:
    """The checkpoint of ``out`` (``checkpoints/<step>/pretrained_model``, lerobot-train's and REPTILE's
    layout) with the lowest behaviour-cloning loss on the episodes of ``dataset`` that ``fitting_set`` held out;
    the choice and every checkpoint's loss are recorded in ``out/early_stopping.json``."""
    record = out / EARLY_STOPPING_FILE
    if not record.is_file():
        from lerobot_dcrl.demos.dataset import DemonstrationBank, episodes_by_task
        from lerobot_dcrl.modeling_dcrl import DcrlPolicy
        from lerobot_dcrl.training.early_stopping import held_out_episodes, select_checkpoint

        held_out = held_out_episodes(episodes_by_task(bench.repo_id, dataset), share)
        checkpoints = kept_checkpoints(out)
        bank = DemonstrationBank.from_dataset(bench.repo_id, dataset)
        chosen = select_checkpoint(checkpoints, bank, held_out, DcrlPolicy.from_pretrained)
        path = checkpoints[chosen["selected_step"]]
        write_json(record, {"share": share, "held_out_episodes": len(held_out), **chosen,
                            "selected": str(path.relative_to(out))})  # fmt: skip
    return out / json.loads(record.read_text())["selected"]


def kept_checkpoints(out: Path) -> dict[int, Path]:
    """Step (or RL update) -> ``checkpoints/<number>/pretrained_model`` of a run's kept checkpoints (lerobot-train's,
    REPTILE's and lerobot-dcrl-rl's layout; ``last`` is left out)."""
    return {int(p.name): p / PRETRAINED for p in (out / "checkpoints").iterdir() if p.name.isdigit()}


# -- training -----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BCBudget:
    steps: int
    batch_size: int
    save_freq: int
    early_stopping_share: float = 0.0  # held out of each task's episodes; 0: the last checkpoint, no stopping


def stage_lock(out: Path):
    """The advisory lock of a stage's output directory (``<out>.lock``, an OS lock freed when its process dies):
    a second run of the same stage (another lane, a script run twice) refuses at once instead of training or
    deleting the first one's directory."""
    return exclusive(out.with_name(out.name + ".lock"), f"the stage {out}")


def behaviour_cloning(
    bench: Benchmark, dataset: Path, out: Path, budget: BCBudget, device: str, *policy_options: str,
    tracking: tuple[str, ...] = (),
) -> Path:  # fmt: skip
    """DCBC+MT: ``lerobot-train --policy.type=dcrl`` on ``dataset`` (resumed from its last checkpoint); with
    ``budget.early_stopping_share``, on the dataset without its held-out episodes, and the checkpoint of
    lowest loss on them is returned (``early_stop``)."""
    checkpoint = out / "checkpoints" / "last" / PRETRAINED
    done = out / "done"
    if done.is_file():
        return (
            early_stop(bench, dataset, out, budget.early_stopping_share)
            if budget.early_stopping_share
            else checkpoint
        )
    fit = fitting_set(bench, dataset, budget.early_stopping_share)
    with stage_lock(out):  # lerobot-train has no lock of its own: a second run would train the same directory
        if not done.is_file():
            if (checkpoint / "train_config.json").is_file():
                command = [
                    BIN / "lerobot-train",
                    f"--config_path={checkpoint / 'train_config.json'}",
                    "--resume=true",
                ]
            else:
                shutil.rmtree(out, ignore_errors=True)  # lerobot-train refuses an existing output dir
                command = [BIN / "lerobot-train", "--policy.type=dcrl", f"--policy.device={device}", "--policy.push_to_hub=false",
                           *policy_options, f"--dataset.repo_id={bench.repo_id}", f"--dataset.root={fit}",
                           f"--steps={budget.steps}", f"--batch_size={budget.batch_size}", "--num_workers=0",
                           "--env_eval_freq=0", *(tracking or tracking_off_flags()), f"--save_freq={budget.save_freq}",
                           f"--log_freq={max(1, budget.save_freq // 4)}", f"--output_dir={out}"]  # fmt: skip
            run(command, out.with_name(out.name + ".log"))
            done.write_text("")
    return (
        early_stop(bench, dataset, out, budget.early_stopping_share)
        if budget.early_stopping_share
        else checkpoint
    )


@dataclass(frozen=True)
class RLBudget:
    frames: int
    n_envs: int
    n_steps: int  # --ppo.n_steps: steps per sub-env per update
    learning_rate: float
    value_warmup_updates: int
    async_envs: bool = True  # environment worker processes (off for tiny runs: their start-up dominates)
    n_workers: int | None = None  # worker processes stepping the n_envs sub-envs (None: one per sub-env)
    # fine-tuning a BC checkpoint (docs/rl.md): --ppo.actor_warmup_updates (PIRLNav's warm-up of the actor's
    # rate) and DAPG's decaying BC term (--ppo.bc_coef, --ppo.bc_coef_decay); 0 / 0 / 1: the paper's PPO
    actor_warmup_updates: int = 0
    bc_coef: float = 0.0
    bc_coef_decay: float = 1.0
    actor_learning_rate: float | None = None  # --ppo.actor_learning_rate (None: the critic's, learning_rate)
    target_kl: float | None = None  # --ppo.target_kl: an update's epochs stop at a KL of 1.5 x it (None: all)
    # the recipe's name, appended to the directories of the RL stages trained with it (train/dcrl_<recipe>) and
    # of their cells, so that a recipe changed since is never resumed, reused or reported as the new one's
    recipe: str = ""


def rl_flags(
    bench: Benchmark, start: Path, dataset: Path, tasks: list[str], out: Path, budget: RLBudget, *options: str
) -> list[str]:
    """The flags of the experiments' ``lerobot-dcrl-rl`` from the checkpoint ``start`` (the RL recipe of a
    scale: its budget, the benchmark's options, then ``options``; the last of a flag wins). Every setting of
    Table 2 that the fine-tuning recipe changes is spelt out, so that a scale never depends on lerobot-dcrl-rl's
    defaults (``TABLE_2``: what the budget does not set is Table 2's)."""
    from lerobot_dcrl.rl.configuration_rl import TABLE_2, ppo_flags

    recipe = {
        **TABLE_2,
        "learning_rate": budget.learning_rate,
        "value_warmup_updates": budget.value_warmup_updates,
        "actor_warmup_updates": budget.actor_warmup_updates,
        "bc_coef": budget.bc_coef,
        "bc_coef_decay": budget.bc_coef_decay,
        "target_kl": budget.target_kl,
        # None stands for the critic's rate (PPOConfig); spelt as that rate, as trained_ppo reads it
        "actor_learning_rate": budget.learning_rate
        if budget.actor_learning_rate is None
        else budget.actor_learning_rate,
    }
    recipe.update(f.removeprefix("--ppo.").split("=", 1) for f in bench.rl_options if f.startswith("--ppo."))
    return [f"--policy.path={start}", *bench.env_args, f"--env.task={','.join(tasks)}",
            f"--env.demo_repo_id={bench.repo_id}", f"--env.demo_root={dataset}", f"--n_envs={budget.n_envs}",
            f"--total_frames={budget.frames}", f"--ppo.n_steps={budget.n_steps}", *ppo_flags(recipe),
            *(f for f in bench.rl_options if not f.startswith("--ppo.")), f"--use_async_envs={str(budget.async_envs).lower()}",
            "--env_eval_freq=0", *options, *([f"--n_workers={budget.n_workers}"] if budget.n_workers else []),
            f"--output_dir={out}"]  # fmt: skip


def reinforcement_learning(
    bench: Benchmark, start: Path, dataset: Path, tasks: list[str], out: Path, budget: RLBudget,
    *options: str,
) -> Path:  # fmt: skip
    """DCRL: ``lerobot-dcrl-rl`` (PPO) from the checkpoint ``start`` on ``tasks``, demonstrations from
    ``dataset``; resumed from its newest checkpoint."""
    done = out / "done"
    flags = rl_flags(bench, start, dataset, tasks, out, budget, *options)
    require_same_recipe(out, flags)
    if not done.is_file():
        # a run that stopped before its first checkpoint starts again from ``start`` (rl.checkpoint.prepare_run)
        resume = ["--resume=true"] if out.is_dir() else []
        run([BIN / "lerobot-dcrl-rl", *flags, *resume], out.with_name(out.name + ".log"))
        done.write_text("")
    return out / "checkpoints" / "last" / PRETRAINED


def _same_setting(flag_value: str, stored) -> bool:
    if stored is None:
        return flag_value.lower() in ("null", "none")
    if isinstance(stored, bool):
        return flag_value.lower() == str(stored).lower()
    try:
        return float(flag_value) == float(stored)
    except (TypeError, ValueError):
        return flag_value == str(stored)


def trained_ppo(out: Path) -> dict | None:
    """The PPO settings the RL stage at ``out`` was trained with (its newest checkpoint's: ``checkpoint_ppo``), or
    None before its first checkpoint."""
    return checkpoint_ppo(out / "checkpoints" / "last" / PRETRAINED)


def checkpoint_ppo(pretrained: Path) -> dict | None:
    """The PPO settings an RL checkpoint (a ``pretrained_model`` directory) was trained with, from its
    ``rl_config.json`` (settings it predates count as Table 2's, the defaults of their day; an actor rate of None
    as the rate it stands for, ``learning_rate``); None for a checkpoint no RL stage wrote."""
    from lerobot_dcrl.rl.configuration_rl import RL_CONFIG_NAME, TABLE_2, PPOConfig

    stored = Path(pretrained) / RL_CONFIG_NAME
    if not stored.is_file():
        return None
    ppo = {**asdict(PPOConfig()), **TABLE_2, **json.loads(stored.read_text())["ppo"]}
    actor_rate = ppo["learning_rate"] if ppo["actor_learning_rate"] is None else ppo["actor_learning_rate"]
    return {**ppo, "actor_learning_rate": actor_rate}


def require_same_recipe(out: Path, flags: list[str]) -> None:
    """Refuse to reuse or resume the RL stage at ``out`` if its newest checkpoint was trained with other PPO
    settings than ``flags`` give (a scale's recipe changed since): its cells would be reported as the new
    recipe's (``trained_ppo``)."""
    if (ppo := trained_ppo(out)) is None:
        return
    asked = dict(f.removeprefix("--ppo.").split("=", 1) for f in flags if f.startswith("--ppo."))
    if differ := [f"{name}={value} (trained: {ppo.get(name)})" for name, value in asked.items()
                  if name in ppo and not _same_setting(value, ppo[name])]:  # fmt: skip
        raise ValueError(f"{out} was trained with another RL recipe: {', '.join(differ)}; move it aside to train "
                         "the new recipe, or give the recipe it was trained with")  # fmt: skip


@dataclass(frozen=True)
class ReptileBudget:
    outer_updates: int
    inner_updates: int
    batch_size: int
    save_every: int
    early_stopping_share: float = 0.0  # held out of each task's episodes; 0: the last checkpoint, no stopping


def reptile(bench: Benchmark, dataset: Path, out: Path, budget: ReptileBudget) -> Path:
    """DCBC+REPTILE (Table 4's rates; budgets from the scale); resumes from its newest checkpoint. With
    ``budget.early_stopping_share``, as ``behaviour_cloning``: the checkpoint of lowest held-out loss."""
    done = out / "done"
    if not done.is_file():
        fit = fitting_set(bench, dataset, budget.early_stopping_share)
        run([BIN / "lerobot-dcrl-reptile", f"--dataset.root={fit}",
             f"--dataset.repo_id={bench.repo_id}", f"--output_dir={out}", f"--outer_updates={budget.outer_updates}",
             f"--inner_updates={budget.inner_updates}", f"--batch_size={budget.batch_size}",
             f"--save_every={budget.save_every}"],
            out.with_name(out.name + ".log"))  # fmt: skip
        done.write_text("")
    if budget.early_stopping_share:
        return early_stop(bench, dataset, out, budget.early_stopping_share)
    checkpoints = sorted(p for p in (out / "checkpoints").iterdir() if p.name.isdigit())
    return checkpoints[-1] / PRETRAINED


def finetune(
    bench: Benchmark,
    start: Path,
    dataset: Path,
    task: str,
    out: Path,
    batch_size: int,
    max_steps: int,
) -> Path:
    """Few-shot fine-tuning (supplementary 3.3) on the demonstrations of ``task`` (by name) in ``dataset``."""
    if not (out / "finetune.json").is_file():
        run([BIN / "lerobot-dcrl-finetune", f"--policy.path={start}",
             f"--dataset.root={dataset}", f"--dataset.repo_id={bench.repo_id}", f"--task={task}",
             f"--output_dir={out}", f"--batch_size={batch_size}", f"--max_steps={max_steps}"],
            out.with_name(out.name + ".log"))  # fmt: skip
    return out / PRETRAINED


# -- evaluation ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EvalBudget:
    episodes: int
    batch_size: int


def protocol(
    bench: Benchmark, policy: Path, demos: Path | None, tasks: list[str], n_demos: list[int], out: Path,
    budget: EvalBudget, *options: str, in_process: bool = False,
) -> ProtocolResult:  # fmt: skip
    """The evaluation protocol (supplementary 3.2) through LeRobot's eval loop; returns its ``protocol.json``,
    typed (``ProtocolResult``; ``.stored``: the file as written).
    ``in_process``: run it in this process (no second LeRobot start-up, ~10 s; for many short evaluations)."""
    results = out / "protocol.json"
    cached = json.loads(results.read_text()) if results.is_file() else None
    if cached is not None:  # only the same checkpoint's (a stage trained again keeps its path)
        require_same_policy(cached, policy_fingerprint(policy), results)
    complete = cached is not None and all(ProtocolResult.from_json(cached).covers(n, tasks) for n in n_demos)
    if not complete:
        demo_args = [f"--env.demo_repo_id={bench.repo_id}", f"--env.demo_root={demos}"] if demos else []
        flags = [*bench.env_args, f"--env.task={','.join(tasks)}", *demo_args, f"--n_demos={json.dumps(n_demos)}",
                 f"--eval.n_episodes={budget.episodes}", f"--eval.batch_size={budget.batch_size}", *options,
                 f"--output_dir={out}"]  # fmt: skip
        if in_process:
            from lerobot_dcrl.evaluation.protocol import protocol_config, run_protocol

            run_protocol(protocol_config(policy, flags))
        else:
            run(
                [BIN / "lerobot-dcrl-eval", f"--policy.path={policy}", *flags],
                out.with_name(out.name + ".log"),
            )
    return ProtocolResult.load(results)
