"""The plugin's env types as a LeRobot 0.7 simulator integration (``lerobot.sim.integrations.<env type>``).

LeRobot 0.7 builds every env of ``lerobot-eval`` (and of the env server) from its config's ``sim_settings()``:
the integration named by its ``type`` gives ``env_fns(task, n_envs, **kwargs)`` -> ``{suite: {task_id:
[factory, ...]}}`` and ``canonical_observation(obs)``, and LeRobot's ``LocalVectorEnv`` runs one task's
``n_envs`` envs with no autoreset (a finished env is not stepped again until the next reset). This module is
that integration for ``dcrl_metaworld`` and ``dcrl_maze``: ``register_sim_integrations`` makes it importable
under both names when the plugin is imported (LeRobot 0.7 only; 0.6.1 calls the configs' ``create_envs``).

What LeRobot 0.7 asks of a sim env, and how ours meet it (``LeRobotSimEnv``):

- dict observations with LeRobot keys: ``agent_pos`` -> ``observation.state``, the demonstrations ->
  ``observation.demos`` and ``observation.demo_lengths`` (LeRobot's own ``canonical_observation``);
- a 1-D ``Box`` action: the maze's discrete action (one index) is a ``Box`` of one value, rounded back;
- frames from the observation (``lerobot-eval``'s videos come from its first RGB observation, not from
  ``render()``): ``pixels`` is the env's ``render()`` at every step, which is black (free) for Meta-World with
  ``--env.render_frames=false`` and the cheap top-down drawing for the mazes;
- ``task_description`` and ``info["is_success"]`` (the envs' own).
"""

import sys
from functools import partial

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot_dcrl.envs.benchmarks import get_benchmark_by_env_type
from lerobot_dcrl.envs.demonstrations import make_env_with_demonstrations
from lerobot_dcrl.lerobot_compat import LEROBOT_07

if LEROBOT_07:
    from lerobot.sim.integrations.utils import canonical_observation

__all__ = ["LeRobotSimEnv", "canonical_observation", "env_fns"]


class LeRobotSimEnv(gym.Wrapper):
    """One env of ours as LeRobot 0.7's ``LocalVectorEnv`` takes it (module docstring)."""

    def __init__(self, env: gym.Env, discrete_actions: bool):
        super().__init__(env)
        self.discrete_actions = discrete_actions
        frame = np.asarray(env.render())
        self.observation_space = spaces.Dict(
            {**env.observation_space.spaces, "pixels": spaces.Box(0, 255, frame.shape, np.uint8)}
        )
        if discrete_actions:
            self.action_space = spaces.Box(0.0, env.action_space.n - 1, (1,), np.float32)

    @property
    def task_description(self) -> str:
        return self.env.get_wrapper_attr("task_description")

    def _with_frame(self, observation: dict) -> dict:
        return {**observation, "pixels": np.asarray(self.env.render(), dtype=np.uint8)}

    def reset(self, *, seed=None, options=None):
        observation, info = self.env.reset(seed=seed, options=options)
        return self._with_frame(observation), info

    def step(self, action):
        if self.discrete_actions:
            action = int(np.rint(np.asarray(action, dtype=np.float64).reshape(-1)[0]))
        observation, reward, terminated, truncated, info = self.env.step(action)
        return self._with_frame(observation), reward, terminated, truncated, info


def _make(env_type: str, task: str, demo_task: str, gym_kwargs: dict) -> gym.Env:
    benchmark = get_benchmark_by_env_type(env_type)
    env = make_env_with_demonstrations(benchmark, task=task, demo_task=demo_task, **gym_kwargs)
    return LeRobotSimEnv(env, benchmark.discrete_actions)


def env_fns(
    task: str, n_envs: int, env_type: str, gym_kwargs: dict, demo_tasks: dict[str, str]
) -> dict[str, dict[int, list]]:
    """``n_envs`` factories per task of ``task`` (a task spec: ``fold1``, ``MAP51,MAP52``, ...), grouped as the
    spec groups them; ``demo_tasks``: each task -> the task its demonstrations come from (the ``other`` control)."""
    groups = get_benchmark_by_env_type(env_type).resolve_task_groups(task)
    return {
        group: {
            task_id: [partial(_make, env_type, name, demo_tasks.get(name, name), gym_kwargs)] * n_envs
            for task_id, name in enumerate(names)
        }
        for group, names in groups.items()
    }


def register_sim_integrations(env_types: list[str]) -> None:
    """Make this module LeRobot 0.7's integration of each of ``env_types``: 0.7 imports
    ``lerobot.sim.integrations.<type>`` for a config whose ``sim_settings()`` names that type. Adds those names
    only; nothing of LeRobot's own changes. A no-op on 0.6.1."""
    if not LEROBOT_07:
        return
    import lerobot.sim.integrations as integrations

    for env_type in env_types:
        sys.modules.setdefault(f"{integrations.__name__}.{env_type}", sys.modules[__name__])
        if not hasattr(integrations, env_type):
            setattr(integrations, env_type, sys.modules[__name__])
