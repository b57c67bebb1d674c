# Sourced by the scripts: the venv on PATH, and DDS kept on this machine.
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${MPC_FOLLOWER_VENV:-$here/.venv}"
export PATH="$venv/bin:$PATH"
export VIRTUAL_ENV="$venv"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export MPLBACKEND=Agg
