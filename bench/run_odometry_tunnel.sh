#!/usr/bin/env bash
# Builds lidarcal, installs KISS-ICP in bench/.venv, and runs both on simulated tunnel scans:
# bench/run_odometry_tunnel.sh [--seeds A-B] [--duration S] [--profile P]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
(cd "$here/.." && cargo build --release --quiet)
py="$("$here/setup_venv.sh" | tail -1)"
"$here/.venv/bin/pip" install --quiet -r "$here/requirements-tunnel.txt"
cd "$here/.." && LIDARCAL_BIN="${LIDARCAL_BIN:-$here/../target/release/lidarcal}" "$py" "$here/odometry_tunnel.py" "$@"
