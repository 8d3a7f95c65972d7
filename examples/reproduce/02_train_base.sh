#!/usr/bin/env bash
# Stage 2: the base policy, a LeRobot diffusion policy on the state observation (8-D robot state + 51-D object
# poses), trained on all tasks' mixed-quality demonstrations (data/all: every style but the jittery one, whose
# frames record the executed noise; stage 1 leaves those to the critic). Why diffusion: it is a real LeRobot policy small
# enough to train on a CPU and to ship (1.5 M parameters with down_dims 32/64/128, 6 MB), and it samples
# chunks stochastically, so its N candidates genuinely differ (jiti's diffusion sampler draws them with
# explicit noise); DDIM with 10 steps keeps N = 8 decisions cheap.
# lerobot-jiti-train is LeRobot's lerobot-train (same arguments, checkpoints, resume) with the dataset's table
# columns read from memory: plain lerobot-train is bound by data loading here (3.7 ms per sample, ~3.6
# updates/s at batch 64 on 2 cores), with it ~10 updates/s; items are identical (tests/data/
# test_in_memory_columns.py). Checkpoints every BASE_SAVE_FREQ steps; a larger BASE_STEPS extends a finished
# run (the cosine schedule is rebuilt for the new length); an interrupted run resumes where it stopped.
# Prediction type: the U-Net predicts the clean chunk (`sample`) instead of LeRobot's default, the noise
# (`epsilon`), with lr 1e-3 instead of 1e-4. Measured with `lerobot-jiti-report fit` on 512 training frames (the
# sampled chunk's mean |error| against the recorded one, the data's mean-action floor 0.235): after 3 000 updates
# epsilon / 1e-4 0.392, sample / 1e-4 0.110, sample / 1e-3 0.099; the epsilon run at 15 000 updates reached only
# 0.187 (and 1.2 % task success). With epsilon, the high-noise steps that fix the chunk's shape learn slowly.
# Normalization: LeRobot's diffusion default maps only VISUAL / STATE / ACTION, so the ENV feature
# (observation.environment_state) would reach the network in raw metres, where the few-millimetre offsets
# that decide a grasp are ~0.005; ENV is min-max normalized like the robot state.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
final="$WORK/base/checkpoints/$(printf %06d "$BASE_STEPS")/pretrained_model"
[ -f "$final/model.safetensors" ] && { echo "base exists: $final"; exit 0; }
if [ -f "$WORK/base/checkpoints/last/pretrained_model/train_config.json" ]; then
    lerobot-jiti-train --config_path="$WORK/base/checkpoints/last/pretrained_model/train_config.json" --resume=true \
        --steps="$BASE_STEPS" --save_freq="${BASE_SAVE_FREQ:-5000}"
    exit 0
fi
rm -rf "$WORK/base"
lerobot-jiti-train --policy.type=diffusion --policy.device="${DEVICE:-cpu}" --policy.push_to_hub=false \
    "--policy.down_dims=[32,64,128]" --policy.noise_scheduler_type=DDIM --policy.num_inference_steps=10 \
    --policy.n_obs_steps=2 --policy.horizon=16 --policy.n_action_steps=8 \
    --policy.prediction_type=sample --policy.optimizer_lr=1e-3 \
    '--policy.normalization_mapping={"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ENV": "MIN_MAX", "ACTION": "MIN_MAX"}' \
    --dataset.repo_id=local/libero_elegant_all --dataset.root="$WORK/data/all" \
    --steps="$BASE_STEPS" --batch_size=64 --save_freq="${BASE_SAVE_FREQ:-5000}" --log_freq=200 --num_workers=2 \
    --output_dir="$WORK/base" --wandb.enable=false
