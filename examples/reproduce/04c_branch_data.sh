#!/usr/bin/env bash
# Stage 4c: training data for the within-state ranking loss (critic/branch_ranking.py). `lerobot-jiti-report
# branch` on layouts of their own (--env.init_states=false: init-state ids from 1000 lay each scene out from its own
# seed; the evaluation uses LIBERO's fixed init states, the calibration ids 0-9) with the calibrated checkpoint of
# BRANCH_DATA_CRITIC: at each of BRANCH_DATA_STEPS the base's N candidates, each executed in its own copy of the
# simulation and finished by the base, their outcomes and critic inputs recorded. After every BRANCH_HELDOUT_EVERY
# training layouts (ids 1000, 1001, ...) one held-out layout (ids 2000, 2001, ...) goes to a file of its own, which
# no critic trains on: `--rescore` checks any critic on it (stage 4d). One process per task group of
# BRANCH_DATA_GROUPS (2 on the 2-core CPU), each walking the layouts in turn so every task gets data early; each
# layout is its own `lerobot-jiti-report branch` run, resumable per trunk, and one already in its output is skipped
# without loading anything. ~65-90 s per branch of 8 candidates on one core; BRANCH_DATA_LAYOUTS (default 100) per
# task is more than a session: stop it any time, and the critic trains on what is there. BRANCH_REPEATS=R
# (default 1) continues every candidate R times (`--repeats`: rates over R draws instead of one, R times the cost);
# give such a run a folder of its own, BRANCH_DATA_DIR (stages 3 and 4d read the same variable), since the layouts
# and the first draw are those of a one-draw run with the same seed. BRANCH_NOISE_SCALE=s (`--candidate_noise_scale`)
# proposes candidates 1..N-1 from s times the base's noise (candidate 0 and the trunks stay the base's own, so a run
# that differs only in it branches at the same states as one without: a folder of its own again).
# Output: $BRANCH_DATA_DIR (default $WORK/branch_data)/{train,heldout}_<group>.json (+ .md, + .inputs.safetensors),
# logs in its logs/.
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
policy="$(calibrated_checkpoint "${BRANCH_DATA_CRITIC:-segment}")"
out="$BRANCH_DATA_DIR"
[[ "$out" != *,* ]] || { echo "stage 4c writes one folder, and BRANCH_DATA_DIR lists several ($out): name the one" \
    "to write (a list is for stages 3 and 4d, which read them all)" >&2; exit 2; }
layouts="${BRANCH_DATA_LAYOUTS:-100}" every="${BRANCH_HELDOUT_EVERY:-4}"
mkdir -p "$out/logs"
flags=(--policy.path="$policy" --env.task=libero_elegant --env.init_states=false
    --branch_steps="${BRANCH_DATA_STEPS:-48,120,200}" --seed="$EVAL_SEED" --repeats="${BRANCH_REPEATS:-1}")
[ -n "${BRANCH_NOISE_SCALE:-}" ] && flags+=(--candidate_noise_scale="$BRANCH_NOISE_SCALE")
[ -n "${BRANCH_EPISODE_LENGTH:-}" ] && flags+=(--env.episode_length="$BRANCH_EPISODE_LENGTH")  # smoke runs only
# has_trunks FILE TASK_IDS INIT_STATE: whether FILE already holds INIT_STATE's trunk of every task of TASK_IDS
has_trunks() {
    [ -f "$1" ] && python -c 'import json, sys
ids = [int(x) for part in sys.argv[2].split(",") for x in (range(int(part.split("-")[0]), int(part.split("-")[-1]) + 1))]
done = {t for t, s in json.load(open(sys.argv[1]))["trunks"] if s == int(sys.argv[3])}
sys.exit(0 if len(done) >= len(ids) else 1)' "$1" "$2" "$3"
}
branch_layout() {  # branch_layout TASK_IDS INIT_STATE OUTPUT
    has_trunks "$3" "$1" "$2" && return 0
    OMP_NUM_THREADS=1 lerobot-jiti-report branch "${flags[@]}" --env.task_ids="$1" --init_states="$2" --output="$3" \
        > "$out/logs/$(basename "$3" .json)_$2.log" 2>&1 \
        || { tail -20 "$out/logs/$(basename "$3" .json)_$2.log" >&2; return 1; }
}
collect() {  # collect TASK_IDS GROUP_INDEX
    local i
    for ((i = 0; i < layouts; i++)); do
        branch_layout "$1" $((1000 + i)) "$out/train_$2.json"
        if (( (i + 1) % every == 0 )); then
            branch_layout "$1" $((2000 + i / every)) "$out/heldout_$2.json"
        fi
    done
}
index=0 pids=()
for group in ${BRANCH_DATA_GROUPS:-0-3 4-7}; do
    collect "$group" "$index" & pids+=($!)
    index=$((index + 1))
done
for pid in "${pids[@]}"; do wait "$pid"; done
