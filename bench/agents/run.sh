#!/usr/bin/env bash
# HTTP benchmark of agent steps (POST /v1/agents/{id}/steps) on the paper's
# set-up: starts the server on a free loopback port with a throw-away SQLite
# database (WAL, synchronous = NORMAL: every step is committed before its
# answer), then runs bench/agents/load.cpp twice:
#   1. one kept-alive connection, one agent, STEPS (2000) steps: p50 / p99
#      (cpp-httplib's client), then the same with a plain-socket client;
#   2. AGENTS (1000) agents stepped round-robin by CONNECTIONS (64)
#      kept-alive connections, ROUNDS (3) steps each: steps/s, p50 / p99,
#      errors (must be 0).
# and prints the server's CPU time per step.
#
# Usage: bench/agents/run.sh [BUILD_DIR]   (default build/dev; it needs the
#   targets efeplan-server and efeplan-agents-load)
# Environment: STEPS, AGENTS, CONNECTIONS, ROUNDS.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
build="${1:-$root/build/dev}"
bin="$build/server/efeplan-server"
load="$build/bench/efeplan-agents-load"
steps="${STEPS:-2000}"
agents="${AGENTS:-1000}"
conns="${CONNECTIONS:-64}"
rounds="${ROUNDS:-3}"
for f in "$bin" "$load"; do
  [ -x "$f" ] || { echo "missing $f: ninja -C $build efeplan-server efeplan-agents-load" >&2; exit 1; }
done

tmp="$(mktemp -d)"
pid=""
cleanup() {
  if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then kill -TERM "$pid"; wait "$pid" || true; fi
  rm -rf "$tmp"
}
trap cleanup EXIT

# Threads: one per connection (a kept-alive connection holds its thread);
# the agents limit fits the fleet; no access log (its lines are not the
# step's work).
"$bin" --host 127.0.0.1 --port 0 --db "$tmp/agents.db" --web-root "$root/web" \
  --threads $((conns + 8)) --max-connections $((conns + 64)) --keep-alive-max 1000000 \
  --max-agents $((agents + 10)) --no-access-log >"$tmp/out" 2>"$tmp/err" &
pid=$!
port=""
for _ in $(seq 1 300); do
  port="$(grep -o 'listening on http://127.0.0.1:[0-9]*' "$tmp/out" 2>/dev/null | grep -o '[0-9]*$' || true)"
  [ -n "$port" ] && break
  kill -0 "$pid" 2>/dev/null || { cat "$tmp/err" >&2; exit 1; }
  sleep 0.1
done
[ -n "$port" ] || { echo "the server did not start" >&2; exit 1; }

cpu() { awk '{print $14 + $15}' "/proc/$pid/stat"; }
tick="$(getconf CLK_TCK)"
echo "machine: $(nproc) CPUs, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), load average $(cut -d' ' -f1-3 /proc/loadavg)"
c0="$(cpu)"
"$load" single "$port" "$steps"
c1="$(cpu)"
echo "server CPU per step (single connection): $(awk -v a="$c0" -v b="$c1" -v t="$tick" -v n="$steps" 'BEGIN {printf "%.3f ms", (b - a) * 1000 / t / n}')"
"$load" single_raw "$port" "$steps"
c1="$(cpu)"
"$load" fleet "$port" "$agents" "$conns" "$rounds"
c2="$(cpu)"
echo "server CPU per step (fleet, creations included): $(awk -v a="$c1" -v b="$c2" -v t="$tick" -v n="$((agents * (rounds + 1)))" 'BEGIN {printf "%.3f ms", (b - a) * 1000 / t / n}')"
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
