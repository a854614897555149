"""Shared fixtures. Nothing is downloaded: datasets are exported locally and loaded with ``root=``."""

import os

os.environ["HF_HUB_OFFLINE"] = "1"

import pytest

from datasets_build.export import ExportSettings, export_dataset

EXPORT_TASKS = ["reach-v3", "push-v3"]
EXPORT_EPISODES = 2


@pytest.fixture(scope="session")
def exported_root(tmp_path_factory):
    """2 tasks x 2 episodes of the default (PPO) experts, exported with two worker processes (the parallel path)."""
    root = tmp_path_factory.mktemp("export") / "dcrl_metaworld"
    return export_dataset(EXPORT_TASKS, root, ExportSettings(episodes=EXPORT_EPISODES), workers=2)


MAZE_REPO_ID = "local/dcrl_maze"


@pytest.fixture(scope="session")
def maze_root(tmp_path_factory):
    """2 mazes (a training one and a test one) x 2 planner-expert episodes."""
    root = tmp_path_factory.mktemp("maze") / "dcrl_maze"
    settings = ExportSettings(episodes=2, benchmark="maze", expert="planner")
    return export_dataset(["MAP01", "MAP51"], root, settings, MAZE_REPO_ID)
