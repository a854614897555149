"""The demonstrations wrapper: a collection of demonstrations of one task in every observation of an env.

Both envs wear it (``lerobot_dcrl.envs.demonstrations``, where the env configs and the gymnasium ids build
them); an env of your own can wear it too. At every reset, right after the wrapped env's
own reset, it draws a collection of ``n_demos`` distinct demonstrations of its task from a LeRobot dataset, with
the env's own seeded RNG (with ``dropout`` > 0, that fraction of each one's steps is then removed: the paper's
demonstration-dropout test), and adds it to every observation of the episode as ``demos`` (n_demos, max_len,
d) float32 and ``demo_lengths`` (n_demos,) int64, which ``lerobot-eval`` passes on as ``observation.demos`` and
``observation.demo_lengths``. The dataset is read lazily (inside vector-env worker processes), and only the
episodes of the task.

``n_demos`` says what the observation carries:

- ``None`` (the envs' default): no demonstration key at all, for policies that take none. A ``dcrl`` policy
  trained with demonstrations refuses such an observation, so forgetting ``--env.n_demos`` is an error, not
  no-demonstration figures reported as few-shot ones.
- ``0``: an explicit empty collection (``demo_lengths`` = [0], no ``demos``), the paper's n = 0 condition,
  chosen on purpose.
- ``1..5``: a collection of that many demonstrations.
"""

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lerobot_dcrl.demos.collection import drop_steps
from lerobot_dcrl.demos.dataset import DemonstrationBank, demonstration_dim
from lerobot_dcrl.demos.keys import DEMO_LENGTHS, DEMOS

AGENT_POS = "agent_pos"  # the wrapped env's state, LeRobot's key of observation.state


def check_enough_demonstrations(task: str, n_available: int, n_demos: int) -> None:
    if n_available < n_demos:
        raise ValueError(
            f"task {task!r} has {n_available} demonstration(s) in the dataset, fewer than n_demos={n_demos}"
        )


class Demonstrations(gym.Wrapper):
    """``env`` with ``n_demos`` demonstrations of ``task`` in every observation (module docstring).

    ``env``'s observations are dicts whose ``agent_pos`` is its (d_s,) state, the state the demonstrations of
    the dataset ``repo_id`` at ``root`` record; a demonstration step is that state and the action, d = d_s +
    the action's size (d_s for a dataset of states only). ``description``: ``task``'s string in the dataset;
    ``task`` may be another than ``env``'s own (the ``other`` control). ``max_len``: the steps ``demos`` is
    padded to with zeros, at least the longest demonstration.
    """

    def __init__(
        self,
        env: gym.Env,
        task: str,
        description: str,
        n_demos: int | None,
        repo_id: str | None,
        root: str | None,
        max_len: int,
        dropout: float = 0.0,
    ):
        super().__init__(env)
        if n_demos and root is None:
            raise ValueError("n_demos > 0 needs a demonstration dataset (demo_root)")
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"demo_dropout must be in [0, 1), got {dropout}")
        space = env.observation_space
        if not isinstance(space, spaces.Dict) or AGENT_POS not in space.spaces:
            raise ValueError(
                f"the demonstrations wrapper needs dict observations with {AGENT_POS!r}, got {space}"
            )
        self.task, self.description, self.n_demos, self.max_len = task, description, n_demos, max_len
        self.dropout = dropout
        self._repo_id, self._root = repo_id, root
        self.dim = demonstration_dim(root, space[AGENT_POS].shape[0]) if n_demos else 0
        self.observation_space = spaces.Dict({**space.spaces, **self._collection_spaces()})
        self._bank: DemonstrationBank | None = None
        self._collection: dict[str, np.ndarray] = {}

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        observation, info = self.env.reset(seed=seed, options=options)
        # the env's seeded RNG, after the env's own draws: every (task, seed) its own collection
        self._collection = self._sample(self.np_random)
        return self._with_collection(observation), info

    def step(self, action) -> tuple[dict, float, bool, bool, dict]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        return self._with_collection(observation), reward, terminated, truncated, info

    def _collection_spaces(self) -> dict[str, spaces.Box]:
        if self.n_demos is None:
            return {}
        if self.n_demos == 0:
            return {DEMO_LENGTHS: spaces.Box(0, self.max_len, (1,), np.int64)}
        return {
            DEMOS: spaces.Box(-np.inf, np.inf, (self.n_demos, self.max_len, self.dim), np.float32),
            DEMO_LENGTHS: spaces.Box(0, self.max_len, (self.n_demos,), np.int64),
        }

    def _sample(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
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

    def _with_collection(self, observation: dict) -> dict:
        # fresh arrays every call (gymnasium's contract: callers may keep and modify what they receive)
        return {**observation, **{key: value.copy() for key, value in self._collection.items()}}
