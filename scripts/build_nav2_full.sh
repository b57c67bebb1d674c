#!/usr/bin/env bash
# Build the full nav2_msgs of Nav2 Jazzy (navigation2 tag 1.3.13: its 51 msg/srv/action) and
# the part of geographic_msgs it uses, from the definitions vendored unchanged in
# test/third_party/, into a cache outside the checkout, keyed by the pinned commit and the
# Python version:
#   ${MPC_FOLLOWER_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/mpc_follower}/nav2_msgs-full-<commit>-py<X.Y>
# Only test/test_simple_commander.py uses it (nav2_simple_commander's robot_navigator.py
# imports about twenty nav2_msgs types); the controller uses the two-interface subset that
# scripts/setup.sh builds into the venv. About 10 CPU-minutes; a no-op when the cache is
# complete. Run scripts/setup.sh first (it installs the rosidl generators). Built without
# optimisation (no CMAKE_BUILD_TYPE, so -O0): only one test uses it, -O3 would add compile time.
#   bash scripts/build_nav2_full.sh              # build (make -j${JOBS:-2})
#   bash scripts/build_nav2_full.sh --prefix     # print the cache's path only
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${MPC_FOLLOWER_VENV:-$here/.venv}"
py="$venv/bin/python"
src="$here/test/third_party"
commit="$(cat "$src/nav2_msgs/COMMIT")"
pyver="$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')"
prefix="${MPC_FOLLOWER_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/mpc_follower}"
prefix="$prefix/nav2_msgs-full-${commit:0:12}-py$pyver"
if [ "${1:-}" = "--prefix" ]; then
  echo "$prefix"
  exit 0
fi
if [ -f "$prefix/.complete" ]; then
  echo "[nav2-full] already built: $prefix"
  exit 0
fi
if [ ! -d "$venv/share/rosidl_default_generators" ]; then
  echo "[nav2-full] no rosidl generators in $venv: run scripts/setup.sh first" >&2
  exit 1
fi
mkdir -p "$(dirname "$prefix")"
exec 9> "$prefix.lock"
flock 9                      # one build at a time; a second one waits, then finds it built
if [ -f "$prefix/.complete" ]; then
  echo "[nav2-full] already built: $prefix"
  exit 0
fi
rm -rf "$prefix"
build="$(mktemp -d "${TMPDIR:-/tmp}/mpc_follower_nav2_full.XXXXXX")"
trap 'rm -rf "$build"' EXIT
start=$SECONDS
for name in geographic_msgs nav2_msgs; do
  echo "[nav2-full] building $name from test/third_party/$name into $prefix" \
    "(nav2_msgs: about 10 CPU-minutes)"
  PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$prefix:$venv" CMAKE_PREFIX_PATH="$prefix:$venv" \
    cmake -S "$src/$name" -B "$build/$name" -DCMAKE_INSTALL_PREFIX="$prefix" \
      -DPython3_EXECUTABLE="$py" -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE= \
      > "$build/$name.log" 2>&1 \
    && cmake --build "$build/$name" -j "${JOBS:-2}" >> "$build/$name.log" 2>&1 \
    && cmake --install "$build/$name" >> "$build/$name.log" 2>&1 \
    || { tail -40 "$build/$name.log"; echo "[nav2-full] building $name failed" >&2; exit 1; }
done
echo "$commit" > "$prefix/.complete"
echo "[nav2-full] done in $((SECONDS - start)) s: $(du -sh "$prefix" | cut -f1) in $prefix"
