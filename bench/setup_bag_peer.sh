#!/usr/bin/env bash
# Creates bench/.venv-bag with the independent bag implementation the interoperability test
# and the decode benchmark compare against (rosbags, from PyPI). Prints its python.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
if [ ! -x "$here/.venv-bag/bin/python" ]; then
  python3 -m venv "$here/.venv-bag"
fi
if ! "$here/.venv-bag/bin/python" -c "import rosbags, numpy" 2>/dev/null; then
  "$here/.venv-bag/bin/pip" install --quiet --disable-pip-version-check -r "$here/requirements-bag.txt"
fi
echo "$here/.venv-bag/bin/python"
