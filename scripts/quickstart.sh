#!/usr/bin/env bash
# The main job on its embedded default: export a small Meta-World demonstration dataset with the scripted
# expert (3 tasks of fold 1's training split, 5 episodes each) and print its summary, loaded back with
# LeRobotDataset. Re-running reuses what is already exported.
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1
ROOT=${ROOT:-outputs/quickstart/dcrl_metaworld}
.venv/bin/dcrl-export --tasks assembly-v3,button-press-v3,drawer-close-v3 --episodes 5 --expert scripted --root "$ROOT"
