#!/usr/bin/env bash
# Stage 5: every variant on the SAME episodes (LIBERO's init states, one seed: paired default chunks), with
# the unchanged lerobot-eval. Variants: base (jiti checkpoint, mode off: exactly the base), random choice
# among N, Full-Guidance (best of N every decision), JITI, JITI with the binary-reward critic, JITI with
# median / worst Q (case study), and base / JITI on the unseen objects. tau/k from stage 4 (window 5).
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
read -r K TAU < <(python -c "import json,sys; w=[w for w in json.load(open('$WORK/calibration/tau.json'))['windows'] if w['history_window']==${HISTORY_WINDOW:-5}][0]; print(w['history_window'], repr(w['threshold']))")
evaluate() {  # name, suite, critic, extra policy flags...
    local name="$1" suite="$2" critic="$3"; shift 3
    local out="$WORK/eval/$name"
    [ -f "$out/eval_info.json" ] && return 0
    rm -rf "$out"
    lerobot-eval --policy.path="$critic" --policy.device="${DEVICE:-cpu}" --policy.stats_dir="$out" "$@" \
        --env.type=libero_elegant --env.task="$suite" --env.obs_type=state "${TASK_FLAG[@]}" --env.stats_dir="$out" \
        --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size="$EVAL_BATCH" --seed="$EVAL_SEED" --output_dir="$out"
}
jiti=(--policy.mode=jiti --policy.history_window="$K" --policy.threshold="$TAU" --policy.num_candidates="$NUM_CANDIDATES")
evaluate base libero_elegant_seen "$CRITIC_SEGMENT" --policy.mode=off --policy.num_candidates=1
evaluate random libero_elegant_seen "$CRITIC_SEGMENT" --policy.mode=full --policy.selection=random --policy.num_candidates="$NUM_CANDIDATES"
evaluate full libero_elegant_seen "$CRITIC_SEGMENT" --policy.mode=full --policy.num_candidates="$NUM_CANDIDATES"
evaluate jiti libero_elegant_seen "$CRITIC_SEGMENT" "${jiti[@]}"
evaluate jiti_binary libero_elegant_seen "$CRITIC_BINARY" "${jiti[@]}"
evaluate jiti_median libero_elegant_seen "$CRITIC_SEGMENT" "${jiti[@]}" --policy.selection=median
evaluate jiti_worst libero_elegant_seen "$CRITIC_SEGMENT" "${jiti[@]}" --policy.selection=worst
evaluate base_unseen libero_elegant_unseen "$CRITIC_SEGMENT" --policy.mode=off --policy.num_candidates=1
evaluate jiti_unseen libero_elegant_unseen "$CRITIC_SEGMENT" "${jiti[@]}"
