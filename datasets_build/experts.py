"""Experts that demonstrate tasks, and the rollout of one demonstration episode.

An expert maps a state to an action. Meta-World: ``scripted`` is Meta-World's hand-written
``Sawyer...V3Policy`` for the task (39-dim observation -> 4-dim action in [-1, 1]). Mazes: ``planner``
(``datasets_build.maze_planner``) returns an action index. ``ppo`` (both benchmarks) is the committed PPO
expert of the task (``datasets_build.expert_store``). Demonstrator noise (the paper's suboptimal demonstrators, continuous actions only) is added
here: the executed action is ``clip(expert(s) + N(0, sigma^2 I), -1, 1)``, and that is what gets recorded.
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import gymnasium as gym
import numpy as np

from lerobot_dcrl.envs import metaworld_tasks


class Expert(Protocol):
    kind: str
    details: dict  # what this expert is, recorded per task in the dataset's provenance and card

    def act(self, observation: np.ndarray) -> np.ndarray: ...


class ScriptedMetaworldExpert:
    """Meta-World's scripted ``Sawyer...V3Policy`` (reads the full 39-dim observation, goal included)."""

    kind = "scripted"

    def __init__(self, task: str):
        import metaworld.policies

        name = metaworld_tasks.expert_policy_class_name(task)
        self._policy = getattr(metaworld.policies, name)()
        self.details = {"policy": f"metaworld.policies.{name}"}

    def act(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(self._policy.get_action(observation), dtype=np.float32)


def _maze_planner(benchmark: str, task: str) -> Expert:
    from datasets_build.maze_planner import MazePlannerExpert

    return MazePlannerExpert(task)


def _ppo(benchmark: str, task: str) -> Expert:
    from datasets_build.expert_store import PPOExpert

    return PPOExpert(benchmark, task)


EXPERT_KINDS: dict[str, Callable[[str, str], Expert]] = {
    "scripted": lambda benchmark, task: ScriptedMetaworldExpert(task),
    "planner": _maze_planner,
    "ppo": _ppo,
}


def check_expert_kind(kind: str) -> None:
    if kind not in EXPERT_KINDS:
        raise ValueError(f"unknown expert kind {kind!r}; available: {sorted(EXPERT_KINDS)}")


def make_expert(kind: str, task: str, benchmark: str = "metaworld") -> Expert:
    """The ``kind`` expert of ``benchmark``'s ``task`` (``ppo`` loads the committed one from ``experts/``)."""
    check_expert_kind(kind)
    return EXPERT_KINDS[kind](benchmark, task)


@dataclass
class Episode:
    """One rollout: per step t, the observation s_t, the executed action a_t and what the step returned."""

    states: np.ndarray  # (T, state_dim) float32
    actions: np.ndarray  # (T, action_dim) float32, or (T, 1) int64 action indices
    rewards: np.ndarray  # (T,) float32 (Meta-World: the paper's modified reward)
    successes: np.ndarray  # (T,) bool
    dones: np.ndarray  # (T,) bool
    columns: dict[str, np.ndarray]  # extra per-step float32 columns read from the step infos

    @property
    def success(self) -> bool:
        return bool(self.successes.any())

    @property
    def length(self) -> int:
        return len(self.actions)


@dataclass(frozen=True)
class DemonstratorVariant:
    """How the demonstrator departs from its expert (continuous actions only).

    ``action_noise_std``: the paper's suboptimal demonstrators, Gaussian noise of that standard deviation.
    ``action_scale`` and ``action_delay``: a domain-shifted demonstrator (standing in for the paper's
    LIMS2-AMBIDEX robot, which Meta-World does not have): the executed action is the expert's action of
    ``action_delay`` steps earlier (zeros before the first), times ``action_scale``, as a robot with other
    actuation gains and latency would execute it.
    """

    action_noise_std: float = 0.0
    action_scale: float = 1.0
    action_delay: int = 0

    @property
    def is_identity(self) -> bool:
        return self == DemonstratorVariant()


def rollout_episode(
    env: gym.Env,
    expert: Expert,
    seed: int,
    variant: DemonstratorVariant = DemonstratorVariant(),
    info_columns: dict[str, str] | None = None,
) -> Episode:
    """Run ``expert`` (as ``variant`` alters it) in ``env`` from the initial state of ``seed`` until success or
    the time limit. ``info_columns`` maps an extra column name to the step-info key whose value it records."""
    info_columns = info_columns or {}
    noise_rng = np.random.default_rng(seed)
    pending: list[np.ndarray] = []
    observation, _ = env.reset(seed=seed)
    states, actions, rewards, successes, dones = [], [], [], [], []
    columns: dict[str, list] = {name: [] for name in info_columns}
    done = False
    while not done:
        state = observation["agent_pos"]
        action = expert.act(state)
        if np.issubdtype(action.dtype, np.floating):  # continuous: what the env executes, clipped to [-1, 1]
            pending.append(action)
            action = pending.pop(0) if len(pending) > variant.action_delay else np.zeros_like(action)
            noise = noise_rng.normal(0.0, variant.action_noise_std, size=action.shape)
            action = np.clip(variant.action_scale * action + noise, -1.0, 1.0).astype(np.float32)
        observation, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        states.append(state)
        actions.append(action)
        rewards.append(reward)
        successes.append(info["is_success"])
        dones.append(done)
        for name, key in info_columns.items():
            columns[name].append(info[key])
    return Episode(
        states=np.stack(states),
        actions=np.stack(actions),
        rewards=np.asarray(rewards, dtype=np.float32),
        successes=np.asarray(successes, dtype=bool),
        dones=np.asarray(dones, dtype=bool),
        columns={name: np.asarray(values, dtype=np.float32) for name, values in columns.items()},
    )
