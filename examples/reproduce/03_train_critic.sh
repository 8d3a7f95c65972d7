#!/usr/bin/env bash
# Stage 3: Elegance Critics (Cal-QL on the frozen base's features) on the critic's tasks (the seen objects and
# the 8 benchmark tasks; the unseen objects stay out for the generalization split), with segment
# rewards (the method) and binary rewards (the ablation), one after the other (side by side they share two
# cores and each ran ~1.1 updates/s instead of ~5), with policies/jiti_critic_train_state.json: critic chunk
# K = the base's n_action_steps (8). The Q learning rate is CORL's Cal-QL default for MLP critics (3e-4): the
# paper's config (jiti_critic_train.json) has 1e-5, its rate for a critic on a VLM's features, which barely
# moves a small MLP in a few thousand updates.
# The CQL term's "policy" samples are the frozen base's own candidates (policy_samples=base), not
# the auxiliary actor: two of the demonstrator's seven action dimensions never vary, which makes the actor's
# importance weights degenerate (measured with the actor: log density of random chunks +71.7, actor entropy
# -72, CQL difference -66, TD targets below zero although every reward is >= 0); the base's candidates are
# also exactly what JITI ranks at inference. The feature cache then holds 4 base candidates per frame.
# A _ranked critic (see CRITICS in common.sh) starts from its plain critic's weights and Cal-QL state
# (--policy.critic_path) and trains RANKED_CRITIC_STEPS more updates with Cal-QL plus the within-state ranking loss
# on stage 4c's training branches (--policy.branch_data; never its held-out ones): run stages 3 and 4 for the plain
# critic, then 4c, then stages 3-5 with CRITICS=segment_ranked. CRITIC_SAVE_FREQ (default: the last update only)
# keeps intermediate checkpoints too, e.g. to score each on stage 4c's held-out branches (`lerobot-jiti-report
# branch --rescore`); the later stages use the last.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
for name in $CRITICS; do
    scheme="$(critic_scheme "$name")"
    heads="$(critic_heads "$name")"
    time_scale="$(critic_time_scale "$name")"
    time_flag=()
    [ -z "$time_scale" ] || time_flag=(--policy.critic_time_scale="$time_scale")
    out="$WORK/critic_$name" data="$WORK/data/critic" repo_id="local/libero_elegant_critic"
    [ -f "$out/checkpoints/last/pretrained_model/model.safetensors" ] && continue
    [ "$scheme" = binary ] && { data="$WORK/data/critic_binary"; repo_id="local/libero_elegant_critic_binary"; }
    ranked_flags=() steps="$CRITIC_STEPS" from="$(critic_ranked_from "$name")"
    if [ -n "$from" ]; then
        branch_data="$(branch_data_files train)"
        [ -f "$(critic_checkpoint "$from")/model.safetensors" ] && [ -n "$branch_data" ] || {
            echo "critic $name trains on from critic $from (stage 3) with stage 4c's branching data" \
                "($BRANCH_DATA_DIR/train_*.json): run those first" >&2; exit 2; }
        ranked_flags=(--policy.critic_path="$(critic_checkpoint "$from")" --policy.branch_data="$branch_data"
            --policy.branch_ranking_weight="${RANKING_WEIGHT:-30}")
        steps="$RANKED_CRITIC_STEPS"
    fi
    rm -rf "$out"
    lerobot-train --config_path="$repo/policies/jiti_critic_train_state.json" \
        --policy.base_policy_path="$BASE" --policy.device="${DEVICE:-cpu}" \
        --policy.reward_scheme="$scheme" --policy.critic_ensemble_size="$heads" "${time_flag[@]}" \
        --policy.num_candidates="$NUM_CANDIDATES" "${ranked_flags[@]}" \
        --dataset.repo_id="$repo_id" --dataset.root="$data" \
        --steps="$steps" --save_freq="${CRITIC_SAVE_FREQ:-$steps}" --log_freq=200 --num_workers=1 \
        --output_dir="$out" --wandb.enable=false >"$WORK/critic_$name.log" 2>&1 \
        || { tail -20 "$WORK/critic_$name.log" >&2; exit 1; }
done
