"""Shared fixtures. Nothing is downloaded: datasets are exported locally and loaded with ``root=``."""

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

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


@pytest.fixture(scope="session")
def experiments_root(tmp_path_factory):
    """Every experiment on Meta-World fold 1 and the mazes' few-shot and no-demonstration ones, at the smoke scale,
    through the real ``lerobot-dcrl-experiment`` (shared by tests/test_experiments.py and test_few_shot_heldout.py,
    whose held-out experiment reuses these stages). The few-shot experiment first (it builds the stages the others
    share), then the rest of Meta-World's beside the mazes': two chains of processes, one per core."""
    from tests.cli import BIN, run_cli

    root = tmp_path_factory.mktemp("experiments")

    def experiment(name: str, *flags: str) -> list:
        return [BIN / "lerobot-dcrl-experiment", "run", name, *flags, "--scale=smoke", f"--work_root={root}"]

    run_cli(experiment("few_shot", "--benchmark=metaworld", "--fold=1"), timeout=1800)
    chains = [[experiment("all", "--benchmark=metaworld", "--fold=1")],
              [experiment(name, "--benchmark=maze") for name in ("few_shot", "no_demonstration")]]  # fmt: skip
    with ThreadPoolExecutor(len(chains)) as pool:
        list(pool.map(lambda chain: [run_cli(command, timeout=2400) for command in chain], chains))
    return root


def pytest_collection_modifyitems(config, items):
    """The tests sharing the smoke experiments' fixture (``xdist_group("experiments")``, ~15 minutes on one worker)
    go first, so that under ``-n auto`` the other worker runs the rest beside them instead of after them."""

    def shares_the_experiments(item) -> bool:
        group = item.get_closest_marker("xdist_group")
        return group is not None and group.args[:1] == ("experiments",)

    items.sort(
        key=lambda item: not shares_the_experiments(item)
    )  # stable: the order within each part is kept


# -- the marker split: `make test` runs the tests not marked slow, `make test-all` all of them -------------------
SLOW_MARKER = "slow"
_fast_test_running: str | None = None  # the node id of the running test when it is not marked slow
_popen_init = subprocess.Popen.__init__
_PROJECT_DIRS = tuple(str(Path(__file__).resolve().parent.parent / name) + os.sep for name in ("tests", "lerobot_dcrl", "datasets_build"))  # fmt: skip


def pytest_runtest_setup(item):
    global _fast_test_running
    _fast_test_running = None if item.get_closest_marker(SLOW_MARKER) else item.nodeid


def pytest_runtest_teardown(item, nextitem):
    global _fast_test_running
    _fast_test_running = None


def _started_by_the_project() -> bool:
    """Whether the code that asked for the process is the project's (a test, the plugin, the exporter), not a
    library probing its system (ctypes' ``ldconfig``, glfw's version check)."""
    frame = sys._getframe(2)
    while frame is not None and frame.f_code.co_filename == subprocess.__file__:
        frame = frame.f_back
    return frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PROJECT_DIRS)


def _fast_tests_start_no_process(self, args, *rest, **kwargs):
    """`make test` is the quick loop: a test that starts a process of the project (a CLI, a training run, a
    helper script) is marked slow. Checked here, at every ``subprocess.Popen``, for the test and the fixtures it
    sets up."""
    if _fast_test_running is not None and _started_by_the_project():
        raise RuntimeError(f"{_fast_test_running} is not marked slow but started a process ({args!r}): mark it "
                           f"@pytest.mark.{SLOW_MARKER} (make test runs only unmarked tests)")  # fmt: skip
    _popen_init(self, args, *rest, **kwargs)


subprocess.Popen.__init__ = _fast_tests_start_no_process
