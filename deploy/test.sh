#!/usr/bin/env bash
# The whole test suite, from a fresh Debian 12 machine: set up, build the release and the
# sanitizer (ASan + UBSan) builds, and run every test in both.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/build.sh release
deploy/build.sh debug
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
status=0
for preset in release debug; do
  echo "== ctest ($preset)"
  ctest --preset "$preset" --timeout 600 || status=1
done
exit $status
