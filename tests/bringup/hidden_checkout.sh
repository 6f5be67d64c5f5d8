#!/usr/bin/env bash
# hidden_checkout.sh CHECKOUT INSTALL WORK COMMAND...: run COMMAND with the install space
# INSTALL sourced, from WORK, in a private mount namespace (run it under `unshare -m`) where
# CHECKOUT is an empty file system but for its .venv (the Python the ROS wheels live in, as
# /usr/lib/python3 would be on a table computer): nothing of the checkout's sources, config/
# or models/ can be read, so whatever runs found it in the install space.
set -euo pipefail
checkout=$1; install=$2; work=$3; shift 3
mount --make-rprivate /
mkdir -p "$work/.venv-mount"
mount --bind "$checkout/.venv" "$work/.venv-mount"
mount -t tmpfs -o size=1m tmpfs "$checkout"
mkdir "$checkout/.venv"
mount --bind "$work/.venv-mount" "$checkout/.venv"
cd "$work"
unset FOOSBALL_CONFIG_DIR PYTHONPATH CMAKE_PREFIX_PATH COLCON_PREFIX_PATH
export PATH="$checkout/.venv/bin:/usr/bin:/bin" AMENT_PREFIX_PATH="$checkout/.venv"
set +u
# shellcheck disable=SC1091
. "$install/setup.bash"
set -u
exec "$@"
