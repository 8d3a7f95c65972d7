#!/usr/bin/env bash
# Stage 6: every figure into examples/reproduce/results.json (+ .md): per variant and task SR / ESR with 95 %
# Wilson intervals, interventions and decision latency; McNemar tests JITI vs base and JITI vs Full-Guidance.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
variants=()
for name in base random full jiti jiti_binary jiti_median jiti_worst base_unseen jiti_unseen; do
    [ -f "$WORK/eval/$name/eval_info.json" ] && variants+=("--variant=$name=$WORK/eval/$name")
done
lerobot-jiti-report compare "${variants[@]}" --pair=jiti:base --pair=jiti:full --pair=jiti:jiti_binary \
    --pair=jiti:random --pair=jiti_unseen:base_unseen --output="${RESULTS:-$repo/examples/reproduce/results.json}"
