#!/usr/bin/env bash
# Stage 2: the base policy, a LeRobot diffusion policy on the state observation (8-D robot state + 45-D object
# poses), trained on all tasks' mixed-quality demonstrations with the unchanged lerobot-train. Why diffusion:
# it is a real LeRobot policy that trains on a CPU in hours (4.8 M parameters with down_dims 64/128/256), and
# it samples chunks stochastically, so its N candidates genuinely differ (jiti's diffusion sampler draws them
# with explicit noise); DDIM with 10 steps keeps N = 8 decisions cheap.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
[ -f "$BASE/model.safetensors" ] && { echo "base exists: $BASE"; exit 0; }
lerobot-train --policy.type=diffusion --policy.device="${DEVICE:-cpu}" --policy.push_to_hub=false \
    "--policy.down_dims=[64,128,256]" --policy.noise_scheduler_type=DDIM --policy.num_inference_steps=10 \
    --policy.n_obs_steps=2 --policy.horizon=16 --policy.n_action_steps=8 \
    --dataset.repo_id=local/libero_elegant_all --dataset.root="$WORK/data/all" \
    --steps="$BASE_STEPS" --batch_size=64 --save_freq="$BASE_STEPS" --log_freq=200 --num_workers=2 \
    --output_dir="$WORK/base" --wandb.enable=false
