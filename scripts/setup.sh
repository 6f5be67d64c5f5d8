#!/usr/bin/env bash
# Set up the workspace from nothing but the package registries, idempotently:
#   1. .venv with every package of requirements.lock (re-installed only when the lock changes);
#   2. the ROS wheels' CMake export files pointed at this venv's include directories;
#   3. `colcon build` of src/ into build/ and install/.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv="$root/.venv"
python="${PYTHON:-python3}"

log() { printf '\033[1;34m[setup]\033[0m %s\n' "$*"; }

# One set-up at a time per checkout (parallel `make` calls would collide in build/).
mkdir -p build
exec 9>build/.setup.lock
flock 9

if [ ! -x "$venv/bin/python" ]; then
  log "creating virtual environment in .venv"
  "$python" -m venv "$venv"
fi

lock_hash="$(sha256sum requirements.lock | cut -c1-16)"
stamp="$venv/.installed-$lock_hash"
if [ ! -f "$stamp" ]; then
  log "installing pinned packages from requirements.lock"
  # (This machine's pip configuration names index folders that may not exist; pip warns about
  # each package it looks up there. Those warnings are filtered, every other message stays.)
  quiet_pip() {
    "$venv/bin/python" -m pip "$@" 2> >(grep -v 'is ignored: it is neither a file nor a directory' >&2)
  }
  quiet_pip install --quiet --upgrade pip
  quiet_pip install --quiet -r requirements.lock
  rm -f "$venv"/.installed-*
  touch "$stamp"
fi

# The ROS wheels were built in a manylinux container; their CMake exports name its Python and
# numpy include directories. Rewrite them to this venv's so CMake's generate step succeeds.
py_include="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_include="$("$venv/bin/python" -c 'import numpy; print(numpy.get_include())')"
mapfile -t stale < <(grep -rl --include='*.cmake' '/opt/python/cp311-cp311' "$venv/share" || true)
if [ "${#stale[@]}" -gt 0 ]; then
  log "pointing ${#stale[@]} CMake export files at this venv's include directories"
  sed -i \
    -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_include#g" \
    -e "s#/opt/python/cp311-cp311/include/python3.11#$py_include#g" \
    "${stale[@]}"
fi

# colcon and CMake find ament_cmake and the rosidl generators under the venv prefix.
export PATH="$venv/bin:$PATH"
export VIRTUAL_ENV="$venv"
export CMAKE_PREFIX_PATH="$venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"

log "colcon build (log: build/colcon.log)"
mkdir -p build
if ! "$venv/bin/colcon" --log-base build/log build \
    --base-paths src \
    --build-base build \
    --install-base install \
    --event-handlers console_direct- console_cohesion- console_stderr- status- summary- \
    --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF \
    > build/colcon.log 2>&1; then
  tail -n 60 build/colcon.log
  log "colcon build failed; the full log is build/colcon.log and build/log/latest_build/"
  exit 1
fi
log "done"
