#!/usr/bin/env bash
# The main job, from a fresh Debian 12 machine: set up, build, and run.
# For now (until the daemon exists) this is the demo: simulate both tests of the default
# profile, with and without the worm-gear friction, and say where the traces went.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/build.sh release
out="var/demo"
mkdir -p "$out"
for test in pulse chirp; do
  build/release/epsqc simulate --profile profiles/sp-eps-paper.json --test "$test" \
    --out "$out/$test.csv" --stats
  build/release/epsqc simulate --profile profiles/sp-eps-paper.json --test "$test" \
    --without lugre_worm --out "$out/$test-frictionless.csv"
done
echo "epsqc demo: benchmark responses of profile sp-eps-paper written to:"
for f in "$out"/*.csv; do echo "  $(pwd)/$f"; done
