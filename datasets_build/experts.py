"""Experts that demonstrate Meta-World tasks, and the rollout of one demonstration episode.

An expert maps Meta-World's 39-dim observation to a 4-dim action in [-1, 1]. ``scripted`` is Meta-World's
hand-written ``Sawyer...V3Policy`` for the task; the PPO experts of a later issue plug in through
``make_expert``. Demonstrator noise (the paper's suboptimal demonstrators) is added here: the executed
action is ``clip(expert(s) + N(0, sigma^2 I), -1, 1)``, and that executed action is what gets recorded.
"""

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from lerobot_dcrl.envs import metaworld_tasks
from lerobot_dcrl.envs.metaworld_env import DcrlMetaworldEnv


class Expert(Protocol):
    kind: str

    def act(self, observation: np.ndarray) -> np.ndarray: ...


class ScriptedMetaworldExpert:
    """Meta-World's scripted ``Sawyer...V3Policy`` (reads the full 39-dim observation, goal included)."""

    kind = "scripted"

    def __init__(self, task: str):
        import metaworld.policies

        self._policy = getattr(metaworld.policies, metaworld_tasks.expert_policy_class_name(task))()

    def act(self, observation: np.ndarray) -> np.ndarray:
        return np.asarray(self._policy.get_action(observation), dtype=np.float32)


EXPERT_KINDS = {"scripted": ScriptedMetaworldExpert}


def check_expert_kind(kind: str) -> None:
    if kind not in EXPERT_KINDS:
        raise ValueError(f"unknown expert kind {kind!r}; available: {sorted(EXPERT_KINDS)}")


def make_expert(kind: str, task: str) -> Expert:
    check_expert_kind(kind)
    return EXPERT_KINDS[kind](task)


@dataclass
class Episode:
    """One rollout: per step t, the observation s_t, the executed action a_t and what the step returned."""

    states: np.ndarray  # (T, 39) float32
    actions: np.ndarray  # (T, 4) float32
    rewards: np.ndarray  # (T,) float32, the paper's modified reward
    original_rewards: np.ndarray  # (T,) float32, Meta-World's reward
    successes: np.ndarray  # (T,) bool
    dones: np.ndarray  # (T,) bool

    @property
    def success(self) -> bool:
        return bool(self.successes.any())

    @property
    def length(self) -> int:
        return len(self.actions)


def rollout_episode(
    env: DcrlMetaworldEnv, expert: Expert, seed: int, action_noise_std: float = 0.0
) -> Episode:
    """Run ``expert`` in ``env`` from the initial state of ``seed`` until success or the time limit."""
    noise_rng = np.random.default_rng(seed)
    observation, _ = env.reset(seed=seed)
    states, actions, rewards, original_rewards, successes, dones = [], [], [], [], [], []
    done = False
    while not done:
        state = observation["agent_pos"]
        action = expert.act(state)
        if action_noise_std > 0:
            action = action + noise_rng.normal(0.0, action_noise_std, size=action.shape).astype(np.float32)
        action = np.clip(action, -1.0, 1.0).astype(np.float32)
        observation, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        states.append(state)
        actions.append(action)
        rewards.append(reward)
        original_rewards.append(info["original_reward"])
        successes.append(info["is_success"])
        dones.append(done)
    return Episode(
        states=np.stack(states),
        actions=np.stack(actions),
        rewards=np.asarray(rewards, dtype=np.float32),
        original_rewards=np.asarray(original_rewards, dtype=np.float32),
        successes=np.asarray(successes, dtype=bool),
        dones=np.asarray(dones, dtype=bool),
    )
