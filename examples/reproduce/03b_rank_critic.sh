#!/usr/bin/env bash
# Stage 3b: does each critic rank what it should, on episodes it was not trained on? `lerobot-jiti-report rank`
# scores the recorded chunks of the RANK_WINDOW frames before each held-out episode's release (elegant) or
# first violation and reports the AUC (elegant above violating) per task, per criterion and overall, with the
# per-episode values ($WORK/rank_<scheme>.json / .md). Seconds per critic after the base's features.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
for scheme in $CRITICS; do
    critic="$CRITIC_SEGMENT"
    [ "$scheme" = binary ] && critic="$CRITIC_BINARY"
    [ -f "$WORK/rank_$scheme.json" ] && continue
    lerobot-jiti-report rank --policy.path "$critic" --dataset.root "$WORK/data/heldout" --window "${RANK_WINDOW:-20}" \
        --output "$WORK/rank_$scheme.json"
done
