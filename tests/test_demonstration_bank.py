"""Demonstration collections (padding, sampling) and reading them from LeRobot datasets."""

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from datasets_build.export import FEATURES
from lerobot_dcrl.demos.collection import sample_demonstration_indices
from lerobot_dcrl.demos.dataset import DemonstrationBank, demonstration_dim


def test_collections_are_padded_and_keep_lengths(tmp_path):
    root = _write_dataset(tmp_path / "two", [np.full((3, 39), 1.0), np.full((5, 39), 2.0)])
    bank = DemonstrationBank.from_dataset("local/tiny", root)
    assert bank.lengths.tolist() == [3, 5] and bank.dim == 43
    collection = bank.collection(np.array([[1, 0, -1]]), max_len=6)
    assert collection.demos.shape == (1, 3, 6, 43) and collection.lengths.tolist() == [[5, 3, 0]]
    assert (collection.demos[0, 0, :5, :39] == 2).all() and not collection.demos[0, 0, 5:].any()
    assert (collection.demos[0, 1, :3, :39] == 1).all() and not collection.demos[0, 1, 3:].any()
    assert not collection.demos[0, 2].any()  # -1: no demonstration
    with pytest.raises(ValueError, match="more than max_len=4"):
        bank.collection(np.array([1]), max_len=4)


def test_sampling_is_distinct_and_uniform():
    rng = np.random.default_rng(0)
    draws = np.stack([sample_demonstration_indices(5, 3, rng) for _ in range(3000)])
    assert all(len(set(row)) == 3 for row in draws)
    counts = np.bincount(draws.ravel(), minlength=5) / draws.size
    np.testing.assert_allclose(counts, 0.2, atol=0.02)
    with pytest.raises(ValueError, match="cannot sample 4 distinct demonstrations from 3"):
        sample_demonstration_indices(3, 4, rng)


def _write_dataset(root, episodes):
    """A LeRobot dataset with one episode per (T, 39) array of states, all of one task."""
    dataset = LeRobotDataset.create("local/tiny", fps=80, features=FEATURES, root=root, use_videos=False)
    for states in episodes:
        for state in states:
            dataset.add_frame(
                {
                    "observation.state": state.astype(np.float32),
                    "action": np.zeros(4, np.float32),
                    "next.reward": np.zeros(1, np.float32),
                    "next.original_reward": np.zeros(1, np.float32),
                    "next.success": np.zeros(1, bool),
                    "next.done": np.zeros(1, bool),
                    "task": "a task",
                }
            )
        dataset.save_episode()
    dataset.finalize()
    return root


def test_nan_in_demonstrations_is_a_clear_error(tmp_path):
    states = np.zeros((4, 39))
    states[2, 5] = np.nan
    root = _write_dataset(tmp_path / "nan", [states])
    with pytest.raises(ValueError, match=r"episode\(s\) \[0\] contain NaN or inf"):
        DemonstrationBank.from_dataset("local/tiny", root)


def test_a_dataset_of_the_wrong_state_size_is_a_clear_error(tmp_path):
    root = _write_dataset(tmp_path / "ok", [np.zeros((4, 39))])
    assert demonstration_dim(root, expected_state_dim=39) == 43
    with pytest.raises(ValueError, match="39-dim states, but this benchmark's states are 7-dim"):
        demonstration_dim(root, expected_state_dim=7)
