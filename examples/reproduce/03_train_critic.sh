#!/usr/bin/env bash
# Stage 3: Elegance Critics (Cal-QL on the frozen base's features) on the SEEN tasks only, with segment
# rewards (the method) and binary rewards (the ablation). Critic chunk K = the base's n_action_steps (8).
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
for scheme in segment binary; do
    out="$WORK/critic_$scheme"
    [ -f "$out/checkpoints/last/pretrained_model/model.safetensors" ] && continue
    data="$WORK/data/seen"; [ "$scheme" = binary ] && data="$WORK/data/seen_binary"
    lerobot-train --config_path="$repo/policies/jiti_critic_train.json" \
        --policy.base_policy_path="$BASE" --policy.device="${DEVICE:-cpu}" --policy.critic_chunk_length=8 \
        --policy.reward_scheme="$scheme" --policy.num_candidates="$NUM_CANDIDATES" \
        --dataset.repo_id="local/libero_elegant_seen_$scheme" --dataset.root="$data" \
        --steps="$CRITIC_STEPS" --save_freq="$CRITIC_STEPS" --log_freq=200 --num_workers=0 \
        --output_dir="$out" --wandb.enable=false
done
