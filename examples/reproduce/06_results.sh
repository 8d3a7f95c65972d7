#!/usr/bin/env bash
# Stage 6: every figure into examples/reproduce/results.json (+ .md): per variant and task SR / ESR with 95 %
# Wilson intervals, interventions and decision latency; McNemar tests JITI vs base, Full-Guidance,
# the binary-reward critic, random choice and median / worst Q, random choice vs Full-Guidance (both choose at
# every decision: a random candidate against the critic's best), JITI with N = 16 vs N = 8, JITI vs base on
# the unseen objects, and the 10-head, elapsed-time and ranking-trained critics' Full-Guidance / JITI against the
# segment critic's, the ranking-trained critic's JITI among wider candidates against its JITI and the base, and
# its JITI at 10 % and 50 % intervention rates against its JITI (30 %), the base and (50 %) Full-Guidance, and
# each JITI against the same trigger executing a random candidate (the critic's choice alone), and the peers' rules:
# the medoid at every decision (OpenTau) against Full-Guidance, random choice, the base and the ranking-trained
# critic's JITI, that JITI executing the medoid when it intervenes against its argmax, the medoid at every decision
# and the base, and drawing from softmax(Q / beta) (V-GPS) against its argmax, its random candidate and the base,
# and that JITI on top of the medoid (the medoid where it does not intervene) against the medoid alone, its JITI and
# the base, and both on the unseen objects against the base there (and that JITI against the medoid and its JITI
# there), and both again with the medoid keeping the base's gripper choice against the plain medoid's and the base,
# on the 8 tasks and the unseen objects, and that JITI also intervening where the candidates disagree on the gripper
# (or there only) against the same JITI without it, the medoid keeping the base's gripper choice and the base.
# Reads the variants stage 5 completed in EVAL_DIR; a pair is tested when both of its variants are there (a
# subset run with VARIANTS, e.g. base, jiti and full, gets the pairs among them).
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
completed() { [ -f "$EVAL_DIR/$1/complete" ]; }
variants=()
for name in $ALL_VARIANTS; do
    completed "$name" && variants+=("--variant=$name=$EVAL_DIR/$name")
done
pairs=()
for pair in jiti:base jiti:full jiti:jiti_binary jiti:random random:full jiti_n16:jiti jiti:jiti_median \
    jiti:jiti_worst jiti_unseen:base_unseen full_ensemble10:full full_ensemble10:random jiti_ensemble10:jiti \
    jiti_ensemble10:base full_time:full full_time:random jiti_time:jiti jiti_time:base full_ranked:full \
    full_ranked:random jiti_ranked:jiti jiti_ranked:base \
    jiti_ranked_unseen:base_unseen jiti_ranked_unseen:jiti_unseen jiti_ranked_wide:jiti_ranked jiti_ranked_wide:base \
    jiti_ranked_rate10:jiti_ranked jiti_ranked_rate10:base jiti_ranked_rate50:jiti_ranked jiti_ranked_rate50:base \
    jiti_ranked_rate50:full_ranked jiti:jiti_random jiti_random:base jiti_ranked:jiti_ranked_random \
    jiti_ranked_random:base jiti_ranked_n16:jiti_ranked full_medoid:full full_medoid:random full_medoid:base \
    jiti_ranked:full_medoid jiti_ranked_medoid:jiti_ranked jiti_ranked_medoid:full_medoid jiti_ranked_medoid:base \
    jiti_ranked_softmax:jiti_ranked jiti_ranked_softmax:jiti_ranked_random jiti_ranked_softmax:base \
    jiti_ranked_on_medoid:full_medoid jiti_ranked_on_medoid:jiti_ranked jiti_ranked_on_medoid:base \
    full_medoid_unseen:base_unseen jiti_ranked_on_medoid_unseen:base_unseen \
    jiti_ranked_on_medoid_unseen:full_medoid_unseen jiti_ranked_on_medoid_unseen:jiti_ranked_unseen \
    full_medoid_gripper:full_medoid full_medoid_gripper:base jiti_ranked_on_medoid_gripper:jiti_ranked_on_medoid \
    jiti_ranked_on_medoid_gripper:base jiti_ranked_on_medoid_gripper:full_medoid_gripper \
    jiti_ranked_on_medoid_gripper:jiti_ranked full_medoid_gripper_unseen:full_medoid_unseen \
    full_medoid_gripper_unseen:base_unseen jiti_ranked_on_medoid_gripper_unseen:jiti_ranked_on_medoid_unseen \
    jiti_ranked_on_medoid_gripper_unseen:base_unseen jiti_ranked_split:jiti_ranked_on_medoid_gripper \
    jiti_ranked_split:jiti_ranked_on_medoid jiti_ranked_split:base jiti_ranked_split_only:full_medoid_gripper \
    jiti_ranked_split_only:full_medoid jiti_ranked_split_only:base jiti_ranked_split_unseen:base_unseen \
    jiti_ranked_split_unseen:jiti_ranked_on_medoid_gripper_unseen; do
    completed "${pair%%:*}" && completed "${pair#*:}" && pairs+=("--pair=$pair")
done
lerobot-jiti-report compare "${variants[@]}" "${pairs[@]}" --output="${RESULTS:-$repo/examples/reproduce/results.json}"
