#!/usr/bin/env bash
# The hostile-request benchmark, end to end: build the release preset's epsqc and epsqc_bombs,
# start `epsqc serve` on a temporary database (port 0, read from its JSON log), create a station
# token (bound to L1-EOL-03) and an engineer token, send the worst request of each class with
# epsqc_bombs (answer time, /healthz meanwhile, the daemon's peak RSS), stop the daemon with
# SIGTERM and check it exited 0. A benchmark: figures, not assertions (tests/hostile_test.cpp
# asserts the answers).
#
#   deploy/bombs.sh [--repeat 3] [--no-build] [--keep] [any other epsqc serve flag]
#
# Exit 0 when the daemon answered /healthz after every class and stopped cleanly; 1 otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."

repeat=3 build=1 keep=0
serve_extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --repeat) repeat="$2"; shift 2 ;;
    --no-build) build=0; shift ;;
    --keep) keep=1; shift ;;
    -h|--help) sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) serve_extra+=("$1"); shift ;;
  esac
done

if [ "$build" = 1 ]; then
  deploy/build.sh release
  if grep -q '^EPSQC_BUILD_BENCHMARKS:BOOL=OFF' build/release/CMakeCache.txt; then
    cmake --preset release -DEPSQC_BUILD_BENCHMARKS=ON >/dev/null
  fi
  cmake --build --preset release -j2 --target epsqc epsqc_bombs
fi
bin=build/release/epsqc
bombs=build/release/tests/bench/epsqc_bombs
for f in "$bin" "$bombs"; do
  [ -x "$f" ] || { echo "epsqc bombs: $f is missing (run without --no-build)" >&2; exit 1; }
done

tmp="$(mktemp -d /tmp/epsqc-bombs.XXXXXX)"
pid=""
cleanup() {
  if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then kill -TERM "$pid" 2>/dev/null || true; fi
  if [ "$keep" = 1 ]; then echo "epsqc bombs: kept $tmp" >&2; else rm -rf "$tmp"; fi
}
trap cleanup EXIT

# Any measured_at is accepted (the traces carry a fixed one).
"$bin" serve --db "$tmp/epsqc.db" --listen 127.0.0.1:0 --measured-at-past-hours 87840 \
  "${serve_extra[@]}" >"$tmp/serve.log" 2>"$tmp/serve.err" &
pid=$!
port=""
for _ in $(seq 1 300); do
  port="$(grep -m1 '"event":"listening"' "$tmp/serve.log" 2>/dev/null |
          grep -o '"port":[0-9]*' | cut -d: -f2 || true)"
  [ -n "$port" ] && break
  kill -0 "$pid" 2>/dev/null || { echo "epsqc bombs: the daemon died:" >&2; cat "$tmp/serve.err" >&2; exit 1; }
  sleep 0.1
done
[ -n "$port" ] || { echo "epsqc bombs: the daemon logged no port in 30 s" >&2; exit 1; }

station="$("$bin" token create --db "$tmp/epsqc.db" --role station --name bomb-station \
  --station L1-EOL-03 | tail -n1)"
engineer="$("$bin" token create --db "$tmp/epsqc.db" --role engineer --name bomb-engineer | tail -n1)"

echo "epsqc bombs: daemon pid $pid on port $port, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
bombs_rc=0
"$bombs" --port "$port" --station-token "$station" --engineer-token "$engineer" --pid "$pid" \
  --repeat "$repeat" || bombs_rc=$?

kill -TERM "$pid"
serve_rc=0
wait "$pid" || serve_rc=$?
pid=""
if [ "$serve_rc" -ne 0 ]; then
  echo "epsqc bombs: the daemon exited $serve_rc after SIGTERM (expected 0)" >&2
  tail -n 5 "$tmp/serve.err" >&2 || true
  exit 1
fi
echo "  daemon stop        SIGTERM -> exit 0"
[ "$bombs_rc" -eq 0 ] || { echo "epsqc bombs: /healthz did not answer after a class" >&2; exit 1; }
