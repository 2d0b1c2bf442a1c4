#!/usr/bin/env bash
# Runs the test suite (installing PoCL first when missing); extra arguments go to `cargo test --release --workspace`.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo test --release --workspace "$@"
