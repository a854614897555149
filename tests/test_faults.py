"""Kill anywhere: the exporter, ``lerobot-dcrl-rl`` and the expert trainer, SIGKILLed at points spread over
their run (real processes), then rerun. Each kill is triggered by a progress event of the run (the n-th finished
part, checkpoint or phase on disk), not by elapsed time, so it lands whatever the machine's load: a rerun that
resumes past an event ends early and a late kill would otherwise miss. After every kill the output is absent or
loadable, no worker outlives its parent, and the finished result is an uninterrupted run's (exports bit for bit)."""

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import psutil
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from datasets_build.export import DEFAULT_REPO_ID, PART_RECORD_FILE
from tests.cli import BIN

pytestmark = pytest.mark.slow  # every test here starts a process

ENV = {**os.environ, "HF_HUB_OFFLINE": "1"}


def _run_killed_when(args: list, event: Callable[[], bool], cwd: Path) -> bool:
    """Start ``args``; SIGKILL it as soon as ``event()`` holds (True if it was killed, False if the run ended
    first). Its worker processes must be gone within seconds of the kill."""
    process = subprocess.Popen(args, cwd=cwd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    descendants: set[psutil.Process] = set()
    while process.poll() is None and not event():
        try:
            descendants |= set(psutil.Process(process.pid).children(recursive=True))
        except psutil.NoSuchProcess:
            break
        time.sleep(0.05)
    if process.poll() is not None:
        assert process.returncode == 0, process.stderr.read().decode()[-3000:]
        return False
    process.send_signal(signal.SIGKILL)
    process.wait()
    _, alive = psutil.wait_procs([d for d in descendants if d.is_running()], timeout=10)
    assert not [p for p in alive if p.status() != psutil.STATUS_ZOMBIE], f"workers outlived the kill: {alive}"
    return True


def _timed(args: list, cwd: Path) -> float:
    start = time.perf_counter()
    result = subprocess.run(args, cwd=cwd, env=ENV, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    return time.perf_counter() - start


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_an_export_killed_anywhere_resumes_to_the_same_dataset(tmp_path):
    args = [BIN / "lerobot-dcrl-export", "--tasks", "reach-v3,push-v3,button-press-v3", "--episodes", "2", "--dataset.root", "data",
            "--workers", "2"]  # fmt: skip
    reference, killed = tmp_path / "reference", tmp_path / "killed"
    reference.mkdir(), killed.mkdir()
    _timed(args, reference)  # the same relative --dataset.root: the same recorded command
    parts = killed / "data.parts"

    def finished_parts() -> int:
        return len(list(parts.glob(f"*/{PART_RECORD_FILE}")))

    events = [
        parts.is_dir,
        lambda: finished_parts() >= 1,
        lambda: finished_parts() >= 2,
    ]  # before, between tasks
    kills = 0
    for event in events:
        kills += _run_killed_when(args, event, killed)
        root = killed / "data"
        if root.exists():
            assert LeRobotDataset(DEFAULT_REPO_ID, root=root).meta.total_episodes == 6
        for part in (killed / "data.parts").glob("*-v3"):  # finished parts only, each a loadable dataset
            assert (part / PART_RECORD_FILE).is_file()
            LeRobotDataset(f"parts/{part.name}", root=part)
    assert kills == len(events), f"only {kills} of the kills landed before the export ended"
    print(f"export: {kills} kills landed, every output readable")
    _timed(args, killed)
    assert _files(killed / "data") == _files(reference / "data")
    leftovers = sorted(p.name for p in killed.iterdir())
    assert leftovers == ["data", "data.lock", "data.parts"]  # no staging left behind


def test_an_rl_run_killed_anywhere_resumes_to_its_frame_count(exported_root, tmp_path):
    from lerobot_dcrl.modeling_dcrl import DcrlPolicy
    from lerobot_dcrl.rl.checkpoint import read_metrics, run_lock_file

    out = tmp_path / "rl"
    args = [BIN / "lerobot-dcrl-rl", "--env.type=dcrl_metaworld", "--env.task=reach-v3,push-v3",
            f"--env.demo_root={exported_root}", "--env.episode_length=20", "--env.render_frames=false",
            "--policy.type=dcrl", "--policy.device=cpu", "--n_envs=4", "--n_workers=2", "--ppo.n_steps=10",
            "--ppo.n_epochs=1", "--total_frames=1600", "--save_freq=5", f"--output_dir={out}"]  # fmt: skip

    def newest_checkpoint() -> int:  # the newest complete checkpoint's update (0: none yet)
        return max((int(p.name) for p in (out / "checkpoints").glob("[0-9]*") if p.name.isdigit()), default=0)

    events = [  # of ~40 updates: before the first checkpoint (the run holds its lock, its envs are starting; a
        # checkpoint is written after every update, so "after the first update" would race it), then after the
        # 8th and the 20th
        lambda: run_lock_file(out).is_file(),
        lambda: newest_checkpoint() >= 8,
        lambda: newest_checkpoint() >= 20,
    ]
    kills = 0
    for i, event in enumerate(events):
        resume = (
            ["--resume=true"] if out.exists() else []
        )  # with no checkpoint yet: starts again (prepare_run)
        kills += _run_killed_when([*args, *resume], event, tmp_path)
        if i == 0:
            assert newest_checkpoint() == 0  # the kill came before any checkpoint
        for checkpoint in sorted((out / "checkpoints").glob("[0-9]*")) if out.exists() else []:
            DcrlPolicy.from_pretrained(checkpoint / "pretrained_model")  # every complete checkpoint loads
    assert kills == len(events)
    print(f"lerobot-dcrl-rl: {kills} kills landed, every checkpoint loadable")
    resumed_from = newest_checkpoint()
    kept = out / "checkpoints" / f"{resumed_from:06d}" / "pretrained_model" / "model.safetensors"
    kept_at = kept.stat().st_mtime_ns
    _timed([*args, "--resume=true"], tmp_path)
    last = out / "checkpoints" / "last"
    assert not list((out / "checkpoints").glob(".*"))  # no staging or trash of a killed run is left
    state = json.loads((last / "training_state" / "rl_state.json").read_text())
    assert state["frames"] >= 1600 and state["update"] >= resumed_from
    # resumed, not restarted: the checkpoint it resumed from is untouched (unless a newer one replaced it), and
    # every update is logged once, in order
    assert not kept.exists() or kept.stat().st_mtime_ns == kept_at
    assert [row.update for row in read_metrics(out)] == list(range(1, state["update"] + 1))
    DcrlPolicy.from_pretrained(last / "pretrained_model")


def test_an_expert_trainer_killed_anywhere_finishes_a_loadable_expert(tmp_path):
    from datasets_build.expert_store import (
        MANIFEST_FILE,
        expert_dir,
        load_expert_policy,
        read_manifest,
        staging_dir,
    )

    code = (
        "import sys; from pathlib import Path; import datasets_build.ppo_experts as ppo\n"
        "from tests.test_ppo_experts import TINY\n"
        "ppo.train_expert('metaworld', 'reach-v3', TINY, Path(sys.argv[1]))"
    )
    repo = Path(__file__).resolve().parent.parent
    final = expert_dir("metaworld", "reach-v3", tmp_path / "killed")
    staging = staging_dir("metaworld", "reach-v3", tmp_path / "killed")

    def phase() -> str | None:
        try:
            return (read_manifest(staging) or {}).get("phase")
        except (OSError, ValueError):  # being written
            return None

    # during behaviour cloning, during PPO (warm start saved), during the gate (PPO saved)
    events = [staging.is_dir, lambda: phase() == "warm_started", lambda: phase() == "ppo"]
    kills = 0
    for event in events:
        kills += _run_killed_when([sys.executable, "-c", code, str(tmp_path / "killed")], event, repo)
        if final.exists():  # the finished expert is moved into place whole, or not at all
            load_expert_policy(final)
    assert kills == len(events)
    print(f"expert trainer: {kills} kills landed, the expert absent or loadable")
    _timed([sys.executable, "-c", code, str(tmp_path / "killed")], repo)
    assert json.loads((final / MANIFEST_FILE).read_text())["phase"] == "done"
    load_expert_policy(final)
