#!/usr/bin/env bash
# Set up the venv (if needed) and run the closed-loop demo; extra arguments go to `demo`.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
source "$here/scripts/env.sh"
cd "$here"
exec demo "$@"
