"""dcrl_maze env steps per second against raw VizDoom ``make_action`` on the same map, in one run.

Both sides run the same action sequence (cycling forward, turn left, forward, turn right) for the same number
of actions of ``tics_per_action`` tics, on one core. The env's overhead is its state, reward and distance
computations; episodes are not reset inside the timing (time limit raised). Target: ratio >= 0.7.

    .venv/bin/python benchmarks/maze_speed.py [--map MAP05] [--actions 5000] [--repeats 3]
"""

import time
from dataclasses import dataclass

from lerobot_dcrl.cli_errors import one_line_errors
from lerobot_dcrl.cli_flags import parse_config
from lerobot_dcrl.envs.maze.maze_env import DcrlMazeEnv, make_doom_game

CYCLE = (0, 2, 0, 3)


def raw_steps_per_second(task: str, n: int, tics: int) -> float:
    game = make_doom_game(task)
    game.new_episode()
    buttons = [[float(i == a) for i in range(5)] for a in range(4)]
    start = time.perf_counter()
    for i in range(n):
        game.make_action(buttons[CYCLE[i % 4]], tics)
    elapsed = time.perf_counter() - start
    game.close()
    return n / elapsed


def env_steps_per_second(task: str, n: int) -> float:
    env = DcrlMazeEnv(task, max_episode_steps=n + 1)
    env.reset(seed=0)
    start = time.perf_counter()
    for i in range(n):
        env.step(CYCLE[i % 4])
    elapsed = time.perf_counter() - start
    env.close()
    return n / elapsed


@dataclass
class MazeSpeedConfig:
    """``python benchmarks/maze_speed.py``: dcrl_maze env steps per second against raw VizDoom's."""

    # The maze (a VizDoom map, MAP01-MAP60).
    map: str = "MAP05"
    # Actions timed per run (each of 4 tics).
    actions: int = 5000
    # Runs of each side; the best is reported.
    repeats: int = 3

    def __post_init__(self):
        if self.actions < 1 or self.repeats < 1:
            raise ValueError(f"--actions and --repeats must be >= 1, got {self.actions} and {self.repeats}")


@one_line_errors("maze_speed")
def main(argv: list[str] | None = None) -> None:
    config = parse_config(MazeSpeedConfig, argv, "benchmarks/maze_speed.py")
    env = max(env_steps_per_second(config.map, config.actions) for _ in range(config.repeats))
    raw = max(raw_steps_per_second(config.map, config.actions, 4) for _ in range(config.repeats))
    print(f"{config.map}, {config.actions} actions of 4 tics, best of {config.repeats}:")
    print(f"raw DoomGame.make_action: {raw:.0f} steps/s; dcrl_maze env.step: {env:.0f} steps/s")
    print(f"ratio env/raw = {env / raw:.2f} (target >= 0.7)")


if __name__ == "__main__":
    main()
