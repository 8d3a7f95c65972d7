# Shared settings of the reproduction stages (sourced by every stage script). Override any of them in the
# environment, e.g. `EPISODES_PER_TASK=10 EVAL_EPISODES=10 bash examples/reproduce/01_collect.sh` for a
# quick pass. Every stage is a plain sequence of lerobot-jiti and LeRobot commands.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
source "$repo/examples/use_project_venv.sh"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}" TOKENIZERS_PARALLELISM=false

WORK="${WORK:-$repo/outputs/reproduce}"
# The pick-and-place tasks the scripted demonstrator performs: the seen objects train the critic, the unseen
# ones test its transfer (the paper's generalization split); the base policy learns all of them.
SEEN_TASKS="${SEEN_TASKS:-T-0,G-milk,G-alphabet_soup}"
UNSEEN_TASKS="${UNSEEN_TASKS:-G-salad_dressing,G-bbq_sauce,G-tomato_sauce,G-orange_juice}"
# The other LIBERO-Elegant benchmark tasks (T-0 is among the seen tasks).
BENCHMARK_TASKS="${BENCHMARK_TASKS:-T-1,T-2,T-3,T-4,T-5,T-6,T-7}"
EPISODES_PER_TASK="${EPISODES_PER_TASK:-50}"   # mixed-quality demonstrations per task
HELDOUT_EPISODES_PER_TASK="${HELDOUT_EPISODES_PER_TASK:-10}"  # per critic task, never trained on (stage 3b)
# Corrective demonstrations for the base only (DART, Laskey et al. 2017): the 8 benchmark tasks again, other seeds,
# with a corrective noise as large as the base's own action error (its sampled chunks miss the recorded ones by
# ~0.095 action units in position, `lerobot-jiti-report fit`) and held over its 8-step chunk: the states a learned
# policy drifts into, labelled with the demonstrator's clean action from there. Off by default (0) until measured:
# 25 per task (200 episodes) fine-tuned into the 40 000-update base for 5 000 updates gave 53.8 % SR against its
# 57.5 % (progress/base_levers/); a base trained from scratch with them is the measurement still to make.
CORRECTIVE_TASKS="${CORRECTIVE_TASKS:-T-0,$BENCHMARK_TASKS}"
CORRECTIVE_EPISODES_PER_TASK="${CORRECTIVE_EPISODES_PER_TASK:-0}"
CORRECTIVE_NOISE_MAX="${CORRECTIVE_NOISE_MAX:-0.15}"
BASE_STEPS="${BASE_STEPS:-40000}"             # diffusion base policy updates (~90 min here: 20 000 -> 40 000 took SR 66 -> 74 %)
CRITIC_STEPS="${CRITIC_STEPS:-2000}"           # Cal-QL critic updates
EVAL_EPISODES="${EVAL_EPISODES:-50}"           # per task: LIBERO's 50 init states, paired across variants
ABLATION_EPISODES="${ABLATION_EPISODES:-$((EVAL_EPISODES < 20 ? EVAL_EPISODES : 20))}"  # per task, the first init states
EVAL_DIR="${EVAL_DIR:-$WORK/eval}"          # stage 5 writes eval/<variant>/, stage 6 reads it
# Stage 5's variants (the names of its eval/<variant>/ folders), in the order stage 6 reports them.
ALL_VARIANTS="base random full jiti jiti_binary jiti_n16 jiti_median jiti_worst jiti_random base_unseen jiti_unseen full_ensemble10 jiti_ensemble10 full_time jiti_time full_ranked jiti_ranked jiti_ranked_random jiti_ranked_n16 jiti_ranked_unseen jiti_ranked_wide jiti_ranked_rate10 jiti_ranked_rate50 full_medoid jiti_ranked_medoid jiti_ranked_softmax jiti_ranked_on_medoid full_medoid_unseen jiti_ranked_on_medoid_unseen full_medoid_gripper jiti_ranked_on_medoid_gripper full_medoid_gripper_unseen jiti_ranked_on_medoid_gripper_unseen jiti_ranked_split jiti_ranked_split_unseen jiti_ranked_split_only"
# jiti_ranked_wide's --policy.candidate_noise_scale: candidates 1..N-1 from this many times the base's noise
# (stage 4c with BRANCH_NOISE_SCALE=3 at step 152: the median state's candidates 10x as far from the base's chunk)
WIDE_NOISE_SCALE="${WIDE_NOISE_SCALE:-3}"
# jiti_ranked_softmax's --policy.selection_temperature (beta of V-GPS's softmax(Q / beta) draw), in the critic's value
# units: a quarter of the ranked critic's median range of Q among one state's 8 candidates (r = 0.119 on the held-out
# branches, branch_heldout_segment_ranked.json). The best candidate's probability is at most e^(r/beta) / (e^(r/beta)
# + 7): 0.88 here; at V-GPS's own beta = 1 it is 0.14, next to a uniform draw's 0.125
SOFTMAX_TEMPERATURE="${SOFTMAX_TEMPERATURE:-0.03}"
# The *_medoid_gripper variants' --policy.medoid_discrete_dims: LIBERO's 7-D action ends with the gripper (-1 open,
# +1 closed), which the medoid then keeps at the base's own sampled choice
MEDOID_DISCRETE_DIMS="${MEDOID_DISCRETE_DIMS:-[6]}"
EVAL_BATCH="${EVAL_BATCH:-10}"                 # parallel envs per lerobot-eval
# Step the batch's envs in subprocesses? On the 2-core CPU one process is twice as fast (10 episodes of one
# task: 64 s vs 129 s; the 10 subprocesses spend the difference importing and building LIBERO); with many cores
# set ASYNC_ENVS=true.
ASYNC_ENVS="${ASYNC_ENVS:-false}"
EVAL_SEED="${EVAL_SEED:-1000}"                 # one seed for every variant: paired episodes and noise
NUM_CANDIDATES="${NUM_CANDIDATES:-8}"
# The critics stages 3-4b train, check and calibrate, by name: a reward scheme (`segment`: the method; `binary`: the
# ablation), optionally with `_ensemble<E>` for E Q heads instead of the recipe's 2 (selection and TD targets take
# their minimum: the SAC-N pessimism of An et al. 2021, against an argmax that finds the heads' over-estimates),
# optionally then `_time` for the elapsed-time input (`--policy.critic_time_scale=$CRITIC_TIME_SCALE`: the critic
# also reads the steps since the episode began, so it can value the time left under the step limit), optionally
# last `_ranked`: the critic of the name without it, trained on for RANKED_CRITIC_STEPS more updates with the
# within-state ranking loss on stage 4c's branching data (`--policy.branch_data`: the base's own candidates of one
# state, ordered by how they ended), e.g. CRITICS="segment_ensemble10 segment_time segment_ranked".
# critic_scheme / critic_heads / critic_time_scale / critic_ranked_from read a name; every name is checked once,
# below, so a malformed one is refused before any stage starts its work.
CRITICS="${CRITICS:-segment binary segment_ensemble10 segment_time}"
CRITIC_TIME_SCALE="${CRITIC_TIME_SCALE:-520}"   # env steps: the longest step budget of the 8 tasks (T-4's)
CRITIC_NAME_PATTERN='^(segment|binary)(_ensemble([1-9][0-9]*))?(_time)?(_ranked)?$'
RANKED_CRITIC_STEPS="${RANKED_CRITIC_STEPS:-1000}"   # ranking-loss updates of a _ranked critic (see stage 3)
critic_name_part() {  # critic_name_part NAME GROUP: the regex group GROUP of a valid critic name
    if ! [[ "$1" =~ $CRITIC_NAME_PATTERN ]]; then
        echo "CRITICS names '$1': a critic's name is segment or binary, optionally followed by _ensemble<E> (E a" \
            "positive number of Q heads), then by _time (the elapsed-time input) and then by _ranked (trained on with" \
            "stage 4c's branching data)" >&2
        return 2
    fi
    echo "${BASH_REMATCH[$2]}"
}
critic_scheme() { critic_name_part "$1" 1; }
critic_heads() { local heads; heads="$(critic_name_part "$1" 3)" || return 2; echo "${heads:-2}"; }
critic_time_scale() {  # the critic's --policy.critic_time_scale, empty for a critic without the time input
    local time; time="$(critic_name_part "$1" 4)" || return 2; [ -z "$time" ] || echo "$CRITIC_TIME_SCALE"
}
critic_ranked_from() {  # the critic a _ranked critic is trained on from (its name without _ranked), empty for others
    local ranked; ranked="$(critic_name_part "$1" 5)" || return 2; [ -z "$ranked" ] || echo "${1%_ranked}"
}
for _critic in $CRITICS; do critic_scheme "$_critic" >/dev/null || exit 2; done
# Stage 4c writes its results into this folder; stages 3 and 4d read them from it, or from several folders given
# comma-separated, e.g. BRANCH_DATA_DIR=$WORK/branch_data,$WORK/branch_data_mid_r3_noise3 for a _ranked critic
# trained on the base's own candidates and on wider ones (stage 4c refuses a list: it writes one folder).
BRANCH_DATA_DIR="${BRANCH_DATA_DIR:-$WORK/branch_data}"
# branch_data_files KIND: stage 4c's KIND (train or heldout) results in every folder of BRANCH_DATA_DIR,
# comma-separated (--policy.branch_data); nothing when there are none (the stages then say to run stage 4c). In a
# list, a folder that does not exist is refused and one without KIND results is named on stderr and skipped (a
# wide-candidate run may have no held-out layouts).
branch_data_files() {
    local folder found files=()
    for folder in ${BRANCH_DATA_DIR//,/ }; do
        [[ -d "$folder" || "$BRANCH_DATA_DIR" != *,* ]] || { echo "BRANCH_DATA_DIR names $folder, which does not" \
            "exist: list stage 4c's output folders (comma-separated)" >&2; return 2; }
        found=("$folder/$1"_*.json)
        if [ -f "${found[0]}" ]; then files+=("${found[@]}")
        elif [[ "$BRANCH_DATA_DIR" == *,* ]]; then echo "no $1 branches in $folder" >&2; fi
    done
    [ "${#files[@]}" -gt 0 ] || return 0
    local IFS=,; echo "${files[*]}"
}
# rate_threshold NAME RATE: the tau at which critic NAME's JITI (with its calibrated k) intervenes at RATE of the
# decisions of its stage-4 calibration episodes ($WORK/calibration/NAME): JITI at another target rate than
# TARGET_RATE's without running the calibration episodes again (stage 5's jiti_ranked_rate* variants).
rate_threshold() {
    local logs="$WORK/calibration/$1" k
    [ -f "$logs/jiti_episodes.jsonl" ] || { echo "no calibration episodes of critic $1 in $logs: run stage 4 with" \
        "CRITICS=$1 (or restore_progress.sh) first" >&2; return 2; }
    k="$(python -c 'import json, sys; print(json.load(open(sys.argv[1]))["history_window"])' \
        "$(calibrated_checkpoint "$1")/config.json")" || return 2
    lerobot-jiti-calibrate "$logs" --target_rate "$2" --history_windows "$k" |
        python -c 'import json, sys; print(repr(json.load(sys.stdin)["windows"][0]["threshold"]))'
}
EVAL_TASK_IDS="${EVAL_TASK_IDS:-}"              # e.g. [0] to evaluate only the suites' first task (smoke runs)
TASK_FLAG=()
if [ -n "$EVAL_TASK_IDS" ]; then TASK_FLAG=(--env.task_ids="$EVAL_TASK_IDS"); fi

# merge_datasets NEW_REPO_ID NEW_ROOT REPO_ID:ROOT...: LeRobot's merge into NEW_ROOT, unless it exists with as
# many episodes as its sources (one more source, or a source collected further, redoes it). Written to a partial
# folder and renamed when complete, so a merge stopped halfway is redone, not taken as finished.
merge_datasets() {
    local repo_id="$1" root="$2" repo_ids="" roots="" source
    shift 2
    local sources=("${@#*:}")
    if [ -d "$root" ]; then
        [ "$(dataset_episodes "$root")" = "$(dataset_episodes "${sources[@]}")" ] && return 0
        echo "$root does not hold its sources' episodes: merging again" >&2
        rm -rf "$root"
    fi
    for source in "$@"; do repo_ids+="'${source%%:*}', "; roots+="'${source#*:}', "; done
    rm -rf "$root.partial"
    lerobot-edit-dataset --new_repo_id "$repo_id" --new_root "$root.partial" --operation.type merge \
        --operation.repo_ids "[${repo_ids%, }]" --operation.roots "[${roots%, }]"
    mv "$root.partial" "$root"
}

# without_recorded_noise SPLIT: $WORK/data/SPLIT_base, a copy of $WORK/data/SPLIT without the episodes whose frames
# record the executed noisy action instead of the demonstrator's clean one (`recorded_action` in the collector's
# meta/elegance_episodes.json: the `jittery` style, ~12 % of episodes). They stay in the critic's data, where they
# are what a jerky chunk looks like; the base, imitating them, executed one chunk in seven with that noise (std 0.35
# action units a step: 14 % of the 40 000-update base's chunks changed by > 0.15 a step, as 99.9 % of jittery and
# 0-2 % of the other styles' chunks do; progress/base_levers/). Written to a partial folder and renamed when
# complete; an existing copy with as many episodes as the source's clean ones is kept.
without_recorded_noise() {
    local split="$1" root="$WORK/data/$1" out="$WORK/data/$1_base" drop kept
    drop="$(python -c 'import json, sys
print([e["episode"] for e in json.load(open(sys.argv[1])) if e["recorded_action"] != "clean"])' \
        "$root/meta/elegance_episodes.json")"
    kept=$(( $(dataset_episodes "$root") - $(python -c 'import json, sys; print(len(json.loads(sys.argv[1])))' "$drop") ))
    if [ -d "$out" ]; then
        [ "$(dataset_episodes "$out")" = "$kept" ] && return 0
        rm -rf "$out"
    fi
    rm -rf "$out.partial"
    if [ "$drop" = "[]" ]; then
        cp -r "$root" "$out.partial"
    else
        lerobot-edit-dataset --repo_id "local/libero_elegant_$split" --root "$root" \
            --new_repo_id "local/libero_elegant_${split}_base" --new_root "$out.partial" \
            --operation.type delete_episodes --operation.episode_indices "$drop"
    fi
    mv "$out.partial" "$out"
}

# dataset_episodes ROOT...: the total number of episodes of the LeRobotDatasets at ROOT...
dataset_episodes() {
    python -c 'import json, sys; print(sum(json.load(open(f"{root}/meta/info.json"))["total_episodes"] for root in sys.argv[1:]))' "$@"
}

# eval_run_key EPISODES LEROBOT_EVAL_FLAGS...: one line naming what makes a task's episodes what they are: the
# episode count and the flags, --policy.path's folder replaced by a digest of its files' contents, so a checkpoint
# retrained or recalibrated under the same path gets another key and the same files restored under another $WORK
# the same one.
eval_run_key() {
    local flag key="episodes=$1"
    shift
    for flag in "$@"; do
        case "$flag" in
            --policy.path=*) key+=" --policy.path=sha256:$(folder_digest "${flag#--policy.path=}")" ;;
            *) key+=" $flag" ;;
        esac
    done
    echo "$key"
}
# folder_digest DIR: sha256 (first 16 hex digits) over the relative names and contents of the files under DIR
# (an embedded base_policy/ included), not its path, and not the model cards (README.md: prose a newer release
# words differently, no weight or setting); a --policy.path that is no local folder (a Hub id) stands for itself
folder_digest() {
    [ -d "$1" ] || { echo "$1"; return 0; }
    (cd "$1" && find . -type f ! -name README.md -print0 | LC_ALL=C sort -z | xargs -0 sha256sum | sha256sum |
        cut -c1-16)
}
# eval_jiti_per_task OUT SUITE EPISODES LEROBOT_EVAL_FLAGS...: the unchanged lerobot-eval on each task of SUITE
# (those of EVAL_TASK_IDS, or all) in a folder of its own, OUT/tasks/<id>, with the env's and jiti's per-episode
# statistics there; then those logs concatenated into OUT (what lerobot-jiti-report and -calibrate read) and
# every task's command line into OUT/command.txt. Resumable per task: a task whose folder holds eval_info.json is
# not run again, so a stopped run loses at most one task's episodes; OUT/complete names the tasks whose logs OUT
# joins, so a run over other tasks (EVAL_TASK_IDS=[0], then all of them) joins them again, never stops at the
# first run's marker. Splitting changes no episode: lerobot-eval seeds every task from --seed, and jiti's noise
# streams count each task's episodes apart (sampling/noise_streams.py). A finished task records its
# run key (eval_run_key) in run_key.txt; one finished under another key (another episode count or flag, or other
# weights or calibration under the same --policy.path) is refused, never taken for this run's episodes. Tasks
# finished before run keys existed (no run_key.txt) are resumed with a notice.
eval_jiti_per_task() {
    local out="$1" suite="$2" episodes="$3" ids all_ids id part log key
    shift 3
    key="$(eval_run_key "$episodes" "$@")"
    # the suite's task ids from tasks.py alone (stdlib only; importing the package takes ~20 s)
    all_ids="$(python -c 'import importlib.util, sys
spec = importlib.util.spec_from_file_location("libero_elegant_tasks", sys.argv[1])
tasks = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tasks)
print(",".join(str(i) for i in range(len(tasks.SUITES[sys.argv[2]]))))' "$repo/lerobot_jiti/envs/libero_elegant/tasks.py" "$suite")"
    ids="${EVAL_TASK_IDS:-$all_ids}"
    ids="${ids//[][ ]/}"
    for id in ${ids//,/ }; do
        part="$out/tasks/$id"
        [ -f "$part/eval_info.json" ] || continue
        if [ ! -f "$part/run_key.txt" ]; then
            echo "$part: finished without a run_key.txt (before run keys were recorded); resumed unchecked" >&2
        elif [ "$(cat "$part/run_key.txt")" != "$key" ]; then
            printf '%s\n' "$part was evaluated with other settings than this run's:" \
                "  recorded: $(cat "$part/run_key.txt")" "  this run: $key" \
                "move $out away (or set EVAL_DIR to a new folder) to evaluate it again" >&2
            exit 2
        fi
    done
    [ -f "$out/complete" ] && [ "$(cat "$out/complete")" = "$ids" ] && return 0
    for id in ${ids//,/ }; do
        part="$out/tasks/$id"
        [ -f "$part/eval_info.json" ] && continue
        rm -rf "$part"
        local command=(lerobot-eval "$@" --policy.stats_dir="$part" --env.type=libero_elegant --env.task="$suite"
            --env.task_ids="[$id]" --env.obs_type=state --env.stats_dir="$part" --eval.n_episodes="$episodes"
            --eval.batch_size="$EVAL_BATCH" --eval.use_async_envs="$ASYNC_ENVS" --output_dir="$part")
        "${command[@]}"
        printf '%q ' "${command[@]}" > "$part/command.txt"
        echo "$key" > "$part/run_key.txt"
    done
    for log in libero_elegant_episodes.jsonl jiti_episodes.jsonl command.txt; do
        for id in ${ids//,/ }; do
            cat "$out/tasks/$id/$log"
            if [ "$log" = command.txt ]; then echo; fi
        done > "$out/$log"
    done
    echo "$ids" > "$out/complete"
    # a split run (one process per task group) joins only its own tasks: stage 6 would read them as the variant
    [ "$ids" = "$all_ids" ] || echo "$out: joined tasks $ids of $suite's $all_ids only (EVAL_TASK_IDS); once the" \
        "other tasks are evaluated, run stage 5 again without EVAL_TASK_IDS to join them all" >&2
}

BASE="$WORK/base/checkpoints/last/pretrained_model"
# critic_checkpoint NAME: the trained critic NAME of CRITICS (stage 3); calibrated_checkpoint NAME: it with its
# calibrated tau / k (stage 4), what `lerobot-eval --policy.path=...` runs as JITI.
critic_checkpoint() { echo "$WORK/critic_$1/checkpoints/last/pretrained_model"; }
calibrated_checkpoint() { echo "$WORK/jiti_$1"; }
JITI_SEGMENT="$(calibrated_checkpoint segment)"
JITI_BINARY="$(calibrated_checkpoint binary)"
JITI_SEGMENT_ENSEMBLE10="$(calibrated_checkpoint segment_ensemble10)"
JITI_SEGMENT_TIME="$(calibrated_checkpoint segment_time)"
JITI_SEGMENT_RANKED="$(calibrated_checkpoint segment_ranked)"
mkdir -p "$WORK"
