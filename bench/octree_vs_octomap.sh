#!/usr/bin/env bash
# lidarcal's octree against OctoMap's insertPointCloud on the same real HDL-64E scan
# (../shared/data/mulls_kitti_like, 124,668 points) at 0.1 m with rays to 50 m, both in this
# run: each the median of REPEATS insertions into an empty tree, then the ratio and both
# trees' counts (OctoMap reading lidarcal's .bt).
#   bench/octree_vs_octomap.sh [REPEATS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repeats="${1:-7}"
scan="$here/../../shared/data/mulls_kitti_like/bin_xyzi/000000.bin"
[ -f "$scan" ] || { echo "SKIPPED: $scan absent"; exit 0; }
peer="$("$here/setup_octomap.sh")"
cd "$here/.."
cargo build --release -q -p lidarcal-octree --example octree_bench
out="$(mktemp -d)"
ours="$(./target/release/examples/octree_bench "$scan" 0.1 50 "$repeats" "$out/rays.bin" "$out/ours.bt")"
theirs="$("$peer" insert "$out/rays.bin" 0.1 50 "$repeats" "$out/theirs.bt" 2>/dev/null)"
read_ours="$("$peer" count "$out/ours.bt" 2>/dev/null)"
read_theirs="$("$peer" count "$out/theirs.bt" 2>/dev/null)"
ms_ours="$(echo "$ours" | awk '/first_scan_ms/ {print $2}')"
ms_theirs="$(echo "$theirs" | awk '/first_scan_ms/ {print $2}')"
echo "lidarcal (median of $repeats): $ms_ours ms;  OctoMap insertPointCloud: $ms_theirs ms"
awk -v a="$ms_theirs" -v b="$ms_ours" 'BEGIN { printf "ratio OctoMap / lidarcal: %.1fx\n", a / b }'
echo "lidarcal in memory:      $(echo "$ours" | sed -n 2p)"
echo "OctoMap in memory:       $(echo "$theirs" | sed -n 2p)"
echo "lidarcal's .bt, OctoMap reading it: $read_ours"
echo "OctoMap's .bt, OctoMap reading it:  $read_theirs"
rm -rf "$out"
