#!/usr/bin/env bash
# Stage 5: every variant on the SAME episodes (LIBERO's init states, one seed: jiti's per-episode noise streams
# give episode e of a task the same noise in every run, whatever its batch size or episode count), with
# the unchanged lerobot-eval. Variants: base (jiti checkpoint, mode off: exactly the base), random choice
# among N, Full-Guidance (best of N every decision), JITI (the calibrated checkpoint of stage 4, no flags),
# JITI with the binary-reward critic (its own calibration), JITI with N = 16 candidates (same tau / k), JITI
# with median / worst Q (case study), and base / JITI on the unseen objects. The ablations run on the first
# ABLATION_EPISODES init states of each task (by default all EVAL_EPISODES; fewer gives a subset of the main
# episodes, still paired).
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
evaluate() {  # name, suite, episodes per task, checkpoint, extra policy flags...
    local name="$1" suite="$2" episodes="$3" checkpoint="$4"; shift 4
    local out="$WORK/eval/$name"
    [ -f "$out/eval_info.json" ] && return 0
    rm -rf "$out"
    local command=(lerobot-eval --policy.path="$checkpoint" --policy.device="${DEVICE:-cpu}" --policy.stats_dir="$out" "$@"
        --env.type=libero_elegant --env.task="$suite" --env.obs_type=state "${TASK_FLAG[@]}" --env.stats_dir="$out"
        --eval.n_episodes="$episodes" --eval.batch_size="$EVAL_BATCH" --eval.use_async_envs="$ASYNC_ENVS"
        --seed="$EVAL_SEED" --output_dir="$out")
    "${command[@]}"
    printf '%q ' "${command[@]}" > "$out/command.txt"  # results.json quotes it (stage 6)
}
seen=libero_elegant_seen
evaluate base "$seen" "$EVAL_EPISODES" "$JITI_SEGMENT" --policy.mode=off --policy.num_candidates=1
evaluate jiti "$seen" "$EVAL_EPISODES" "$JITI_SEGMENT"
evaluate full "$seen" "$EVAL_EPISODES" "$JITI_SEGMENT" --policy.mode=full
evaluate jiti_binary "$seen" "$ABLATION_EPISODES" "$JITI_BINARY"
evaluate random "$seen" "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.mode=full --policy.selection=random
evaluate jiti_n16 "$seen" "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.num_candidates=16
evaluate base_unseen libero_elegant_unseen "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.mode=off --policy.num_candidates=1
evaluate jiti_unseen libero_elegant_unseen "$ABLATION_EPISODES" "$JITI_SEGMENT"
evaluate jiti_median "$seen" "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.selection=median
evaluate jiti_worst "$seen" "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.selection=worst
