#!/usr/bin/env bash
# Configures and builds one CMake preset (release, debug or fuzz), after installing what is
# missing: every target, or only the targets named after the preset.
#
#   deploy/build.sh release            # everything: the daemon, tests, benchmarks
#   deploy/build.sh release epsqc      # the daemon and CLI only (what deploy/run.sh needs)
set -euo pipefail
cd "$(dirname "$0")/.."
preset="${1:-release}"
shift || true
deploy/setup.sh
[ -f "build/$preset/build.ninja" ] || cmake --preset "$preset" >/dev/null
targets=()
for t in "$@"; do targets+=(--target "$t"); done
cmake --build --preset "$preset" -j2 "${targets[@]}"
