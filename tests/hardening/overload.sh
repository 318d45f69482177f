#!/usr/bin/env bash
# Overload of POST /v1/plan (the paper's first planning step, with the
# horizon OVERLOAD_HORIZON) on the release efeplan-server with its default
# admission (by queueing delay: --queue-target-ms, --queue-interval-ms),
# driven by wrk. This is open-loop overload: each connection pauses and then
# sends, so the offered rate does not follow the server's answers. The paper's horizon 5 costs about 0.2 ms,
# more plans a second than one CPU of wrk can offer ten times over on this
# kind of machine; horizon 20 (about 2 ms) can be.
#  1. Unloaded: a probe alone (20 plans and 20 /healthz a second, each from
#     one curl process on a kept-alive connection) gives the unloaded
#     latencies.
#  2. Capacity: wrk back to back (closed loop) on 16 connections: served
#     requests a second (every one is admitted).
#  3. 2x and 10x: wrk paced (bench/wrk/plan_paced.lua) to offer about 2 and
#     10 times that rate for OVERLOAD_SECONDS each, with the probe running.
# Prints offered / served / refused rates, the refusals' Retry-After, the
# probe's admitted-plan p50/p99, refused-plan p99 and /healthz p99, and the
# server's state after. Fails if the server died, /healthz failed, a
# refusal lacked Retry-After, the admitted p99 exceeded twice the unloaded
# p99 plus twice --queue-target-ms (what admission lets a request wait), the
# refused p99 exceeded half the target (a refusal must come well before an
# admitted answer would), or wrk offered less than 3/4 of the asked load, so
# that a load generator too weak for the test cannot pass it.
#
# Where the load comes from (OVERLOAD_ISOLATION):
#   split   the load generator and the probe act as a second host: they run
#           in their own network namespace, reaching the server over a veth
#           pair, on their own CPUs (taskset), while the server keeps the
#           other half of the machine's CPUs (its default --max-inflight
#           follows its affinity mask). Needs root, iproute2 and >= 2 CPUs.
#   shared  wrk (niced) and the probe share the server's CPUs over loopback:
#           the figures then include the generator's CPU use.
#   auto    (default) split where possible, else shared.
#
# Usage: tests/hardening/overload.sh
# Environment: OVERLOAD_SECONDS (60), CAPACITY_SECONDS (20),
#   OVERLOAD_HORIZON (20), OVERLOAD_ISOLATION (auto), EFEPLAN_SERVER,
#   OVERLOAD_SERVER_FLAGS (extra server flags, e.g. "--max-queued 0"),
#   OVERLOAD_FACTORS (the loads as multiples of the capacity; "2 10"),
#   OVERLOAD_CONNECTIONS (wrk connections, 768).
# A scripted check (about three minutes), not part of CTest.
set -euo pipefail
. "$(dirname "$0")/lib.sh"
command -v wrk >/dev/null || { hd_log "wrk is missing: scripts/bootstrap.sh --test installs it"; exit 1; }

isolation="${OVERLOAD_ISOLATION:-auto}"
ns="efeplan-lg-$$"
cleanup() {
  hd_cleanup
  [ "$isolation" = split ] && ip netns del "$ns" 2>/dev/null
  return 0
}
trap cleanup EXIT
split_possible() {
  [ "$(id -u)" -eq 0 ] && [ "$(nproc)" -ge 2 ] && command -v ip >/dev/null &&
    command -v taskset >/dev/null
}
case "$isolation" in
  auto) if split_possible; then isolation=split; else isolation=shared; fi ;;
  split) split_possible || { hd_log "split needs root, iproute2, taskset and 2 CPUs"; exit 1; } ;;
  shared) ;;
  *) hd_log "OVERLOAD_ISOLATION must be split, shared or auto"; exit 2 ;;
esac

client=()         # what wrk runs under
wrk_threads=2
if [ "$isolation" = split ]; then
  cpus="$(nproc)"
  half=$(( cpus / 2 ))
  server_cpus="0-$(( half - 1 ))"
  client_cpus="$half-$(( cpus - 1 ))"
  octet=$(( $$ % 200 + 20 ))
  host_if="efh$$"
  ns_if="efg$$"
  ip netns add "$ns"
  ip link add "$host_if" type veth peer name "$ns_if"
  ip link set "$ns_if" netns "$ns"
  ip addr add "10.213.$octet.1/30" dev "$host_if"
  ip link set "$host_if" up
  ip netns exec "$ns" ip addr add "10.213.$octet.2/30" dev "$ns_if"
  ip netns exec "$ns" ip link set "$ns_if" up
  ip netns exec "$ns" ip link set lo up
  hd_host="10.213.$octet.1"
  hd_wrap=(taskset -c "$server_cpus")
  client=(ip netns exec "$ns" taskset -c "$client_cpus")
  hd_client=("${client[@]}")
  wrk_threads=$(( cpus - half ))
  hd_log "split: server on CPUs $server_cpus at $hd_host; wrk and the probe on CPUs $client_cpus in netns $ns over a veth pair"
else
  hd_log "shared: wrk (nice 10), the probe and the server share all CPUs over loopback"
fi
hd_build
# shellcheck disable=SC2086 # OVERLOAD_SERVER_FLAGS is a list of flags
hd_start ${OVERLOAD_SERVER_FLAGS:-}
seconds="${OVERLOAD_SECONDS:-60}"
cap_seconds="${CAPACITY_SECONDS:-20}"
lua="$hd_root/bench/wrk/plan_paced.lua"
body="$hd_tmp/plan.json"
horizon="${OVERLOAD_HORIZON:-20}"
# The request body of bench/wrk/plan.lua with that horizon, for wrk and the probe.
awk '/^wrk.body = \[=\[/ {on = 1; next} /^\]=\]/ {on = 0} on' "$hd_root/bench/wrk/plan.lua" |
  sed "s/\"horizon\": 5,/\"horizon\": $horizon,/" >"$body"
grep -q "\"horizon\": $horizon," "$body" || { hd_log "could not set the horizon in the body"; exit 1; }
export BODY_FILE="$body"
inflight="$(sed -n 's/^  max-inflight *//p' "$hd_tmp/server.out")"
queued="$(sed -n 's/^  max-queued *//p' "$hd_tmp/server.out")"
target_ms="$(sed -n 's/^  queue-target-ms *//p' "$hd_tmp/server.out")"
interval_ms="$(sed -n 's/^  queue-interval-ms *//p' "$hd_tmp/server.out")"
admitted=16
hd_log "server: $inflight executing, waiting: $queued, queue target $target_ms ms over $interval_ms ms; plan horizon $horizon"

probe() {  # probe SECONDS TAG: plan and healthz probes side by side
  hd_probe_steady "$hd_base/v1/plan" "$1" 20 "$hd_tmp/plan_$2.txt" \
    -X POST -H 'Content-Type: application/json' --data-binary "@$body" &
  local p1=$!
  hd_probe_steady "$hd_base/healthz" "$1" 20 "$hd_tmp/healthz_$2.txt" &
  local p2=$!
  wait "$p1" "$p2"
}
stat_of() {  # stat_of FILE STATUS: "n p50 p99 max" of that status's latencies
  awk -v s="$2" '$1 == s' "$1" >"$1.$2"
  hd_percentiles "$1.$2" 2
}
served_rate() {  # from a wrk output with plan_paced.lua's lines
  awk -v d="$2" '$1 == "status" && $2 == 200 { printf "%.0f", $3 / d }' "$1"
}
status_count() { awk -v s="$2" '$1 == "status" && $2 == s { print $3 }' "$1" | head -1; }

# 1. Unloaded.
probe 30 unloaded
read -r base_n base_p50 base_p99 _ < <(stat_of "$hd_tmp/plan_unloaded.txt" 200)
read -r _ _ base_h99 _ < <(stat_of "$hd_tmp/healthz_unloaded.txt" 200)
hd_log "unloaded: plan p50 $base_p50 ms, p99 $base_p99 ms ($base_n probes); /healthz p99 $base_h99 ms (probe, curl)"

# 2. Capacity.
PACE_MS=0 "${client[@]}" nice -n 10 wrk -t"$wrk_threads" -c"$admitted" -d"${cap_seconds}s" --latency -s "$lua" "$hd_base/v1/plan" \
  >"$hd_tmp/wrk_capacity.txt"
capacity="$(served_rate "$hd_tmp/wrk_capacity.txt" "$cap_seconds")"
refused_cap="$(status_count "$hd_tmp/wrk_capacity.txt" 503)"
hd_log "capacity: $capacity plans/s on $admitted connections (refused: ${refused_cap:-0})"
[ "${capacity:-0}" -gt 0 ] || { hd_log "no capacity measured"; cat "$hd_tmp/wrk_capacity.txt" >&2; exit 1; }

status=0
printf '\n%-5s %-7s %-9s %-9s %-9s %-11s %-13s %-13s %-13s %-12s %s\n' load conns offered/s \
  served/s refused/s retry_after admitted_p50 admitted_p99 refused_p99 healthz_p99 healthz_fail
for factor in ${OVERLOAD_FACTORS:-2 10}; do
  target="$(awk -v f="$factor" -v c="$capacity" 'BEGIN { printf "%d", f * c }')"
  # Enough connections that, were nothing refused, their queue would be
  # longer than --queue-target-ms (conns / capacity - pace > target): with
  # fewer, paced connections are a closed loop with think time, which the
  # server serves (bench/wrk/closed_loop.sh) rather than refuses.
  conns="${OVERLOAD_CONNECTIONS:-768}"
  # Each connection waits PACE_MS on average before each request:
  # conns / (pace + latency) = target.
  pace=$(( conns * 1000 / target ))
  [ "$pace" -ge 1 ] || pace=1
  PACE_MS="$pace" "${client[@]}" nice -n 10 wrk -t"$wrk_threads" -c"$conns" -d"${seconds}s" --timeout 10s -s "$lua" \
    "$hd_base/v1/plan" >"$hd_tmp/wrk_$factor.txt" &
  wrk_pid=$!
  sleep 2
  probe "$(( seconds - 4 ))" "x$factor"
  wait "$wrk_pid" || true
  total="$(awk '/requests in/ {print $1}' "$hd_tmp/wrk_$factor.txt")"
  offered=$(( ${total:-0} / seconds ))
  served="$(served_rate "$hd_tmp/wrk_$factor.txt" "$seconds")"
  refused_n="$(status_count "$hd_tmp/wrk_$factor.txt" 503)"
  refused=$(( ${refused_n:-0} / seconds ))
  retry="$(awk '$1 == "retry_after" {print $2}' "$hd_tmp/wrk_$factor.txt")"
  read -r a_n a50 a99 _ < <(stat_of "$hd_tmp/plan_x$factor.txt" 200)
  read -r _ _ r99 _ < <(stat_of "$hd_tmp/plan_x$factor.txt" 503)
  read -r _ _ h99 _ < <(stat_of "$hd_tmp/healthz_x$factor.txt" 200)
  hfail="$(awk '$1 != 200' "$hd_tmp/healthz_x$factor.txt" | wc -l)"
  printf '%-5s %-7s %-9s %-9s %-9s %-11s %-13s %-13s %-13s %-12s %s\n' "${factor}x" "$conns" \
    "$offered" "$served" "$refused" "$retry" "$a50" "$a99" "$r99" "$h99" "$hfail"
  grep -E '^status|^socket_errors' "$hd_tmp/wrk_$factor.txt" | sed 's/^/      wrk: /'
  awk -v o="$offered" -v s="$served" -v c="$capacity" -v n="$a_n" -v a="$a99" -v b="$base_p99" \
    'BEGIN { printf "      offered %.1fx capacity, served %.0f%% of capacity; %d admitted probes, p99 %.2fx unloaded\n", o / c, 100 * s / c, n, (a == "-" ? 0 : a / b) }'
  if ! kill -0 "$hd_pid" 2>/dev/null; then
    hd_log "the server died at ${factor}x"; cat "$hd_tmp/server.err" >&2; exit 1
  fi
  [ "$hfail" -eq 0 ] || { hd_log "/healthz failed $hfail times at ${factor}x"; status=1; }
  [ "$refused" -eq 0 ] || [ "$retry" = 1 ] || { hd_log "refusals without Retry-After: 1"; status=1; }
  # wrk must have offered at least three quarters of the asked load.
  if awk -v o="$offered" -v f="$factor" -v c="$capacity" 'BEGIN { exit !(o < 0.75 * f * c) }'; then
    hd_log "wrk offered only $offered/s, under 3/4 of ${factor}x the capacity"; status=1
  fi
  if [ "$a99" != "-" ] && awk -v a="$a99" -v b="$base_p99" -v t="$target_ms" 'BEGIN { exit !(a > 2 * b + 2 * t) }'; then
    hd_log "admitted p99 $a99 ms is over twice the unloaded $base_p99 ms plus twice the $target_ms ms target at ${factor}x"; status=1
  fi
  if [ "$r99" != "-" ] && awk -v r="$r99" -v t="$target_ms" 'BEGIN { exit !(r > t / 2) }'; then
    hd_log "refused p99 $r99 ms is not fast (over half the $target_ms ms target) at ${factor}x"; status=1
  fi
done
printf '\n%s: unloaded plan p99 %s ms, /healthz p99 %s ms; capacity %s plans/s; RSS %s KiB after\n' \
  "$isolation" "$base_p99" "$base_h99" "$capacity" "$(hd_rss_kib)"
[ "$status" -eq 0 ] && hd_log "overload: PASS" || hd_log "overload: FAIL"
exit "$status"
