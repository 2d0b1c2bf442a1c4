#!/usr/bin/env bash
# Computes the Cornell box with a spot light and writes out/cornell/grid.{exr,json}.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo run --release -p lpv-cli -- grid scenes/cornell_spot.json --out out/cornell
echo "demo: wrote $(pwd)/out/cornell/grid.exr and $(pwd)/out/cornell/grid.json"
