#!/usr/bin/env bash
# Stage 4d: each critic of CRITICS on stage 4c's held-out branches (layouts no critic trained on), without
# simulating: `lerobot-jiti-report branch --rescore` scores the recorded candidates again with the critic (the
# outcomes do not depend on it) and reports its choice against a random, the worst-Q and the best candidate and the
# within-state AUC ($WORK/branch_heldout_<critic>.json / .md). Seconds per critic.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
heldout="$(branch_data_files heldout)"
[ -n "$heldout" ] || { echo "no held-out branches in $BRANCH_DATA_DIR: run stage 4c first" >&2; exit 2; }
for name in $CRITICS; do
    lerobot-jiti-report branch --policy.path="$(critic_checkpoint "$name")" --rescore="$heldout" \
        --output="$WORK/branch_heldout_$name.json" > /dev/null
done
