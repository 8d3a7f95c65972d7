#!/usr/bin/env bash
# Stage 2: the base policy, a LeRobot diffusion policy on the state observation (8-D robot state + 45-D object
# poses), trained on all tasks' mixed-quality demonstrations with the unchanged lerobot-train. Why diffusion:
# it is a real LeRobot policy small enough to train on a CPU and to ship (1.5 M parameters with down_dims
# 32/64/128, 6 MB; ~3.6 updates/s at batch 64 on 2 cores, bound by data loading, so 12 000 updates take
# ~72 min), and it samples chunks stochastically, so its N candidates genuinely differ (jiti's diffusion
# sampler draws them with explicit noise); DDIM with 10 steps keeps N = 8 decisions cheap. At 12 000 updates
# it does not yet solve the tasks (README "Results"): it needs many more. Checkpoints every BASE_SAVE_FREQ
# steps; an interrupted run resumes where it stopped.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
final="$WORK/base/checkpoints/$(printf %06d "$BASE_STEPS")/pretrained_model"
[ -f "$final/model.safetensors" ] && { echo "base exists: $final"; exit 0; }
if [ -f "$WORK/base/checkpoints/last/pretrained_model/train_config.json" ]; then
    # (a larger BASE_STEPS extends a finished run: the cosine schedule is rebuilt for the new length)
    lerobot-train --config_path="$WORK/base/checkpoints/last/pretrained_model/train_config.json" --resume=true \
        --steps="$BASE_STEPS"
    exit 0
fi
rm -rf "$WORK/base"
lerobot-train --policy.type=diffusion --policy.device="${DEVICE:-cpu}" --policy.push_to_hub=false \
    "--policy.down_dims=[32,64,128]" --policy.noise_scheduler_type=DDIM --policy.num_inference_steps=10 \
    --policy.n_obs_steps=2 --policy.horizon=16 --policy.n_action_steps=8 \
    --dataset.repo_id=local/libero_elegant_all --dataset.root="$WORK/data/all" \
    --steps="$BASE_STEPS" --batch_size=64 --save_freq="${BASE_SAVE_FREQ:-5000}" --log_freq=200 --num_workers=2 \
    --output_dir="$WORK/base" --wandb.enable=false
