#!/usr/bin/env bash
# Set up the workspace from nothing but the package registries, idempotently:
#   1. .venv with every package of requirements.lock (re-installed only when the lock changes);
#   2. the ROS wheels' CMake export files pointed at this venv's include directories;
#   3. `colcon build` of src/ into build/ and install/;
#   4. the firmware's Debian packages (cross compiler, C library, simavr; apt-get, as root) and
#      `make -C firmware` + `make -C firmware sim` (the ELF and its simulator harness).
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

# The firmware (firmware/README.md): gcc-avr and avr-libc cross-compile it, simavr with
# libsimavr runs it in tests/firmware/. Installed only when a tool or header is missing;
# without root or apt the firmware tests skip (outside CI) and set-up goes on.
firmware_packages=(gcc-avr avr-libc simavr libsimavr-dev libelf-dev pkg-config)
firmware_tools_present() {
  command -v avr-gcc >/dev/null && command -v simavr >/dev/null \
    && command -v pkg-config >/dev/null && [ -f /usr/lib/avr/include/avr/io.h ] \
    && [ -f /usr/include/simavr/sim_avr.h ] && [ -f /usr/include/libelf.h ]
}
if ! firmware_tools_present; then
  apt_install() { DEBIAN_FRONTEND=noninteractive apt-get install -y -q "${firmware_packages[@]}"; }
  if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null \
      && { apt_install || { apt-get update -q && apt_install; }; } >build/apt.log 2>&1; then
    log "installed ${firmware_packages[*]}"
  else
    log "warning: could not install ${firmware_packages[*]} (needs root and apt-get;" \
        "build/apt.log): the firmware is not built and its tests skip"
  fi
fi
if firmware_tools_present && [ -f firmware/Makefile ]; then
  log "make -C firmware, make -C firmware sim (log: build/firmware.log)"
  if ! { make -C firmware PYTHON="$venv/bin/python" && make -C firmware sim PYTHON="$venv/bin/python"; } \
      > build/firmware.log 2>&1; then
    tail -n 40 build/firmware.log
    log "the firmware build failed; the full log is build/firmware.log"
    # Fatal in CI (its tests would test an old build or none); elsewhere the rest still works.
    if [ "${CI:-}" = true ]; then exit 1; fi
  fi
fi
log "done"
