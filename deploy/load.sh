#!/usr/bin/env bash
# Load test of the daemon, end to end: build the release preset with the benchmarks (epsqc and
# epsqc_load), start `epsqc serve` on a temporary database (port 0, read from its JSON log),
# create a station token, simulate a station's pulse trace, send the submissions with
# epsqc_load (which samples the daemon's memory), stop the daemon with SIGTERM, check it exited
# 0, and print the figures: the client's (throughput, latency, non-201 answers, RSS) and the
# daemon's own (its per-request "ms" log, SQLite time from /metrics).
#
#   deploy/load.sh [--connections 8] [--requests 10000] [--warmup 100] [--no-build] [--keep]
#                  [--threads N] [any other epsqc_load flag, e.g. --idempotency]
#
# The daemon inherits the environment: GLIBC_TUNABLES=... deploy/load.sh measures it with the
# malloc settings of deploy/epsqc.service.
#
# Exit 0 when every submission got 201 and the daemon stopped cleanly; 1 otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."

connections=8 requests=10000 warmup=100 build=1 keep=0 threads=""
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --connections) connections="$2"; shift 2 ;;
    --requests) requests="$2"; shift 2 ;;
    --warmup) warmup="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --no-build) build=0; shift ;;
    --keep) keep=1; shift ;;
    -h|--help) sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) extra+=("$1"); shift ;;
  esac
done

. deploy/temp_daemon.sh
temp_daemon_name="epsqc load"
[ "$build" = 1 ] && temp_daemon_build "$temp_daemon_name" epsqc_load
load=build/release/tests/bench/epsqc_load
temp_daemon_require "$load"

# The daemon, on a fresh database with the shipped default profile.
serve_args=()
[ -n "$threads" ] && serve_args+=(--threads "$threads")
temp_daemon_start "${serve_args[@]}"

token="$("$bin" token create --db "$tmp/epsqc.db" --role station --name load-station \
  --station L1-EOL-LOAD | tail -n1)"

# A station's trace: the paper's pulse test with station noise, as `epsqc check` would see it.
"$bin" simulate --profile profiles/sp-eps-paper.json --test pulse \
  --channels t,T_in,T_tb,theta_sw --noise T_tb=0.005 --noise theta_sw=0.0005 --seed 1 \
  --out "$tmp/pulse.csv" >/dev/null

echo "epsqc load: daemon pid $pid on port $port, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)${GLIBC_TUNABLES:+, GLIBC_TUNABLES=$GLIBC_TUNABLES}"
load_rc=0
"$load" --port "$port" --token "$token" --trace "$tmp/pulse.csv" --pid "$pid" \
  --connections "$connections" --requests "$requests" --warmup "$warmup" "${extra[@]}" \
  | tee "$tmp/load.out" || load_rc=$?

# The daemon's view, before stopping it: SQLite time per operation from /metrics.
curl -fsS "http://127.0.0.1:$port/metrics" >"$tmp/metrics.txt" || true

temp_daemon_stop

# The daemon's per-request time ("ms": request read to response ready, without the network and
# the wait for a thread) from its JSON log, and where it went.
python3 - "$tmp/serve.log" "$tmp/metrics.txt" "$warmup" <<'EOF'
import json, math, re, sys
log, metrics, warmup = sys.argv[1], sys.argv[2], int(sys.argv[3])
ms = []
for line in open(log):
    try:
        j = json.loads(line)
    except ValueError:
        continue
    if j.get("event") == "request" and j.get("route") == "POST /api/v1/measurements":
        ms.append(j["ms"])
ms = sorted(ms[warmup:])
def pct(q):
    return ms[max(1, math.ceil(q * len(ms))) - 1] if ms else float("nan")
if ms:
    print("  daemon ms/request  p50 %.1f  p90 %.1f  p99 %.1f  max %.1f  mean %.1f  (%d logged)"
          % (pct(.5), pct(.9), pct(.99), ms[-1], sum(ms) / len(ms), len(ms)))
sums, counts = {}, {}
for line in open(metrics):
    m = re.match(r'epsqc_db_duration_seconds_(sum|count)\{operation="([^"]+)"\} (\S+)', line)
    if m:
        (sums if m.group(1) == "sum" else counts)[m.group(2)] = float(m.group(3))
for op in sorted(sums):
    if counts.get(op):
        print("  daemon SQLite      %-20s mean %.2f ms over %d" % (op, 1e3 * sums[op] / counts[op], counts[op]))
EOF

[ "$load_rc" -eq 0 ] || { echo "epsqc load: some submissions did not get 201 (epsqc_load exit $load_rc)" >&2; exit 1; }
