#!/usr/bin/env bash
# Plumbing demo on a vision-language base: builds a tiny offline SmolVLA (random weights, no Hub access) and
# evaluates it wrapped by jiti, in modes off / full / jiti, with LeRobot's unchanged `lerobot-eval` on the
# plugin's `jiti_reach` env; prints the per-mode success rate and interventions per episode (random weights:
# the rates mean nothing, the flow through SmolVLA's shared-prefix sampler does). The main job with a trained
# checkpoint is examples/quickstart.sh.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$repo/examples/use_project_venv.sh"
export HF_HUB_OFFLINE=1
out="${1:-$repo/outputs/tiny_smolvla_reach}"
base="$out/tiny_smolvla"
[ -f "$base/model.safetensors" ] || lerobot-jiti-make-tiny-smolvla "$base" >/dev/null
for mode in off full jiti; do
    candidates=8
    [ "$mode" = off ] && candidates=1
    rm -rf "$out/eval_$mode"
    lerobot-eval --config_path="$repo/policies/jiti_tiny_smolvla.json" \
        --policy.base_policy_path="$base" --policy.mode="$mode" --policy.num_candidates="$candidates" \
        --policy.stats_dir="$out/eval_$mode" --env.type=jiti_reach --eval.n_episodes=4 --eval.batch_size=2 \
        --seed=1000 --output_dir="$out/eval_$mode" >"$out/eval_$mode.log" 2>&1
done
python - "$out" <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
print(f"{'mode':<6} {'episodes':>8} {'success %':>10} {'decisions/ep':>13} {'interventions/ep':>17}")
for mode in ("off", "full", "jiti"):
    info = json.loads((out / f"eval_{mode}" / "eval_info.json").read_text())["overall"]
    episodes = [json.loads(l) for l in (out / f"eval_{mode}" / "jiti_episodes.jsonl").read_text().splitlines()]
    decisions = sum(e["decisions"] for e in episodes) / len(episodes)
    interventions = sum(e["interventions"] for e in episodes) / len(episodes)
    print(f"{mode:<6} {info['n_episodes']:>8} {info['pc_success']:>10.1f} {decisions:>13.1f} {interventions:>17.1f}")
PY
