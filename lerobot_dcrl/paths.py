"""Where the project's data files live.

The folds and experiment configs are plain files under the repository's ``configs/`` (the layout the user asked
for). The package is installed in editable mode by ``scripts/setup.sh``, so they are found next to it.
"""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent
CONFIGS_DIR = REPO_ROOT / "configs"
if not CONFIGS_DIR.is_dir():
    raise FileNotFoundError(
        f"lerobot_dcrl expects its configs/ directory at {CONFIGS_DIR}; install the project from a checkout "
        "with `pip install -e .` (scripts/setup.sh does)"
    )
