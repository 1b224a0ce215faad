#!/usr/bin/env bash
# All tests: every package's tests under colcon test, then the system tests in test/.
# Expects the environment of scripts/env.sh (./rcas test sets it up).
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
# shellcheck disable=SC1091
. "$ROOT/scripts/env.sh"

echo "== colcon test (package tests) =="
# Sequential: node tests use real DDS; one package at a time keeps graphs apart.
colcon test --executor sequential --return-code-on-test-failure \
  --event-handlers console_direct+ --pytest-args -p no:cacheprovider -rs
rc_test=$?
colcon test-result --all --verbose
rc_result=$?

echo "== pytest test/ (system tests: the full graph on the field-test bags) =="
python -m pytest -p no:cacheprovider -rs test
rc_system=$?

echo "== summary: colcon test rc=$rc_test, colcon test-result rc=$rc_result, system tests rc=$rc_system =="
[ "$rc_test" -eq 0 ] && [ "$rc_result" -eq 0 ] && [ "$rc_system" -eq 0 ]
