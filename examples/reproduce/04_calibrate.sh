#!/usr/bin/env bash
# Stage 4: tau and k from training-layout rollouts, never the evaluation episodes: the 8 benchmark tasks with
# randomly sampled initial layouts (--env.init_states=false, another seed; CALIBRATION_EPISODES per task, one
# lerobot-eval per task, resumable), each critic watching and never intervening
# (--policy.threshold=inf); lerobot-jiti-calibrate picks tau per k for a target intervention rate and writes a
# self-contained copy of the critic's checkpoint (base embedded) that runs JITI with k = HISTORY_WINDOW and its
# tau. Each critic is calibrated on its own q values (the segment and binary critics' q scales differ).
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
for name in $CRITICS; do
    critic="$(critic_checkpoint "$name")" calibrated="$(calibrated_checkpoint "$name")" out="$WORK/calibration/$name"
    eval_jiti_per_task "$out" libero_elegant "${CALIBRATION_EPISODES:-10}" --policy.path="$critic" \
        --policy.device="${DEVICE:-cpu}" --policy.mode=jiti --policy.threshold=inf \
        --policy.num_candidates="$NUM_CANDIDATES" --env.init_states=false --env.hard_reset=true --seed=77
    rm -rf "$calibrated"
    lerobot-jiti-calibrate "$out" --target_rate "${TARGET_RATE:-0.3}" --history_windows 3,5,8 \
        --window "${HISTORY_WINDOW:-5}" --checkpoint "$critic" --save "$calibrated" --embed_base --output "$out/tau.json"
done
