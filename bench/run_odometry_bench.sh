#!/usr/bin/env bash
# Builds lidarcal, installs KISS-ICP, small_gicp and Open3D in bench/.venv, runs the comparison.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
(cd "$here/.." && cargo build --release --quiet)
py="$("$here/setup_venv.sh" | tail -1)"
"$here/.venv/bin/pip" install --quiet -r "$here/requirements-odometry.txt"
cd "$here" && OMP_NUM_THREADS=2 "$py" "$here/odometry_bench.py" "$@"
