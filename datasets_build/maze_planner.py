"""The maze expert (``--expert planner``): a shortest path on the maze's cell graph, followed by a controller.

The path is a breadth-first shortest path over the 4 x 4 cells from the agent's cell to the goal's; its
waypoints are the centres of the cells after the agent's (each removed wall is a whole 200-unit opening, so
centre-to-centre lines keep 100 units from its corners), then the goal itself. The controller turns toward
the current waypoint when the heading error exceeds ``turn_threshold`` degrees, and moves forward otherwise;
a waypoint is passed once the agent is inside its cell.
"""

from collections import deque

import numpy as np

from lerobot_dcrl.envs.maze.generator import CELL, Cell, Maze, cell_of, mazes, split_goal_task
from lerobot_dcrl.envs.maze.maze_env import ACTIONS, fixed_goal
from lerobot_dcrl.envs.maze.state import GOAL, HEADING, POSITION

FORWARD, TURN_LEFT, TURN_RIGHT = (
    ACTIONS.index("forward"),
    ACTIONS.index("turn_left"),
    ACTIONS.index("turn_right"),
)


def shortest_cell_path(maze: Maze, start: Cell, goal: Cell) -> list[Cell]:
    """Cells from ``start`` to ``goal`` inclusive, fewest moves first (breadth-first search)."""
    previous: dict[Cell, Cell | None] = {start: None}
    frontier = deque([start])
    while frontier:
        cell = frontier.popleft()
        if cell == goal:
            break
        for neighbour in maze.open_neighbours(cell):
            if neighbour not in previous:
                previous[neighbour] = cell
                frontier.append(neighbour)
    path = [goal]
    while previous[path[-1]] is not None:
        path.append(previous[path[-1]])
    return path[::-1]


def cell_centre(cell: Cell) -> np.ndarray:
    row, col = cell
    return np.array([(col + 0.5) * CELL, (row + 0.5) * CELL])


def next_waypoints(maze: Maze, position: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The next two waypoints from ``position`` to ``goal`` (the goal itself once the path has no further cell
    centre) and the number of cells on the path."""
    path = shortest_cell_path(maze, cell_of(position), cell_of(goal))
    centres = [cell_centre(cell) for cell in path[1:]] + [goal, goal]
    return centres[0], centres[1], len(path)


class MazePlannerExpert:
    kind = "planner"

    def __init__(self, task: str, turn_threshold: float = 12.0):
        name, goal = split_goal_task(task)
        self.maze = mazes()[name]
        # a hidden-goal task's state holds no goal: the planner, an oracle, knows the task's
        self.goal = None if goal is None else fixed_goal(self.maze, goal)
        self.turn_threshold = turn_threshold
        self.details = {
            "policy": "shortest cell path (breadth-first), turn then move",
            "turn_threshold": turn_threshold,
        }

    def act(self, observation: np.ndarray) -> np.ndarray:
        position, goal, angle = state_parts(observation)
        goal = goal if self.goal is None else self.goal
        target, _, _ = next_waypoints(self.maze, position, goal)
        return steer(position, target, angle, self.turn_threshold)


def state_parts(observation: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The agent's position (x, y), the goal (x, y) and the heading in degrees of a maze state (supplementary
    5.1.2's 7 floats: position, velocity, goal, orientation)."""
    return (observation[POSITION].astype(np.float64), observation[GOAL].astype(np.float64),
            float(observation[HEADING]))  # fmt: skip


def steer(position: np.ndarray, target: np.ndarray, angle: float, turn_threshold: float) -> np.ndarray:
    """Turn toward ``target`` while the heading is more than ``turn_threshold`` degrees off it, else move
    forward: the action index (1,)."""
    heading = np.degrees(np.arctan2(*(target - position)[::-1]))
    error = (heading - angle + 180.0) % 360.0 - 180.0
    if error > turn_threshold:
        return np.array([TURN_LEFT], dtype=np.int64)
    if error < -turn_threshold:
        return np.array([TURN_RIGHT], dtype=np.int64)
    return np.array([FORWARD], dtype=np.int64)
