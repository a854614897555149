"""Running the project's and LeRobot's command-line tools as a user would (subprocesses, offline)."""

import contextlib
import json
import os
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent


def run_cli(args: list[str], timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(args, capture_output=True, text=True, timeout=timeout, env=env)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


def lerobot_train(repo_id: str, root: Path, output_dir: Path, *extra: str) -> Path:
    """A few lerobot-train steps of dcrl; returns the checkpoint directory."""
    run_cli([
        BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu", *extra,
        f"--dataset.repo_id={repo_id}", f"--dataset.root={root}",
        "--steps=4", "--batch_size=4", "--num_workers=0", "--env_eval_freq=0", "--wandb.enable=false",
        "--save_freq=4", "--log_freq=2", f"--output_dir={output_dir}",
    ])  # fmt: skip
    return output_dir / "checkpoints" / "last" / "pretrained_model"


def lerobot_eval(checkpoint: Path, output_dir: Path, *env_args: str) -> dict:
    run_cli([
        BIN / "lerobot-eval", f"--policy.path={checkpoint}", *env_args,
        "--eval.n_episodes=2", "--eval.batch_size=2", f"--output_dir={output_dir}",
    ])  # fmt: skip
    return json.loads((output_dir / "eval_info.json").read_text())


@contextlib.contextmanager
def lock_held_elsewhere(lock_file: Path):
    """Another live process holds ``lock_file`` (``lerobot_dcrl.atomic.exclusive``) for the block, as a run in
    progress does; it is killed at the end, as a crash would."""
    code = ("import time; from lerobot_dcrl.atomic import exclusive\n"
            f"with exclusive({str(lock_file)!r}, 'x'):\n print('held', flush=True); time.sleep(600)")  # fmt: skip
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        yield
    finally:
        holder.kill()
        holder.wait()
