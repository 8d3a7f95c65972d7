#!/usr/bin/env bash
# Stage 6: every figure into examples/reproduce/results.json (+ .md): per variant and task SR / ESR with 95 %
# Wilson intervals, interventions and decision latency; McNemar tests JITI vs base, Full-Guidance,
# the binary-reward critic, random choice and median / worst Q, JITI with N = 16 vs N = 8, and JITI vs base on the unseen objects.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
variants=()
for name in base random full jiti jiti_binary jiti_n16 jiti_median jiti_worst base_unseen jiti_unseen; do
    [ -f "$WORK/eval/$name/complete" ] && variants+=("--variant=$name=$WORK/eval/$name")
done
lerobot-jiti-report compare "${variants[@]}" --pair=jiti:base --pair=jiti:full --pair=jiti:jiti_binary \
    --pair=jiti:random --pair=jiti_n16:jiti --pair=jiti:jiti_median --pair=jiti:jiti_worst \
    --pair=jiti_unseen:base_unseen --output="${RESULTS:-$repo/examples/reproduce/results.json}"
