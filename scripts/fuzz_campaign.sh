#!/usr/bin/env bash
# scripts/fuzz_campaign.sh — the parser fuzz campaign (docs/robustness.md).
#
#   scripts/fuzz_campaign.sh [MINUTES_PER_FAMILY] [FAMILY...]
#
# Builds tests/fuzz/pprnet_fuzz with AddressSanitizer + UndefinedBehaviorSanitizer
# in a separate build folder without LibTorch (PPRNET_WITH_TORCH=OFF: the
# parsers do not need it), then runs each family (default: mesh cloud png
# camera json) for MINUTES_PER_FAMILY minutes (default 10) and prints
# execs, seconds and failures per family. A failure (a crash, a sanitizer
# report, a hang, or an exception other than pprnet::Error) leaves its input
# in $BUILD/fuzz-crashes/ (replay: pprnet_fuzz FAMILY --replay FILE).
#
# Environment: BUILD (default build-fuzz), JOBS (default 2), SEED (default 1),
# CCACHE=1 to compile through ccache.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
minutes=${1:-10}
shift || true
families=${*:-mesh cloud png camera json}
build=${BUILD:-$root/build-fuzz}
jobs=${JOBS:-2}
seed=${SEED:-1}

launcher=()
if [[ "${CCACHE:-0}" == 1 ]]; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer" \
  -DPPRNET_WITH_TORCH=OFF -DPPRNET_BUILD_BENCH=OFF "${launcher[@]}" >/dev/null
nice -n 5 cmake --build "$build" --target pprnet_fuzz -j "$jobs"

# Oversized allocations return null (-> std::bad_alloc, counted as a failure)
# instead of exhausting the machine; UB aborts.
export ASAN_OPTIONS=${ASAN_OPTIONS:-allocator_may_return_null=1:max_allocation_size_mb=2048:detect_leaks=0:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
crashes="$build/fuzz-crashes"
mkdir -p "$crashes"
log="$build/fuzz_campaign.log"
: >"$log"
printf '%-8s %12s %10s %9s  %s\n' family execs seconds failures status | tee -a "$log"
total_fail=0
for f in $families; do
  start=$(date +%s.%N)
  set +e
  out=$(nice -n 5 "$build/pprnet_fuzz" "$f" --seconds $((minutes * 60)) --seed "$seed" \
    --crash-dir "$crashes" 2>"$build/fuzz_$f.stderr")
  rc=$?
  set -e
  end=$(date +%s.%N)
  echo "$out" >>"$log"
  execs=$(sed -n 's/.*: \([0-9]*\) execs in.*/\1/p' <<<"$out")
  secs=$(awk -v a="$start" -v b="$end" 'BEGIN{printf "%.0f", b-a}')
  fails=$(sed -n 's/.* \([0-9]*\) failures$/\1/p' <<<"$out")
  status=ok
  if [[ $rc -ne 0 ]]; then
    status="FAILED (rc $rc, see $build/fuzz_$f.stderr)"
    fails=${fails:-1}
    total_fail=$((total_fail + 1))
  fi
  printf '%-8s %12s %10s %9s  %s\n' "$f" "${execs:-?}" "$secs" "${fails:-0}" "$status" | tee -a "$log"
done
echo "log: $log; crashing inputs (if any): $crashes" | tee -a "$log"
exit $((total_fail > 0))
