#!/usr/bin/env bash
# Stage 4: tau and k from TRAINING-task rollouts, never the evaluation episodes: the seen tasks with randomly
# sampled initial layouts (--env.init_states=false, another seed), the critic watching and never intervening
# (--policy.threshold=inf); lerobot-jiti-calibrate picks tau per k for a target intervention rate.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
out="$WORK/calibration"
[ -f "$out/jiti_episodes.jsonl" ] || lerobot-eval --policy.path="$CRITIC_SEGMENT" --policy.device="${DEVICE:-cpu}" \
    --policy.mode=jiti --policy.threshold=inf --policy.stats_dir="$out" \
    --env.type=libero_elegant --env.task=libero_elegant_seen --env.obs_type=state "${TASK_FLAG[@]}" \
    --env.init_states=false --env.hard_reset=true --env.stats_dir="$out" \
    --eval.n_episodes="${CALIBRATION_EPISODES:-20}" --eval.batch_size="$EVAL_BATCH" --seed=77 --output_dir="$out"
lerobot-jiti-calibrate "$out" --target-rate "${TARGET_RATE:-0.3}" --history-windows 3,5,8 --output "$out/tau.json"
