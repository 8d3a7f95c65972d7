#!/usr/bin/env bash
# Stage 5: every variant on the 8 LIBERO-Elegant tasks (suite libero_elegant) and the unseen objects, on the SAME
# episodes (LIBERO's init states, one seed: jiti's per-episode noise streams give episode e of a task the same noise
# in every run, whatever its batch size or episode count), with the unchanged lerobot-eval. Variants: base (jiti
# checkpoint, mode off: exactly the base), random choice among N, Full-Guidance (best of N every decision), JITI
# (the calibrated checkpoint of stage 4, no flags), JITI with the binary-reward critic (its own calibration), JITI
# with N = 16 candidates (same tau / k), JITI with median / worst Q (case study) and with a random candidate when it
# intervenes (jiti_random: the trigger without the critic's choice), base / JITI on the unseen objects, and
# Full-Guidance / JITI with the 10-head segment critic (segment_ensemble10 of CRITICS: its minimum over more heads
# against the argmax's over-estimates) and with the segment critic that also reads the elapsed time (segment_time:
# the time left under the step limit, against Full-Guidance's hold-on time-outs), and Full-Guidance / JITI with the
# segment critic trained on with the within-state ranking loss (segment_ranked: stage 4c's branching data), with a
# random candidate when it intervenes (jiti_ranked_random), with N = 16 (jiti_ranked_n16), also on the unseen
# objects (jiti_ranked_unseen, paired with base_unseen), and JITI with that critic choosing among wider candidates
# (jiti_ranked_wide: --policy.candidate_noise_scale=$WIDE_NOISE_SCALE), and its JITI triggered at other rates than
# stage 4's TARGET_RATE (jiti_ranked_rate10 / _rate50: the tau that intervenes at 10 % / 50 % of its calibration
# episodes' decisions, `rate_threshold` in common.sh; 0 % is the base, 100 % Full-Guidance), and two peers' rules:
# OpenTau's best-of-N heuristic, the medoid candidate at every decision (full_medoid: Q not read) and when the
# ranking-trained critic's JITI intervenes (jiti_ranked_medoid: its trigger, not its choice), and V-GPS's draw from
# softmax(Q / beta) when that JITI intervenes (jiti_ranked_softmax, beta = $SOFTMAX_TEMPERATURE), and that JITI on top
# of the medoid (jiti_ranked_on_medoid: --policy.default_chunk=medoid, the medoid where it does not intervene), the
# last two also on the unseen objects (full_medoid_unseen, jiti_ranked_on_medoid_unseen), and both with the medoid
# keeping the base's own gripper choice (full_medoid_gripper, jiti_ranked_on_medoid_gripper and their _unseen runs:
# --policy.medoid_discrete_dims=$MEDOID_DISCRETE_DIMS), and that JITI also intervening where the candidates disagree
# on the gripper, the critic deciding the grasp or release (jiti_ranked_split, and on the unseen objects
# jiti_ranked_split_unseen: --policy.trigger_on_discrete_split=true), or intervening there only
# (jiti_ranked_split_only: tau = 1e9, the critic's discrete choice alone). The ablations run on the first
# ABLATION_EPISODES init states of each task (by default 20, a subset of the main episodes, still paired); the
# comparisons the conclusions rest on run on all EVAL_EPISODES, as base, JITI and Full-Guidance do: jiti_random, the
# ranking-trained critic's jiti_ranked, jiti_ranked_random and jiti_ranked_wide, full_medoid and jiti_ranked_on_medoid.
# Each task of a variant is its own lerobot-eval run (eval_jiti_per_task in common.sh), so a stopped stage resumes
# at the task it was on. VARIANTS (comma-separated names of ALL_VARIANTS, default all; another name is refused
# before anything runs) runs some of them; a quick first look goes to a folder of its own, e.g.
# `EVAL_DIR=$WORK/eval_quick10 EVAL_EPISODES=10 VARIANTS=base,jiti,full`, so it is never taken for the full run's
# tasks (06_results.sh reads the same EVAL_DIR).
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
VARIANTS="${VARIANTS:-}"
for name in ${VARIANTS//,/ }; do
    [[ " $ALL_VARIANTS " == *" $name "* ]] || { echo "VARIANTS names '$name', which is not a stage-5 variant; use some of: ${ALL_VARIANTS// /,}" >&2; exit 2; }
done
selected() { [ -z "$VARIANTS" ] || [[ ",$VARIANTS," == *",$1,"* ]]; }  # selected NAME: does this run evaluate NAME?
evaluate() {  # name, suite, episodes per task, checkpoint, extra policy flags...
    local name="$1" suite="$2" episodes="$3" checkpoint="$4"; shift 4
    selected "$name" || return 0
    if [[ "$name" == *_ranked* ]] && [ ! -f "$checkpoint/config.json" ]; then
        # a second pass (stage 4c's data, then CRITICS=segment_ranked stages 3-4): left out of a first full run
        # with a notice; refused when VARIANTS names it
        local notice="$name needs $checkpoint: run stage 4c, then CRITICS=segment_ranked stages 3 and 4"
        [ -z "$VARIANTS" ] || { echo "$notice" >&2; exit 2; }
        echo "$notice; left out of this run" >&2
        return 0
    fi
    eval_jiti_per_task "$EVAL_DIR/$name" "$suite" "$episodes" --policy.path="$checkpoint" \
        --policy.device="${DEVICE:-cpu}" "$@" --seed="$EVAL_SEED"
}
# evaluate_at_rate NAME CRITIC RATE: JITI with CRITIC's calibrated checkpoint and the tau for intervention rate RATE
evaluate_at_rate() {
    local name="$1" checkpoint; checkpoint="$(calibrated_checkpoint "$2")"
    selected "$name" || return 0  # before rate_threshold: a run that leaves NAME out needs no calibration episodes
    [ -f "$checkpoint/config.json" ] || { evaluate "$name" "$suite" "$ABLATION_EPISODES" "$checkpoint"; return 0; }
    local threshold; threshold="$(rate_threshold "$2" "$3")" || exit 2
    evaluate "$name" "$suite" "$ABLATION_EPISODES" "$checkpoint" --policy.threshold="$threshold"
}
suite=libero_elegant
evaluate base "$suite" "$EVAL_EPISODES" "$JITI_SEGMENT" --policy.mode=off --policy.num_candidates=1
evaluate jiti "$suite" "$EVAL_EPISODES" "$JITI_SEGMENT"
evaluate full "$suite" "$EVAL_EPISODES" "$JITI_SEGMENT" --policy.mode=full
evaluate jiti_binary "$suite" "$ABLATION_EPISODES" "$JITI_BINARY"
evaluate random "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.mode=full --policy.selection=random
evaluate jiti_n16 "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.num_candidates=16
evaluate base_unseen libero_elegant_unseen "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.mode=off --policy.num_candidates=1
evaluate jiti_unseen libero_elegant_unseen "$ABLATION_EPISODES" "$JITI_SEGMENT"
evaluate jiti_median "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.selection=median
evaluate jiti_random "$suite" "$EVAL_EPISODES" "$JITI_SEGMENT" --policy.selection=random
evaluate jiti_worst "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.selection=worst
evaluate full_ensemble10 "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_ENSEMBLE10" --policy.mode=full
evaluate jiti_ensemble10 "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_ENSEMBLE10"
evaluate full_time "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_TIME" --policy.mode=full
evaluate jiti_time "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_TIME"
evaluate full_ranked "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_RANKED" --policy.mode=full
evaluate jiti_ranked "$suite" "$EVAL_EPISODES" "$JITI_SEGMENT_RANKED"
evaluate jiti_ranked_random "$suite" "$EVAL_EPISODES" "$JITI_SEGMENT_RANKED" --policy.selection=random
evaluate jiti_ranked_n16 "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_RANKED" --policy.num_candidates=16
evaluate jiti_ranked_unseen libero_elegant_unseen "$ABLATION_EPISODES" "$JITI_SEGMENT_RANKED"
evaluate jiti_ranked_wide "$suite" "$EVAL_EPISODES" "$JITI_SEGMENT_RANKED" --policy.candidate_noise_scale="$WIDE_NOISE_SCALE"
evaluate_at_rate jiti_ranked_rate10 segment_ranked 0.1
evaluate_at_rate jiti_ranked_rate50 segment_ranked 0.5
evaluate full_medoid "$suite" "$EVAL_EPISODES" "$JITI_SEGMENT" --policy.mode=full --policy.selection=medoid
evaluate jiti_ranked_medoid "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_RANKED" --policy.selection=medoid
evaluate jiti_ranked_on_medoid "$suite" "$EVAL_EPISODES" "$JITI_SEGMENT_RANKED" --policy.default_chunk=medoid
evaluate jiti_ranked_softmax "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_RANKED" --policy.selection=softmax \
    --policy.selection_temperature="$SOFTMAX_TEMPERATURE"
evaluate full_medoid_unseen libero_elegant_unseen "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.mode=full \
    --policy.selection=medoid
evaluate jiti_ranked_on_medoid_unseen libero_elegant_unseen "$ABLATION_EPISODES" "$JITI_SEGMENT_RANKED" \
    --policy.default_chunk=medoid
for split in "" _unseen; do
    [ -z "$split" ] && gripper_suite="$suite" || gripper_suite=libero_elegant_unseen
    evaluate "full_medoid_gripper$split" "$gripper_suite" "$ABLATION_EPISODES" "$JITI_SEGMENT" --policy.mode=full \
        --policy.selection=medoid --policy.medoid_discrete_dims="$MEDOID_DISCRETE_DIMS"
    evaluate "jiti_ranked_on_medoid_gripper$split" "$gripper_suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_RANKED" \
        --policy.default_chunk=medoid --policy.medoid_discrete_dims="$MEDOID_DISCRETE_DIMS"
    evaluate "jiti_ranked_split$split" "$gripper_suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_RANKED" \
        --policy.default_chunk=medoid --policy.medoid_discrete_dims="$MEDOID_DISCRETE_DIMS" \
        --policy.trigger_on_discrete_split=true
done
evaluate jiti_ranked_split_only "$suite" "$ABLATION_EPISODES" "$JITI_SEGMENT_RANKED" --policy.default_chunk=medoid \
    --policy.medoid_discrete_dims="$MEDOID_DISCRETE_DIMS" --policy.trigger_on_discrete_split=true --policy.threshold=1e9
