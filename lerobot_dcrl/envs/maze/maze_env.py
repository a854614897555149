"""The navigation benchmark's env: one of the 60 mazes, run in real VizDoom (supplementary 5.1).

State (5.1.2), 7 floats read from VizDoom's game variables: position (x, y), velocity (vx, vy, map units per
tic), goal position (x, y), orientation in degrees [0, 360). Actions: 4 discrete (forward, backward, turn left,
turn right), each held for ``tics_per_action`` game tics (our choice: 4 tics, ~24 units forward or ~12-14
degrees of turn per action at full speed). Initial position, orientation and goal are uniform over the free
space (at least the player's radius + 1 from every wall; the start rounded to whole map units, as ``warp``
needs), drawn from the env's seeded RNG; the player is moved
there with ZDoom's ``warp`` and turned with a one-tic turn delta.

Reward (5.1.3): the decrease of the Euclidean distance to the goal, minus 20 when closer than 20 to the nearest
wall, plus 100 when within 64 of the goal. The paper writes the last two terms at the state s before the
action; we evaluate them at the state the action leads to, since an episode ends (success) as soon as the agent
is within 64 of the goal and the bonus could otherwise never be paid. Episodes truncate after
``max_episode_steps`` (our choice: 300 actions, about 3x what the planner expert needs on the longest paths).

The hidden-goal variant (ours; ``generator``): a task ``MAP51:g3`` keeps maze MAP51's goal number 3 in every
episode (``fixed_goal``: a free point drawn from that goal's own seed), draws only the start and orientation
from the episode's seed, and reports the goal in the state as (0, 0): the reward and success still measure
the distance to it, but the policy can learn where it is only from the demonstrations of the same task.

The demonstrations (``demos``, ``demo_lengths``) are added by the wrapper the env is built with
(``lerobot_dcrl.demos.source.Demonstrations``, through ``lerobot_dcrl.envs.demonstrations``),
which draws them from the env's seeded RNG after its start, goal and orientation.
"""

import os
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot_dcrl.envs.benchmarks import MAZE
from lerobot_dcrl.envs.maze.generator import (
    GOAL_RADIUS,
    SIZE,
    Maze,
    mazes,
    split_goal_task,
    task_description,
)
from lerobot_dcrl.envs.maze.render import draw_maze
from lerobot_dcrl.envs.maze.state import GOAL
from lerobot_dcrl.envs.maze.wad import build_wad, doom_config
from lerobot_dcrl.envs.seeding import task_rng
from lerobot_dcrl.extras import require

ACTIONS = ("forward", "backward", "turn_left", "turn_right")
STATE_DIM = MAZE.state_dim
TICS_PER_ACTION = 4
MAX_EPISODE_STEPS = MAZE.episode_length
DOOM_TICS_PER_SECOND = 35
PLAYER_RADIUS = 16.0
WALL_PENALTY_DISTANCE = 20.0
WALL_PENALTY = 20.0
GOAL_BONUS = 100.0


def fixed_goal(maze: Maze, goal: int) -> np.ndarray:
    """The hidden-goal variant's goal number ``goal`` of ``maze``: a free point (as far from the walls as an
    episode's goal) drawn from its own seed, the same in every process."""
    return maze.sample_free_point(task_rng(goal, f"{maze.name} goal"), PLAYER_RADIUS + 1.0)


def navigation_reward(distance_before: float, distance_after: float, wall_distance_after: float) -> float:
    """The paper's navigation reward, with its penalty and bonus terms at the new state."""
    reward = distance_before - distance_after
    if wall_distance_after < WALL_PENALTY_DISTANCE:
        reward -= WALL_PENALTY
    if distance_after < GOAL_RADIUS:
        reward += GOAL_BONUS
    return reward


def make_doom_game(task: str) -> Any:
    """A headless VizDoom game on maze ``task``: no screen buffer wanted, 4 buttons + the turn delta."""
    vzd = require("vizdoom", "the maze benchmark (dcrl_maze)")
    game = vzd.DoomGame()
    game.set_doom_game_path(os.path.join(os.path.dirname(vzd.__file__), "freedoom2.wad"))
    game.set_doom_scenario_path(str(build_wad()))
    game.set_doom_config_path(str(doom_config(game)))  # its own, nothing in the current directory
    game.set_doom_map(task)
    game.set_screen_resolution(vzd.ScreenResolution.RES_160X120)
    game.set_screen_format(vzd.ScreenFormat.GRAY8)
    game.set_window_visible(False)
    game.set_render_hud(False)
    game.set_sound_enabled(False)
    game.set_mode(vzd.Mode.PLAYER)
    game.set_episode_timeout(0)
    for variable in ("POSITION_X", "POSITION_Y", "VELOCITY_X", "VELOCITY_Y", "ANGLE"):
        game.add_available_game_variable(getattr(vzd.GameVariable, variable))
    for button in ("MOVE_FORWARD", "MOVE_BACKWARD", "TURN_LEFT", "TURN_RIGHT", "TURN_LEFT_RIGHT_DELTA"):
        game.add_available_button(getattr(vzd.Button, button))
    game.add_game_args("+sv_cheats 1")  # for `warp`
    game.init()
    return game


class DcrlMazeEnv(gym.Env):
    metadata: ClassVar[dict] = {
        "render_modes": ["rgb_array"],
        "render_fps": DOOM_TICS_PER_SECOND // TICS_PER_ACTION,
    }

    def __init__(
        self,
        task: str = "MAP01",
        max_episode_steps: int = MAX_EPISODE_STEPS,
        tics_per_action: int = TICS_PER_ACTION,
        render_size: int = 256,
    ):
        super().__init__()
        self.task = task
        self.task_description = task_description(task)
        self.map_name, self.goal_index = split_goal_task(task)  # a hidden-goal task: its maze and goal number
        self.maze = mazes()[self.map_name]
        self.render_mode = "rgb_array"
        self._max_episode_steps = max_episode_steps
        self.tics_per_action = tics_per_action
        self.render_size = render_size
        low = np.array([0, 0, -np.inf, -np.inf, 0, 0, 0], dtype=np.float32)
        high = np.array([SIZE, SIZE, np.inf, np.inf, SIZE, SIZE, 360], dtype=np.float32)
        self.observation_space = spaces.Dict({"agent_pos": spaces.Box(low, high, dtype=np.float32)})
        self.action_space = spaces.Discrete(len(ACTIONS))
        self._game: Any = None
        self._goal = np.zeros(2)
        self._state = np.zeros(STATE_DIM, dtype=np.float32)
        self._path: list[tuple[float, float]] = []
        self._elapsed = 0

    # -- gymnasium API ----------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        if seed is not None:  # every (maze, seed) its own start, goal (and demonstrations)
            self.np_random = task_rng(seed, self.task)
        clearance = PLAYER_RADIUS + 1.0
        start = np.round(self.maze.sample_free_point(self.np_random, clearance + 1.0))  # warp takes integers
        goal = self.maze.sample_free_point(self.np_random, clearance)
        if self.goal_index is not None:  # the hidden-goal variant: the task's own goal, not the episode's
            goal = fixed_goal(self.maze, self.goal_index)
        self.start_episode(start, goal, angle=self.np_random.uniform(0.0, 360.0))
        return self._observation(), {"is_success": self._distance_to_goal() < GOAL_RADIUS}

    def step(self, action: Any) -> tuple[dict, float, bool, bool, dict]:
        if self._game is None:
            raise RuntimeError("call reset() before step()")
        index = int(np.asarray(action).reshape(-1)[0])
        if not self.action_space.contains(index):
            raise ValueError(f"action {action!r} is not one of the {len(ACTIONS)} actions {ACTIONS}")
        before = self._distance_to_goal()
        buttons = [0.0] * (len(ACTIONS) + 1)
        buttons[index] = 1.0
        self._game.make_action(buttons, self.tics_per_action)
        self._read_state()
        self._elapsed += 1
        self._path.append(tuple(self._state[:2]))
        after = self._distance_to_goal()
        wall_distance = float(self.maze.distance_to_walls(self._state[:2].astype(np.float64))[0])
        success = after < GOAL_RADIUS
        truncated = not success and self._elapsed >= self._max_episode_steps
        info = {"is_success": success, "distance_to_goal": after, "distance_to_wall": wall_distance}
        return self._observation(), navigation_reward(before, after, wall_distance), success, truncated, info

    def render(self) -> np.ndarray:
        x, y, _, _, _, _, angle = self._state
        return draw_maze(
            self.maze, self.render_size, agent=(x, y, angle), path=self._path, goal=tuple(self._goal)
        )

    def close(self) -> None:
        if self._game is not None:
            self._game.close()
            self._game = None

    def start_episode(self, start: np.ndarray, goal: np.ndarray, angle: float) -> None:
        """Begin a VizDoom episode with the player at rest at ``start`` (whole map units), facing ``angle``."""
        if self._game is None:
            self._game = make_doom_game(self.map_name)
        self._game.new_episode()
        self._goal = np.asarray(goal, dtype=np.float64)
        self._place_player(start, angle)
        self._elapsed = 0
        self._path = [tuple(self._state[:2])]

    # -- internals --------------------------------------------------------------------------------------
    def _place_player(self, position: np.ndarray, angle: float) -> None:
        self._game.send_game_command(f"warp {int(position[0])} {int(position[1])}")
        self._game.advance_action(1)
        for _ in range(4):  # a turn delta applies on the next tic; one correction is normally enough
            self._read_state()
            error = (angle - self._state[6] + 180.0) % 360.0 - 180.0
            if abs(error) < 0.5:
                break
            self._game.make_action([0.0] * len(ACTIONS) + [-error], 1)
            self._game.make_action([0.0] * (len(ACTIONS) + 1), 1)
        self._read_state()
        if np.linalg.norm(self._state[:2] - position) > 1.0:
            raise RuntimeError(
                f"{self.task}: VizDoom did not move the player to {position} ({self._state[:2]})"
            )

    def _read_state(self) -> None:
        x, y, vx, vy, angle = self._game.get_state().game_variables
        self._state = np.array([x, y, vx, vy, *self._goal, angle % 360.0], dtype=np.float32)

    def _distance_to_goal(self) -> float:
        return float(np.linalg.norm(self._state[:2].astype(np.float64) - self._goal))

    def _observation(self) -> dict[str, np.ndarray]:
        state = self._state.copy()
        if self.goal_index is not None:
            state[GOAL] = 0.0  # the hidden-goal variant: where to go is in the demonstrations only
        return {"agent_pos": state}
