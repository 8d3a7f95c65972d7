#!/usr/bin/env bash
# The main job on the embedded default: the shipped demo checkpoint (examples/checkpoints/jiti_libero_elegant:
# a LeRobot diffusion base trained by examples/reproduce/, embedded, with its segment-reward Elegance Critic
# and the tau / k calibrated on training rollouts) evaluated by LeRobot's unchanged lerobot-eval on the
# 8 LIBERO-Elegant benchmark tasks (T-0..T-7): the base alone (--policy.mode=off) and with JITI, on the same episodes
# (LIBERO's first init states, one seed). Prints each run's per-task SR / ESR / violation table and the paired
# comparison (Wilson intervals, McNemar test). EPISODES_PER_TASK (default 5) sets the size (README "Set-up"
# gives the time on a 2-core CPU); README "Results" has the same comparison at larger size. ASYNC_ENVS=true
# steps the envs in subprocesses: worth it with many cores, twice as slow on 2 (examples/reproduce/common.sh).
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$repo/examples/use_project_venv.sh"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}" TOKENIZERS_PARALLELISM=false
checkpoint="${CHECKPOINT:-$repo/examples/checkpoints/jiti_libero_elegant}"
out="${1:-$repo/outputs/quickstart}"
episodes="${EPISODES_PER_TASK:-5}"
mkdir -p "$out"
for variant in base jiti; do
    flags=()
    [ "$variant" = base ] && flags=(--policy.mode=off --policy.num_candidates=1)
    rm -rf "${out:?}/$variant"
    echo "lerobot-eval: $variant on libero_elegant (T-0..T-7), $episodes episodes per task (log: $out/$variant.log)"
    lerobot-eval --policy.path="$checkpoint" "${flags[@]}" --policy.stats_dir="$out/$variant" \
        --env.type=libero_elegant --env.task=libero_elegant --env.obs_type=state --env.stats_dir="$out/$variant" \
        --eval.n_episodes="$episodes" --eval.batch_size="$episodes" --eval.use_async_envs="${ASYNC_ENVS:-false}" --seed=1000 \
        --output_dir="$out/$variant" >"$out/$variant.log" 2>&1 || { tail -20 "$out/$variant.log" >&2; exit 1; }
done
for variant in base jiti; do
    echo
    echo "## $variant"
    lerobot-jiti-report "$out/$variant"
done
echo
echo "## jiti vs base (same episodes)"
lerobot-jiti-report compare --variant base="$out/base" --variant jiti="$out/jiti" --pair jiti:base \
    --output "$out/comparison.json"
