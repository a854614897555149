"""The maze state (supplementary 5.1.2: 7 floats read from VizDoom) and an egocentric view of it the network can
learn from.

Layout: position (x, y), velocity (vx, vy, map units per tic), goal (x, y), orientation in degrees [0, 360).
Two things make it hard to learn from as it is: the heading wraps (359 and 1 degrees are 2 degrees apart, but
358 standard deviations of nothing apart once standardized), and where to go is the goal minus the position
turned into the agent's frame, which a small network has to compute from world coordinates. ``egocentric``
gives both directly: the heading's cosine and sine, and the goal offset ahead of and to the left of the agent,
in maze cells. A representation choice of ours (``--policy.state_features=maze_egocentric``,
docs/deviations.md); the paper's 7 floats are what the env returns and what the datasets store.
"""

import torch
from torch import Tensor

from lerobot_dcrl.envs.maze.generator import CELL

POSITION = slice(0, 2)
VELOCITY = slice(2, 4)
GOAL = slice(4, 6)
HEADING = 6  # degrees, counter-clockwise from +x (VizDoom's ANGLE)
STATE_DIM = 7
EGOCENTRIC_DIM = 4  # cos, sin of the heading; goal ahead, goal to the left (cells)


def egocentric(states: Tensor) -> Tensor:
    """Raw maze states (…, 7) -> (…, 4): cos and sin of the heading, and the goal's offset from the agent along
    its heading and to its left, in cells of ``CELL`` map units."""
    if states.shape[-1] != STATE_DIM:
        raise ValueError(f"a maze state has {STATE_DIM} values, got {states.shape[-1]}")
    angle = torch.deg2rad(states[..., HEADING])
    cos, sin = angle.cos(), angle.sin()
    offset = (states[..., GOAL] - states[..., POSITION]) / CELL
    ahead = offset[..., 0] * cos + offset[..., 1] * sin
    left = -offset[..., 0] * sin + offset[..., 1] * cos
    return torch.stack([cos, sin, ahead, left], -1)
