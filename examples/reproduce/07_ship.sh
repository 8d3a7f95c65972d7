#!/usr/bin/env bash
# Stage 7: the README's embedded default: the calibrated segment-reward JITI checkpoint of stage 4 (critic +
# embedded diffusion base + tau / k), copied into examples/checkpoints/jiti_libero_elegant without the
# training-only files (optimizer state lives elsewhere; train_config.json names this machine's paths), its model
# card (README.md) written with stage 6's figures (RESULTS, default examples/reproduce/results.json: the run whose
# checkpoint this is).
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"
target="${SHIP_TO:-$repo/examples/checkpoints/jiti_libero_elegant}"
rm -rf "$target.partial" && mkdir -p "$(dirname "$target")"
cp -r "$JITI_SEGMENT" "$target.partial"
find "$target.partial" -name train_config.json -delete
lerobot-jiti-report card --policy.path="$target.partial" --results="${RESULTS:-$repo/examples/reproduce/results.json}"
rm -rf "$target" && mv "$target.partial" "$target"
du -sh "$target"
