"""The GPU path: pack a dataset, train with nothing but PyTorch (LeRobot made unimportable), turn the weights
into a dcrl checkpoint that lerobot-eval runs. On CPU, at a tiny size."""

import json
import subprocess
import sys

import numpy as np
import pytest
from safetensors.numpy import load_file

from datasets_build.export import DEFAULT_REPO_ID
from lerobot_dcrl.demos.dataset import DemonstrationBank
from tests.cli import lerobot_eval, load_tool

gpu_path = load_tool("gpu_path")

pytestmark = pytest.mark.slow  # every test here starts a process

SCRIPT = gpu_path.__file__.replace("tools/gpu_path.py", "tools/gpu_train_dcbc.py")
WITHOUT_LEROBOT = "import sys, runpy; sys.modules['lerobot'] = None; sys.argv = sys.argv[1:]; runpy.run_path(sys.argv[0], run_name='__main__')"


def test_pack_train_without_lerobot_and_evaluate(exported_root, tmp_path):
    packed = gpu_path.pack(exported_root, tmp_path / "demos.safetensors")
    tensors = load_file(packed)
    bank = DemonstrationBank.from_dataset(DEFAULT_REPO_ID, exported_root)
    assert tensors["states"].dtype == np.float16 and len(tensors["lengths"]) == len(bank.lengths)
    np.testing.assert_allclose(tensors["states"].astype(np.float32), bank.states, rtol=1e-3, atol=1e-3)

    run = tmp_path / "run"
    result = subprocess.run(
        [sys.executable, "-c", WITHOUT_LEROBOT, SCRIPT, "--demos", str(packed), "--out", str(run), "--device", "cpu",
         "--max_steps", "4", "--batch_size", "8", "--log_every", "2"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    log = [json.loads(line) for line in (run / "train_log.jsonl").read_text().splitlines()]
    assert [row["step"] for row in log] == [1, 2, 4] and json.loads((run / "run.json").read_text())[
        "samples"
    ] == 32

    checkpoint = gpu_path.checkpoint(run, exported_root, tmp_path / "checkpoint")
    saved, trained = load_file(checkpoint / "model.safetensors"), load_file(run / "weights.safetensors")
    assert set(saved) == set(trained)
    for key in ("network.demo_embedding.weight", "network.action_head.mean.0.bias", "inputs.state_std"):
        np.testing.assert_array_equal(saved[key], trained[key])
    info = lerobot_eval(checkpoint, tmp_path / "eval", "--env.type=dcrl_metaworld", "--env.task=reach-v3",
                        "--env.n_demos=1", f"--env.demo_root={exported_root}", "--env.episode_length=20",
                        "--env.render_frames=false", "--env.render_size=32")  # fmt: skip
    assert info["overall"]["n_episodes"] == 2
    with pytest.raises(FileExistsError, match="already holds files"):
        gpu_path.checkpoint(run, exported_root, tmp_path / "checkpoint")
