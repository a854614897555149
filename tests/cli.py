"""Running the project's and LeRobot's command-line tools as a user would (subprocesses, offline)."""

import contextlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from lerobot_dcrl.lerobot_compat import tracking_off_flags

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parent.parent


def load_tool(name: str):
    """The operations tool ``tools/<name>.py`` (outside the wheel, run by path) as a module."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"tools_{name}", REPO / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # where inspect (draccus's --help comments) finds its source
    spec.loader.exec_module(module)
    return module


def run_cli(args: list[str], timeout: int = 600, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run a command-line tool offline (``env``: variables to add); its exit code must be 0."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", **(env or {})}
    result = subprocess.run(args, capture_output=True, text=True, timeout=timeout, env=env)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


def run_forked(
    commands: list[list[str]], cwd: Path, timeout: int = 1200
) -> list[subprocess.CompletedProcess]:
    """Each command line in its own process, forked from one that imported the tools' libraries once
    (``tests/forked_commands.py``): exit codes and output as the installed scripts give them, without a start-up
    per command. Programs are console-script names (a path's last part is taken)."""
    with tempfile.TemporaryDirectory() as work:
        commands_file, results_file = Path(work) / "commands.json", Path(work) / "results.json"
        commands_file.write_text(
            json.dumps([{"argv": [str(a) for a in c], "cwd": str(cwd)} for c in commands])
        )
        env = {**os.environ, "HF_HUB_OFFLINE": "1"}
        runner = [sys.executable, "-m", "tests.forked_commands", str(commands_file), str(results_file)]
        done = subprocess.run(runner, capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)
        assert done.returncode == 0, done.stderr[-3000:]
        results = json.loads(results_file.read_text())
    return [subprocess.CompletedProcess([str(a) for a in c], r["returncode"], r["stdout"], r["stderr"])
            for c, r in zip(commands, results, strict=True)]  # fmt: skip


def lerobot_train(repo_id: str, root: Path, output_dir: Path, *extra: str) -> Path:
    """A few lerobot-train steps of dcrl; returns the checkpoint directory."""
    run_cli([
        BIN / "lerobot-train", "--policy.type=dcrl", "--policy.device=cpu", *extra,
        f"--dataset.repo_id={repo_id}", f"--dataset.root={root}",
        "--steps=4", "--batch_size=4", "--num_workers=0", "--env_eval_freq=0", *tracking_off_flags(),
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
