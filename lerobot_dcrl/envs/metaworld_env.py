"""A state-based Meta-World v3 environment with the paper's modified reward.

Observation (a dict, as LeRobot expects): ``agent_pos`` (39,) float32, Meta-World's full observation; LeRobot
maps it to ``observation.state``. The paper's 13-dim state is ``metaworld_tasks.paper_state(agent_pos)``. The
demonstrations (``demos``, ``demo_lengths``) are added by the wrapper the env is built with
(``lerobot_dcrl.demos.source.Demonstrations``, through ``lerobot_dcrl.envs.demonstrations``).

Reward (supplementary 4.1.3): ``R(s_{t+1}) - R(s_t)``, the change of Meta-World's original reward ``R``.
The paper sets the reward of the episode's last state to 0; in a gymnasium env no action is taken from the
last state, so every step returns the difference and the return telescopes to ``R(s_T) - R(s_0)``
(``R(s_0)`` is Meta-World's reward evaluated on the initial state with a zero action). The original
reward is in ``info["original_reward"]``.

An episode terminates on success and truncates after ``max_episode_steps`` (500, Meta-World's limit).
Object and goal positions are re-sampled at every reset from the env's RNG, which ``reset(seed=...)``
seeds (the demonstrations wrapper then draws the collection from the same seeded RNG).
"""

import logging
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot_dcrl.envs import metaworld_tasks
from lerobot_dcrl.envs.benchmarks import METAWORLD
from lerobot_dcrl.envs.rendering import configure_headless_gl, gl_available
from lerobot_dcrl.envs.seeding import task_rng, task_seed

logger = logging.getLogger(__name__)

MAX_EPISODE_STEPS = METAWORLD.episode_length
CAMERA_NAME = "corner2"
FPS = METAWORLD.fps


def make_metaworld_env(task: str, render_size: int | None = None) -> Any:
    """A raw Meta-World v3 env of ``task`` with per-reset randomized object and goal positions.

    Built as LeRobot's Meta-World integration builds it (MT1, first train task, then unfrozen seeded
    randomization), so initial-state distributions match LeRobot's. ``render_size`` enables offscreen
    rendering from the ``corner2`` camera.
    """
    if render_size is not None:  # only a rendering env chooses the GL backend (envs.rendering)
        configure_headless_gl()
    import metaworld

    metaworld_tasks.check_task(task)
    benchmark = metaworld.MT1(task, seed=42)
    render_kwargs = {}
    if render_size is not None:
        render_kwargs = dict(
            render_mode="rgb_array", camera_name=CAMERA_NAME, width=render_size, height=render_size
        )
    env = benchmark.train_classes[task](**render_kwargs)
    env.set_task(benchmark.train_tasks[0])
    if render_size is not None:
        env.model.cam_pos[2] = [0.75, 0.075, 0.7]  # LeRobot's corner2 placement
    env.reset()
    env._freeze_rand_vec = False
    env.seeded_rand_vec = True
    return env


def initial_original_reward(env: Any, observation: np.ndarray) -> float:
    """Meta-World's original reward of the initial state (reward functions take an action: use zeros)."""
    reward, _ = env.evaluate_state(observation, np.zeros(metaworld_tasks.ACTION_DIM, dtype=np.float32))
    return float(reward)


class DcrlMetaworldEnv(gym.Env):
    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": FPS}

    def __init__(
        self,
        task: str,
        max_episode_steps: int = MAX_EPISODE_STEPS,
        render_frames: bool = True,
        render_size: int = 256,
    ):
        super().__init__()
        metaworld_tasks.check_task(task)
        if not 1 <= max_episode_steps <= MAX_EPISODE_STEPS:
            raise ValueError(f"max_episode_steps must be in 1..{MAX_EPISODE_STEPS}, got {max_episode_steps}")
        self.task = task
        self.task_description = metaworld_tasks.task_description(task)
        self.render_mode = "rgb_array"
        self._max_episode_steps = max_episode_steps
        if render_frames:
            configure_headless_gl()
        self._render_frames = render_frames and gl_available()
        self._render_size = render_size
        if render_frames and not self._render_frames:
            logger.warning(
                "no OpenGL backend found (install libosmesa6): dcrl_metaworld renders blank frames"
            )

        self.observation_space = spaces.Dict(
            {"agent_pos": spaces.Box(-np.inf, np.inf, (metaworld_tasks.FULL_STATE_DIM,), np.float32)}
        )
        self.action_space = spaces.Box(-1.0, 1.0, (metaworld_tasks.ACTION_DIM,), np.float32)

        self._env: Any = None  # built on first reset, inside the vector-env worker process
        self._elapsed = 0
        self._previous_original_reward = 0.0

    # -- gymnasium API ----------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self._ensure_env()
        if seed is not None:  # every (task, seed) its own object and goal positions (and demonstrations)
            self.np_random = task_rng(seed, self.task)
            self._env.seed(task_seed(seed, self.task))
        raw, _ = self._env.reset()
        self._elapsed = 0
        self._previous_original_reward = initial_original_reward(self._env, raw)
        info = {"is_success": False, "original_reward": self._previous_original_reward}
        return self._observation(raw), info

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        if self._env is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action, dtype=np.float32)
        if action.shape != self.action_space.shape:
            raise ValueError(f"expected an action of shape {self.action_space.shape}, got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError(f"action contains NaN or inf: {action}")
        raw, original_reward, _, _, info = self._env.step(np.clip(action, -1.0, 1.0))
        self._elapsed += 1
        original_reward = float(original_reward)
        reward = original_reward - self._previous_original_reward
        self._previous_original_reward = original_reward
        success = bool(info["success"])
        terminated = success
        truncated = not terminated and self._elapsed >= self._max_episode_steps
        info = {**info, "is_success": success, "original_reward": original_reward}
        return self._observation(raw), reward, terminated, truncated, info

    def render(self) -> np.ndarray:
        blank = np.zeros((self._render_size, self._render_size, 3), dtype=np.uint8)
        if not self._render_frames:
            return blank
        self._ensure_env()
        try:
            frame = self._env.render()
        except Exception as error:  # a GL context that cannot be created: degrade, once, loudly
            logger.warning("dcrl_metaworld rendering failed (%s); rendering blank frames from now on", error)
            self._render_frames = False
            return blank
        return np.ascontiguousarray(np.flip(frame, (0, 1)))  # the corner2 camera's image is upside down

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None

    # -- internals --------------------------------------------------------------------------------------
    def _ensure_env(self) -> None:
        if self._env is None:
            self._env = make_metaworld_env(self.task, self._render_size if self._render_frames else None)

    def _observation(self, raw: np.ndarray) -> dict[str, np.ndarray]:
        # a fresh array every call (gymnasium's contract: callers may keep and modify what they receive)
        return {"agent_pos": raw.astype(np.float32)}
