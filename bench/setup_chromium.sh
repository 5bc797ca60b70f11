#!/usr/bin/env bash
# Installs Debian's chromium, the real browser the report's test opens report.html in (headless:
# no console error, no network request, every section there, a screenshot kept). Prints the
# browser's path.
set -euo pipefail
if ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" -ne 0 ]; then
    echo "setup_chromium.sh: needs root to install chromium" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -qq --no-install-recommends chromium >/dev/null 2>&1 ||
    { apt-get update -qq >/dev/null && apt-get install -y -qq --no-install-recommends chromium >/dev/null; }
fi
command -v chromium
