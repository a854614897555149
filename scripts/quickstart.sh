#!/usr/bin/env bash
# Few-shot imitation in minutes on 2 CPU cores (the README gives the measured times), with real LeRobot tools and a COMMITTED checkpoint:
# pretrained/dcbc_mt_metaworld_fold1_heldout_cpu (DCBC+MT, trained by lerobot-train on fold 1's 45 training tasks only,
# see its README) on two of fold 1's HELD-OUT tasks, which it never saw, on the same 10 seeds per task, shown
#   own    one demonstration of the task itself,
#   other  one demonstration of an unrelated task (the other task's, of another family: --env.demos_of=other),
#   none   no demonstration;
# then a table of success per task and condition, and its figure. A policy that imitates succeeds with `own`
# where it fails with `other` and `none`. Steps:
#   1. lerobot-dcrl-export: 5 demonstrations of each of the two tasks by their committed PPO experts;
#   2. lerobot-eval under each condition (10 episodes a task);
#   3. the table and outputs/quickstart/few_shot.png (lerobot_dcrl.evaluation.eval_table);
#   4. the same tools from scratch, tiny, so that each command is seen once: 20 lerobot-train steps of a new
#      dcrl policy on the exported demonstrations, then lerobot-eval of it (it learns nothing in 20 steps).
# The whole path from scratch (export -> lerobot-train -> lerobot-dcrl-rl -> lerobot-eval) at smoke scale is
# `make pipeline` (scripts/pipeline.sh, ~30 minutes). Re-running reuses the export (delete outputs/quickstart).
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1
OUT=${OUT:-outputs/quickstart}
TASKS=${TASKS:-plate-slide-side-v3,reach-v3}
CHECKPOINT=pretrained/dcbc_mt_metaworld_fold1_heldout_cpu
EPISODES=${EPISODES:-10}
BIN=.venv/bin
# lerobot-train's tracking off, in the flags of the LeRobot installed (0.7: --trackio.*, 0.6.1: --wandb.*)
TRACKING_OFF=$($BIN/python -c "from lerobot_dcrl.lerobot_compat import tracking_off_flags; print(*tracking_off_flags())")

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
$BIN/python -m lerobot_dcrl.evaluation.eval_table --png="$OUT/few_shot.png" \
    --evals="[own:1=$OUT/eval_own,other:1=$OUT/eval_other,none:0=$OUT/eval_none]"

echo "== the tools from scratch, tiny: lerobot-train (20 steps of a new dcrl policy), then lerobot-eval =="
rm -rf "$OUT/train" "$OUT/eval_train"
$BIN/lerobot-train --policy.type=dcrl --policy.device=cpu \
    --dataset.repo_id=local/dcrl_metaworld --dataset.root="$OUT/heldout_demos" --steps=20 --batch_size=8 \
    --num_workers=0 --save_freq=20 --log_freq=5 $TRACKING_OFF --output_dir="$OUT/train"
$BIN/lerobot-eval --policy.path="$OUT/train/checkpoints/last/pretrained_model" --env.type=dcrl_metaworld \
    --env.task="$TASKS" --env.n_demos=1 --env.demo_root="$OUT/heldout_demos" --env.render_frames=false \
    --env.episode_length=100 --eval.n_episodes=2 --eval.batch_size=2 --eval.use_async_envs=false \
    --output_dir="$OUT/eval_train"
$BIN/python -m lerobot_dcrl.evaluation.eval_table --evals="[new:1=$OUT/eval_train]"
