#!/usr/bin/env bash
# Slow clients against the release efeplan-server, with Debian's
# slowhttptest: slow heads (Slowloris, -H), slow bodies (-B) and slow reads
# (-X), each with 500 connections, while /healthz is probed every 100 ms.
# Prints, per mode, the connections slowhttptest held at most, /healthz
# n / p50 / p99 / max / failures, and the server's RSS; fails if /healthz
# ever failed or the server died.
#
# Usage: tests/hardening/slow_clients.sh
# Environment: SLOW_SECONDS_H, SLOW_SECONDS_B, SLOW_SECONDS_X (60 each),
#   SLOW_CONNECTIONS (500), EFEPLAN_SERVER (the binary).
# A scripted check (about three and a half minutes), not part of CTest; the front door
# tests (tests/server/front_door_test.cpp) cover the same mechanism in CI.
set -euo pipefail
. "$(dirname "$0")/lib.sh"
trap hd_cleanup EXIT
command -v slowhttptest >/dev/null || { hd_log "slowhttptest is missing: scripts/bootstrap.sh --test installs it"; exit 1; }
hd_build
hd_start
conns="${SLOW_CONNECTIONS:-500}"
status=0
printf '%-6s %-10s %-9s %-8s %-8s %-8s %-8s %-9s %s\n' mode seconds held_max \
  healthz p50_ms p99_ms max_ms failures rss_mib
for mode in H B X; do
  var="SLOW_SECONDS_$mode"
  seconds="${!var:-}"
  [ -n "$seconds" ] || seconds=60
  case "$mode" in
    H) url="$hd_base/v1/plan"; extra=(-t POST -i 5) ;;
    B) url="$hd_base/v1/plan"; extra=(-t POST -i 5 -s 65536) ;;
    X) url="$hd_base/v1/openapi.json"; extra=(-k 3 -n 2 -w 1 -y 4 -z 1) ;;
  esac
  slowhttptest "-$mode" -c "$conns" -r 250 -l "$seconds" -p 3 -u "$url" "${extra[@]}" \
    -g -o "$hd_tmp/slow_$mode" >"$hd_tmp/slow_$mode.log" 2>&1 &
  slow_pid=$!
  sleep 3  # let it open its connections
  hd_probe "$hd_base/healthz" "$(( seconds - 4 ))" 0.1 "$hd_tmp/probe_$mode.txt"
  wait "$slow_pid" || true
  held="$(awk -F, 'NR > 1 && $4 + 0 > m { m = $4 + 0 } END { print m + 0 }' "$hd_tmp/slow_$mode.csv" 2>/dev/null || echo '?')"
  read -r n p50 p99 mx < <(hd_percentiles "$hd_tmp/probe_$mode.txt" 2)
  failures="$(awk '$1 != 200' "$hd_tmp/probe_$mode.txt" | wc -l)"
  if ! kill -0 "$hd_pid" 2>/dev/null; then
    hd_log "the server died during -$mode"; cat "$hd_tmp/server.err" >&2; exit 1
  fi
  rss="$(awk -v k="$(hd_rss_kib)" 'BEGIN { printf "%.1f", k / 1024 }')"
  printf '%-6s %-10s %-9s %-8s %-8s %-8s %-8s %-9s %s\n' "-$mode" "$seconds" "$held" "$n" \
    "$p50" "$p99" "$mx" "$failures" "$rss"
  [ "$failures" -eq 0 ] || status=1
done
grep -c "by=front_door" "$hd_tmp/server.err" >/dev/null 2>&1 || true
[ "$status" -eq 0 ] && hd_log "slow clients: PASS (/healthz never failed)" || hd_log "slow clients: FAIL"
exit "$status"
