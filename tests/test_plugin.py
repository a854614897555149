"""LeRobot discovers the plugin through its distribution name, with no extra flag (fresh interpreters)."""

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # every test here starts a process

BIN = Path(sys.executable).parent

DISCOVERY = """
from lerobot.envs.configs import EnvConfig
from lerobot.utils.import_utils import register_third_party_plugins
assert "dcrl_metaworld" not in EnvConfig.get_known_choices()
register_third_party_plugins()
assert "dcrl_metaworld" in EnvConfig.get_known_choices()
"""


def test_register_third_party_plugins_registers_dcrl_metaworld():
    result = subprocess.run([sys.executable, "-c", DISCOVERY], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]


def test_lerobot_eval_help_lists_dcrl_metaworld():
    result = subprocess.run([BIN / "lerobot-eval", "--help"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "dcrl_metaworld" in result.stdout
