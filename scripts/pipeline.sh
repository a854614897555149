#!/usr/bin/env bash
# The main job at SMOKE SCALE (minutes on 2 CPU cores; the numbers it prints say nothing about DCRL's
# performance): few-shot imitation on fold 1 of the paper's Meta-World folds.
#   1. export PPO-expert demonstrations of 8 of fold 1's 45 training tasks and 2 of its 5 test tasks;
#   2. write the training subset (the 8 training tasks only: no episode of a test task reaches training);
#   3. lerobot-train --policy.type=dcrl on it (behaviour cloning, the paper's DCBC+MT baseline), briefly;
#   4. lerobot-dcrl-rl from that checkpoint: two PPO updates on the 8 training tasks (the RL stage);
#   5. lerobot-eval on the 2 held-out test tasks with 1 and with 3 demonstrations of each (BC), and with 3
#      for the RL checkpoint;
#   6. print a table: task, demonstrations, success rate, return;
#   7. the COMMITTED pretrained maze checkpoint (pretrained/dcrl_maze_cpu: DCBC+MT then DCRL at the cpu scale,
#      see its README) on the 10 held-out mazes MAP51-60 with no demonstration and with 3 of the maze's own,
#      to show what the demonstrations do for a policy trained with them (at that budget: little).
# Re-running reuses what exists (delete outputs/pipeline to start over). `make pipeline` runs it; the few-minute
# `make quickstart` (scripts/quickstart.sh) shows few-shot imitation with a committed checkpoint instead.
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1
OUT=${OUT:-outputs/pipeline}
TRAIN_TASKS=button-press-v3,drawer-close-v3,drawer-open-v3,door-close-v3,faucet-open-v3,window-open-v3,window-close-v3,handle-press-v3
TEST_TASKS=reach-v3,plate-slide-side-v3
STEPS=${STEPS:-300}
BIN=.venv/bin
# lerobot-train's tracking off, in the flags of the LeRobot installed (0.7: --trackio.*, 0.6.1: --wandb.*)
TRACKING_OFF=$($BIN/python -c "from lerobot_dcrl.lerobot_compat import tracking_off_flags; print(*tracking_off_flags())")

echo "== SMOKE-SCALE run: a few minutes of CPU training; success rates here are not the paper's =="
$BIN/lerobot-dcrl-export --tasks "$TRAIN_TASKS,$TEST_TASKS" --episodes 10 --dataset.root "$OUT/metaworld"
$BIN/lerobot-dcrl-export --subset_of "$OUT/metaworld" --tasks "$TRAIN_TASKS" --dataset.root "$OUT/metaworld_fold1_train"

CHECKPOINT="$OUT/train/checkpoints/last/pretrained_model"
if [ ! -f "$CHECKPOINT/model.safetensors" ]; then
    rm -rf "$OUT/train"
    $BIN/lerobot-train --policy.type=dcrl --policy.device=cpu \
        --dataset.repo_id=local/dcrl_metaworld --dataset.root="$OUT/metaworld_fold1_train" \
        --steps="$STEPS" --batch_size=32 --num_workers=0 --env_eval_freq=0 $TRACKING_OFF \
        --save_freq="$STEPS" --log_freq=50 --output_dir="$OUT/train"
fi

RL_CHECKPOINT="$OUT/rl/checkpoints/last/pretrained_model"
if [ ! -f "$RL_CHECKPOINT/model.safetensors" ]; then
    rm -rf "$OUT/rl"
    $BIN/lerobot-dcrl-rl --policy.path="$CHECKPOINT" --env.type=dcrl_metaworld --env.task="$TRAIN_TASKS" \
        --env.demo_root="$OUT/metaworld_fold1_train" --env.render_frames=false --n_envs=2 \
        --ppo.n_steps=1024 --total_frames=4096 --ppo.value_warmup_updates=1 --output_dir="$OUT/rl"
fi
rm -rf "$OUT/eval_rl_3demo"
$BIN/lerobot-eval --policy.path="$RL_CHECKPOINT" --env.type=dcrl_metaworld --env.task="$TEST_TASKS" \
    --env.n_demos=3 --env.demo_root="$OUT/metaworld" --env.render_frames=false \
    --eval.n_episodes=5 --eval.batch_size=5 --output_dir="$OUT/eval_rl_3demo"

for N in 1 3; do
    rm -rf "$OUT/eval_${N}demo"
    $BIN/lerobot-eval --policy.path="$CHECKPOINT" --env.type=dcrl_metaworld --env.task="$TEST_TASKS" \
        --env.n_demos="$N" --env.demo_root="$OUT/metaworld" --env.render_frames=false \
        --eval.n_episodes=5 --eval.batch_size=5 --output_dir="$OUT/eval_${N}demo"
done

echo "== SMOKE-SCALE results (held-out fold-1 tasks, $STEPS training steps) =="
$BIN/python -m lerobot_dcrl.evaluation.eval_table --evals="[1=$OUT/eval_1demo,3=$OUT/eval_3demo,rl:3=$OUT/eval_rl_3demo]"

echo "== PRETRAINED maze checkpoint (pretrained/dcrl_maze_cpu; not the smoke run above) on held-out mazes =="
$BIN/lerobot-dcrl-export --benchmark maze --tasks test --episodes 5 --dataset.root "$OUT/maze_test"
for N in 0 3; do
    rm -rf "$OUT/eval_maze_${N}demo"
    $BIN/lerobot-eval --policy.path=pretrained/dcrl_maze_cpu --env.type=dcrl_maze --env.task=test \
        --env.n_demos="$N" --env.demo_repo_id=local/dcrl_maze --env.demo_root="$OUT/maze_test" --env.render_size=32 \
        --eval.n_episodes=10 --eval.batch_size=10 --output_dir="$OUT/eval_maze_${N}demo"
done
$BIN/python -m lerobot_dcrl.evaluation.eval_table --benchmark=maze \
    --evals="[pretrained:0=$OUT/eval_maze_0demo,pretrained:3=$OUT/eval_maze_3demo]"
