# Sourced: the environment of the built workspace (venv, ament/CMake prefixes, install/).
RCAS_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
. "$RCAS_ROOT/.venv/bin/activate"
# Fix 1 of the wheel notes: the wheels' prefix on the ament/CMake search paths.
case ":${AMENT_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *) export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;; esac
case ":${CMAKE_PREFIX_PATH:-}:" in *":$VIRTUAL_ENV:"*) ;; *) export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}" ;; esac
if [ -f "$RCAS_ROOT/install/setup.bash" ]; then
  _rcas_nounset=0; case $- in *u*) _rcas_nounset=1; set +u ;; esac
  # shellcheck disable=SC1091
  . "$RCAS_ROOT/install/setup.bash"
  [ "$_rcas_nounset" = 1 ] && set -u
fi
# Keep test and replay traffic on this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# Third-party data lives beside the project, never inside it.
export RCAS_SHARED_DATA="${RCAS_SHARED_DATA:-$(cd "$RCAS_ROOT/.." && pwd)/shared/data}"
