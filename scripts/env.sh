# Source this file (bash) to use the built workspace. It is the one place that keeps DDS on this
# machine: every demo, test and CI run goes through it.
#   ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST  discovery never leaves loopback
#   ROS_DOMAIN_ID                             per run (override with FOOSBALL_DOMAIN_ID), so
#                                             parallel runs on one machine never cross-talk
# tests/conftest.py additionally gives each multi-process test a domain of its own.
_foosball_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_STATIC_PEERS=""
export ROS_DOMAIN_ID="${FOOSBALL_DOMAIN_ID:-$(( ($$ % 100) + 1 ))}"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
# Always this checkout's config/ (a value inherited from another checkout would mislead).
export FOOSBALL_CONFIG_DIR="$_foosball_root/config"
export PYTHONUNBUFFERED=1

export VIRTUAL_ENV="$_foosball_root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# colcon's setup scripts reference unset variables; relax nounset while sourcing them.
case $- in *u*) _foosball_nounset=1; set +u ;; *) _foosball_nounset=0 ;; esac
# shellcheck disable=SC1091
. "$_foosball_root/install/setup.bash"
[ "$_foosball_nounset" = 1 ] && set -u
# The `foosball` command (installed where `ros2 run foosball_bringup foosball` would look).
export PATH="$_foosball_root/install/foosball_bringup/lib/foosball_bringup:$PATH"
unset _foosball_root _foosball_nounset
