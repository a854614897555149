"""Maze generation (supplementary 5.1.1), deterministic from one seed.

A maze is an 800 x 800 square split into a 4 x 4 grid of 200 x 200 cells. Generation starts with a wall on
every edge between two cells, then deletes interior walls in random order, checking after each deletion
whether every cell can reach every other; it stops as soon as they can (so every point of the free space is
reachable from every other). A maze equal to an earlier one is rejected. Mazes are named MAP01..MAP60; MAP01-50
are the training tasks, MAP51-60 the test tasks.

The hidden-goal variant (ours, beyond the paper; docs/envs.md): a task ``MAP51:g3`` is a (maze, goal) pair, the
maze's goal number 3 of ``GOALS_PER_MAZE`` fixed points (``lerobot_dcrl.envs.maze.maze_env.fixed_goal``); its env
keeps the goal out of the state, so only the demonstrations (episodes to the same goal from other starts) say
where to go. ``train_goals`` and ``test_goals`` are the splits' goal tasks (MAP51-60's goals unseen in training).

A wall is an interior cell edge ``((row, col), (row, col))`` between two adjacent cells; the outer boundary is
always closed. ``wall_segments`` gives walls (boundary included) as line segments in map units.
"""

import json
from dataclasses import dataclass
from functools import cache

import numpy as np

from lerobot_dcrl.paths import CONFIGS_DIR

GRID = 4
CELL = 200
SIZE = GRID * CELL
GOAL_RADIUS = 64.0  # an episode succeeds within this distance of the goal (map units; the +100 term of supplementary 5.1.3)
N_MAZES = 60
N_TRAIN = 50
GENERATOR_SEED = 2021
GOALS_PER_MAZE = 5  # the hidden-goal variant's goals per maze
GOAL_SEPARATOR = ":g"
LAYOUTS_FILE = CONFIGS_DIR / "maze_layouts.json"

Cell = tuple[int, int]
Edge = tuple[Cell, Cell]


def interior_edges() -> list[Edge]:
    """The 24 edges between horizontally or vertically adjacent cells, in a fixed order."""
    edges = [((r, c), (r, c + 1)) for r in range(GRID) for c in range(GRID - 1)]
    return edges + [((r, c), (r + 1, c)) for r in range(GRID - 1) for c in range(GRID)]


def is_connected(walls: set[Edge]) -> bool:
    """Whether every cell reaches every other through edges that are not walls."""
    open_edges = [e for e in interior_edges() if e not in walls]
    neighbours: dict[Cell, list[Cell]] = {}
    for a, b in open_edges:
        neighbours.setdefault(a, []).append(b)
        neighbours.setdefault(b, []).append(a)
    seen, frontier = {(0, 0)}, [(0, 0)]
    while frontier:
        for n in neighbours.get(frontier.pop(), []):
            if n not in seen:
                seen.add(n)
                frontier.append(n)
    return len(seen) == GRID * GRID


def generate_maze(rng: np.random.Generator) -> frozenset[Edge]:
    """Delete walls in random order until the maze is connected; return the remaining walls."""
    edges = interior_edges()
    walls = set(edges)
    for index in rng.permutation(len(edges)):
        walls.discard(edges[index])
        if is_connected(walls):
            break
    return frozenset(walls)


def generate_mazes(n: int = N_MAZES, seed: int = GENERATOR_SEED) -> list[frozenset[Edge]]:
    """``n`` distinct mazes from one seed."""
    rng = np.random.default_rng(seed)
    mazes: list[frozenset[Edge]] = []
    while len(mazes) < n:
        maze = generate_maze(rng)
        if maze not in mazes:
            mazes.append(maze)
    return mazes


@cache
def _cached_segments(maze: "Maze") -> np.ndarray:
    return maze.wall_segments()


def cell_of(point: np.ndarray) -> Cell:
    """The (row, col) of the cell containing a point (x, y)."""
    x, y = np.clip(point, 0, SIZE - 1e-6)
    return int(y // CELL), int(x // CELL)


def map_name(index: int) -> str:
    """0 -> 'MAP01'."""
    return f"MAP{index + 1:02d}"


def map_names() -> list[str]:
    return [map_name(i) for i in range(N_MAZES)]


@dataclass(frozen=True)
class Maze:
    name: str
    walls: frozenset[Edge]

    def wall_segments(self) -> np.ndarray:
        """(K, 4) segments x1, y1, x2, y2 in map units: the 4 boundary sides, then the interior walls.

        Cell (row, col) spans x in [col*200, (col+1)*200] and y in [row*200, (row+1)*200].
        """
        segments = [[0, 0, SIZE, 0], [SIZE, 0, SIZE, SIZE], [SIZE, SIZE, 0, SIZE], [0, SIZE, 0, 0]]
        for (r1, c1), (r2, _) in sorted(self.walls):
            if r1 == r2:  # horizontally adjacent cells: a vertical wall at x = (c1 + 1) * CELL
                x = (c1 + 1) * CELL
                segments.append([x, r1 * CELL, x, (r1 + 1) * CELL])
            else:  # vertically adjacent cells: a horizontal wall at y = (r1 + 1) * CELL
                y = (r1 + 1) * CELL
                segments.append([c1 * CELL, y, (c1 + 1) * CELL, y])
        return np.asarray(segments, dtype=np.float64)

    def distance_to_walls(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point (P, 2) to the nearest wall: (P,)."""
        return distance_to_segments(np.atleast_2d(points), self._segments)

    def sample_free_point(self, rng: np.random.Generator, clearance: float) -> np.ndarray:
        """A point uniform over the square, at least ``clearance`` from every wall (rejection sampling)."""
        while True:
            point = rng.uniform(0.0, SIZE, size=2)
            if self.distance_to_walls(point)[0] >= clearance:
                return point

    def open_neighbours(self, cell: Cell) -> list[Cell]:
        """Cells adjacent to ``cell`` with no wall between them."""
        r, c = cell
        around = [(r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)]
        inside = [(a, b) for a, b in around if 0 <= a < GRID and 0 <= b < GRID]
        return [n for n in inside if tuple(sorted((cell, n))) not in self.walls]

    @property
    def _segments(self) -> np.ndarray:
        return _cached_segments(self)


def distance_to_segments(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Euclidean distance from each point (P, 2) to its nearest segment (K, 4): (P,)."""
    start, end = segments[:, :2], segments[:, 2:]
    direction = end - start
    offset = points[:, None, :] - start[None]
    t = np.clip((offset * direction).sum(-1) / (direction * direction).sum(-1), 0.0, 1.0)
    nearest = start[None] + t[..., None] * direction[None]
    return np.linalg.norm(points[:, None, :] - nearest, axis=-1).min(axis=1)


def layouts_to_json(mazes: list[frozenset[Edge]]) -> dict:
    return {
        "grid": GRID,
        "cell_size": CELL,
        "generator_seed": GENERATOR_SEED,
        "mazes": {map_name(i): sorted([list(a), list(b)] for a, b in walls) for i, walls in enumerate(mazes)},
    }


@cache
def mazes() -> dict[str, Maze]:
    """The 60 mazes, from the committed layouts (``configs/maze_layouts.json``, written by the generator)."""
    layouts = json.loads(LAYOUTS_FILE.read_text())["mazes"]
    return {
        name: Maze(name, frozenset((tuple(a), tuple(b)) for a, b in walls)) for name, walls in layouts.items()
    }


def split_goal_task(task: str) -> tuple[str, int | None]:
    """``MAP51:g3`` -> (``MAP51``, 3): a hidden-goal task's maze and goal number; ``MAP51`` -> (``MAP51``, None)."""
    if GOAL_SEPARATOR not in task:
        return task, None
    name, goal = task.split(GOAL_SEPARATOR, 1)
    if not goal.isdigit() or not 0 <= int(goal) < GOALS_PER_MAZE:
        raise ValueError(
            f"{task!r}: a hidden-goal task is MAPxx{GOAL_SEPARATOR}k with k in 0..{GOALS_PER_MAZE - 1}"
        )
    return name, int(goal)


def goal_tasks(maps: list[str]) -> list[str]:
    """The hidden-goal variant's tasks of ``maps``: each maze with each of its goals, goal by goal (every maze's
    goal 0, then every maze's goal 1, ...: a split cut to its first tasks, as the smoke scale cuts it, keeps
    several mazes, which the unrelated-maze control needs)."""
    return [f"{m}{GOAL_SEPARATOR}{k}" for k in range(GOALS_PER_MAZE) for m in maps]


def check_map(name: str) -> None:
    """A maze (``MAP51``) or a hidden-goal task (``MAP51:g3``), else a clear error."""
    maze, _ = split_goal_task(name)
    if maze not in map_names():
        raise ValueError(
            f"unknown maze {name!r}; the mazes are MAP01..MAP{N_MAZES} (train MAP01-50, test MAP51-60), a "
            f"hidden-goal task MAPxx{GOAL_SEPARATOR}k (k < {GOALS_PER_MAZE})"
        )


def task_description(task: str) -> str:
    """The dataset's task string of a maze or of a hidden-goal task."""
    check_map(task)
    maze, goal = split_goal_task(task)
    return f"Navigate maze {task} to the goal" if goal is None else f"Navigate maze {maze} to its goal {goal}"


def resolve_map_groups(spec: str) -> dict[str, list[str]]:
    """Parse a maze spec: comma-separated items, each a map ('MAP51'), 'train' (MAP01-50), 'test' (MAP51-60) or
    'all', or the hidden-goal variant's tasks: 'MAP51:g3', 'train_goals', 'test_goals', 'all_goals'; each item is
    one group."""
    names = map_names()
    named = {"train": names[:N_TRAIN], "test": names[N_TRAIN:], "all": names}
    named.update({f"{split}_goals": goal_tasks(maps) for split, maps in list(named.items())})
    items = [item.strip() for item in spec.split(",") if item.strip()]
    if not items:
        raise ValueError(f"empty maze spec {spec!r}")
    for item in items:
        if item not in named:
            check_map(item)
    return {item: named.get(item, [item]) for item in items}


def resolve_maps(spec: str) -> list[str]:
    return list(dict.fromkeys(m for maps in resolve_map_groups(spec).values() for m in maps))


if __name__ == "__main__":  # regenerate the committed layouts
    LAYOUTS_FILE.write_text(json.dumps(layouts_to_json(generate_mazes()), indent=1) + "\n")
    print(f"wrote {LAYOUTS_FILE}")
