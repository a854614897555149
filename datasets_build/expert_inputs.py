"""What a per-task PPO expert sees: a fixed encoding of the env's state vector (our choice, not the paper's).

Meta-World experts see the 39-dim state as it is. Maze experts see the 7-dim state (position, velocity, goal,
orientation; supplementary 5.1.2) through ``maze_expert_input``: the one-hot cells of the agent and of the goal
in the 4 x 4 grid, the agent's offset from its cell's centre, that centre and the goal in the agent's frame
(rotated by its orientation), the velocity and the orientation as sine and cosine. It is a function of the
state alone (no maze layout, no path): the expert still learns its maze from the reward. Why: behaviour
cloning of the planner into Table 5's 64 x 64 tanh MLP on the raw state reached 17% success on MAP01, and 90%
with this encoding (400 episodes; measured with the same gate). Demonstrations record the raw state only.
"""

import numpy as np

from lerobot_dcrl.envs.maze.generator import CELL, GRID, cell_of

MAZE_EXPERT_INPUT_DIM = 2 * GRID * GRID + 10


def _agent_frame(vector: np.ndarray, angle_rad: float) -> np.ndarray:
    """``vector`` (x, y) in the frame of an agent facing ``angle_rad``: (ahead, to the left)."""
    cos, sin = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([cos * vector[0] + sin * vector[1], -sin * vector[0] + cos * vector[1]])


def _one_hot_cell(point: np.ndarray) -> np.ndarray:
    row, col = cell_of(point)
    one_hot = np.zeros(GRID * GRID)
    one_hot[row * GRID + col] = 1.0
    return one_hot


def maze_expert_input(state: np.ndarray) -> np.ndarray:
    """The maze expert's input (``MAZE_EXPERT_INPUT_DIM`` floats) from one 7-dim state."""
    state = np.asarray(state, dtype=np.float64)
    if state.shape != (7,):
        raise ValueError(
            f"a maze state has 7 values (position, velocity, goal, orientation), got {state.shape}"
        )
    position, velocity, goal, angle = state[:2], state[2:4], state[4:6], np.radians(state[6])
    centre = (np.floor(np.clip(position, 0, GRID * CELL - 1e-6) / CELL) + 0.5) * CELL
    return np.concatenate(
        [
            _one_hot_cell(position),
            _one_hot_cell(goal),
            (position - centre) / (CELL / 2),
            _agent_frame(centre - position, angle) / (CELL / 2),
            _agent_frame(goal - position, angle) / (GRID * CELL),
            velocity / 10.0,
            [np.sin(angle), np.cos(angle)],
        ]
    ).astype(np.float32)
