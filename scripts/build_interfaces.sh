#!/usr/bin/env bash
# Build the message packages that the ROS 2 wheels on PyPI lack (tf2_msgs, a nav2_msgs subset,
# bond) from their upstream definitions (interfaces/), with the rosidl generators from PyPI,
# and install them into the venv beside the wheels' own message packages. Needs cmake and a
# C/C++ compiler; without them it says so and exits 0 (the controller then refuses paths in
# other frames than odometry's, and has no follow_path action).
# Never used on a ROS install: there the system packages are found first.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${MPC_FOLLOWER_VENV:-$here/.venv}"
py="$venv/bin/python"
if ! command -v cmake >/dev/null 2>&1 || ! command -v c++ >/dev/null 2>&1; then
  echo "[setup] no cmake or C++ compiler: tf2_msgs, nav2_msgs, bond not built (paths must be" \
       "in odometry's frame, no follow_path action)"
  exit 0
fi
echo "[setup] installing the rosidl generators and ament_cmake (requirements-build.txt)"
"$py" -m pip install -q -r "$here/requirements-build.txt" 2> >(grep -v "is ignored" >&2)
# The wheels' CMake exports name the include directories of the machine they were built on.
py_include="$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_include="$("$py" -c 'import numpy; print(numpy.get_include())')"
{ grep -rlE '/opt/python/cp311-cp311/(include|lib/python3.11/site-packages/numpy)' \
    "$venv/share" --include='*.cmake' 2>/dev/null || true; } | while read -r f; do
  sed -i -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_include#g" \
         -e "s#/opt/python/cp311-cp311/include/python3.11#$py_include#g" "$f"
done
build="$(mktemp -d "${TMPDIR:-/tmp}/mpc_follower_interfaces.XXXXXX")"
trap 'rm -rf "$build"' EXIT
for pkg in "$here"/interfaces/*/; do
  name="$(basename "$pkg")"
  echo "[setup] building $name from interfaces/$name (rosidl, cmake; about 10 s)"
  PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" \
    cmake -S "$pkg" -B "$build/$name" -DCMAKE_INSTALL_PREFIX="$venv" \
      -DPython3_EXECUTABLE="$py" -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release \
      > "$build/$name.log" 2>&1 \
    && cmake --build "$build/$name" -j 2 >> "$build/$name.log" 2>&1 \
    && cmake --install "$build/$name" >> "$build/$name.log" 2>&1 \
    || { tail -40 "$build/$name.log"; echo "[setup] building $name failed"; exit 1; }
done
