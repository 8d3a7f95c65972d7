#!/usr/bin/env bash
# The SO-100 workflow end to end on the simulated arm (`--robot.type=so100_sim`), offline, with LeRobot's
# unchanged CLIs: demos -> elegance labels -> critic training -> jiti on the arm. On a real arm replace
# so100_sim by so100_follower (+ --robot.port, --robot.cameras) and the tiny random base by your fine-tuned
# SmolVLA; see examples/so100/README.md for the real-arm commands.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
source "$repo/examples/use_project_venv.sh"
export HF_HUB_OFFLINE=1
work="${1:-$repo/outputs/so100_sim_workflow}"
demo_episodes="${DEMO_EPISODES:-4}" train_steps="${TRAIN_STEPS:-100}" jiti_episodes="${JITI_EPISODES:-2}"
task="Put the red cube on the green target"
cameras="{front: {width: 128, height: 96}, wrist: {width: 128, height: 96, view: wrist}}"
rm -rf "$work" && mkdir -p "$work"

# 0. A base policy with the SO-100's features (6 joints, cameras front + wrist). Yours: --policy.path=<user>/smolvla_so100
lerobot-jiti-make-tiny-smolvla "$work/base" --state_dim 6 --action_dim 6 --cameras front,wrist >/dev/null

# 1. Demonstrations. On the real arm: lerobot-record --teleop.type=so100_leader (README). Offline, the base
#    policy drives the simulated arm and lerobot-rollout's episodic strategy records what it does.
lerobot-rollout --robot.type=so100_sim --robot.cameras="$cameras" --robot.control_fps=10 \
    --policy.path="$work/base" --strategy.type=episodic --fps=10 --device=cpu --play_sounds=false \
    --dataset.repo_id=local/rollout_so100_sim_demos --dataset.root="$work/demos" --dataset.fps=10 \
    --dataset.num_episodes="$demo_episodes" --dataset.episode_time_s=4 --dataset.reset_time_s=0 \
    --dataset.single_task="$task" --dataset.push_to_hub=false

# 2. Elegance labels. By hand: lerobot-jiti-annotator --dataset.repo_id=local/rollout_so100_sim_demos \
#    --dataset.root="$work/demos" (browser, Export button). Here: the middle third of every other episode.
python - "$work" <<'PY'
import json, sys
from pathlib import Path
import pyarrow.parquet as pq
work = Path(sys.argv[1])
episodes = pq.read_table(next((work / "demos/meta/episodes").rglob("*.parquet"))).to_pylist()
segments = [{"episode": e["episode_index"], "start": e["length"] // 3, "end": 2 * e["length"] // 3 + 1,
             "label": "elegant", "criterion": "task_sequence", "labelled_by": "script:example"}
            for e in episodes if e["episode_index"] % 2 == 0]
(work / "segments.json").write_text(json.dumps({"format": "lerobot-jiti/elegance-segments@1", "segments": segments}))
PY
lerobot-jiti-annotate --dataset.root="$work/demos" --segments="$work/segments.json" --new_root="$work/rewarded" \
    --new_repo_id=local/so100_sim_rewarded
lerobot-jiti-annotator plot --dataset.repo_id=local/so100_sim_rewarded --dataset.root="$work/rewarded" \
    --output_dir="$work/plots" >/dev/null

# 3. The Elegance Critic, trained offline with Cal-QL on the frozen base's features (unchanged lerobot-train).
lerobot-train --config_path="$repo/policies/jiti_critic_train.json" \
    --policy.base_policy_path="$work/base" --policy.device=cpu \
    --dataset.repo_id=local/so100_sim_rewarded --dataset.root="$work/rewarded" \
    --output_dir="$work/train" --steps="$train_steps" --save_freq="$train_steps" --log_freq=50 --num_workers=0 --batch_size=8

# 4. jiti on the arm at the control rate, recording what it does (the real arm: --robot.type=so100_follower).
lerobot-rollout --robot.type=so100_sim --robot.cameras="$cameras" --robot.control_fps=10 \
    --policy.path="$work/train/checkpoints/last/pretrained_model" --policy.stats_dir="$work/jiti_stats" \
    --strategy.type=episodic --fps=10 --device=cpu --play_sounds=false \
    --dataset.repo_id=local/rollout_so100_sim_jiti --dataset.root="$work/jiti_rollout" --dataset.fps=10 \
    --dataset.num_episodes="$jiti_episodes" --dataset.episode_time_s=4 --dataset.reset_time_s=0 \
    --dataset.single_task="$task" --dataset.push_to_hub=false
echo "critic: $work/train/checkpoints/last/pretrained_model"
echo "jiti decisions per episode: $work/jiti_stats/jiti_episodes.jsonl; reward plots: $work/plots"
