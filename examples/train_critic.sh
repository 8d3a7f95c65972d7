#!/usr/bin/env bash
# Train an Elegance Critic with Cal-QL through the unchanged `lerobot-train`, fully offline:
# a tiny random SmolVLA base + a small synthetic dataset with segment rewards, then evaluate the
# checkpoint with `lerobot-eval --policy.path`. Replace the base and the dataset with yours:
#   --policy.base_policy_path=lerobot/smolvla_libero --dataset.repo_id=<your annotated dataset>
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$("$repo/.ci/venv.sh")"
export PATH="$venv/bin:$PATH" HF_HUB_OFFLINE=1
work="${1:-$repo/outputs/train_critic}"
mkdir -p "$work"

[ -d "$work/base" ] || lerobot-jiti-make-tiny-smolvla "$work/base" >/dev/null
[ -d "$work/dataset" ] || python -c "
from pathlib import Path
from lerobot_jiti.testing.synthetic_dataset import build_reward_dataset
build_reward_dataset(Path('$work/dataset'), num_episodes=6, episode_length=40)"

rm -rf "$work/train"
lerobot-train --config_path="$repo/policies/jiti_critic_train.json" \
    --policy.base_policy_path="$work/base" --policy.device=cpu --policy.optimizer_lr=1e-4 --policy.optimizer_actor_lr=1e-4 \
    --dataset.repo_id=local/jiti_synthetic --dataset.root="$work/dataset" \
    --output_dir="$work/train" --steps=200 --save_freq=200 --log_freq=50 --num_workers=0

lerobot-eval --policy.path="$work/train/checkpoints/last/pretrained_model" --policy.device=cpu \
    --policy.stats_dir="$work/eval" --env.type=jiti_reach --eval.n_episodes=2 --eval.batch_size=2 \
    --output_dir="$work/eval"
echo "critic checkpoint: $work/train/checkpoints/last/pretrained_model"
