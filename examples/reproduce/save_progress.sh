#!/usr/bin/env bash
# Keep what a long reproduction run has reached in the repository, so a stopped run loses nothing that took hours:
# the base's newest checkpoint (weights, config and normalizer stats, no optimizer state: <= 10 MB), the learning
# curve (JSON, table, plot) and every checkpoint's per-episode evaluation log, gzipped; after stages 3-4, per
# critic: its training diagnostics (the logged lines), its ranking checks (stages 3b, 4b, 4d) and the calibrated,
# self-contained JITI checkpoint (critic + embedded base, ~9 MB; the base is the same file as base/ when both are
# the newest, one blob in git; none over KEEP_CHECKPOINT_MB) with its tau.json, which is all stage 5 needs, and its
# calibration episodes' q sequences (gzipped: tau for other rates); stage 4c's branching data; after stage 5, every
# finished task of every variant (logs gzipped). restore_progress.sh puts it back into a fresh $WORK. Goes to
# examples/reproduce/progress/ (PROGRESS= to change); run it after any stage from 2 on, commit the folder.
# What is not kept: the datasets (stage 1 re-collects them exactly: seeded, resumable) and the optimizer state (a
# run continued from the kept weights starts a fresh optimizer; with $WORK kept, stage 2 resumes exactly).
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
progress="${PROGRESS:-$repo/examples/reproduce/progress}"
# the largest calibrated checkpoint kept in git (MB, the folder without its train_config.json): the 2-head critics
# with their embedded base are ~9 MB; a wider one (e.g. segment_ensemble10, 18 MB) is left out with a notice
KEEP_CHECKPOINT_MB="${KEEP_CHECKPOINT_MB:-10}"
[[ "$KEEP_CHECKPOINT_MB" =~ ^[0-9]+$ ]] || { echo "KEEP_CHECKPOINT_MB must be a whole number of MB (got '$KEEP_CHECKPOINT_MB')" >&2; exit 2; }
mkdir -p "$progress"
last="$(ls -d "$WORK"/base/checkpoints/[0-9]* 2>/dev/null | sort | tail -1 || true)"
if [ -n "$last" ]; then
    rm -rf "$progress/base.partial" && cp -r "$last/pretrained_model" "$progress/base.partial"
    find "$progress/base.partial" -name train_config.json -delete
    # a resumed run's config names the machine's own checkpoint folder as its pretrained_path: not kept
    python -c 'import json, sys; c = json.load(open(sys.argv[1])); c["pretrained_path"] = None
json.dump(c, open(sys.argv[1], "w"), indent=4)' "$progress/base.partial/config.json"
    basename "$last" > "$progress/base.partial/step.txt"
    rm -rf "$progress/base" && mv "$progress/base.partial" "$progress/base"
fi
# the curve logs of this run only (rebuilt, then swapped in: logs of an earlier run's steps do not linger; a
# $WORK without any curve point keeps what was saved before)
rm -rf "$progress/curve_logs.partial" && mkdir -p "$progress/curve_logs.partial"
for log in "$WORK"/curve/*/libero_elegant_episodes.jsonl; do
    [ -f "$log" ] || continue
    step="$(basename "$(dirname "$log")")"
    gzip -9 -n -c "$log" > "$progress/curve_logs.partial/$step.jsonl.gz"
    for file in command.txt eval_info.json; do
        [ -f "$WORK/curve/$step/$file" ] && cp "$WORK/curve/$step/$file" "$progress/curve_logs.partial/$step.$file"
    done
done
if [ -n "$(ls -A "$progress/curve_logs.partial")" ]; then
    rm -rf "$progress/curve_logs" && mv "$progress/curve_logs.partial" "$progress/curve_logs"
else
    rmdir "$progress/curve_logs.partial"
fi
for file in learning_curve.json learning_curve.md learning_curve.png; do
    [ -f "$WORK/$file" ] && cp "$WORK/$file" "$progress/$file"
done
for name in $CRITICS; do
    kept="$progress/critic_$name"
    rm -rf "$kept.partial" && mkdir -p "$kept.partial"
    # a critic trained in this $WORK is kept afresh (nothing of an earlier critic lingers); in a $WORK that
    # restore_progress.sh rebuilt (no training log) what is kept stays, and what $WORK has replaces it
    if [ ! -f "$WORK/critic_$name.log" ] && [ -d "$kept" ]; then
        rmdir "$kept.partial" && cp -r "$kept" "$kept.partial"
    fi
    [ -f "$WORK/critic_$name.log" ] && tr '\r' '\n' < "$WORK/critic_$name.log" | grep -oE 'INFO .*( step:|Critic training data).*' \
        > "$kept.partial/training_log.txt" || true
    for file in "$WORK/rank_$name.json" "$WORK/rank_$name.md" "$WORK/branch_$name.json" "$WORK/branch_$name.md" \
        "$WORK/branch_heldout_$name.json" "$WORK/branch_heldout_$name.md" "$WORK/calibration/$name/tau.json"; do
        [ -f "$file" ] && cp "$file" "$kept.partial/"
    done
    # the calibration episodes' q sequences (what lerobot-jiti-calibrate reads), so tau for another target rate
    # (common.sh's rate_threshold) needs no calibration run after a restore
    calibration_log="$WORK/calibration/$name/jiti_episodes.jsonl"
    [ -f "$calibration_log" ] && gzip -9 -n -c "$calibration_log" > "$kept.partial/calibration_jiti_episodes.jsonl.gz"
    jiti="$(calibrated_checkpoint "$name")"
    if [ -f "$jiti/model.safetensors" ]; then
        size="$(du -sb --exclude=train_config.json "$jiti" | cut -f1)"
        if [ "$size" -le $((KEEP_CHECKPOINT_MB * 1000000)) ]; then
            rm -rf "$kept.partial/jiti" && cp -r "$jiti" "$kept.partial/jiti"
            find "$kept.partial/jiti" -name train_config.json -delete
        else
            echo "jiti_$name is $((size / 1000000)) MB, over KEEP_CHECKPOINT_MB=$KEEP_CHECKPOINT_MB: not kept (its diagnostics" \
                "and tau.json are); stages 3-4 rebuild it from the re-collected data, or raise KEEP_CHECKPOINT_MB" >&2
        fi
    fi
    if [ -n "$(ls -A "$kept.partial")" ]; then  # a $WORK without this critic keeps what was saved before
        rm -rf "$kept" && mv "$kept.partial" "$kept"
    else
        rmdir "$kept.partial"
    fi
done
# stage 4c's branching data (results, tables, critic inputs: ~30 KB a branch; not its logs), as it stands, of
# every folder $WORK/branch_data* (the default BRANCH_DATA_DIR and e.g. a --repeats run's branch_data_r3)
for folder in "$WORK"/branch_data*/; do
    name="$(basename "$folder")"
    ls "$folder"*.json >/dev/null 2>&1 || continue
    rm -rf "$progress/$name.partial" && mkdir -p "$progress/$name.partial"
    for file in "$folder"*.json "$folder"*.md "$folder"*.inputs.safetensors; do  # each kind where there is one
        [ -f "$file" ] && cp "$file" "$progress/$name.partial/"
    done
    rm -rf "${progress:?}/$name" && mv "$progress/$name.partial" "$progress/$name"
done
# stage 5 (and any EVAL_DIR under $WORK named eval*): every task a variant has finished, its eval_info.json,
# command line and gzipped per-episode logs, added to what is kept (a task saved before and missing from $WORK
# stays), so restore_progress.sh lets stage 5 go on at the next task
for task in "$WORK"/eval*/*/tasks/*/; do
    [ -f "$task/eval_info.json" ] || continue
    relative="${task#"$WORK"/}"
    kept="$progress/${relative%/}"
    rm -rf "$kept.partial" && mkdir -p "$kept.partial"
    cp "$task/eval_info.json" "$kept.partial/"
    for record in command.txt run_key.txt; do
        [ -f "$task/$record" ] && cp "$task/$record" "$kept.partial/"
    done
    for log in "$task"*.jsonl; do
        [ -f "$log" ] && gzip -9 -n -c "$log" > "$kept.partial/$(basename "$log").gz"
    done
    rm -rf "$kept" && mv "$kept.partial" "$kept"
done
du -sh "$progress"/*
