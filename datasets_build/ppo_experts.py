"""Per-task PPO experts (supplementary Table 5), trained with stable-baselines3, warm-started from the script.

From-scratch PPO does not reach high success on 110 tasks within 2 CPU cores (docs/experts.md), so an expert
is obtained in phases, each recorded in its manifest:
  1. behaviour cloning of the scripted (Meta-World) or planner (maze) expert: maximum likelihood of the
     demonstrator's actions under the PPO policy (``bc_episodes`` episodes, ``bc_epochs`` passes);
  2. value warm-up: the value network alone regresses the discounted returns of those episodes, so that the
     first PPO updates do not move a good policy with a random critic's advantages;
  3. PPO on the task's reward (the paper's modified reward for Meta-World: a success-seeking, telescoping
     reward; the paper's navigation reward for mazes) for ``ppo_frames`` frames.
The quality gate evaluates the deterministic policy on ``gate_episodes`` fresh seeded episodes; an expert is
accepted at ``gate_success`` (0.9 Meta-World, 0.95 mazes). Weights are saved as safetensors with a JSON
manifest (no pickle), under ``experts/<benchmark>/<task>/``. An expert in training lives under
``experts/.staging/<benchmark>/<task>/`` (ignored by git) and is moved into place when it is done, so a running or
killed trainer never leaves a half-trained expert among the committed ones; a killed run resumes from the last
saved phase or PPO checkpoint there (the optimizer state restarts).
"""

import dataclasses
import shutil
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from datasets_build.benchmarks import Demonstrators, get_demonstrators
from datasets_build.expert_store import (
    EXPERTS_DIR,
    MANIFEST_FILE,
    STAGING_DIR,
    WEIGHTS_FILE,
    PPOSettings,
    default_settings,
    deterministic_actor,
    expert_dir,
    expert_input,
    input_name,
    make_training_env,
    policy_kwargs,
    read_manifest,
    save_expert,
    staging_dir,
)
from datasets_build.experts import make_expert, rollout_episode
from lerobot_dcrl.atomic import (
    building,
    exclusive,
    remove_directory,
    remove_stale,
    replace_directory,
    write_json,
)
from lerobot_dcrl.checks import readable_weights, require_finite_numbers
from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.returns import returns_to_go

GATE_SEED = 200_000  # far from the export (100000+) and lerobot-eval (1000+) seeds
SELECTION_SEED = 300_000  # model selection during PPO: never the gate's episodes
BEST_WEIGHTS_FILE = "best_policy.safetensors"  # the selected weights while PPO runs (removed when done)


def gate_success(bench: Demonstrators) -> float:
    return 0.95 if bench.benchmark.discrete_actions else 0.9


def make_ppo(benchmark: str, task: str, settings: PPOSettings, n_envs: int | None = None):
    """A stable-baselines3 PPO with Table 5's settings on ``n_envs`` copies of the task's env."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    n_envs = n_envs or settings.n_envs
    factories = [partial(make_training_env, benchmark, task) for _ in range(n_envs)]
    vec_env = SubprocVecEnv(factories, start_method="forkserver") if n_envs > 1 else DummyVecEnv(factories)
    return PPO(
        "MlpPolicy",
        vec_env,
        learning_rate=lambda progress_remaining: settings.learning_rate * progress_remaining,
        n_steps=settings.update_timesteps // n_envs,
        batch_size=settings.batch_size,
        n_epochs=settings.n_epochs,
        gamma=settings.gamma,
        gae_lambda=settings.gae_lambda,
        clip_range=settings.clip_range,
        ent_coef=settings.ent_coef,
        vf_coef=settings.vf_coef,
        max_grad_norm=settings.max_grad_norm,
        policy_kwargs=policy_kwargs(settings),
        seed=settings.seed,
        device="cpu",
        verbose=0,
    )


# -- warm start ---------------------------------------------------------------------------------------------
def expert_demonstrations(benchmark: str, task: str, settings: PPOSettings) -> tuple[np.ndarray, ...]:
    """States, actions and discounted returns-to-go of the scripted/planner expert's episodes."""
    bench = get_demonstrators(benchmark)
    env = bench.make_env(task)
    expert = make_expert(bench.teacher, task, benchmark)
    encode = expert_input(benchmark, task)
    states, actions, returns = [], [], []
    for i in tqdm(
        range(settings.bc_episodes), desc=f"warm start: {bench.teacher} episodes", unit="ep", leave=False
    ):
        episode = rollout_episode(env, expert, seed=settings.seed + i)
        states.append(np.stack([encode(state) for state in episode.states]))
        actions.append(episode.actions)
        returns.append(returns_to_go(episode.rewards, settings.gamma))
    env.close()
    return np.concatenate(states), np.concatenate(actions), np.concatenate(returns)


def behaviour_clone(policy, states: np.ndarray, actions: np.ndarray, settings: PPOSettings) -> float:
    """Fit the policy to the demonstrator by maximum likelihood; returns the final mean negative log-likelihood."""
    obs = torch.as_tensor(states, dtype=torch.float32)
    target = torch.as_tensor(actions)
    target = target.squeeze(-1).long() if policy.action_space.shape == () else target.float()
    params = [p for name, p in policy.named_parameters() if "value" not in name and "vf" not in name]
    optimizer = torch.optim.Adam(params, lr=settings.bc_learning_rate)
    nll = torch.tensor(0.0)
    for _ in tqdm(range(settings.bc_epochs), desc="warm start: behaviour cloning", unit="epoch", leave=False):
        _, log_prob, _ = policy.evaluate_actions(obs, target)
        nll = -log_prob.mean()
        optimizer.zero_grad()
        nll.backward()
        optimizer.step()
    return nll.item()


def warm_up_value(policy, states: np.ndarray, returns: np.ndarray, settings: PPOSettings) -> float:
    """Regress the value network alone on the demonstrations' returns; returns the final mean squared error."""
    obs = torch.as_tensor(states, dtype=torch.float32)
    target = torch.as_tensor(returns, dtype=torch.float32)
    params = list(policy.mlp_extractor.value_net.parameters()) + list(policy.value_net.parameters())
    optimizer = torch.optim.Adam(params, lr=settings.bc_learning_rate)
    error = torch.tensor(0.0)
    for _ in tqdm(range(settings.value_epochs), desc="value warm-up", unit="epoch", leave=False):
        error = (policy.predict_values(obs).squeeze(-1) - target).pow(2).mean()
        optimizer.zero_grad()
        error.backward()
        optimizer.step()
    return error.item()


# -- evaluation, saving, loading ----------------------------------------------------------------------------
def evaluate_expert(
    act, benchmark: str, task: str, episodes: int, seed: int = GATE_SEED, phase: str = "gate"
) -> tuple[float, float]:
    """Success rate and mean return of ``act(state) -> action`` over seeded episodes (``phase``: the bar's name)."""
    env = make_training_env(benchmark, task)
    successes, returns = [], []
    for i in tqdm(range(episodes), desc=phase, unit="ep", leave=False):
        observation, _ = env.reset(seed=seed + i)
        done, total, info = False, 0.0, {}
        while not done:
            observation, reward, terminated, truncated, info = env.step(act(observation))
            total += reward
            done = terminated or truncated
        successes.append(info["is_success"])
        returns.append(total)
    env.close()
    return float(np.mean(successes)), float(np.mean(returns))


# -- training with phases, checkpoints and the gate ---------------------------------------------------------
def progress_callback(total: int, on_update: Callable[[int], None]):
    """A stable-baselines3 callback: a tqdm bar over PPO frames with the running success rate (last 100
    episodes), and ``on_update(frames)`` before every rollout, when the weights have been trained on exactly
    ``frames`` frames of this ``learn`` call (the checkpoint and the model selection)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Progress(BaseCallback):
        def _on_training_start(self) -> None:
            self.bar = tqdm(total=total, unit="frame", desc="ppo")
            self.successes: list[bool] = []

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if done:
                    self.successes = [*self.successes[-99:], bool(info.get("is_success", False))]
            if self.successes:
                self.bar.set_postfix(success=f"{np.mean(self.successes):.0%}")
            return True

        def _on_rollout_start(self) -> None:
            on_update(self.num_timesteps)

        def _on_training_end(self) -> None:
            self.bar.close()

    return Progress()


def _without_budget(settings: dict) -> dict:
    """What must match to continue an expert: everything but the budget and the model selection."""
    return {
        k: v for k, v in settings.items() if k not in ("ppo_frames", "selection_episodes", "selection_every")
    }


class ModelSelection:
    """Keeps the best weights seen during PPO (success, then return, of the deterministic policy over
    ``selection_episodes`` episodes at SELECTION_SEED+), so that PPO degrading a warm-started policy cannot
    make the committed expert worse than its best point. Measured: handle-pull-side-v3 fell from 68% at 200k
    PPO frames to 38% at 400k. State lives in the manifest and ``best_policy.safetensors`` (resumable)."""

    def __init__(
        self, model, benchmark: str, task: str, settings: PPOSettings, manifest: dict, directory: Path
    ):
        self.model, self.benchmark, self.task, self.settings = model, benchmark, task, settings
        self.path = directory / BEST_WEIGHTS_FILE
        self.record = manifest.setdefault("selection", {"evaluations": []})
        if "best" in self.record and not self.path.is_file():  # continuing a finished expert: its weights
            self._keep_current_weights()

    @property
    def enabled(self) -> bool:
        return self.settings.selection_episodes > 0

    def due(self, ppo_frames: int) -> bool:
        done = [frames for frames, *_ in self.record["evaluations"]]
        return self.enabled and (not done or ppo_frames - done[-1] >= self.settings.selection_every)

    def evaluate(self, ppo_frames: int) -> None:
        """Score the current weights; keep them if they are the best so far."""
        act = deterministic_actor(self.model.policy)
        score = evaluate_expert(
            act,
            self.benchmark,
            self.task,
            self.settings.selection_episodes,
            SELECTION_SEED,
            "model selection",
        )
        self.record["evaluations"].append([ppo_frames, *score])
        best = self.record.get("best")
        if best is None or tuple(score) > tuple(best[1:]):
            self.record["best"] = [ppo_frames, *score]
            self._keep_current_weights()

    def _keep_current_weights(self) -> None:
        weights = {k: v.detach().contiguous() for k, v in self.model.policy.state_dict().items()}
        save_file(weights, str(self.path.with_suffix(".tmp")))
        self.path.with_suffix(".tmp").replace(self.path)

    def restore_best(self) -> None:
        """Load the best weights into the model (when selection ran)."""
        if self.enabled and self.path.is_file():
            self.model.policy.load_state_dict(load_file(str(self.path)))

    def discard(self) -> None:
        """Forget the temporary best weights (the committed ones are the selected ones)."""
        self.path.unlink(missing_ok=True)


def train_expert(
    benchmark: str, task: str, settings: PPOSettings | None = None, root: Path = EXPERTS_DIR
) -> dict:
    """Train (or resume) ``task``'s expert through the phases; returns its manifest.

    Finished experts are skipped, except that a larger ``ppo_frames`` budget continues the PPO phase of an
    expert the gate rejected (the learning-rate annealing restarts over the added frames). Training happens in
    ``staging_dir``; the finished expert replaces ``expert_dir`` in one rename. A second trainer of the same
    task (and root) refuses at once while this one runs.
    """
    get_demonstrators(benchmark).benchmark.check_task(task)
    settings = settings or default_settings(benchmark)
    with exclusive(expert_lock_file(benchmark, task, root), f"the {benchmark} expert of {task!r} in {root}"):
        return _train_expert(benchmark, task, settings, root)


def expert_lock_file(benchmark: str, task: str, root: Path = EXPERTS_DIR) -> Path:
    """The advisory lock of one task's expert (beside its staging directory, ignored by git)."""
    return staging_dir(benchmark, task, root).with_name(task + ".lock")


def _train_expert(benchmark: str, task: str, settings: PPOSettings, root: Path) -> dict:
    bench = get_demonstrators(benchmark)
    final, directory = expert_dir(benchmark, task, root), staging_dir(benchmark, task, root)
    for path in (final, directory):  # a killed run's trash or partial copy beside them (marked, ours)
        remove_stale(path)
    in_training = read_manifest(directory)
    manifest = in_training or read_manifest(final)
    if manifest is not None:
        if _without_budget(manifest["settings"]) != _without_budget(dataclasses.asdict(settings)):
            raise ValueError(
                f"{final} holds an expert trained with other settings; delete it or use the same ones"
            )
        more_budget = settings.ppo_frames > manifest["frames"]["ppo"]
        if manifest["phase"] == "done" and (manifest["accepted"] or not more_budget):
            return manifest
        if in_training is None:  # continue a finished, rejected expert on a copy (whole or none)
            with building(directory) as copy:
                shutil.copytree(final, copy, ignore=shutil.ignore_patterns("*.tmp"))
        if manifest["phase"] == "done":
            manifest["phase"] = "ppo"
        manifest["settings"] = dataclasses.asdict(settings)
    start = time.perf_counter()
    model = make_ppo(benchmark, task, settings)
    manifest = manifest or {
        "benchmark": benchmark, "task": task, "algorithm": "PPO (stable-baselines3 2.9.2), BC warm start",
        "input": input_name(bench),
        "settings": dataclasses.asdict(settings), "phase": "new", "frames": {"bc": 0, "ppo": 0}, "wall_s": 0.0,
    }  # fmt: skip
    if manifest["phase"] != "new":
        with readable_weights(directory / WEIGHTS_FILE):
            model.policy.load_state_dict(load_file(str(directory / WEIGHTS_FILE)))

    def checkpoint(phase: str, ppo_frames: int | None = None) -> None:
        manifest["phase"] = phase
        if ppo_frames is not None:
            manifest["frames"]["ppo"] = ppo_frames
        manifest["wall_s"] = round(manifest["wall_s"] + time.perf_counter() - checkpoint.since, 1)
        checkpoint.since = time.perf_counter()
        save_expert(model.policy, directory, manifest)

    checkpoint.since = start
    if manifest["phase"] == "new":
        states, actions, returns = expert_demonstrations(benchmark, task, settings)
        manifest["frames"]["bc"] = len(states)
        manifest["bc_nll"] = behaviour_clone(model.policy, states, actions, settings)
        manifest["value_mse"] = warm_up_value(model.policy, states, returns, settings)
        checkpoint("warm_started")
    selection = ModelSelection(model, benchmark, task, settings, manifest, directory)
    if selection.due(manifest["frames"]["ppo"]):
        selection.evaluate(manifest["frames"]["ppo"])
        checkpoint(manifest["phase"])
    remaining = settings.ppo_frames - manifest["frames"]["ppo"]
    if remaining > 0:
        done_before = manifest["frames"]["ppo"]

        def before_rollout(frames: int) -> None:
            if selection.due(done_before + frames):
                selection.evaluate(done_before + frames)
            checkpoint("ppo", done_before + frames)

        model.learn(total_timesteps=remaining, callback=progress_callback(remaining, before_rollout))
        if selection.enabled:
            selection.evaluate(settings.ppo_frames)  # the final weights
    model.get_env().close()
    selection.restore_best()
    checkpoint("ppo", settings.ppo_frames)  # the selected weights: a kill during the gate resumes here
    success, mean_return = evaluate_expert(
        deterministic_actor(model.policy), benchmark, task, settings.gate_episodes
    )
    manifest.update(
        gate_success_rate=success, gate_mean_return=mean_return, gate_episodes=settings.gate_episodes,
        accepted=success >= gate_success(bench),
    )  # fmt: skip
    checkpoint("done", settings.ppo_frames)
    selection.discard()
    final.parent.mkdir(parents=True, exist_ok=True)
    replace_directory(directory, final)
    return manifest


def _attempt_summary(manifest: dict) -> dict:
    keys = ("settings", "frames", "wall_s", "gate_success_rate", "gate_mean_return")
    return {key: manifest[key] for key in keys}


def retry_expert(benchmark: str, task: str, settings: PPOSettings, root: Path = EXPERTS_DIR) -> dict:
    """A fresh attempt, with other ``settings`` (e.g. a lower learning rate, more BC data), at an expert the gate
    rejected. The attempt trains (resumably) under the staging directory; the one with the higher gate success
    is kept in ``expert_dir``, and the other's figures are recorded in the kept manifest's ``attempts``.
    Accepted experts, missing ones (train them first) and settings already tried are left as they are."""
    with exclusive(expert_lock_file(benchmark, task, root), f"the {benchmark} expert of {task!r} in {root}"):
        return _retry_expert(benchmark, task, settings, root)


def _retry_expert(benchmark: str, task: str, settings: PPOSettings, root: Path) -> dict:
    attempt_root = root / STAGING_DIR / "retries"
    attempt_dir = expert_dir(benchmark, task, attempt_root)
    for path in (expert_dir(benchmark, task, root), attempt_dir):  # a killed retry's trash (marked, ours)
        remove_stale(path)
    committed = read_manifest(expert_dir(benchmark, task, root))
    if committed is None or committed["phase"] != "done" or committed["accepted"]:
        return committed
    tried = [committed, *committed.get("attempts", [])]
    if any(
        _without_budget(old["settings"]) == _without_budget(dataclasses.asdict(settings)) for old in tried
    ):
        return committed
    attempt = train_expert(benchmark, task, settings, attempt_root)
    better = attempt["gate_success_rate"] > committed["gate_success_rate"]
    kept, other = (attempt, committed) if better else (committed, attempt)
    kept["attempts"] = [*committed.pop("attempts", []), _attempt_summary(other)]
    kept_dir = attempt_dir if better else expert_dir(benchmark, task, root)
    write_json(kept_dir / MANIFEST_FILE, kept)
    if better:
        replace_directory(attempt_dir, expert_dir(benchmark, task, root))
    if attempt_dir.exists():  # the worse attempt (the better one was moved into place)
        remove_directory(attempt_dir)
    return kept


@dataclasses.dataclass
class TrainExpertsConfig:
    """``lerobot-dcrl-train-experts``'s flags: which experts, where, and the settings that differ from Table 5's."""

    # The benchmark: metaworld or maze.
    benchmark: str = "metaworld"
    # Task spec, as for lerobot-dcrl-export (default: all the benchmark's tasks).
    tasks: str | None = None
    # PPO budget per task in frames (default: the benchmark's, 200k for Meta-World).
    ppo_frames: int | None = None
    # Parallel env processes.
    n_envs: int = PPOSettings.n_envs
    # Where the experts are written (default: the package's experts/).
    experts_root: Path = EXPERTS_DIR
    # PPO learning rate, linearly annealed to 0 (default 3e-4, Table 5).
    learning_rate: float | None = None
    # Warm-start episodes of the scripted policy (default: the benchmark's).
    bc_episodes: int | None = None
    # A fresh attempt, with these settings, at every rejected expert of --tasks (the better one is kept).
    retry_rejected: bool = False

    def __post_init__(self):
        require_finite_numbers(self)
        get_demonstrators(self.benchmark)  # an unknown one fails here, in one line


@one_line_errors("lerobot-dcrl-train-experts")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(TrainExpertsConfig, argv, "lerobot-dcrl-train-experts")
    bench = get_demonstrators(config.benchmark)
    flags = {
        "ppo_frames": config.ppo_frames,
        "learning_rate": config.learning_rate,
        "bc_episodes": config.bc_episodes,
    }
    changes = {name: value for name, value in flags.items() if value is not None}
    settings = default_settings(config.benchmark, n_envs=config.n_envs, **changes)
    train = retry_expert if config.retry_rejected else train_expert
    tasks = bench.benchmark.resolve_tasks(config.tasks or "all")
    bar = tqdm(tasks, desc=f"{config.benchmark} experts", unit="task")
    for task in bar:
        bar.set_postfix_str(task)
        manifest = train(config.benchmark, task, settings, config.experts_root)
        if manifest is None:
            tqdm.write(f"{task}: no committed expert to retry; train it first")
            continue
        verdict = "accepted" if manifest["accepted"] else "REJECTED (below the gate)"
        tqdm.write(
            f"{task}: success {manifest['gate_success_rate']:.0%} over {manifest['gate_episodes']} episodes, {verdict}"
        )


if __name__ == "__main__":
    main()
