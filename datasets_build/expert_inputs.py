"""What a per-task PPO expert sees: a fixed encoding of the env's state vector (our choice, not the paper's).

Meta-World experts see the 39-dim state as it is. A maze expert sees the 7-dim state (position, velocity, goal,
orientation; supplementary 5.1.2) through ``maze_waypoint_input(task)``: the next two waypoints of the shortest
cell path to the goal (the planner's, ``datasets_build.maze_planner.next_waypoints``), the goal, and the
velocity, all in the agent's frame (rotated by its orientation), the orientation as sine and cosine, and the
path's length in cells. An expert is specific to its maze, so the maze's layout is a constant of its task and
the path a function of the state; the expert still learns the control (when to turn, how close to corners) by
behaviour cloning and PPO on the reward. Why: behaviour cloning of the planner into Table 5's 64 x 64 tanh MLP
reached 17% gate success on MAP01 from the raw state; with cells and offsets but no path (one-hot cells of agent
and goal, offsets in the agent's frame), 81-96% over MAP01-10 even after PPO or DAgger (MAP02: 87%; 81% after 4
DAgger rounds); with the waypoints, MAP02 reached 100% from behaviour cloning alone. Demonstrations record the
raw state only.
"""

from collections.abc import Callable

import numpy as np

from datasets_build.maze_planner import next_waypoints
from lerobot_dcrl.envs.maze.generator import CELL, GRID, mazes

MAZE_EXPERT_INPUT_DIM = 11


def _agent_frame(vector: np.ndarray, angle_rad: float) -> np.ndarray:
    """``vector`` (x, y) in the frame of an agent facing ``angle_rad``: (ahead, to the left)."""
    cos, sin = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([cos * vector[0] + sin * vector[1], -sin * vector[0] + cos * vector[1]])


def maze_waypoint_input(task: str) -> Callable[[np.ndarray], np.ndarray]:
    """The encoder of maze ``task``'s expert: one 7-dim state -> ``MAZE_EXPERT_INPUT_DIM`` floats."""
    maze = mazes()[task]

    def encode(state: np.ndarray) -> np.ndarray:
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (7,):
            raise ValueError(
                f"a maze state has 7 values (position, velocity, goal, orientation), got {state.shape}"
            )
        position, velocity, goal, angle = state[:2], state[2:4], state[4:6], np.radians(state[6])
        first, second, path_cells = next_waypoints(maze, position, goal)
        return np.concatenate(
            [
                _agent_frame(first - position, angle) / CELL,
                _agent_frame(second - position, angle) / CELL,
                _agent_frame(goal - position, angle) / (GRID * CELL),
                _agent_frame(velocity, angle) / 10.0,
                [np.sin(angle), np.cos(angle), path_cells / (GRID * GRID)],
            ]
        ).astype(np.float32)

    return encode
