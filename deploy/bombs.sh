#!/usr/bin/env bash
# The hostile-request benchmark, end to end: build the release preset's epsqc and epsqc_bombs,
# start `epsqc serve` on a temporary database (port 0, read from its JSON log), create a station
# token (bound to L1-EOL-03) and an engineer token, send the worst request of each class with
# epsqc_bombs (answer time, /healthz meanwhile, the daemon's peak RSS), stop the daemon with
# SIGTERM and check it exited 0. A benchmark: figures, not assertions (tests/e2e/hostile_test.cpp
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

. deploy/temp_daemon.sh
temp_daemon_name="epsqc bombs"
[ "$build" = 1 ] && temp_daemon_build "$temp_daemon_name" epsqc_bombs
bombs=build/release/tests/bench/epsqc_bombs
temp_daemon_require "$bombs"

# Any measured_at is accepted (the traces carry a fixed one).
temp_daemon_start --measured-at-past-hours 87840 "${serve_extra[@]}"

station="$("$bin" token create --db "$tmp/epsqc.db" --role station --name bomb-station \
  --station L1-EOL-03 | tail -n1)"
engineer="$("$bin" token create --db "$tmp/epsqc.db" --role engineer --name bomb-engineer | tail -n1)"

echo "epsqc bombs: daemon pid $pid on port $port, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)"
bombs_rc=0
"$bombs" --port "$port" --station-token "$station" --engineer-token "$engineer" --pid "$pid" \
  --repeat "$repeat" || bombs_rc=$?

temp_daemon_stop
[ "$bombs_rc" -eq 0 ] || { echo "epsqc bombs: /healthz did not answer after a class" >&2; exit 1; }
