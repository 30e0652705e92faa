#!/usr/bin/env bash
# The whole test suite, from a fresh Debian 12 machine: set up, build the release and the
# sanitizer (ASan + UBSan) builds, and run every test in both.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/build.sh release
deploy/build.sh debug  # clang 16, ASan + UBSan: the tests and the libFuzzer targets
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
status=0
for preset in release debug; do
  echo "== ctest ($preset)"
  ctest --preset "$preset" --timeout 600 || status=1
done
# libFuzzer, ASan + UBSan: each target for a bounded time from its seed corpus (copied, so the
# repository is not written), then every input that once crashed it (tests/fuzz/regressions/).
# Two targets at a time, one per core.
fuzz_seconds="${EPSQC_FUZZ_SECONDS:-30}"
fuzz_dir=build/debug/tests/fuzz
fuzz_one() {  # TARGET: fuzzes it, prints its report; exit status 1 if it found something
  local target="$1" work rc=0
  work="$(mktemp -d)"
  cp tests/fuzz/corpus/"$target"/* "$work"/
  "$fuzz_dir"/fuzz_"$target" -max_total_time="$fuzz_seconds" -timeout=10 \
    -rss_limit_mb=2048 -max_len=16384 -print_final_stats=1 -artifact_prefix="$work/" "$work" \
    >"$work.log" 2>&1 || {
      rc=1
      tail -n 60 "$work.log"
      # The input that broke it, to become a regression (tests/fuzz/regressions/TARGET/).
      mkdir -p build/debug/fuzz-artifacts/"$target"
      cp "$work"/crash-* "$work"/leak-* "$work"/timeout-* build/debug/fuzz-artifacts/"$target"/ 2>/dev/null || true
    }
  {
    echo "== fuzz $target (${fuzz_seconds} s)"
    grep -E "^stat::(number_of_executed_units|average_exec_per_sec|peak_rss_mb)|^#[0-9]+ +DONE" \
      "$work.log" || true
  }
  if compgen -G "tests/fuzz/regressions/$target/*" >/dev/null; then
    "$fuzz_dir"/fuzz_"$target" tests/fuzz/regressions/"$target"/* >"$work.replay" 2>&1 || {
      rc=1
      cat "$work.replay"
    }
  fi
  rm -rf "$work" "$work.log" "$work.replay"
  return $rc
}
targets=(trace_csv submission profile expression http trace_codec)
for ((i = 0; i < ${#targets[@]}; i += 2)); do
  pids=()
  for t in "${targets[@]:i:2}"; do
    fuzz_one "$t" >"build/debug/fuzz-$t.out" 2>&1 &
    pids+=($!)
  done
  for pid in "${pids[@]}"; do wait "$pid" || status=1; done
  for t in "${targets[@]:i:2}"; do cat "build/debug/fuzz-$t.out"; done
done
exit $status
