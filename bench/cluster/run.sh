#!/usr/bin/env bash
# Several efeplan servers on one PostgreSQL database: trials per second with
# 1, 2 and 3 servers (each with one trial worker, --workers 1), against one
# server on SQLite; the per-trial store overhead (the seconds the trial
# workers spent claiming and recording, from each server's /metrics, per
# stored trial); and the take-over time: a server holding trials is killed
# with kill -9, and the time is measured until no claim of it is left (its
# leases expired and other servers took its trials), and until the run is
# done.
#
# PostgreSQL 15 runs in a temporary folder (as nobody when run as root), on
# a free loopback port, with its default durability (fsync on). Everything
# it starts is stopped on exit.
#
# Usage: bench/cluster/run.sh
# Environment: EFEPLAN_SERVER (the binary; default build/release, else
# build/dev), REPS (repetitions of each of the 2 agents, default 50), STEPS
# (30), LEASE_MS (2000), PG_BIN (/usr/lib/postgresql/15/bin).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
bin="${EFEPLAN_SERVER:-}"
if [ -z "$bin" ]; then
  bin="$root/build/release/server/efeplan-server"
  [ -x "$bin" ] || bin="$root/build/dev/server/efeplan-server"
fi
[ -x "$bin" ] || { echo "no efeplan-server at $bin (build it first)" >&2; exit 1; }
reps="${REPS:-50}"
steps="${STEPS:-30}"
lease_ms="${LEASE_MS:-2000}"
pg_bin="${PG_BIN:-/usr/lib/postgresql/15/bin}"
trials=$((2 * reps))

tmp="$(mktemp -d)"
as_user=()
if [ "$(id -u)" = 0 ]; then
  chown nobody: "$tmp"
  as_user=(runuser -u nobody --)
fi
pids=()
pg_up=0
cleanup() {
  for p in "${pids[@]}"; do kill -KILL "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done
  if [ "$pg_up" = 1 ]; then
    "${as_user[@]}" "$pg_bin/pg_ctl" -D "$tmp/data" -m immediate -w -t 30 stop >/dev/null 2>&1 || true
  fi
  rm -rf "$tmp"
}
trap cleanup EXIT

"${as_user[@]}" "$pg_bin/initdb" -D "$tmp/data" -U efeplan --auth=trust -E UTF8 --locale=C \
  >"$tmp/initdb.log" 2>&1
port=""
for _ in 1 2 3 4 5; do
  candidate=$((20000 + RANDOM % 40000))
  if "${as_user[@]}" "$pg_bin/pg_ctl" -D "$tmp/data" -l "$tmp/pg.log" -w -t 60 \
       -o "-p $candidate -k $tmp -c listen_addresses=127.0.0.1" start >/dev/null 2>&1; then
    port="$candidate"; pg_up=1; break
  fi
done
[ -n "$port" ] || { echo "PostgreSQL did not start:" >&2; tail "$tmp/pg.log" >&2; exit 1; }
psql_q() { psql -X -A -t -h 127.0.0.1 -p "$port" -U efeplan -d "$1" -c "$2"; }

# start_server NAME DB [ARGS...]: starts one, sets $server_pid and $server_port.
start_server() {
  local name="$1" db="$2"; shift 2
  "$bin" --host 127.0.0.1 --port 0 --db "$db" --workers 1 --run-threads 1 \
    --web-root "$root/web" "$@" >"$tmp/$name.out" 2>"$tmp/$name.err" &
  server_pid=$!
  pids+=("$server_pid")
  server_port=""
  for _ in $(seq 300); do
    server_port="$(sed -n 's/^listening on http:\/\/127\.0\.0\.1:\([0-9]*\)$/\1/p' "$tmp/$name.out")"
    [ -n "$server_port" ] && break
    sleep 0.1
  done
  [ -n "$server_port" ] || { echo "server $name did not start:" >&2; cat "$tmp/$name.err" >&2; exit 1; }
}

request() {
  printf '{"name":"bench","preset":"kouw2024","scenario":{"steps":%d},"agents":["EFE1","EFE2"],"repetitions":%d,"seed":%d}' \
    "$steps" "$1" "$2"
}
submit() { curl -sf -X POST "localhost:$1/v1/runs" -H 'Content-Type: application/json' -d "$2" | jq -r .id; }
status() { curl -sf "localhost:$1/v1/runs/$2" | jq -r .status 2>/dev/null || echo unknown; }
wait_done() {
  for _ in $(seq 6000); do
    case "$(status "$1" "$2")" in done) return 0 ;; failed|cancelled) return 1 ;; esac
    sleep 0.1
  done
  return 1
}
metric() { curl -sf "localhost:$1/metrics" | awk -v k="$2" '$1 == k { print $2 }'; }
now() { date +%s.%N; }

echo "efeplan-server: $bin"
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'); load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "run: kouw2024, 2 agents x $reps repetitions x $steps steps = $trials trials; lease ${lease_ms} ms"
echo

# One server on SQLite: the reference.
start_server sqlite "$tmp/bench.db"
t0="$(now)"
id="$(submit "$server_port" "$(request "$reps" 1)")"
wait_done "$server_port" "$id"
t1="$(now)"
kill -TERM "$server_pid"; wait "$server_pid" 2>/dev/null || true
sqlite_rate="$(echo "$trials / ($t1 - $t0)" | bc -l)"
printf '%-22s %8.2f trials/s  (%.1f s)\n' "sqlite, 1 server" "$sqlite_rate" "$(echo "$t1 - $t0" | bc -l)"

for n in 1 2 3; do
  psql_q postgres "CREATE DATABASE bench$n" >/dev/null
  uri="postgresql://efeplan@127.0.0.1:$port/bench$n"
  ports=(); spids=()
  for i in $(seq "$n"); do
    start_server "pg$n-$i" "$uri" --lease-ms "$lease_ms"
    ports+=("$server_port"); spids+=("$server_pid")
  done
  t0="$(now)"
  id="$(submit "${ports[0]}" "$(request "$reps" 1)")"
  wait_done "${ports[0]}" "$id"
  t1="$(now)"
  store=0; sim=0; rec=0; shares=""
  for p in "${ports[@]}"; do
    s="$(metric "$p" efeplan_cluster_store_seconds)"; m="$(metric "$p" efeplan_cluster_simulate_seconds)"
    r="$(metric "$p" efeplan_cluster_trials_recorded)"
    store="$(echo "$store + $s" | bc -l)"; sim="$(echo "$sim + $m" | bc -l)"; rec=$((rec + r))
    shares="$shares $r"
  done
  for p in "${spids[@]}"; do kill -TERM "$p"; wait "$p" 2>/dev/null || true; done
  rate="$(echo "$trials / ($t1 - $t0)" | bc -l)"
  printf '%-22s %8.2f trials/s  (%.1f s; x%.2f of sqlite; trials per server:%s)\n' \
    "postgresql, $n server(s)" "$rate" "$(echo "$t1 - $t0" | bc -l)" \
    "$(echo "$rate / $sqlite_rate" | bc -l)" "$shares"
  printf '%-22s %8.2f ms per trial in the store (claim + record), %.1f ms simulating\n' "" \
    "$(echo "1000 * $store / $rec" | bc -l)" "$(echo "1000 * $sim / $rec" | bc -l)"
done

# Take-over: two servers, one killed while it holds a trial (tried again,
# with a new victim, when the kill fell between two of its trials).
psql_q postgres "CREATE DATABASE takeover" >/dev/null
uri="postgresql://efeplan@127.0.0.1:$port/takeover"
start_server survivor "$uri" --lease-ms "$lease_ms"; survivor_port="$server_port"
for attempt in 1 2 3 4 5; do
  start_server "victim$attempt" "$uri" --lease-ms "$lease_ms"
  victim_pid="$server_pid"; victim_port="$server_port"
  id="$(submit "$victim_port" "$(request "$reps" $((attempt + 1)))")"
  for _ in $(seq 3000); do
    [ "$(metric "$victim_port" efeplan_cluster_trials_recorded)" -ge 2 ] &&
      [ "$(metric "$victim_port" efeplan_cluster_trials_in_flight)" -ge 1 ] && break
    sleep 0.02
  done
  kill -KILL "$victim_pid"
  t_kill="$(now)"
  wait "$victim_pid" 2>/dev/null || true
  held="$(psql_q takeover "SELECT count(*) FROM claims WHERE owner LIKE '%:$victim_pid:%'")"
  if [ "$held" -ge 1 ]; then
    for _ in $(seq 6000); do
      [ "$(psql_q takeover "SELECT count(*) FROM claims WHERE owner LIKE '%:$victim_pid:%'")" = 0 ] && break
      sleep 0.02
    done
    t_taken="$(now)"
    wait_done "$survivor_port" "$id"
    t_done="$(now)"
    printf 'take-over: the killed server held %d claim(s); all were taken %.2f s after kill -9 (lease %d ms, renewed every %d ms); the run was done %.2f s after it\n' \
      "$held" "$(echo "$t_taken - $t_kill" | bc -l)" "$lease_ms" "$((lease_ms / 4))" "$(echo "$t_done - $t_kill" | bc -l)"
    exit 0
  fi
  echo "take-over: attempt $attempt: the kill fell between two trials; again"
  wait_done "$survivor_port" "$id"
done
echo "take-over: no kill hit a held trial in 5 attempts" >&2
exit 1
