#!/usr/bin/env bash
# Stage 2b: the base's learning curve. Every saved base checkpoint (checkpoints/<step>/) runs the 8-task
# LIBERO-Elegant suite with the unchanged lerobot-eval, CURVE_EPISODES per task (LIBERO's first init states,
# one seed), so SR and ESR per task can be read against the number of updates: is the base still improving
# (more updates), flat below its demonstrator (more or corrective data, a wider model), or competent (go on to
# the critic)? Resumable: a checkpoint whose folder holds eval_info.json is not evaluated again. The curve goes
# to $WORK/learning_curve.json / .md / .png (lerobot-jiti-report curve), beside the demonstrator's own rates.
# Newest checkpoint first: it is the point that decides the next step, so a run stopped early still has it.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
CURVE_EPISODES="${CURVE_EPISODES:-10}"
points=()
mapfile -t checkpoints < <(ls -d "$WORK"/base/checkpoints/[0-9]*/pretrained_model 2>/dev/null | sort -r)
for checkpoint in "${checkpoints[@]}"; do
    step="$(basename "$(dirname "$checkpoint")")"
    out="$WORK/curve/$step"
    if [ ! -f "$out/eval_info.json" ]; then
        rm -rf "$out"
        command=(lerobot-eval --policy.path="$checkpoint" --policy.device="${DEVICE:-cpu}"
            --env.type=libero_elegant --env.task=libero_elegant --env.obs_type=state "${TASK_FLAG[@]}"
            --env.stats_dir="$out" --eval.n_episodes="$CURVE_EPISODES" --eval.batch_size="$EVAL_BATCH"
            --eval.use_async_envs="$ASYNC_ENVS" --seed="$EVAL_SEED" --output_dir="$out")
        "${command[@]}"
        printf '%q ' "${command[@]}" > "$out/command.txt"
    fi
    points+=("--checkpoint=$((10#$step))=$out")
done
[ ${#points[@]} -gt 0 ] || { echo "no base checkpoint under $WORK/base/checkpoints: run 02_train_base.sh" >&2; exit 1; }
demonstrators=()
for data in seen unseen benchmark; do
    [ -d "$WORK/data/$data" ] && demonstrators+=("--demonstrator=$WORK/data/$data")
done
lerobot-jiti-report curve "${points[@]}" "${demonstrators[@]}" --output="${CURVE:-$WORK/learning_curve.json}"
