#!/usr/bin/env bash
# The whole test suite, from a fresh Debian 12 machine: set up, build the release and the
# sanitizer (ASan + UBSan) builds, and run every test in both.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/build.sh release
deploy/build.sh debug
deploy/build.sh fuzz
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
status=0
for preset in release debug; do
  echo "== ctest ($preset)"
  ctest --preset "$preset" --timeout 600 || status=1
done
# libFuzzer, ASan + UBSan: each target for a bounded time from its seed corpus (copied, so the
# repository is not written), then every input that once crashed it (tests/fuzz/regressions/).
fuzz_seconds="${EPSQC_FUZZ_SECONDS:-30}"
for target in trace_csv submission profile expression http; do
  echo "== fuzz $target (${fuzz_seconds} s)"
  work="$(mktemp -d)"
  cp tests/fuzz/corpus/"$target"/* "$work"/
  build/fuzz/tests/fuzz/fuzz_"$target" -max_total_time="$fuzz_seconds" -timeout=10 \
    -rss_limit_mb=2048 -max_len=16384 -print_final_stats=1 -artifact_prefix="$work/" "$work" \
    >"$work.log" 2>&1 || {
      status=1
      tail -n 60 "$work.log"
      # The input that broke it, to become a regression (tests/fuzz/regressions/TARGET/).
      mkdir -p build/fuzz/artifacts/"$target"
      cp "$work"/crash-* "$work"/leak-* "$work"/timeout-* build/fuzz/artifacts/"$target"/ 2>/dev/null || true
    }
  grep -E "^stat::(number_of_executed_units|average_exec_per_sec|peak_rss_mb)|^#[0-9]+ +DONE" \
    "$work.log" || true
  if compgen -G "tests/fuzz/regressions/$target/*" >/dev/null; then
    build/fuzz/tests/fuzz/fuzz_"$target" tests/fuzz/regressions/"$target"/* || status=1
  fi
  rm -rf "$work" "$work.log"
done
exit $status
