#!/usr/bin/env bash
# Set up the venv (if needed) and run every test: core, nodes over DDS, recordings, linters.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
source "$here/scripts/env.sh"
cd "$here"
exec python -m pytest -n 2 --timeout=600 -q -p no:cacheprovider "$@" test
