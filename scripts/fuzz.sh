#!/usr/bin/env bash
# libFuzzer runs of efeplan's fuzz harnesses (tests/fuzz/README.md).
#
#   scripts/fuzz.sh [--short] [--merge] [--runs N] [request|core|head ...]
#
# Configures and builds build/fuzz with clang-14 (-DEFEPLAN_FUZZ=ON: ASan,
# UBSan, coverage), then runs each harness on a temporary copy of its
# committed corpus (tests/fuzz/corpus/fuzz_<harness>): N executions (default
# 1000000), or with --short 20 seconds each (CI). Prints per harness the
# executions, executions per second, corpus size, crashes and time.
# --merge adds the inputs that reach new edges to the committed corpus
# (libFuzzer -merge=1 -use_counters=0). Exits 1 if any harness crashed (the crash input's
# path is printed; it is kept under build/fuzz/artifacts), 77 if clang-14 or
# its libFuzzer runtime is not installed.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
build=${EFEPLAN_FUZZ_BUILD_DIR:-$root/build/fuzz}
corpus_root=$root/tests/fuzz/corpus
runs=1000000
short=0
merge=0
harnesses=()

while [[ $# -gt 0 ]]; do
  case $1 in
    --short) short=1 ;;
    --merge) merge=1 ;;
    --runs) runs=$2; shift ;;
    --runs=*) runs=${1#--runs=} ;;
    request|core|head) harnesses+=("$1") ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "fuzz.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done
[[ ${#harnesses[@]} -gt 0 ]] || harnesses=(request core head)

# The toolchain: clang-14 and the libFuzzer runtime (libclang-rt-14-dev).
if ! command -v clang++-14 >/dev/null || ! command -v clang-14 >/dev/null; then
  echo "fuzz.sh: skipped: clang-14 is not installed (apt-get install clang-14 libclang-rt-14-dev)"
  exit 77
fi
probe=$(mktemp -d)
trap 'rm -rf "$probe"' EXIT
echo 'extern "C" int LLVMFuzzerTestOneInput(const unsigned char*, unsigned long) { return 0; }' \
  >"$probe/probe.cpp"
if ! clang++-14 -fsanitize=fuzzer,address,undefined "$probe/probe.cpp" -o "$probe/probe" \
    >"$probe/log" 2>&1; then
  echo "fuzz.sh: skipped: clang++-14 cannot link a libFuzzer binary (is libclang-rt-14-dev" \
       "installed?):"
  cat "$probe/log"
  exit 77
fi

mkdir -p "$build"
# One build at a time per build directory (CTest may start fuzz_short while
# someone runs this script by hand); the runs themselves share nothing.
exec 9>"$build/.fuzz.lock"
flock 9

t0=$(date +%s)
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_COMPILER=clang-14 -DCMAKE_CXX_COMPILER=clang++-14 \
  -DEFEPLAN_FUZZ=ON -DEFEPLAN_WERROR=ON -DEFEPLAN_BUILD_BENCH=OFF >"$probe/configure.log" 2>&1 ||
  { cat "$probe/configure.log"; exit 1; }
targets=()
for h in "${harnesses[@]}"; do targets+=("fuzz_$h"); done
nice -n 5 cmake --build "$build" -j2 --target "${targets[@]}"
echo "fuzz.sh: built ${targets[*]} in $(( $(date +%s) - t0 )) s"
flock -u 9

artifacts=$build/artifacts
mkdir -p "$artifacts"
failed=0
summary=()
for h in "${harnesses[@]}"; do
  bin=$build/tests/fuzz/fuzz_$h
  work=$probe/$h
  mkdir -p "$work/out"
  cp -r "$corpus_root/fuzz_$h" "$work/corpus"
  args=(-print_final_stats=1 -timeout=30 -rss_limit_mb=2048 "-artifact_prefix=$work/out/")
  if [[ $h == core ]]; then
    # fuzz_core reads at most about 2 KB. Entropic scheduling's per-feature
    # bookkeeping costs more than the core's own work on the many features
    # of its Eigen loops (4.3 vs 1.6 ms per execution measured), so it is off.
    args+=(-max_len=2048 -entropic=0)
  else
    args+=(-max_len=8192)
  fi
  if [[ $short -eq 1 ]]; then args+=(-max_total_time=20); else args+=("-runs=$runs"); fi
  echo "fuzz.sh: fuzz_$h ${args[*]}"
  start=$(date +%s)
  set +e
  nice -n 5 "$bin" "${args[@]}" "$work/corpus" >"$work/log" 2>&1
  rc=$?
  set -e
  seconds=$(( $(date +%s) - start ))
  stat() { sed -n "s/^stat::$1: *//p" "$work/log" | tail -1; }
  execs=$(stat number_of_executed_units)
  rate=$(stat average_exec_per_sec)
  files=$(find "$work/corpus" -type f | wc -l)
  bytes=$(du -sb "$work/corpus" | cut -f1)
  crashes=$(find "$work/out" -type f \( -name 'crash-*' -o -name 'leak-*' -o -name 'timeout-*' \
            -o -name 'oom-*' \) | wc -l)
  line="fuzz_$h: ${execs:-?} executions, ${rate:-?} exec/s, corpus $files files ($bytes bytes), crashes $crashes, ${seconds} s"
  if [[ $rc -ne 0 || $crashes -ne 0 ]]; then
    failed=1
    line+=" (libFuzzer exit $rc)"
    tail -n 60 "$work/log"
    for f in "$work"/out/*; do
      [[ -e $f ]] || continue
      cp "$f" "$artifacts/fuzz_${h}-$(basename "$f")"
      echo "fuzz.sh: crash input kept at $artifacts/fuzz_${h}-$(basename "$f")"
    done
    cp "$work/log" "$artifacts/fuzz_$h.log"
    echo "fuzz.sh: log at $artifacts/fuzz_$h.log"
  elif [[ $merge -eq 1 ]]; then
    # Only inputs that reach new edges (-use_counters=0: hit counts do not
    # count), which keeps the committed corpus at a few hundred files.
    nice -n 5 "$bin" -merge=1 -use_counters=0 -max_len=8192 -timeout=30 \
      "$corpus_root/fuzz_$h" "$work/corpus" \
      >"$work/merge.log" 2>&1 || { cat "$work/merge.log"; exit 1; }
    mfiles=$(find "$corpus_root/fuzz_$h" -type f | wc -l)
    mbytes=$(du -sb "$corpus_root/fuzz_$h" | cut -f1)
    line+="; committed corpus now $mfiles files ($mbytes bytes)"
    if [[ $mfiles -gt 500 || $mbytes -gt 2000000 ]]; then
      line+=" -- larger than the budget of 500 files / 2 MB"
    fi
  fi
  echo "$line"
  summary+=("$line")
done

echo "fuzz.sh: summary"
printf '  %s\n' "${summary[@]}"
exit $failed
