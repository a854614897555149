#!/usr/bin/env bash
# Maze RL from a BC checkpoint, with and without reward scaling (--ppo.normalize_rewards); every stage is
# skipped when done, so a rerun resumes. Summary: python -m lerobot_dcrl.experiments.studies.maze_reward_scaling --work=outputs/maze_rl --out=<out>
set -euo pipefail
cd "$(dirname "$0")/.."
export HF_HUB_OFFLINE=1
W=outputs/maze_rl
B=.venv/bin
# lerobot-train's tracking off, in the flags of the LeRobot installed (0.7: --trackio.*, 0.6.1: --wandb.*)
TRACKING_OFF=$($B/python -c "from lerobot_dcrl.lerobot_compat import tracking_off_flags; print(*tracking_off_flags())")
# Table 2's PPO, which this study measured (lerobot-dcrl-rl's defaults are the fine-tuning recipe since 2026-12-24)
TABLE_2=$($B/python -c "from lerobot_dcrl.rl.configuration_rl import TABLE_2_FLAGS; print(*TABLE_2_FLAGS)")
[ -f $W/demos/meta/info.json ] || $B/lerobot-dcrl-export --benchmark maze --tasks train --episodes 20 --dataset.root $W/demos > $W/export.log 2>&1
[ -d $W/bc/checkpoints/last/pretrained_model ] || $B/lerobot-train --policy.type=dcrl --policy.device=cpu --policy.use_paper_state=false \
  --dataset.repo_id=local/dcrl_maze --dataset.root=$W/demos --steps=400 --batch_size=256 --num_workers=0 --env_eval_freq=0 \
  $TRACKING_OFF --save_freq=400 --log_freq=50 --output_dir=$W/bc > $W/bc.log 2>&1
for norm in true false; do
  out=$W/rl_norm_$norm
  [ -f $out/done ] && continue
  start="--policy.path=$W/bc/checkpoints/last/pretrained_model"
  [ -d $out/checkpoints ] && start="--resume=true"
  $B/lerobot-dcrl-rl $start --env.type=dcrl_maze --env.task=train --env.demo_repo_id=local/dcrl_maze --env.demo_root=$W/demos \
    $TABLE_2 --n_envs=16 --n_workers=2 --total_frames=120000 --ppo.learning_rate=1e-4 --ppo.value_warmup_updates=2 --ppo.normalize_rewards=$norm \
    --env_eval_freq=0 --output_dir=$out > $out.log 2>&1
  touch $out/done
done
for name in bc rl_norm_true rl_norm_false; do
  ckpt=$W/$name/checkpoints/last/pretrained_model
  [ -f $W/eval_$name/done ] && continue
  $B/lerobot-dcrl-eval --policy.path=$ckpt --env.type=dcrl_maze --env.task=MAP01,MAP05,MAP10,MAP15,MAP20,MAP25,MAP30,MAP35,MAP40,MAP45 \
    --env.demo_repo_id=local/dcrl_maze --env.demo_root=$W/demos --env.render_size=32 --n_demos='[3]' --eval.n_episodes=20 --eval.batch_size=10 \
    --output_dir=$W/eval_$name > $W/eval_$name.log 2>&1
  touch $W/eval_$name/done
done
echo ALL DONE
