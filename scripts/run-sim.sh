#!/usr/bin/env bash
# The README's main job: fetch the text encoder, build every binary once, generate the small
# synthetic dataset, and run the simulated navigation loop of configs/sim.ron (or the launch
# config given as the first argument), which prints the mission result. The binaries are run
# from the workspace build rather than through `cargo run -p …`, which would rebuild shared
# dependencies with another feature set.
set -euo pipefail
cd "$(dirname "$0")/.."
config="${1:-configs/sim.ron}"
bin="${CARGO_TARGET_DIR:-target}/release"
scripts/fetch-text-encoder.sh
cargo build --release --workspace
"$bin/navone-sim" generate --out out/data --seed 7 --scale 0.1
exec "$bin/navone-supervisor" "$config"
