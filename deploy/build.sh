#!/usr/bin/env bash
# Configures and builds one CMake preset (release or debug), after installing what is missing:
# every target, or only the targets named after the preset.
#
#   deploy/build.sh release            # everything: the daemon, tests, benchmarks
#   deploy/build.sh release epsqc      # the daemon and CLI only (what deploy/run.sh needs)
#
# EPSQC_SETUP=daemon installs only the daemon's build packages (deploy/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
preset="${1:-release}"
shift || true
deploy/setup.sh "${EPSQC_SETUP:-all}"
[ -f "build/$preset/build.ninja" ] || cmake --preset "$preset" >/dev/null
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build --preset "$preset" -j2 "${targets[@]}"
