"""As a new user would: lerobot-train --policy.type=dcrl, then lerobot-eval on dcrl_metaworld (real CLIs)."""

import json
import os
import subprocess
import sys
from pathlib import Path

from datasets_build.export import DEFAULT_REPO_ID

BIN = Path(sys.executable).parent


def _run(args: list[str], timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(args, capture_output=True, text=True, timeout=timeout, env=env)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


def test_lerobot_train_then_lerobot_eval(exported_root, tmp_path):
    train_dir = tmp_path / "train"
    _run([
        BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu",
        f"--dataset.repo_id={DEFAULT_REPO_ID}", f"--dataset.root={exported_root}",
        "--steps=4", "--batch_size=4", "--num_workers=0", "--env_eval_freq=0", "--wandb.enable=false",
        "--save_freq=4", "--log_freq=2", f"--output_dir={train_dir}",
    ])  # fmt: skip
    checkpoint = train_dir / "checkpoints" / "last" / "pretrained_model"
    for name in ("config.json", "model.safetensors", "train_config.json", "policy_preprocessor.json",
                 "policy_postprocessor.json"):  # fmt: skip
        assert (checkpoint / name).is_file(), name
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["type"] == "dcrl" and config["demo_content"] == "state_action"

    eval_dir = tmp_path / "eval"
    _run([
        BIN / "lerobot-eval", f"--policy.path={checkpoint}", "--env.type=dcrl_metaworld", "--env.task=reach-v3",
        "--env.n_demos=2", f"--env.demo_root={exported_root}", "--env.episode_length=60",
        "--env.render_frames=false", "--env.render_size=32",
        "--eval.n_episodes=2", "--eval.batch_size=2", f"--output_dir={eval_dir}",
    ])  # fmt: skip
    info = json.loads((eval_dir / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2
    (task,) = info["per_task"]
    assert task["task_group"] == "reach-v3" and len(task["metrics"]["successes"]) == 2
