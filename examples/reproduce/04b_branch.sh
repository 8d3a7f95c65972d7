#!/usr/bin/env bash
# Stage 4b: does each calibrated JITI checkpoint's critic pick, among the N candidates of ONE state, those that end
# elegant? `lerobot-jiti-report branch` lets the base run alone on each task's LIBERO init states BRANCH_INIT_STATES
# up to each of BRANCH_STEPS, executes every candidate proposed there in its own copy of the simulation, lets the
# base finish each, and reports the critic's choice against a random, the worst-Q and the best candidate, with the
# within-state AUC ($WORK/branch_<critic>.json / .md). Stage 3b's ranking compares chunks of different episodes;
# this is the comparison JITI's choice makes. Resumable per trunk (task x init state); ~1-2 min per branch of 8
# candidates on the 2-core CPU.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
flags=(--env.task=libero_elegant --env.task_ids="${BRANCH_TASK_IDS:-0-7}" --init_states="${BRANCH_INIT_STATES:-0-2}"
    --branch_steps="${BRANCH_STEPS:-48,120}" --seed="$EVAL_SEED")
[ -n "${BRANCH_EPISODE_LENGTH:-}" ] && flags+=(--env.episode_length="$BRANCH_EPISODE_LENGTH")
for name in $CRITICS; do
    lerobot-jiti-report branch --policy.path="$(calibrated_checkpoint "$name")" "${flags[@]}" --output="$WORK/branch_$name.json"
done
