#!/usr/bin/env bash
# Stage 1: mixed-quality scripted demonstrations on LIBERO-Elegant (state observations), labelled by the
# constraint monitors (segment rewards); the critic's training set (the seen objects and the benchmark tasks,
# segment rewards and the binary-reward copy for the ablation); corrective demonstrations for the base only
# (a larger noise held over the base's chunk, see common.sh); the merged set of every episode that records the
# demonstrator's clean action for the base (the jittery style's recorded noise is left out, see common.sh); and
# held-out episodes of the critic's tasks (other seeds: other styles and noise on the same 50 LIBERO layouts)
# for its ranking check (stage 3b). Merging drops the plugin's per-episode meta files, so the binary copies are
# annotated per split before they are merged.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
lerobot-jiti-collect --dataset.root "$WORK/data/seen" --dataset.repo_id local/libero_elegant_seen \
    --tasks "$SEEN_TASKS" --episodes_per_task "$EPISODES_PER_TASK" --seed 100
lerobot-jiti-collect --dataset.root "$WORK/data/unseen" --dataset.repo_id local/libero_elegant_unseen \
    --tasks "$UNSEEN_TASKS" --episodes_per_task "$EPISODES_PER_TASK" --seed 5100
lerobot-jiti-collect --dataset.root "$WORK/data/benchmark" --dataset.repo_id local/libero_elegant_benchmark \
    --tasks "$BENCHMARK_TASKS" --episodes_per_task "$EPISODES_PER_TASK" --seed 9100
lerobot-jiti-collect --dataset.root "$WORK/data/heldout" --dataset.repo_id local/libero_elegant_heldout \
    --tasks "$SEEN_TASKS,$BENCHMARK_TASKS" --episodes_per_task "$HELDOUT_EPISODES_PER_TASK" --seed 20100
base_splits=(seen unseen benchmark)
if [ "$CORRECTIVE_EPISODES_PER_TASK" -gt 0 ]; then
    lerobot-jiti-collect --dataset.root "$WORK/data/corrective" --dataset.repo_id local/libero_elegant_corrective \
        --tasks "$CORRECTIVE_TASKS" --episodes_per_task "$CORRECTIVE_EPISODES_PER_TASK" --seed 40100 \
        --noise_max "$CORRECTIVE_NOISE_MAX" --noise_hold 8
    base_splits+=(corrective)
fi
base_sets=()
for split in "${base_splits[@]}"; do  # the base imitates clean actions only (common.sh: without_recorded_noise)
    without_recorded_noise "$split"
    base_sets+=("local/libero_elegant_${split}_base:$WORK/data/${split}_base")
done
for split in seen benchmark; do
    [ -d "$WORK/data/${split}_binary" ] || lerobot-jiti-annotate --dataset.root "$WORK/data/$split" --reward_scheme binary \
        --new_root "$WORK/data/${split}_binary" --new_repo_id "local/libero_elegant_${split}_binary"
done
for suffix in "" _binary; do  # the critic's set, segment and binary rewards
    merge_datasets "local/libero_elegant_critic$suffix" "$WORK/data/critic$suffix" \
        "local/libero_elegant_seen$suffix:$WORK/data/seen$suffix" \
        "local/libero_elegant_benchmark$suffix:$WORK/data/benchmark$suffix"
done
merge_datasets local/libero_elegant_all "$WORK/data/all" "${base_sets[@]}"
lerobot-jiti-stats "$WORK/data/seen" | tee "$WORK/data/seen_table.md"
lerobot-jiti-stats "$WORK/data/unseen" | tee "$WORK/data/unseen_table.md"
lerobot-jiti-stats "$WORK/data/benchmark" | tee "$WORK/data/benchmark_table.md"
lerobot-jiti-stats "$WORK/data/heldout" | tee "$WORK/data/heldout_table.md"
if [ "$CORRECTIVE_EPISODES_PER_TASK" -gt 0 ]; then  # only when it is part of the base's data
    lerobot-jiti-stats "$WORK/data/corrective" | tee "$WORK/data/corrective_table.md"
fi
