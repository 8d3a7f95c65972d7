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
BASE_STEPS="${BASE_STEPS:-20000}"             # diffusion base policy updates (the published run: ~50 min here)
CRITIC_STEPS="${CRITIC_STEPS:-2000}"           # Cal-QL critic updates
EVAL_EPISODES="${EVAL_EPISODES:-50}"           # per task: LIBERO's 50 init states, paired across variants
ABLATION_EPISODES="${ABLATION_EPISODES:-$EVAL_EPISODES}"  # the same first init states, for the ablations
EVAL_BATCH="${EVAL_BATCH:-10}"                 # parallel envs per lerobot-eval
# Step the batch's envs in subprocesses? On the 2-core CPU one process is twice as fast (10 episodes of one
# task: 64 s vs 129 s; the 10 subprocesses spend the difference importing and building LIBERO); with many cores
# set ASYNC_ENVS=true.
ASYNC_ENVS="${ASYNC_ENVS:-false}"
EVAL_SEED="${EVAL_SEED:-1000}"                 # one seed for every variant: paired episodes and noise
NUM_CANDIDATES="${NUM_CANDIDATES:-8}"
CRITICS="${CRITICS:-segment binary}"            # reward schemes whose critics stages 3-4 train and calibrate
EVAL_TASK_IDS="${EVAL_TASK_IDS:-}"              # e.g. [0] to evaluate only the suites' first task (smoke runs)
TASK_FLAG=()
if [ -n "$EVAL_TASK_IDS" ]; then TASK_FLAG=(--env.task_ids="$EVAL_TASK_IDS"); fi

# merge_datasets NEW_REPO_ID NEW_ROOT REPO_ID:ROOT...: LeRobot's merge into NEW_ROOT, unless it exists. Written to
# a partial folder and renamed when complete, so a merge stopped halfway is redone, not taken as finished.
merge_datasets() {
    local repo_id="$1" root="$2" repo_ids="" roots="" source
    shift 2
    [ -d "$root" ] && return 0
    for source in "$@"; do repo_ids+="'${source%%:*}', "; roots+="'${source#*:}', "; done
    rm -rf "$root.partial"
    lerobot-edit-dataset --new_repo_id "$repo_id" --new_root "$root.partial" --operation.type merge \
        --operation.repo_ids "[${repo_ids%, }]" --operation.roots "[${roots%, }]"
    mv "$root.partial" "$root"
}

BASE="$WORK/base/checkpoints/last/pretrained_model"
CRITIC_SEGMENT="$WORK/critic_segment/checkpoints/last/pretrained_model"
CRITIC_BINARY="$WORK/critic_binary/checkpoints/last/pretrained_model"
# The critics with their calibrated tau / k (stage 4): what `lerobot-eval --policy.path=...` runs as JITI.
JITI_SEGMENT="$WORK/jiti_segment"
JITI_BINARY="$WORK/jiti_binary"
mkdir -p "$WORK"
