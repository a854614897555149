"""The store of per-task PPO experts: their settings (supplementary Table 5), input encoding, files and loading.

An expert lives in ``experts/<benchmark>/<task>/``: ``policy.safetensors`` (a stable-baselines3
``ActorCriticPolicy``'s weights, no pickle) and ``manifest.json`` (settings, phases, gate). ``PPOExpert`` is the
exporter's ``--expert ppo``. Training them is ``datasets_build.ppo_experts`` (``lerobot-dcrl-train-experts``).
"""

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
from safetensors.torch import load_file, save_file
from torch import nn

from datasets_build.benchmarks import Demonstrators, get_demonstrators
from lerobot_dcrl.atomic import write_json
from lerobot_dcrl.checks import readable_weights, require_finite_numbers
from lerobot_dcrl.paths import package_data
from lerobot_dcrl.returns import DISCOUNT

# the committed experts: the repository's experts/, package data of datasets_build (symlink datasets_build/experts)
EXPERTS_DIR = package_data("datasets_build", "experts")
WEIGHTS_FILE = "policy.safetensors"
MANIFEST_FILE = "manifest.json"
STAGING_DIR = ".staging"  # experts in training, under the experts root (ignored by git)


@dataclasses.dataclass(frozen=True)
class PPOSettings:
    """Table 5, plus the warm-start phases and the gate."""

    clip_range: float = 0.2
    gamma: float = DISCOUNT
    gae_lambda: float = 0.95
    update_timesteps: int = 4096  # frames per PPO update, over all envs
    batch_size: int = 1024
    n_epochs: int = 6
    learning_rate: float = 3e-4  # linearly annealed to 0
    max_grad_norm: float = 0.5
    ent_coef: float = 1e-3
    vf_coef: float = 0.5
    hidden: int = 64  # 3 linear layers: 64, 64, output; tanh
    n_envs: int = 4
    bc_episodes: int = 50
    bc_epochs: int = 1500
    bc_learning_rate: float = 1e-3
    value_epochs: int = 500
    ppo_frames: int = 200_000
    gate_episodes: int = 100
    seed: int = 0
    selection_episodes: int = 20  # model selection during PPO (0: off), on seeds apart from the gate's
    selection_every: int = 50_000  # PPO frames between selection evaluations

    def __post_init__(self):
        require_finite_numbers(self)


# Per-benchmark departures from the defaults above. Mazes: more behaviour-cloning data (400 planner episodes:
# about 16k frames, cheap), half the PPO budget (behaviour cloning through the waypoint input already passes the
# gate: MAP02 100%), model selection on 100 episodes (they are short; on 20, a selected point scored 100% there
# and 87% at the gate).
BENCHMARK_SETTINGS: dict[str, dict] = {
    "metaworld": {},
    "maze": {"bc_episodes": 400, "ppo_frames": 100_000, "selection_episodes": 100},
}


def default_settings(benchmark: str, **changes) -> PPOSettings:
    """The settings a benchmark's experts are trained with, with ``changes`` (e.g. the budget) applied."""
    return PPOSettings(**{**BENCHMARK_SETTINGS[get_demonstrators(benchmark).name], **changes})


def input_name(bench: Demonstrators) -> str:
    """The name of the benchmark's expert input encoding, recorded in each manifest."""
    return "state" if bench.expert_input is None else bench.expert_input.__name__


def expert_input(benchmark: str, task: str) -> Callable[[np.ndarray], np.ndarray]:
    """The encoding of one state vector into ``task``'s expert's input (the identity for Meta-World)."""
    encoder_of = get_demonstrators(benchmark).expert_input
    return encoder_of(task) if encoder_of is not None else np.asarray


class ExpertObservation(gym.ObservationWrapper):
    """What an expert sees: the env's state vector through the benchmark's expert input encoding
    (``datasets_build.expert_inputs``); demonstrations are not part of an expert's input."""

    def __init__(self, env: gym.Env, benchmark: str, task: str):
        super().__init__(env)
        self.encode = expert_input(benchmark, task)
        dim = len(self.encode(env.observation_space["agent_pos"].sample()))
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), dtype=np.float32)

    def observation(self, observation: dict) -> np.ndarray:
        return self.encode(observation["agent_pos"])


def make_training_env(benchmark: str, task: str) -> gym.Env:
    return ExpertObservation(get_demonstrators(benchmark).make_env(task), benchmark, task)


def policy_kwargs(settings: PPOSettings) -> dict:
    arch = [settings.hidden, settings.hidden]
    return {"net_arch": {"pi": arch, "vf": arch}, "activation_fn": nn.Tanh}


def deterministic_actor(policy):
    def act(observation: np.ndarray) -> np.ndarray:
        action, _ = policy.predict(observation, deterministic=True)
        return np.asarray(action)

    return act


def save_expert(policy, directory: Path, manifest: dict) -> None:
    """Weights (safetensors) and manifest (JSON), each written atomically."""
    directory.mkdir(parents=True, exist_ok=True)
    weights = {k: v.detach().contiguous() for k, v in policy.state_dict().items()}
    save_file(weights, str(directory / (WEIGHTS_FILE + ".tmp")))
    (directory / (WEIGHTS_FILE + ".tmp")).replace(directory / WEIGHTS_FILE)
    write_json(directory / MANIFEST_FILE, manifest)


def load_expert_policy(directory: Path):
    """Rebuild an expert's stable-baselines3 policy from its manifest and safetensors weights."""
    from stable_baselines3.common.policies import ActorCriticPolicy

    manifest = json.loads((directory / MANIFEST_FILE).read_text())
    expected = input_name(get_demonstrators(manifest["benchmark"]))
    if manifest.get("input", "state") != expected:
        raise ValueError(
            f"the expert at {directory} sees its state through {manifest.get('input')!r}, not the current "
            f"{expected!r}; retrain it"
        )
    settings = PPOSettings(**manifest["settings"])
    env = make_training_env(manifest["benchmark"], manifest["task"])
    policy = ActorCriticPolicy(
        env.observation_space, env.action_space, lambda _: 0.0, **policy_kwargs(settings)
    )
    env.close()
    with readable_weights(directory / WEIGHTS_FILE):
        policy.load_state_dict(load_file(str(directory / WEIGHTS_FILE)))
    return policy.eval()


def expert_details(directory: Path) -> dict:
    """The manifest's facts a dataset records about the expert that demonstrated it."""
    manifest = json.loads((directory / MANIFEST_FILE).read_text())
    keys = ("algorithm", "input", "frames", "wall_s", "gate_success_rate", "gate_episodes", "accepted")
    # the committed experts are named as in the repository (experts/<benchmark>/<task>), wherever installed
    where = (
        Path("experts") / directory.relative_to(EXPERTS_DIR)
        if directory.is_relative_to(EXPERTS_DIR)
        else directory
    )
    return {
        "manifest": str(where / MANIFEST_FILE),
        "seed": manifest["settings"]["seed"],
        **{key: manifest[key] for key in keys if key in manifest},
    }


def expert_dir(benchmark: str, task: str, root: Path = EXPERTS_DIR) -> Path:
    return root / benchmark / task


def staging_dir(benchmark: str, task: str, root: Path = EXPERTS_DIR) -> Path:
    """Where ``task``'s expert lives while it trains (moved to ``expert_dir`` when done)."""
    return root / STAGING_DIR / benchmark / task


def read_manifest(directory: Path) -> dict | None:
    path = directory / MANIFEST_FILE
    return json.loads(path.read_text()) if path.is_file() else None


class PPOExpert:
    """A committed PPO expert as an exporter expert (``--expert ppo``): deterministic actions."""

    kind = "ppo"

    def __init__(self, benchmark: str, task: str, root: Path = EXPERTS_DIR):
        directory = expert_dir(benchmark, task, root)
        if not (directory / MANIFEST_FILE).is_file():
            raise FileNotFoundError(
                f"no PPO expert for {benchmark} task {task!r} at {directory}; train it first"
            )
        self.details = expert_details(directory)
        self._act = deterministic_actor(load_expert_policy(directory))
        self._encode = expert_input(benchmark, task)
        self._discrete = get_demonstrators(benchmark).benchmark.discrete_actions

    def act(self, observation: np.ndarray) -> np.ndarray:
        action = self._act(self._encode(observation))
        return action.reshape(1).astype(np.int64) if self._discrete else action.astype(np.float32)
