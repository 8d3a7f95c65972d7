#!/usr/bin/env bash
# Stage 1: mixed-quality scripted demonstrations on LIBERO-Elegant (state observations), labelled by the
# constraint monitors (segment rewards); the binary-reward copy for the ablation; the merged set for the base.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
lerobot-jiti-collect --output-root "$WORK/data/seen" --repo-id local/libero_elegant_seen \
    --tasks "$SEEN_TASKS" --episodes-per-task "$EPISODES_PER_TASK" --seed 100
lerobot-jiti-collect --output-root "$WORK/data/unseen" --repo-id local/libero_elegant_unseen \
    --tasks "$UNSEEN_TASKS" --episodes-per-task "$EPISODES_PER_TASK" --seed 5100
lerobot-jiti-collect --output-root "$WORK/data/benchmark" --repo-id local/libero_elegant_benchmark \
    --tasks "$BENCHMARK_TASKS" --episodes-per-task "$EPISODES_PER_TASK" --seed 9100
[ -d "$WORK/data/seen_binary" ] || lerobot-jiti-annotate --root "$WORK/data/seen" --reward-scheme binary \
    --output-root "$WORK/data/seen_binary" --repo-id local/libero_elegant_seen_binary
[ -d "$WORK/data/all" ] || lerobot-edit-dataset --new_repo_id local/libero_elegant_all --new_root "$WORK/data/all" \
    --operation.type merge \
    --operation.repo_ids "['local/libero_elegant_seen', 'local/libero_elegant_unseen', 'local/libero_elegant_benchmark']" \
    --operation.roots "['$WORK/data/seen', '$WORK/data/unseen', '$WORK/data/benchmark']"
lerobot-jiti-stats "$WORK/data/seen" | tee "$WORK/data/seen_table.md"
lerobot-jiti-stats "$WORK/data/unseen" | tee "$WORK/data/unseen_table.md"
lerobot-jiti-stats "$WORK/data/benchmark" | tee "$WORK/data/benchmark_table.md"
