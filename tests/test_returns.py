"""One home for an episode's figures (``lerobot_dcrl.returns``), used by exporter, RL trainer and protocol."""

import numpy as np
import pytest
import torch

from lerobot_dcrl.evaluation.protocol import rollout_metrics
from lerobot_dcrl.returns import discounted_return, episode_metrics, mean_metrics, returns_to_go


def test_discounted_return_masked_and_unmasked_and_returns_to_go_agree():
    rewards = np.array([1.0, 1.0, 2.0])
    assert discounted_return(rewards, 0.5) == pytest.approx(1 + 0.5 + 0.5)
    assert returns_to_go(rewards, 0.5)[0] == pytest.approx(discounted_return(rewards, 0.5))
    np.testing.assert_allclose(returns_to_go(rewards, 0.5), [2.0, 2.0, 2.0])
    batch = np.array([[1.0, 1.0, 2.0], [3.0, 5.0, 7.0]])
    mask = np.array([[True, True, True], [True, False, False]])
    np.testing.assert_allclose(discounted_return(batch, 0.5, mask), [2.0, 3.0])


def test_episode_metrics_and_their_means():
    one = episode_metrics(np.array([1.0, -1.0, 4.0]), True, gamma=0.5)
    assert one == {
        "success": 1.0,
        "return": 4.0,
        "discounted_return": pytest.approx(1.5),
        "episode_length": 3.0,
    }
    two = episode_metrics(np.array([2.0]), False, gamma=0.5)
    assert mean_metrics([one, two])["return"] == 3.0 and mean_metrics([one, two])["success"] == 0.5


def test_the_protocol_counts_an_episode_up_to_its_first_done():
    """LeRobot's rollout goes on after a sub-env is done (frozen, no reward): those steps are not counted."""
    data = {
        "reward": torch.tensor([[1.0, 1.0, 9.0], [0.0, 2.0, 2.0]]),
        "done": torch.tensor([[False, True, True], [False, False, False]]),
        "success": torch.tensor([[False, True, True], [True, False, False]]),
    }
    figures = rollout_metrics(data, gamma=0.5)
    np.testing.assert_allclose(figures["return"], [2.0, 4.0])
    np.testing.assert_allclose(figures["discounted_return"], [1.5, 1.5])
    np.testing.assert_allclose(figures["success"], [1.0, 1.0])
    np.testing.assert_allclose(figures["solved_at_first_step"], [0.0, 1.0])
