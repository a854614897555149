"""As a new user would: lerobot-train --policy.type=dcrl, then lerobot-eval on dcrl_metaworld (real CLIs)."""

import json
import subprocess
from pathlib import Path

import pytest

from datasets_build.export import DEFAULT_REPO_ID
from tests.cli import BIN, lerobot_eval, lerobot_train
from tests.conftest import MAZE_REPO_ID

pytestmark = pytest.mark.slow  # every test here starts a process


def test_lerobot_train_then_lerobot_eval(exported_root, tmp_path):
    checkpoint = lerobot_train(DEFAULT_REPO_ID, exported_root, tmp_path / "train")
    for name in ("config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
                 "policy_postprocessor.json"):  # fmt: skip
        assert (checkpoint / name).is_file(), name
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == "dcrl" and config["demo_content"] == "state_action"

    info = lerobot_eval(
        checkpoint, tmp_path / "eval", "--env.type=dcrl_metaworld", "--env.task=reach-v3", "--env.n_demos=2",
        f"--env.demo_root={exported_root}", "--env.episode_length=60", "--env.render_frames=false",
        "--env.render_size=32",
    )  # fmt: skip
    assert info["overall"]["n_episodes"] == 2
    (task,) = info["per_task"]
    assert task["task_group"] == "reach-v3" and len(task["metrics"]["successes"]) == 2


def test_maze_lerobot_train_then_lerobot_eval(maze_root, tmp_path):
    checkpoint = lerobot_train(MAZE_REPO_ID, maze_root, tmp_path / "train", "--policy.use_paper_state=false")
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["discrete_actions"] is True  # read from the dataset's int64 actions
    info = lerobot_eval(
        checkpoint, tmp_path / "eval", "--env.type=dcrl_maze", "--env.task=MAP51", "--env.n_demos=2",
        f"--env.demo_root={maze_root}", "--env.episode_length=40", "--env.render_size=32",
    )  # fmt: skip
    (task,) = info["per_task"]
    assert task["task_group"] == "MAP51" and len(task["metrics"]["successes"]) == 2
    assert (tmp_path / "eval" / "videos" / "MAP51_0" / "eval_episode_0.mp4").is_file()


def test_the_committed_pretrained_maze_checkpoint_loads_and_acts(maze_root, tmp_path):
    """``pretrained/dcrl_maze_cpu`` (what the quickstart evaluates) runs under lerobot-eval, with and without
    demonstrations of the held-out maze."""
    checkpoint = Path(__file__).resolve().parent.parent / "pretrained" / "dcrl_maze_cpu"
    assert (checkpoint / "README.md").is_file() and json.loads((checkpoint / "config.json").read_text())[
        "type"
    ] == "dcrl"
    for n in (0, 1):
        info = lerobot_eval(checkpoint, tmp_path / f"eval{n}", "--env.type=dcrl_maze", "--env.task=MAP51",
                            f"--env.n_demos={n}", "--env.demo_repo_id=local/dcrl_maze", f"--env.demo_root={maze_root}",
                            "--env.episode_length=20", "--env.render_size=32")  # fmt: skip
        assert info["overall"]["n_episodes"] == 2
    forgot = subprocess.run(
        [BIN / "lerobot-eval", f"--policy.path={checkpoint}", "--env.type=dcrl_maze", "--env.task=MAP51",
         "--env.episode_length=20", "--env.render_size=32", "--eval.n_episodes=1", "--eval.batch_size=1",
         f"--output_dir={tmp_path / 'forgot'}"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert forgot.returncode != 0  # no --env.n_demos: refused, not no-demonstration figures
    assert (
        "takes demonstrations (max_demos=5), but the observation has no observation.demo_lengths"
        in forgot.stderr
    )
    assert not (tmp_path / "forgot" / "eval_info.json").exists()


def test_the_committed_pretrained_metaworld_checkpoint_loads_and_acts(exported_root, tmp_path):
    """``pretrained/dcbc_mt_metaworld_fold1_cpu`` runs under lerobot-eval on a fold-1 test task, with and without
    demonstrations."""
    checkpoint = Path(__file__).resolve().parent.parent / "pretrained" / "dcbc_mt_metaworld_fold1_cpu"
    config = json.loads((checkpoint / "config.json").read_text())
    assert (
        (checkpoint / "README.md").is_file() and config["type"] == "dcrl" and not config["discrete_actions"]
    )
    for n in (0, 2):
        info = lerobot_eval(checkpoint, tmp_path / f"eval{n}", "--env.type=dcrl_metaworld", "--env.task=reach-v3",
                            f"--env.n_demos={n}", f"--env.demo_root={exported_root}", "--env.episode_length=30",
                            "--env.render_frames=false", "--env.render_size=32")  # fmt: skip
        assert info["overall"]["n_episodes"] == 2
