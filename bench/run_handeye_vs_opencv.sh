#!/usr/bin/env bash
# Builds lidarcal, sets up the Python peers, and runs the hand-eye comparison.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
(cd "$here/.." && cargo build --release --quiet)
py="$("$here/setup_venv.sh" | tail -1)"
"$py" "$here/handeye_vs_opencv.py" "$@"
