#!/usr/bin/env bash
# The inverse of save_progress.sh: rebuild in $WORK what examples/reproduce/progress/ keeps, so a run on a fresh
# machine (or after $WORK was lost) goes on from where the committed one stopped instead of from stage 1: the base's
# kept checkpoint as base/checkpoints/<step>/ (and last), the curve's per-episode logs (stage 2b then skips those
# steps), each critic's calibrated JITI checkpoint, tau.json, calibration q sequences and ranking checks (stage 5
# needs nothing else), stage 4c's branching data (stage 4c goes on after its trunks), and every stage-5 task already
# evaluated (eval*/<variant>/tasks/<id>/: stage 5 skips it). Only what $WORK lacks is written; nothing there is
# replaced. Not restorable: the datasets (stage 1 re-collects them from their seeds) and the optimizer state (stage
# 2 continued from the kept weights starts a fresh optimizer).
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
progress="${PROGRESS:-$repo/examples/reproduce/progress}"
[ -d "$progress" ] || { echo "no progress folder at $progress: nothing to restore (set PROGRESS=)" >&2; exit 1; }

# copy_missing SRC DST: SRC to DST through a partial folder, unless DST exists.
copy_missing() {
    [ -e "$2" ] && return 0
    mkdir -p "$(dirname "$2")"
    rm -rf "$2.partial" && cp -r "$1" "$2.partial" && mv "$2.partial" "$2"
    echo "restored $2"
}

if [ -f "$progress/base/step.txt" ] && ! ls -d "$WORK"/base/checkpoints/[0-9]* >/dev/null 2>&1; then
    step="$(cat "$progress/base/step.txt")"
    copy_missing "$progress/base" "$WORK/base/checkpoints/$step/pretrained_model"
    rm -f "$WORK/base/checkpoints/$step/pretrained_model/step.txt"
    ln -sfn "$step" "$WORK/base/checkpoints/last"
fi
for file in learning_curve.json learning_curve.md learning_curve.png; do
    [ -f "$progress/$file" ] && [ ! -f "$WORK/$file" ] && cp "$progress/$file" "$WORK/$file"
done
for log in "$progress"/curve_logs/*.jsonl.gz; do
    [ -f "$log" ] || continue
    step="$(basename "$log" .jsonl.gz)"
    out="$WORK/curve/$step"
    [ -e "$out" ] && continue
    mkdir -p "$out.partial"
    gunzip -c "$log" > "$out.partial/libero_elegant_episodes.jsonl"
    [ -f "$progress/curve_logs/$step.command.txt" ] && cp "$progress/curve_logs/$step.command.txt" "$out.partial/command.txt"
    [ -f "$progress/curve_logs/$step.eval_info.json" ] && cp "$progress/curve_logs/$step.eval_info.json" "$out.partial/eval_info.json"
    mv "$out.partial" "$out"
    echo "restored $out"
done
for kept in "$progress"/critic_*; do
    [ -d "$kept" ] || continue
    name="${kept##*/critic_}"
    [ -d "$kept/jiti" ] && copy_missing "$kept/jiti" "$(calibrated_checkpoint "$name")"
    [ -f "$kept/tau.json" ] && [ ! -f "$WORK/calibration/$name/tau.json" ] &&
        mkdir -p "$WORK/calibration/$name" && cp "$kept/tau.json" "$WORK/calibration/$name/tau.json"
    [ -f "$kept/calibration_jiti_episodes.jsonl.gz" ] && [ ! -f "$WORK/calibration/$name/jiti_episodes.jsonl" ] &&
        mkdir -p "$WORK/calibration/$name" && gunzip -c "$kept/calibration_jiti_episodes.jsonl.gz" \
        > "$WORK/calibration/$name/jiti_episodes.jsonl.partial" &&
        mv "$WORK/calibration/$name/jiti_episodes.jsonl.partial" "$WORK/calibration/$name/jiti_episodes.jsonl"
    for file in "$kept/rank_$name.json" "$kept/rank_$name.md" "$kept/branch_$name.json" "$kept/branch_$name.md" \
        "$kept/branch_heldout_$name.json" "$kept/branch_heldout_$name.md"; do
        [ -f "$file" ] && [ ! -f "$WORK/$(basename "$file")" ] && cp "$file" "$WORK/"
    done
done
# stage 4c's branching data of every kept folder branch_data*, file by file (a run there goes on after the
# trunks they hold)
for file in "$progress"/branch_data*/*; do
    [ -f "$file" ] || continue
    folder="$(basename "$(dirname "$file")")"
    out="$WORK/$folder/$(basename "$file")"
    [ -e "$out" ] && continue
    mkdir -p "$WORK/$folder" && cp "$file" "$out.partial" && mv "$out.partial" "$out"
    echo "restored $out"
done
# stage-5 tasks: progress/<eval dir>/<variant>/tasks/<id>/ with eval_info.json and gzipped logs
for task in "$progress"/eval*/*/tasks/*/; do
    [ -f "$task/eval_info.json" ] || continue
    relative="${task#"$progress"/}"
    out="$WORK/${relative%/}"
    [ -e "$out" ] && continue
    mkdir -p "$out.partial"
    for file in "$task"*; do
        case "$file" in
            *.gz) gunzip -c "$file" > "$out.partial/$(basename "$file" .gz)" ;;
            *) cp "$file" "$out.partial/" ;;
        esac
    done
    mv "$out.partial" "$out"
    echo "restored $out"
done
