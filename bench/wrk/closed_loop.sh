#!/usr/bin/env bash
# Closed-loop load on POST /v1/plan (the paper's first planning step,
# bench/wrk/plan.lua) against the release efeplan-server with its DEFAULT
# flags: wrk with 1, 16, 64 and 256 connections, each waiting for its answer
# before it sends the next. Prints per connection count the requests/s, p50,
# p90, p99 and max latency, the non-2xx answers (503s are refusals) and the
# socket errors. Every connection is served: admission refuses by queueing
# delay (--queue-target-ms), not by count, and a closed loop keeps at most
# one request per connection waiting. Exits 1 if any answer was not 200 or
# a socket error occurred.
#
# Usage: bench/wrk/closed_loop.sh   (builds the release preset if needed)
# Environment: WRK_THREADS (2), WRK_DURATION (10s), CONNECTIONS ("1 16 64
#   256"), EFEPLAN_SERVER (the binary), SERVER_FLAGS (extra server flags).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
bin="${EFEPLAN_SERVER:-$root/build/release/server/efeplan-server}"
threads="${WRK_THREADS:-2}"
duration="${WRK_DURATION:-10s}"

command -v wrk >/dev/null || { echo "wrk is missing: scripts/bootstrap.sh --test installs it" >&2; exit 1; }
if [ ! -x "$bin" ]; then
  echo "building the release server" >&2
  cmake --preset release >/dev/null
  cmake --build --preset release --target efeplan-server -j 2
fi

tmp="$(mktemp -d)"
pid=""
cleanup() {
  if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
    kill -TERM "$pid" 2>/dev/null || true
    for _ in $(seq 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$pid" 2>/dev/null || true
  fi
  rm -rf "$tmp"
}
trap cleanup EXIT
mkdir -p "$tmp/web"
# shellcheck disable=SC2086 # SERVER_FLAGS is a list of flags
"$bin" --host 127.0.0.1 --port 0 --db "$tmp/bench.db" --web-root "$tmp/web" --no-access-log \
  ${SERVER_FLAGS:-} >"$tmp/server.out" 2>"$tmp/server.err" &
pid=$!
port=""
for _ in $(seq 300); do
  port="$(sed -n 's|^listening on http://127\.0\.0\.1:\([0-9]*\)$|\1|p' "$tmp/server.out")"
  [ -n "$port" ] && break
  kill -0 "$pid" 2>/dev/null || { cat "$tmp/server.err" >&2; exit 1; }
  sleep 0.1
done
[ -n "$port" ] || { echo "the server printed no port" >&2; exit 1; }
base="http://127.0.0.1:$port"
for _ in $(seq 100); do curl -fsS "$base/healthz" >/dev/null 2>&1 && break; sleep 0.1; done
inflight="$(sed -n 's/^  max-inflight *//p' "$tmp/server.out")"
target="$(sed -n 's/^  queue-target-ms *//p' "$tmp/server.out")"
interval="$(sed -n 's/^  queue-interval-ms *//p' "$tmp/server.out")"

# Warm-up.
wrk -t1 -c1 -d2s -s bench/wrk/plan.lua "$base/v1/plan" >/dev/null

status=0
echo "POST /v1/plan closed loop, wrk -t$threads -d$duration, $(nproc) cores, server defaults" \
  "(--max-inflight $inflight, --queue-target-ms $target, --queue-interval-ms $interval)"
printf '%-6s %-11s %-9s %-9s %-9s %-9s %-8s %s\n' conns requests/s p50 p90 p99 max non2xx socket_errors
for c in ${CONNECTIONS:-1 16 64 256}; do
  t="$threads"
  [ "$c" -lt "$t" ] && t="$c"
  wrk -t"$t" -c"$c" -d"$duration" --timeout 10s --latency -s bench/wrk/plan.lua "$base/v1/plan" \
    >"$tmp/wrk_$c.txt"
  rps="$(awk '/^Requests\/sec:/ {print $2}' "$tmp/wrk_$c.txt")"
  p50="$(awk '/^ +50%/ {print $2}' "$tmp/wrk_$c.txt")"
  p90="$(awk '/^ +90%/ {print $2}' "$tmp/wrk_$c.txt")"
  p99="$(awk '/^ +99%/ {print $2}' "$tmp/wrk_$c.txt")"
  max="$(awk '/^ +Latency/ {print $4}' "$tmp/wrk_$c.txt")"
  non2xx="$(awk '/Non-2xx or 3xx responses:/ {print $5}' "$tmp/wrk_$c.txt")"
  sock="$(awk '/Socket errors:/ {gsub(",", ""); print $4+$6+$8+$10}' "$tmp/wrk_$c.txt")"
  printf '%-6s %-11s %-9s %-9s %-9s %-9s %-8s %s\n' "$c" "$rps" "$p50" "$p90" "$p99" "$max" \
    "${non2xx:-0}" "${sock:-0}"
  if [ "${non2xx:-0}" != 0 ] || [ "${sock:-0}" != 0 ]; then status=1; fi
done
kill -0 "$pid" 2>/dev/null || { echo "the server died" >&2; exit 1; }
echo "server RSS after: $(awk '/^VmRSS:/ {print $2}' "/proc/$pid/status") KiB"
[ "$status" -eq 0 ] && echo "closed loop: PASS (every answer 200)" || echo "closed loop: FAIL"
exit "$status"
