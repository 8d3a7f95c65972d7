#!/usr/bin/env bash
# Stage 3: Elegance Critics (Cal-QL on the frozen base's features) on the SEEN tasks only, with segment
# rewards (the method) and binary rewards (the ablation). Critic chunk K = the base's n_action_steps (8).
# Learning rates are CORL's Cal-QL defaults for MLP critics (Q 3e-4, actor 1e-4): the config file's 1e-5 is
# the paper's rate for a critic on a VLM's features and barely moves a small MLP in a few thousand updates.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
train_critic() {  # scheme
    local scheme="$1" out="$WORK/critic_$1" data="$WORK/data/seen"
    [ -f "$out/checkpoints/last/pretrained_model/model.safetensors" ] && return 0
    [ "$scheme" = binary ] && data="$WORK/data/seen_binary"
    lerobot-train --config_path="$repo/policies/jiti_critic_train.json" \
        --policy.base_policy_path="$BASE" --policy.device="${DEVICE:-cpu}" --policy.critic_chunk_length=8 \
        --policy.reward_scheme="$scheme" --policy.num_candidates="$NUM_CANDIDATES" \
        --policy.optimizer_lr=3e-4 --policy.optimizer_actor_lr=1e-4 \
        --dataset.repo_id="local/libero_elegant_seen_$scheme" --dataset.root="$data" \
        --steps="$CRITIC_STEPS" --save_freq="$CRITIC_STEPS" --log_freq=200 --num_workers=1 \
        --output_dir="$out" --wandb.enable=false >"$WORK/critic_$scheme.log" 2>&1
}
# The critics train side by side (data loading dominates; one loader worker each); logs in $WORK.
pids=()
for scheme in $CRITICS; do train_critic "$scheme" & pids+=("$!:$scheme"); done
for entry in "${pids[@]}"; do
    wait "${entry%%:*}" || { tail -20 "$WORK/critic_${entry#*:}.log" >&2; exit 1; }
done
