# Sourced by deploy/load.sh and deploy/bombs.sh: build the release preset's epsqc and one
# benchmark client, and run `epsqc serve` on a temporary database for it.
#
#   temp_daemon_build NAME TARGET   builds epsqc and TARGET (benchmarks on); NAME prefixes messages
#   temp_daemon_require CLIENT      exits 1 unless epsqc and CLIENT (a path) are built
#   temp_daemon_start ARGS...       starts `epsqc serve --db $temp_daemon_db --listen 127.0.0.1:0
#                                   ARGS...` in the background; sets pid and port (read from its
#                                   JSON log, $tmp/serve$temp_daemon_instance.log); exits 1 if it
#                                   dies or logs no port in 30 s
#   temp_daemon_stop                SIGTERM to $pid; exits 1 unless it exits 0 (sets pid="")
#
# Uses and sets: bin, tmp, pid, port, keep (1: keep $tmp); temp_daemon_db (default
# $tmp/epsqc.db: SQLite), temp_daemon_instance (default "": several daemons log apart). Installs
# an EXIT trap that stops the daemons left running, calls temp_daemon_cleanup_hook if the
# sourcing script defined it (e.g. to stop a database server after the daemons), and removes
# $tmp.

temp_daemon_build() {
  local name="$1" target="$2"
  # The release preset builds the benchmarks unless a cache says otherwise
  # (EPSQC_BUILD_BENCHMARKS defaults to ON; only the debug preset turns it off).
  deploy/build.sh release
  if grep -q '^EPSQC_BUILD_BENCHMARKS:BOOL=OFF' build/release/CMakeCache.txt; then
    cmake --preset release -DEPSQC_BUILD_BENCHMARKS=ON >/dev/null
  fi
  cmake --build --preset release -j2 --target epsqc "$target"
}

# Exits 1 unless epsqc and the client (a path) are built.
temp_daemon_require() {
  local f
  for f in "$bin" "$1"; do
    [ -x "$f" ] || { echo "$temp_daemon_name: $f is missing (run without --no-build)" >&2; exit 1; }
  done
}

temp_daemon_name="epsqc"
bin=build/release/epsqc
tmp="$(mktemp -d /tmp/epsqc-daemon.XXXXXX)"
pid=""
port=""
keep="${keep:-0}"
temp_daemon_db="${temp_daemon_db:-$tmp/epsqc.db}"
temp_daemon_instance="${temp_daemon_instance:-}"
declare -A temp_daemon_logs=()  # pid -> the log name of each daemon started
temp_daemon_cleanup() {
  local p
  for p in "${!temp_daemon_logs[@]}"; do
    if kill -0 "$p" 2>/dev/null; then kill -TERM "$p" 2>/dev/null || true; fi
  done
  for p in "${!temp_daemon_logs[@]}"; do wait "$p" 2>/dev/null || true; done
  if declare -F temp_daemon_cleanup_hook >/dev/null; then temp_daemon_cleanup_hook || true; fi
  if [ "$keep" = 1 ]; then echo "$temp_daemon_name: kept $tmp" >&2; else rm -rf "$tmp"; fi
}
trap temp_daemon_cleanup EXIT

temp_daemon_start() {
  local name="serve$temp_daemon_instance"
  "$bin" serve --db "$temp_daemon_db" --listen 127.0.0.1:0 "$@" \
    >"$tmp/$name.log" 2>"$tmp/$name.err" &
  pid=$!
  temp_daemon_logs[$pid]="$name"
  port=""
  for _ in $(seq 1 300); do
    port="$(grep -m1 '"event":"listening"' "$tmp/$name.log" 2>/dev/null |
            grep -o '"port":[0-9]*' | cut -d: -f2 || true)"
    [ -n "$port" ] && break
    kill -0 "$pid" 2>/dev/null || {
      echo "$temp_daemon_name: the daemon died:" >&2; cat "$tmp/$name.err" >&2; exit 1; }
    sleep 0.1
  done
  [ -n "$port" ] || { echo "$temp_daemon_name: the daemon logged no port in 30 s" >&2; exit 1; }
  curl -fsS "http://127.0.0.1:$port/healthz" >/dev/null
}

temp_daemon_stop() {
  local name="${temp_daemon_logs[$pid]}"
  kill -TERM "$pid"
  local rc=0
  wait "$pid" || rc=$?
  unset "temp_daemon_logs[$pid]"
  pid=""
  if ! grep -q '"event":"stopped"' "$tmp/$name.log"; then
    echo "$temp_daemon_name: the daemon logged no 'stopped' event" >&2
    [ "$rc" -ne 0 ] || rc=1
  fi
  if [ "$rc" -ne 0 ]; then
    echo "$temp_daemon_name: the daemon exited $rc after SIGTERM (expected 0)" >&2
    tail -n 5 "$tmp/$name.err" >&2 || true
    exit 1
  fi
  echo "  daemon stop        SIGTERM -> exit 0"
}
