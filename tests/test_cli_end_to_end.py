"""As a new user would: lerobot-train --policy.type=dcrl, then lerobot-eval on dcrl_metaworld (real CLIs)."""

import json
import os
import subprocess
import sys
from pathlib import Path

from datasets_build.export import DEFAULT_REPO_ID
from tests.conftest import MAZE_REPO_ID

BIN = Path(sys.executable).parent


def _run(args: list[str], timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(args, capture_output=True, text=True, timeout=timeout, env=env)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


def _train(repo_id: str, root: Path, output_dir: Path, *extra: str) -> Path:
    """A few lerobot-train steps of dcrl; returns the checkpoint directory."""
    _run([
        BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu", *extra,
        f"--dataset.repo_id={repo_id}", f"--dataset.root={root}",
        "--steps=4", "--batch_size=4", "--num_workers=0", "--env_eval_freq=0", "--wandb.enable=false",
        "--save_freq=4", "--log_freq=2", f"--output_dir={output_dir}",
    ])  # fmt: skip
    return output_dir / "checkpoints" / "last" / "pretrained_model"


def _evaluate(checkpoint: Path, output_dir: Path, *env_args: str) -> dict:
    _run([
        BIN / "lerobot-eval", f"--policy.path={checkpoint}", *env_args,
        "--eval.n_episodes=2", "--eval.batch_size=2", f"--output_dir={output_dir}",
    ])  # fmt: skip
    return json.loads((output_dir / "eval_info.json").read_text())


def test_lerobot_train_then_lerobot_eval(exported_root, tmp_path):
    checkpoint = _train(DEFAULT_REPO_ID, exported_root, tmp_path / "train")
    for name in ("config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
                 "policy_postprocessor.json"):  # fmt: skip
        assert (checkpoint / name).is_file(), name
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == "dcrl" and config["demo_content"] == "state_action"

    info = _evaluate(
        checkpoint, tmp_path / "eval", "--env.type=dcrl_metaworld", "--env.task=reach-v3", "--env.n_demos=2",
        f"--env.demo_root={exported_root}", "--env.episode_length=60", "--env.render_frames=false",
        "--env.render_size=32",
    )  # fmt: skip
    assert info["overall"]["n_episodes"] == 2
    (task,) = info["per_task"]
    assert task["task_group"] == "reach-v3" and len(task["metrics"]["successes"]) == 2


def test_maze_lerobot_train_then_lerobot_eval(maze_root, tmp_path):
    checkpoint = _train(MAZE_REPO_ID, maze_root, tmp_path / "train", "--policy.use_paper_state=false")
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["discrete_actions"] is True  # read from the dataset's int64 actions
    info = _evaluate(
        checkpoint, tmp_path / "eval", "--env.type=dcrl_maze", "--env.task=MAP51", "--env.n_demos=2",
        f"--env.demo_root={maze_root}", "--env.episode_length=40", "--env.render_size=32",
    )  # fmt: skip
    (task,) = info["per_task"]
    assert task["task_group"] == "MAP51" and len(task["metrics"]["successes"]) == 2
    assert (tmp_path / "eval" / "videos" / "MAP51_0" / "eval_episode_0.mp4").is_file()
