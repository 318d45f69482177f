#!/usr/bin/env bash
# Runs efeplan's tests under the compilers' sanitizers (CMakePresets.json):
#
#   asan  build/asan, AddressSanitizer + UndefinedBehaviorSanitizer (with
#         LeakSanitizer): the WHOLE CTest suite, every label.
#   tsan  build/tsan, ThreadSanitizer: the server's concurrency tests (the job
#         queue and the store's unit tests, the integration tests with
#         concurrent requests and runs), see TSAN_TESTS below.
#
# Usage: scripts/sanitize.sh [asan|tsan|both] [extra ctest arguments...]
# Environment: EFEPLAN_SANITIZE_JOBS (build and ctest parallelism, default 2),
#   EFEPLAN_TSAN_TESTS (a ctest -R regex replacing TSAN_TESTS),
#   EFEPLAN_SANITIZE_TARGET (the build target instead of "all" for asan and
#   "tests/server/all" for tsan; e.g. EFEPLAN_SANITIZE_TARGET=tests/server/all
#   scripts/sanitize.sh asan -L server for the server's tests alone).
#
# Every sanitizer is set to stop the process at its first report, and every
# report is written to a file under build/<preset>/sanitizer-reports/ (the
# log_path option) instead of stderr. That catches a report from any process
# a test starts, also where the test itself would not notice: the server
# started by tests/server/harness.cpp (the harness also fails a test whose
# server died on its own or wrote a report to stderr), the server started by
# the browser test (tests/web, which does not look at the server's exit
# status), the OpenAPI dump run by the api tests and the program linked
# against the installed library (install_consumer). The run fails when a
# test fails or when any report file exists; the reports are printed.
#
# What runs differently under a sanitizer:
#   - container_smoke (label "container") builds its own image from the
#     sources with the Dockerfile's flags, not this build; as in every build
#     it runs only with EFEPLAN_CONTAINER_TEST=1 or CI=true and is skipped
#     otherwise.
#   - web_dashboard: Chromium and Node.js are Debian's (not instrumented);
#     only the server they talk to is sanitized.
#   - install_consumer compiles examples/consumer without sanitizer flags and
#     links the sanitized library; the exported target carries -fsanitize
#     (top-level CMakeLists.txt), so the consumer runs with the runtime.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

mode=${1:-both}
[ $# -gt 0 ] && shift
case "$mode" in
  asan | tsan | both) ;;
  *)
    echo "usage: scripts/sanitize.sh [asan|tsan|both] [ctest arguments...]" >&2
    exit 2
    ;;
esac
jobs=${EFEPLAN_SANITIZE_JOBS:-2}

# The server's concurrency tests (test names as CTest lists them): the job
# queue (worker threads, cancel, shutdown), the store (concurrent trial
# writers on one SQLite handle), the integration tests with runs on the
# queue's workers, DELETE and SIGTERM racing running runs, the concurrent
# plan requests on the HTTP thread pool, the front door's admission and
# connection limits with many clients at once, and the agents (two clients
# racing on one agent, kill -9 with the store's checkpoint thread, two
# servers on one agent over PostgreSQL). Left out: the tests with time
# bounds (HostileInput's JSON bombs, Attacks' closed- and open-loop load),
# which TSan's slowdown fails on time alone (0 reports when they were run).
TSAN_TESTS=${EFEPLAN_TSAN_TESTS:-'^(JobQueue|SqliteStore|BothStores/StoreTest|PostgreSQL/PgClaims|Cluster|Runs|Robustness|FrontDoor|Agents|AgentsOnPostgres)\.|Concurrent'}

sup="$root/tests/sanitizers"

# A kernel that randomises mmap with more bits than the sanitizer runtime of
# GCC 12 expects makes TSan (and at times ASan) die at start-up ("unexpected
# memory mapping"); the tests then run without address randomisation (the
# personality is inherited by every child, the server included).
wrap=()
if [ -r /proc/sys/vm/mmap_rnd_bits ] && [ "$(cat /proc/sys/vm/mmap_rnd_bits)" -gt 28 ]; then
  wrap=(setarch "$(uname -m)" -R)
  echo "sanitize: vm.mmap_rnd_bits > 28, running the tests under '${wrap[*]}'"
fi

scripts/bootstrap.sh --test

summary=()
status=0

# run PRESET BUILD_TARGET CTEST_ARGS...
run() {
  local preset=$1 target=$2
  shift 2
  local build="$root/build/$preset"
  local reports="$build/sanitizer-reports"
  local log="$build/sanitize-ctest.log"

  echo "sanitize: configuring and building preset $preset (target $target, -j$jobs)"
  local t0
  t0=$(date +%s)
  cmake --preset "$preset" >/dev/null
  if ! nice -n 5 cmake --build --preset "$preset" -j "$jobs" --target "$target"; then
    summary+=("$preset: BUILD FAILED after $(($(date +%s) - t0)) s")
    status=1
    return
  fi
  local build_s=$(($(date +%s) - t0))

  rm -rf "$reports"
  mkdir -p "$reports"
  local common="abort_on_error=1:print_summary=1:log_path=$reports/report"
  # strict_string_checks: libc string functions see whole strings;
  # detect_stack_use_after_return: stack frames outlive no pointer to them;
  # check_initialization_order/strict_init_order: static initialisers do not
  # read other translation units' globals.
  # Timing bounds of the tests (the 50 ms JSON-bomb bound) are for optimised
  # builds; ASan+UBSan and TSan run them several times slower.
  export EFEPLAN_TEST_TIME_SCALE="${EFEPLAN_TEST_TIME_SCALE:-5}"
  export ASAN_OPTIONS="$common:detect_leaks=1:halt_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1:check_initialization_order=1:strict_init_order=1"
  export UBSAN_OPTIONS="$common:print_stacktrace=1:halt_on_error=1:report_error_type=1"
  export TSAN_OPTIONS="$common:halt_on_error=1:second_deadlock_stack=1"
  export LSAN_OPTIONS="$common"
  [ -f "$sup/lsan.supp" ] && LSAN_OPTIONS+=":suppressions=$sup/lsan.supp"
  [ -f "$sup/tsan.supp" ] && TSAN_OPTIONS+=":suppressions=$sup/tsan.supp"
  [ -f "$sup/ubsan.supp" ] && UBSAN_OPTIONS+=":suppressions=$sup/ubsan.supp"
  echo "sanitize: ASAN_OPTIONS=$ASAN_OPTIONS"
  echo "sanitize: UBSAN_OPTIONS=$UBSAN_OPTIONS"
  echo "sanitize: TSAN_OPTIONS=$TSAN_OPTIONS"
  echo "sanitize: LSAN_OPTIONS=$LSAN_OPTIONS"
  echo "sanitize: ctest --preset $preset -j $jobs $*"

  t0=$(date +%s)
  local rc=0
  set +e
  "${wrap[@]}" ctest --preset "$preset" -j "$jobs" "$@" 2>&1 | tee "$log"
  rc=${PIPESTATUS[0]}
  set -e
  local test_s=$(($(date +%s) - t0))
  unset ASAN_OPTIONS UBSAN_OPTIONS TSAN_OPTIONS LSAN_OPTIONS

  local total failed skipped
  total=$(sed -nE 's/.*tests failed out of ([0-9]+).*/\1/p' "$log" | tail -1)
  failed=$(sed -nE 's/.* ([0-9]+) tests failed out of.*/\1/p' "$log" | tail -1)
  skipped=$(grep -cE '^[[:space:]]*[0-9]+ - .*\((Skipped|Disabled)\)' "$log" || true)
  total=${total:-0}
  failed=${failed:-0}
  local passed=$((total - failed - skipped))

  local files=()
  mapfile -t files < <(find "$reports" -type f | sort)
  if [ "${#files[@]}" -gt 0 ]; then
    echo
    echo "sanitize: ${#files[@]} sanitizer report(s) in $reports:"
    for f in "${files[@]}"; do
      echo "----- $f"
      sed -n '1,80p' "$f"
    done
  fi
  summary+=("$preset: $passed passed, $failed failed, $skipped skipped of $total tests; ${#files[@]} sanitizer report file(s); build ${build_s} s, tests ${test_s} s (ctest rc $rc)")
  if [ "$rc" -ne 0 ] || [ "$failed" -ne 0 ] || [ "${#files[@]}" -gt 0 ] || [ "$total" -eq 0 ]; then
    status=1
  fi
}

if [ "$mode" = asan ] || [ "$mode" = both ]; then
  echo "sanitize: container_smoke builds its own image (not this build) and is skipped unless EFEPLAN_CONTAINER_TEST=1 or CI=true"
  run asan "${EFEPLAN_SANITIZE_TARGET:-all}" "$@"
fi
if [ "$mode" = tsan ] || [ "$mode" = both ]; then
  # Only the server's tests and what they need (server, api, planner).
  run tsan "${EFEPLAN_SANITIZE_TARGET:-tests/server/all}" -L server -R "$TSAN_TESTS" "$@"
fi

echo
for line in "${summary[@]}"; do echo "sanitize: $line"; done
exit "$status"
