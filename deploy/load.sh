#!/usr/bin/env bash
# Load test of the daemon, end to end: build the release preset with the benchmarks (epsqc and
# epsqc_load), start `epsqc serve` on a temporary database (port 0, read from its JSON log),
# create a station token, simulate a station's pulse trace, send the submissions with
# epsqc_load (which samples the daemon's memory), stop the daemon with SIGTERM, check it exited
# 0, and print the figures: the client's (throughput, latency, non-201 answers, RSS) and the
# daemon's own (its per-request "ms" log, database time from /metrics).
#
#   deploy/load.sh [--connections 8] [--requests 10000] [--warmup 100] [--no-build] [--keep]
#                  [--threads N] [--db sqlite|postgresql|postgresql://...] [--daemons N]
#                  [--haproxy] [any other epsqc_load flag, e.g. --idempotency]
#
#   --db sqlite      a fresh SQLite file (the default)
#   --db postgresql  a temporary PostgreSQL 15 (Debian's postgresql), started and removed here
#                    with the test harness (epsqc_test_postgres_ctl; fsync on), database epsqc
#   --db postgresql://USER@HOST/DB   that server's database (created and migrated if empty;
#                    each run adds a station token and its submissions, serials unique per run)
#   --daemons N      N daemons on that PostgreSQL database behind haproxy (implies --haproxy)
#   --haproxy        the submissions go through haproxy, configured by deploy/haproxy/haproxy.cfg
#                    from `defaults` on (its addresses replaced, as tests/e2e/failover_test.cpp
#                    does); with one daemon its second server is down and unused
#
# The daemon inherits the environment: GLIBC_TUNABLES=... deploy/load.sh measures it with the
# malloc settings of deploy/epsqc.service.
#
# Exit 0 when every submission got 201 and every daemon stopped cleanly; 1 otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."

connections=8 requests=10000 warmup=100 build=1 keep=0 threads="" db=sqlite daemons=1 proxy=0
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --connections) connections="$2"; shift 2 ;;
    --requests) requests="$2"; shift 2 ;;
    --warmup) warmup="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --db) db="$2"; shift 2 ;;
    --daemons) daemons="$2"; shift 2 ;;
    --haproxy) proxy=1; shift ;;
    --no-build) build=0; shift ;;
    --keep) keep=1; shift ;;
    -h|--help) sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) extra+=("$1"); shift ;;
  esac
done
case "$daemons" in
  1) ;;
  2) proxy=1 ;;
  *) echo "epsqc load: --daemons is 1 or 2 (the haproxy example has two servers)" >&2; exit 1 ;;
esac
case "$db" in
  sqlite|postgresql|postgresql://*|postgres://*) ;;
  *) echo "epsqc load: --db is sqlite, postgresql or a postgresql:// URI, not '$db'" >&2; exit 1 ;;
esac
if [ "$db" = sqlite ] && [ "$daemons" -gt 1 ]; then
  echo "epsqc load: several daemons share a PostgreSQL database, not a SQLite file: add --db postgresql" >&2
  exit 1
fi

. deploy/temp_daemon.sh
temp_daemon_name="epsqc load"
ctl=build/release/tests/support/epsqc_test_postgres_ctl
if [ "$build" = 1 ]; then
  temp_daemon_build "$temp_daemon_name" epsqc_load
  [ "$db" = postgresql ] && cmake --build --preset release -j2 --target epsqc_test_postgres_ctl
fi
load=build/release/tests/bench/epsqc_load
temp_daemon_require "$load"

haproxy_pid="" pg_started=0
temp_daemon_cleanup_hook() {
  if [ -n "$haproxy_pid" ]; then kill -TERM "$haproxy_pid" 2>/dev/null || true; wait "$haproxy_pid" 2>/dev/null || true; fi
  if [ "$pg_started" = 1 ]; then "$ctl" stop "$tmp/pg" >/dev/null || true; fi
}

# The database.
case "$db" in
  sqlite) temp_daemon_db="$tmp/epsqc.db" ;;
  postgresql)
    [ -x "$ctl" ] || { echo "$temp_daemon_name: $ctl is missing (run without --no-build)" >&2; exit 1; }
    command -v psql >/dev/null || { echo "$temp_daemon_name: psql is missing (Debian: postgresql-client)" >&2; exit 1; }
    "$ctl" start "$tmp/pg" >"$tmp/pg.out"
    pg_started=1
    psql "$(cat "$tmp/pg/conninfo")/postgres" -qc 'CREATE DATABASE epsqc' >/dev/null
    temp_daemon_db="$(cat "$tmp/pg/conninfo")/epsqc"
    ;;
  *) temp_daemon_db="$db" ;;
esac

# The daemons, on that database with the shipped default profile.
serve_args=()
[ -n "$threads" ] && serve_args+=(--threads "$threads")
pids=() ports=()
for i in $(seq 1 "$daemons"); do
  temp_daemon_instance="$i"
  temp_daemon_start "${serve_args[@]}"
  pids+=("$pid") ports+=("$port")
done

token="$("$bin" token create --db "$temp_daemon_db" --role station --name "load-station-$$-$(date +%s)" \
  --station L1-EOL-LOAD | tail -n1)"

# haproxy in front, on a free port.
target_port="${ports[0]}"
if [ "$proxy" = 1 ]; then
  haproxy_bin="$(command -v haproxy || echo /usr/sbin/haproxy)"
  [ -x "$haproxy_bin" ] || { echo "$temp_daemon_name: haproxy is missing (deploy/setup.sh installs it)" >&2; exit 1; }
  read -r front stats_port unused_port < <(python3 -c '
import socket
socks = [socket.socket() for _ in range(3)]
for s in socks: s.bind(("127.0.0.1", 0))
print(*[s.getsockname()[1] for s in socks])')
  second="${ports[1]:-$unused_port}"  # one daemon: the second server listens nowhere (down)
  {
    printf 'global\n    log stdout format raw local0\n    maxconn 4096\n\n'
    sed -n '/^defaults$/,$p' deploy/haproxy/haproxy.cfg |
      sed -e "s/0\.0\.0\.0:8080/127.0.0.1:$front/" -e "s/127\.0\.0\.1:8081/127.0.0.1:${ports[0]}/" \
          -e "s/127\.0\.0\.1:8082/127.0.0.1:$second/" -e "s/127\.0\.0\.1:8404/127.0.0.1:$stats_port/"
  } >"$tmp/haproxy.cfg"
  "$haproxy_bin" -c -q -f "$tmp/haproxy.cfg"
  "$haproxy_bin" -db -f "$tmp/haproxy.cfg" >"$tmp/haproxy.log" 2>&1 &
  haproxy_pid=$!
  # Every daemon up, and with one daemon the second server marked down, so that no measured
  # request meets the empty port (haproxy would redispatch it, after a refused connection).
  for _ in $(seq 1 300); do
    csv="$(curl -fsS "http://127.0.0.1:$stats_port/stats;csv" 2>/dev/null || true)"
    up="$(awk -F, '$1 == "epsqc_daemons" && $2 != "BACKEND" && $18 == "UP"' <<<"$csv" | wc -l)"
    down="$(awk -F, '$1 == "epsqc_daemons" && $2 == "epsqc2" && $18 == "DOWN"' <<<"$csv" | wc -l)"
    [ "$up" = "$daemons" ] && { [ "$daemons" = 2 ] || [ "$down" = 1 ]; } && break
    kill -0 "$haproxy_pid" 2>/dev/null || { echo "$temp_daemon_name: haproxy died:" >&2; cat "$tmp/haproxy.log" >&2; exit 1; }
    sleep 0.1
  done
  [ "$up" = "$daemons" ] || { echo "$temp_daemon_name: haproxy saw $up of $daemons daemons up in 30 s" >&2; exit 1; }
  target_port="$front"
fi

# A station's trace: the paper's pulse test with station noise, as `epsqc check` would see it.
"$bin" simulate --profile profiles/sp-eps-paper.json --test pulse \
  --channels t,T_in,T_tb,theta_sw --noise T_tb=0.005 --noise theta_sw=0.0005 --seed 1 \
  --out "$tmp/pulse.csv" >/dev/null

backend="sqlite"; [ "$db" != sqlite ] && backend="postgresql"
echo "epsqc load: $daemons daemon(s) on $backend (pid ${pids[*]}, port ${ports[*]})${haproxy_pid:+ behind haproxy on port $target_port}, $(nproc) cores, load average $(cut -d' ' -f1-3 /proc/loadavg)${GLIBC_TUNABLES:+, GLIBC_TUNABLES=$GLIBC_TUNABLES}"
[ "$daemons" -gt 1 ] && echo "  (daemon RSS below: daemon 1's)"
load_rc=0
"$load" --port "$target_port" --token "$token" --trace "$tmp/pulse.csv" --pid "${pids[0]}" \
  --connections "$connections" --requests "$requests" --warmup "$warmup" "${extra[@]}" \
  | tee "$tmp/load.out" || load_rc=$?
echo "  load average after ${requests} submissions: $(cut -d' ' -f1-3 /proc/loadavg)"

# The daemons' view, before stopping them: database time per operation from /metrics.
for i in "${!ports[@]}"; do
  curl -fsS "http://127.0.0.1:${ports[$i]}/metrics" >"$tmp/metrics$((i + 1)).txt" || true
done
if [ -n "$haproxy_pid" ]; then
  curl -fsS "http://127.0.0.1:$stats_port/stats;csv" >"$tmp/haproxy-stats.csv" || true
fi

for p in "${pids[@]}"; do
  pid="$p"
  temp_daemon_stop
done

# The daemons' per-request time ("ms": request read to response ready, without the network and
# the wait for a thread) from their JSON logs, and where it went; haproxy's retries.
python3 - "$tmp" "$warmup" "$daemons" "$backend" <<'EOF'
import csv, json, math, os, re, sys
tmp, warmup, daemons, backend = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
ms = []
for i in range(1, daemons + 1):
    logged = []
    for line in open(os.path.join(tmp, "serve%d.log" % i)):
        try:
            j = json.loads(line)
        except ValueError:
            continue
        if j.get("event") == "request" and j.get("route") == "POST /api/v1/measurements":
            logged.append(j["ms"])
    # The warm-up's requests are the first of the run; spread over the daemons alike.
    ms += logged[warmup // daemons:]
    if daemons > 1:
        print("  daemon %d           %d submissions logged" % (i, len(logged)))
ms.sort()
def pct(q):
    return ms[max(1, math.ceil(q * len(ms))) - 1] if ms else float("nan")
if ms:
    print("  daemon ms/request  p50 %.1f  p90 %.1f  p99 %.1f  max %.1f  mean %.1f  (%d logged)"
          % (pct(.5), pct(.9), pct(.99), ms[-1], sum(ms) / len(ms), len(ms)))
sums, counts = {}, {}
for i in range(1, daemons + 1):
    path = os.path.join(tmp, "metrics%d.txt" % i)
    if not os.path.exists(path):
        continue
    for line in open(path):
        m = re.match(r'epsqc_db_duration_seconds_(sum|count)\{operation="([^"]+)"\} (\S+)', line)
        if m:
            d = sums if m.group(1) == "sum" else counts
            d[m.group(2)] = d.get(m.group(2), 0) + float(m.group(3))
label = "SQLite" if backend == "sqlite" else "PostgreSQL"
for op in sorted(sums):
    if counts.get(op):
        print("  daemon %-11s %-20s mean %.2f ms over %d" % (label, op, 1e3 * sums[op] / counts[op], counts[op]))
stats = os.path.join(tmp, "haproxy-stats.csv")
if os.path.exists(stats):
    rows = list(csv.DictReader(open(stats).read().lstrip("# ").splitlines()))
    for r in rows:
        if r["pxname"] == "epsqc_daemons" and r["svname"] != "FRONTEND":
            print("  haproxy %-10s status %-5s requests %-6s retries %s redispatches %s 5xx %s"
                  % (r["svname"], r["status"], r["stot"], r["wretr"], r["wredis"], r["hrsp_5xx"]))
EOF

[ "$load_rc" -eq 0 ] || { echo "epsqc load: some submissions did not get 201 (epsqc_load exit $load_rc)" >&2; exit 1; }
