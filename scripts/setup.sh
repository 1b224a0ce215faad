#!/usr/bin/env bash
# Idempotent setup: venv with pinned ROS 2 Jazzy wheels, the three wheel fixes, colcon build.
# Sourced by ./rcas; every failed step stops with a message naming it.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3}"

fail() { echo "setup: FAILED: $*" >&2; exit 1; }
step() { echo "setup: $*" >&2; }

# 1. venv
if [ ! -x "$VENV/bin/python" ]; then
  step "creating venv $VENV"
  "$PY" -m venv "$VENV" || fail "python3 -m venv $VENV (is python3-venv installed?)"
fi
# shellcheck disable=SC1091
. "$VENV/bin/activate"
mkdir -p "$ROOT/log"

# 2. pinned packages (re-run only when requirements.txt changed)
STAMP="$VENV/.rcas-requirements.sha256"
WANT="$(sha256sum "$ROOT/requirements.txt" | cut -d' ' -f1)"
if [ "$(cat "$STAMP" 2>/dev/null || true)" != "$WANT" ]; then
  step "installing pinned packages from requirements.txt"
  python -m pip install -q -r "$ROOT/requirements.txt" || fail "pip install -r requirements.txt"
  echo "$WANT" > "$STAMP"
fi

# 2b. system tools from Debian: tshark (dissects our pcaps, an independent judge of the
#     wire format), iproute2 (network namespaces for the two-tram radio test), chromium
#     (renders the assessment's HTML report headless in its test)
need_apt=()
command -v tshark >/dev/null 2>&1 || need_apt+=(tshark)
command -v ip >/dev/null 2>&1 || need_apt+=(iproute2)
command -v chromium >/dev/null 2>&1 || need_apt+=(chromium)
if [ "${#need_apt[@]}" -gt 0 ]; then
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo -n"
  if [ "$(id -u)" -eq 0 ] || sudo -n true 2>/dev/null; then
    step "installing ${need_apt[*]} from Debian"
    echo "wireshark-common wireshark-common/install-setuid boolean false" | $SUDO debconf-set-selections 2>/dev/null || true
    { $SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}"; } \
      >"$ROOT/log/apt.txt" 2>&1 || fail "apt-get install ${need_apt[*]} (log: log/apt.txt)"
  else
    step "not root and no sudo: ${need_apt[*]} not installed; the tests that need them skip and say so"
  fi
fi

# 3. fix 1: the wheels' prefix on the ament/CMake search paths (scripts/env.sh)
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh"

# 4. fix 2: CMake exports carry the wheel build machine's /opt/python paths
PYINC="$(python -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
NPINC="$(python -c 'import numpy; print(numpy.get_include())')"
BAD_PY='/opt/python/cp311-cp311/include/python3.11'
BAD_NP='/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include'
mapfile -t FILES < <(grep -rlF '/opt/python/' "$VENV/share" --include='*.cmake' 2>/dev/null || true)
if [ "${#FILES[@]}" -gt 0 ]; then
  step "rewriting /opt/python paths in ${#FILES[@]} CMake export files"
  sed -i -e "s#$BAD_NP#$NPINC#g" -e "s#$BAD_PY#$PYINC#g" "${FILES[@]}"
  LEFT="$(grep -rlF '/opt/python/' "$VENV/share" --include='*.cmake' 2>/dev/null || true)"
  [ -z "$LEFT" ] || fail "a /opt/python path is still left in the CMake exports: $LEFT"
fi

# 5. colcon build of the workspace (incremental)
cd "$ROOT"
step "colcon build"
colcon build --event-handlers console_cohesion- summary- >"$ROOT/log/build.txt" 2>&1 \
  || { tail -40 "$ROOT/log/build.txt" >&2 || true; fail "colcon build (full log: log/build.txt)"; }

# 6. the built workspace must import
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh"
python -c 'import rclpy, rcas_msgs.msg' 2>/dev/null || fail "import rclpy / rcas_msgs.msg after build"
step "ready"
