"""The RL stage's training envs: parallel worker processes, each running episodes of many training tasks.

Sub-env ``i`` of ``n`` owns the training tasks ``i, i + n, i + 2n, ...`` (every task belongs to some sub-env;
with more sub-envs than tasks, tasks repeat) and draws one of them uniformly at every reset, from its seeded
RNG; its task envs are built on first use and kept. Every sub-env freezes after its episode ends (LeRobot's
``FreezeAfterEpisodeEnd``): a rollout round runs one episode per sub-env, all started together, so that the
policy's batched demonstration encoding and history cache (the ones evaluation uses) serve the whole round.
The training envs carry no demonstrations: the trainer draws each episode's collection from the same bank it
checks, in the main process, instead of shipping (5, 500, 43) arrays from every worker at every step.
"""

from collections.abc import Callable
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np


class MultiTaskEnv(gym.Env):
    """Episodes of a task drawn uniformly from ``tasks`` at each reset; ``info["task"]`` names it."""

    def __init__(self, tasks: list[str], make_env: Callable[..., gym.Env]):
        super().__init__()
        if not tasks:
            raise ValueError("a multi-task env needs at least one task")
        self.tasks = list(tasks)
        self._make_env = make_env
        self._envs: dict[int, gym.Env] = {}
        self.task_index = 0
        first = self._env(0)
        self.observation_space = first.observation_space
        self.action_space = first.action_space
        self.metadata = first.metadata
        self._max_episode_steps = first.unwrapped._max_episode_steps

    def _env(self, index: int) -> gym.Env:
        if index not in self._envs:
            self._envs[index] = self._make_env(task=self.tasks[index])
        return self._envs[index]

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        self.task_index = int(self.np_random.integers(len(self.tasks)))
        task_seed = int(self.np_random.integers(2**31 - 1))
        observation, info = self._env(self.task_index).reset(seed=task_seed, options=options)
        return observation, {**info, "task": self.tasks[self.task_index]}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        observation, reward, terminated, truncated, info = self._env(self.task_index).step(action)
        return observation, reward, terminated, truncated, {**info, "task": self.tasks[self.task_index]}

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


def tasks_of_sub_env(tasks: list[str], index: int, n_envs: int) -> list[str]:
    """The training tasks sub-env ``index`` of ``n_envs`` draws from."""
    return [tasks[i % len(tasks)] for i in range(index, max(n_envs, len(tasks)), n_envs)]


def make_training_envs(
    tasks: list[str], make_env: Callable[..., gym.Env], n_envs: int, use_async: bool = True
) -> gym.vector.VectorEnv:
    """``n_envs`` multi-task sub-envs, in worker processes (forkserver) unless ``use_async`` is False."""
    from lerobot.envs.utils import freeze_after_episode_end

    factories = [
        freeze_after_episode_end(partial(MultiTaskEnv, tasks_of_sub_env(tasks, i, n_envs), make_env))
        for i in range(n_envs)
    ]
    mode = gym.vector.AutoresetMode.NEXT_STEP
    if use_async and n_envs > 1:
        return gym.vector.AsyncVectorEnv(factories, context="forkserver", autoreset_mode=mode)
    return gym.vector.SyncVectorEnv(factories, autoreset_mode=mode)


def episode_tasks(info: dict, n_envs: int) -> list[str]:
    """Each sub-env's task, from a vector env's reset info."""
    return [str(task) for task in np.asarray(info["task"], dtype=object).reshape(n_envs)]
