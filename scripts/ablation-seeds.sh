#!/usr/bin/env bash
# Table 3's layer connections ranked with seeds: Standard, ArFull and ArFullSq (the tiny
# config), each trained with seeds 0, 1 and 2 on the equal budget of
# configs/train/ablation-seeds.ron (one epoch), then evaluated on all of val_unseen; prints
# each variant's mean and spread of SR. Runs JOBS trainings at a time (default 2), one
# thread each; a run already evaluated is kept.
# Usage: scripts/ablation-seeds.sh DATA OUT   (OUT/<variant>-s<seed>/{last.safetensors,val_unseen.json})
set -euo pipefail
cd "$(dirname "$0")/.."
data="${1:?usage: scripts/ablation-seeds.sh DATA OUT}"
out="${2:?usage: scripts/ablation-seeds.sh DATA OUT}"
export BIN="${CARGO_TARGET_DIR:-target}/release/navone-planner" DATA="$data" OUT="$out"
export RAYON_NUM_THREADS=1
one() {
    local name="$1" seed="$2" model="configs/model/tiny-$1.ron"
    [ "$name" = arfullsq ] && model="configs/model/tiny.ron"
    local run="$OUT/$name-s$seed"
    [ -f "$run/val_unseen.json" ] && return 0
    local resume=()
    [ -f "$run/optimiser.safetensors" ] && resume=(--resume)
    "$BIN" train --config configs/train/ablation-seeds.ron --model "$model" --seed "$seed" \
        --data "$DATA" --out "$run" "${resume[@]}" > "$run.log" 2>&1
    "$BIN" eval --planner navone --checkpoint "$run/last.safetensors" --data "$DATA" \
        --split val_unseen --cost paper --out "$run/val_unseen.json" >> "$run.log" 2>&1
}
export -f one
mkdir -p "$out"
for name in standard arfull arfullsq; do for seed in 0 1 2; do echo "$name $seed"; done; done |
    xargs -P "${JOBS:-2}" -L 1 bash -c 'one "$0" "$1"'
python3 - "$out" <<'PY'
import json, statistics, sys
out = sys.argv[1]
print(f"{'variant':<10} {'SR % by seed 0 / 1 / 2':<26} {'mean':>6} {'spread':>7}")
for name in ["standard", "arfull", "arfullsq"]:
    srs = [100 * json.load(open(f"{out}/{name}-s{s}/val_unseen.json"))["summary"]["sr"] for s in range(3)]
    seeds = " / ".join(f"{v:.1f}" for v in srs)
    print(f"{name:<10} {seeds:<26} {statistics.mean(srs):>6.1f} {statistics.stdev(srs):>7.1f}")
PY
