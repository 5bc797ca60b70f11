#!/usr/bin/env bash
# Builds lidarcal, installs rosbags in bench/.venv-bag, runs the bag decoding comparison.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
(cd "$here/.." && cargo build --release --quiet)
py="$("$here/setup_bag_peer.sh" | tail -1)"
OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 "$py" "$here/bag_bench.py" "$@"
