#!/usr/bin/env bash
# Stage 3b: does each critic rank what it should, on episodes it was not trained on? `lerobot-jiti-report rank`
# scores the recorded chunks of the RANK_WINDOW frames before each held-out episode's release (elegant) or
# first violation and reports the AUC (elegant above violating) per task, per criterion and overall, with the
# per-episode values ($WORK/rank_<critic>.json / .md). Seconds per critic after the base's features.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
for name in $CRITICS; do
    [ -f "$WORK/rank_$name.json" ] && continue
    lerobot-jiti-report rank --policy.path "$(critic_checkpoint "$name")" --dataset.root "$WORK/data/heldout" \
        --window "${RANK_WINDOW:-20}" --output "$WORK/rank_$name.json"
done
