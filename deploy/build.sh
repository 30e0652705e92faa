#!/usr/bin/env bash
# Configures and builds one CMake preset (release or debug), after installing what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
preset="${1:-release}"
deploy/setup.sh
[ -f "build/$preset/build.ninja" ] || cmake --preset "$preset" >/dev/null
cmake --build --preset "$preset" -j2
