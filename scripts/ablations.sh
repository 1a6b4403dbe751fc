#!/usr/bin/env bash
# The ablations of the paper's Tables 3 and 7 on the tiny config: Standard, ArFull and
# ArFullSq attention, and RGB-only / semantics-only inputs, each trained with the equal
# budget of configs/train/ablation.ron and evaluated on val_seen and val_unseen.
# Usage: scripts/ablations.sh DATA OUT   (OUT/<name>/{best.safetensors,val_seen.json,val_unseen.json})
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:?usage: scripts/ablations.sh DATA OUT}"
out="${2:?usage: scripts/ablations.sh DATA OUT}"
bin="${CARGO_TARGET_DIR:-target}/release/navone-planner"
for name in standard arfull arfullsq rgb sem; do
    model="configs/model/tiny-$name.ron"
    [ "$name" = arfullsq ] && model="configs/model/tiny.ron"
    run="$out/$name"
    resume=()
    [ -f "$run/optimiser.safetensors" ] && resume=(--resume)
    "$bin" train --config configs/train/ablation.ron --model "$model" --data "$data" --out "$run" "${resume[@]}"
    for split in val_seen val_unseen; do
        "$bin" eval --planner navone --checkpoint "$run/last.safetensors" --data "$data" \
            --split "$split" --cost paper --out "$run/$split.json"
    done
done
