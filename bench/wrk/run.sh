#!/usr/bin/env bash
# HTTP benchmark of POST /v1/plan (the paper's first planning step) on the
# release server: starts build/release/server/efeplan-server on a free
# loopback port with a throw-away database, runs wrk (default -t2 -c16 -d10s)
# and prints requests/s, p50, p99, errors, the server's overhead per request
# (request time minus the planner time the core reports, from /metrics; under
# the wrk load and on one connection without contention), its CPU time per
# request, and
# the server's RSS idle and after 10^5 requests (/proc/PID/status).
#
# Usage: bench/wrk/run.sh            (builds the release preset if needed)
# Environment: WRK_THREADS (2), WRK_CONNECTIONS (16), WRK_DURATION (10s),
#   TOTAL_REQUESTS (100000), EFEPLAN_SERVER (path of the binary).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
bin="${EFEPLAN_SERVER:-$root/build/release/server/efeplan-server}"
threads="${WRK_THREADS:-2}"
conns="${WRK_CONNECTIONS:-16}"
duration="${WRK_DURATION:-10s}"
total="${TOTAL_REQUESTS:-100000}"

command -v wrk >/dev/null || { echo "wrk is missing: scripts/bootstrap.sh --test installs it" >&2; exit 1; }
if [ ! -x "$bin" ]; then
  echo "building the release server" >&2
  cmake --preset release >/dev/null
  cmake --build --preset release --target efeplan-server -j "$(nproc)"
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

# The server's default flags: admission by queueing delay serves every
# closed-loop wrk connection (bench/wrk/closed_loop.sh sweeps 1 to 256);
# tests/hardening/overload.sh measures the refusals under open-loop overload.
"$bin" --host 127.0.0.1 --port 0 --db "$tmp/bench.db" --web-root "$tmp/web" \
  >"$tmp/server.out" 2>"$tmp/server.err" &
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

rss_kib() { awk '/^VmRSS:/ {print $2}' "/proc/$pid/status"; }
# Sums from /metrics for the /v1/plan route: request count, request seconds,
# planner seconds.
plan_metrics() {
  curl -fsS "$base/metrics" | awk '
    /^efeplan_http_request_duration_seconds_count\{route="\/v1\/plan"\}/ {c=$2}
    /^efeplan_http_request_duration_seconds_sum\{route="\/v1\/plan"\}/ {s=$2}
    /^efeplan_planner_seconds_sum\{route="\/v1\/plan"\}/ {p=$2}
    END {printf "%s %s %s\n", (c==""?0:c), (s==""?0:s), (p==""?0:p)}'
}

# One request first: the answer must be a plan.
sed -n '/^wrk.body = \[=\[/,/^\]=\]/p' bench/wrk/plan.lua | sed '1d;$d' >"$tmp/body.json"
code="$(curl -sS -o "$tmp/first.json" -w '%{http_code}' -X POST \
  -H 'Content-Type: application/json' --data-binary "@$tmp/body.json" "$base/v1/plan")"
if [ "$code" != 200 ]; then
  echo "POST /v1/plan answered $code:" >&2; cat "$tmp/first.json" >&2; exit 1
fi
rss_idle="$(rss_kib)"

# CPU time (user + system) the server process has used, in clock ticks.
cpu_ticks() { awk '{print $14 + $15}' "/proc/$pid/stat"; }
overhead_between() {  # c0 s0 p0 c1 s1 p1 -> "X ms (request Y ms - planner Z ms, mean over N)"
  awk -v c0="$1" -v s0="$2" -v p0="$3" -v c1="$4" -v s1="$5" -v p1="$6" \
    'BEGIN { n = c1 - c0; if (n <= 0) { print "n/a"; exit }
             printf "%.3f ms (request %.3f ms - planner %.3f ms, mean over %d)", \
               ((s1 - s0) - (p1 - p0)) / n * 1000, (s1 - s0) / n * 1000, (p1 - p0) / n * 1000, n }'
}

# Overhead without contention: one connection, one request at a time.
read -r q0 r0 t0 < <(plan_metrics)
wrk -t1 -c1 -d5s -s bench/wrk/plan.lua "$base/v1/plan" >/dev/null
read -r q1 r1 t1 < <(plan_metrics)
overhead_serial="$(overhead_between "$q0" "$r0" "$t0" "$q1" "$r1" "$t1")"

read -r c0 s0 p0 < <(plan_metrics)
cpu0="$(cpu_ticks)"
wrk -t"$threads" -c"$conns" -d"$duration" --latency -s bench/wrk/plan.lua "$base/v1/plan" \
  >"$tmp/wrk.txt"
cpu1="$(cpu_ticks)"
read -r c1 s1 p1 < <(plan_metrics)
cpu_per_request="$(awk -v a="$cpu0" -v b="$cpu1" -v c0="$c0" -v c1="$c1" -v hz="$(getconf CLK_TCK)" \
  'BEGIN { n = c1 - c0; if (n <= 0) { print "n/a"; exit } printf "%.3f ms", (b - a) / hz / n * 1000 }')"

rps="$(awk '/^Requests\/sec:/ {print $2}' "$tmp/wrk.txt")"
p50="$(awk '/^ +50%/ {print $2}' "$tmp/wrk.txt")"
p99="$(awk '/^ +99%/ {print $2}' "$tmp/wrk.txt")"
non2xx="$(awk '/Non-2xx or 3xx responses:/ {print $5}' "$tmp/wrk.txt")"
sock="$(awk '/Socket errors:/ {gsub(",", ""); print $4+$6+$8+$10}' "$tmp/wrk.txt")"
errors=$(( ${non2xx:-0} + ${sock:-0} ))
overhead="$(overhead_between "$c0" "$s0" "$p0" "$c1" "$s1" "$p1")"

# Keep going until the server has answered $total plan requests, then read
# its RSS again (bounded: at most 60 more wrk rounds).
for _ in $(seq 60); do
  read -r c _ _ < <(plan_metrics)
  [ "${c%.*}" -ge "$total" ] && break
  wrk -t"$threads" -c"$conns" -d5s -s bench/wrk/plan.lua "$base/v1/plan" >/dev/null
done
read -r served _ _ < <(plan_metrics)
rss_after="$(rss_kib)"

echo "POST /v1/plan, wrk -t$threads -c$conns -d$duration, $(nproc) cores"
echo "  requests/s        $rps"
echo "  latency p50       $p50"
echo "  latency p99       $p99"
echo "  errors            $errors (non-2xx ${non2xx:-0}, socket ${sock:-0})"
echo "  server overhead   $overhead under load"
echo "  server overhead   $overhead_serial, one connection"
echo "  server CPU        $cpu_per_request per request under load (user + system, planner included)"
echo "  RSS idle          $((rss_idle / 1024)) MiB ($rss_idle KiB)"
echo "  RSS after ${served%.*} requests  $((rss_after / 1024)) MiB ($rss_after KiB)"
sed -n '1,/^Requests\/sec/p' "$tmp/wrk.txt" | sed 's/^/  | /'
