#!/usr/bin/env bash
# Few-shot imitation in about 5 minutes on 2 CPU cores, with real LeRobot tools and a COMMITTED checkpoint:
# pretrained/dcbc_mt_metaworld_fold1_cpu (DCBC+MT, trained by lerobot-train on fold 1's 45 training tasks only,
# see its README) on two of fold 1's HELD-OUT tasks, which it never saw, on the same 10 seeds per task, shown
#   own    one demonstration of the task itself,
#   other  one demonstration of an unrelated task (the other task's, of another family: --env.demos_of=other),
#   none   no demonstration;
# then a table of success per task and condition. A policy that imitates succeeds with `own` where it fails
# with `other` and `none`. Steps:
#   1. lerobot-dcrl-export: 5 demonstrations of each of the two tasks by their committed PPO experts;
#   2. lerobot-eval under each condition (10 episodes a task);
#   3. the table (lerobot_dcrl.experiments.eval_table).
# The whole path from scratch (export -> lerobot-train -> lerobot-dcrl-rl -> lerobot-eval) at smoke scale is
# `make pipeline` (scripts/pipeline.sh, ~30 minutes). Re-running reuses the export (delete outputs/quickstart).
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1
OUT=${OUT:-outputs/quickstart}
TASKS=${TASKS:-plate-slide-side-v3,reach-v3}
CHECKPOINT=pretrained/dcbc_mt_metaworld_fold1_cpu
EPISODES=${EPISODES:-10}
BIN=.venv/bin

$BIN/lerobot-dcrl-export --tasks "$TASKS" --episodes 5 --dataset.root "$OUT/heldout_demos"
for CONDITION in own other none; do
    case $CONDITION in
        own) FLAGS=(--env.n_demos=1) ;;
        other) FLAGS=(--env.n_demos=1 --env.demos_of=other) ;;
        none) FLAGS=(--env.n_demos=0) ;;
    esac
    rm -rf "$OUT/eval_$CONDITION"
    $BIN/lerobot-eval --policy.path="$CHECKPOINT" --env.type=dcrl_metaworld --env.task="$TASKS" "${FLAGS[@]}" \
        --env.demo_root="$OUT/heldout_demos" --env.render_frames=false \
        --eval.n_episodes="$EPISODES" --eval.batch_size="$EPISODES" --eval.use_async_envs=false \
        --output_dir="$OUT/eval_$CONDITION"
done

echo "== $CHECKPOINT on held-out fold-1 tasks it never trained on ($EPISODES episodes a cell, the same seeds) =="
$BIN/python -m lerobot_dcrl.experiments.eval_table own:1="$OUT/eval_own" other:1="$OUT/eval_other" none:0="$OUT/eval_none"
