#!/usr/bin/env bash
# Installs OctoMap itself (Debian's octomap-tools and liboctomap-dev) and builds bench/octomap_peer,
# a small C++ program over OctoMap's own library: it inserts scans with OctoMap's insertPointCloud
# (timed), writes OctoMap's .bt, and reads a .bt back to count its leaves. The octree tests and the
# octree benchmark compare lidarcal against it. Prints the peer's path.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
if [ ! -f /usr/include/octomap/octomap.h ] || ! command -v graph2tree >/dev/null 2>&1; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup_octomap.sh: needs root to install octomap-tools and liboctomap-dev" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -qq octomap-tools liboctomap-dev >/dev/null 2>&1 ||
    { apt-get update -qq >/dev/null && apt-get install -y -qq octomap-tools liboctomap-dev >/dev/null; }
fi
out="$here/.octomap/octomap_peer"
if [ ! -x "$out" ] || [ "$here/octomap_peer.cpp" -nt "$out" ]; then
  mkdir -p "$here/.octomap"
  g++ -O2 -std=c++17 -o "$out" "$here/octomap_peer.cpp" -loctomap -loctomath
fi
echo "$out"
