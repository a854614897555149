"""Per-task episode seeds: the same seed gives each task its own episode.

``reset(seed=s)`` of a plain gymnasium env draws everything from ``np.random.default_rng(s)``. With one seed
range for all tasks (the exporter's attempts, ``lerobot-eval``'s ``1000 + i``) that gives every task the same
draws: in the mazes, whose free space is the same square in every maze, the same start and goal in all of
them; in Meta-World, object and goal positions at the same relative place of each task's ranges. Mixing the
task's name into the seed gives every (task, seed) pair its own draws, reproducibly, without anyone passing
per-task seeds.
"""

import zlib

import numpy as np


def task_seed_sequence(seed: int, task: str) -> np.random.SeedSequence:
    """The seed sequence of episode ``seed`` of ``task`` (a stable hash of the name: the same in every process)."""
    return np.random.SeedSequence([int(seed), zlib.crc32(task.encode())])


def task_rng(seed: int, task: str) -> np.random.Generator:
    """A generator for episode ``seed`` of ``task``."""
    return np.random.Generator(np.random.PCG64(task_seed_sequence(seed, task)))


def task_seed(seed: int, task: str) -> int:
    """An integer seed (31 bits) for episode ``seed`` of ``task``, for simulators that take an integer."""
    return int(task_seed_sequence(seed, task).generate_state(1)[0] & 0x7FFFFFFF)
