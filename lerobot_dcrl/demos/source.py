"""Demonstrations of one task inside an env's observation (shared by the Meta-World and maze envs).

At every reset the env draws a collection of ``n_demos`` distinct demonstrations of its task from a LeRobot
dataset, with the env's own seeded RNG (with ``dropout`` > 0, that fraction of each one's steps is then removed:
the paper's demonstration-dropout test). They are returned as ``demos`` (n_demos, max_len, d) float32 and
``demo_lengths`` (n_demos,) int64, which ``lerobot-eval`` passes on as ``observation.demos`` and
``observation.demo_lengths``. The dataset is read lazily (inside vector-env worker processes), and only the
episodes of the env's task.

``n_demos`` says what the observation carries:

- ``None`` (the envs' default): no demonstration key at all, for policies that take none. A ``dcrl`` policy
  trained with demonstrations refuses such an observation, so forgetting ``--env.n_demos`` is an error, not
  no-demonstration figures reported as few-shot ones.
- ``0``: an explicit empty collection (``demo_lengths`` = [0], no ``demos``), the paper's n = 0 condition,
  chosen on purpose.
- ``1..5``: a collection of that many demonstrations.
"""

import numpy as np
from gymnasium import spaces

from lerobot_dcrl.demos.collection import drop_steps
from lerobot_dcrl.demos.dataset import DemonstrationBank, demonstration_dim
from lerobot_dcrl.demos.keys import DEMO_LENGTHS, DEMOS


def check_enough_demonstrations(task: str, n_available: int, n_demos: int) -> None:
    if n_available < n_demos:
        raise ValueError(
            f"task {task!r} has {n_available} demonstration(s) in the dataset, fewer than n_demos={n_demos}"
        )


class DemonstrationSource:
    def __init__(
        self,
        task: str,
        description: str,
        n_demos: int | None,
        repo_id: str | None,
        root: str | None,
        max_len: int,
        state_dim: int,
        dropout: float = 0.0,
    ):
        if n_demos and root is None:
            raise ValueError("n_demos > 0 needs a demonstration dataset (demo_root)")
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"demo_dropout must be in [0, 1), got {dropout}")
        self.task, self.description, self.n_demos, self.max_len = task, description, n_demos, max_len
        self.dropout = dropout
        self._repo_id, self._root = repo_id, root
        self.dim = demonstration_dim(root, state_dim) if n_demos else 0
        self._bank: DemonstrationBank | None = None

    def observation_spaces(self) -> dict[str, spaces.Box]:
        if self.n_demos is None:
            return {}
        if self.n_demos == 0:
            return {DEMO_LENGTHS: spaces.Box(0, self.max_len, (1,), np.int64)}
        return {
            DEMOS: spaces.Box(-np.inf, np.inf, (self.n_demos, self.max_len, self.dim), np.float32),
            DEMO_LENGTHS: spaces.Box(0, self.max_len, (self.n_demos,), np.int64),
        }

    def sample(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A fresh collection for a new episode (an explicit empty one when n_demos is 0, none if None)."""
        if self.n_demos is None:
            return {}
        if self.n_demos == 0:
            return {DEMO_LENGTHS: np.zeros(1, np.int64)}
        if self._bank is None:
            self._bank = DemonstrationBank.from_dataset(self._repo_id, self._root, tasks=[self.description])
            check_enough_demonstrations(self.task, self._bank.n_available(self.description), self.n_demos)
        collection = self._bank.sample(self.description, self.n_demos, rng, self.max_len)
        if self.dropout > 0:
            collection = drop_steps(collection, self.dropout, rng)
        return {DEMOS: collection.demos, DEMO_LENGTHS: collection.lengths}
