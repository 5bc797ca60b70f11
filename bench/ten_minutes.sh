#!/usr/bin/env bash
# The 10-minute run: two simulated VLP-16s at 10 Hz for 600 s (12,000 scans, seed 333, the
# legged tunnel rig of bench/odometry_tunnel.py), calibrated by each binary given, alternated,
# for ROUNDS rounds (default 3); prints the odometry's wall time, the whole run's CPU and peak
# memory per run. The machine's speed drifts: compare medians of alternated runs.
#
#   bash bench/ten_minutes.sh DIR BIN [BIN ...]      (DIR keeps the 7 GB of scans between runs)
set -euo pipefail
dir="$1"; shift
rounds="${ROUNDS:-3}"
mkdir -p "$dir"
if [ ! -f "$dir/scans/truth.json" ]; then
  cat > "$dir/sim.toml" <<'TOML'
seed = 333
duration_s = 600.0
profile = "legged"
world = "tunnel"
speed_mps = 1.0

[[body]]
min_m = [-0.45, -0.22, -0.15]
max_m = [0.45, 0.22, 0.15]

[[lidar]]
name = "lidar_a"
model = "vlp16"
rate_hz = 10.0
translation_m = [0.2, 0.0, 0.75]
rotation_xyzw = [0.0, 0.0, 0.0, 1.0]
range_noise_m = 0.01
dropout = 0.0
max_range_m = 100.0
clock_offset_s = 0.0
motion_distortion = true

[[lidar]]
name = "lidar_b"
model = "vlp16"
rate_hz = 10.0
translation_m = [-0.3, 0.32, 0.75]
rotation_xyzw = [0.0, 0.0, 0.7071067811865476, 0.7071067811865476]
range_noise_m = 0.01
dropout = 0.0
max_range_m = 100.0
clock_offset_s = 0.037
motion_distortion = true
TOML
  "$1" simulate --config "$dir/sim.toml" --out "$dir/scans"
fi
for round in $(seq 1 "$rounds"); do
  for bin in "$@"; do
    rm -rf "$dir/result"
    /usr/bin/time -f "$bin round $round: %U s user, %S s sys, %e s wall, %M KB peak" \
      "$bin" calibrate --lidar lidar_a="$dir/scans/lidar_a" --lidar lidar_b="$dir/scans/lidar_b" \
      --out "$dir/result" 2>&1 | grep -E "side by side in|wall" | tr '\n' ' '
    echo
  done
done
