#!/usr/bin/env bash
# What a browser waits for, on the release server with the real dashboard
# (web/): the page and every file web/static-files.txt lists, fetched one
# after another on one kept-alive connection with a browser's
# Accept-Encoding (cold: nothing cached; warm: every file revalidated with
# its ETag), then a 40-trial run's trajectories, every page, compressed and
# not. Also what compressing an API answer costs against what it saves: the
# trajectories' JSON through gzip 1, gzip 6 and Brotli 5 (zlib/brotli CLIs
# are not needed: the server's own answers are compared).
#
# Usage: bench/http/dashboard.sh        (builds the release preset if needed)
# Environment: EFEPLAN_SERVER (path of the binary), REPEATS (5).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
bin="${EFEPLAN_SERVER:-$root/build/release/server/efeplan-server}"
repeats="${REPEATS:-5}"
accept='Accept-Encoding: gzip, deflate, br'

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

t_start="$(date +%s.%N)"
"$bin" --host 127.0.0.1 --port 0 --db "$tmp/bench.db" --web-root "$root/web" --workers 1 \
  --run-threads 2 >"$tmp/server.out" 2>"$tmp/server.err" &
pid=$!
port=""
for _ in $(seq 300); do
  port="$(sed -n 's|^listening on http://127\.0\.0\.1:\([0-9]*\)$|\1|p' "$tmp/server.out")"
  [ -n "$port" ] && break
  kill -0 "$pid" 2>/dev/null || { cat "$tmp/server.err" >&2; exit 1; }
  sleep 0.05
done
[ -n "$port" ] || { echo "the server printed no port" >&2; exit 1; }
base="http://127.0.0.1:$port"
for _ in $(seq 200); do curl -fsS "$base/healthz" >/dev/null 2>&1 && break; sleep 0.05; done
t_ready="$(date +%s.%N)"
printf 'start-up with the dashboard (read and compressed once): %.2f s\n' \
  "$(echo "$t_ready - $t_start" | bc -l)"

# The files: the manifest, expanded as the server does (web/ relative).
files=(/)
while read -r line; do
  line="${line%%#*}"; line="$(echo "$line" | tr -d '[:space:]')"
  [ -z "$line" ] && continue
  for f in $(cd web && ls -d $line 2>/dev/null); do files+=("/$f"); done
done < web/static-files.txt
urls=()
for f in "${files[@]}"; do urls+=("$base$f"); done

# One curl, one connection, the files in turn: time_total of each.
fetch_all() {  # extra curl arguments...
  local args=()
  for u in "${urls[@]}"; do args+=(-o /dev/null "$u"); done
  curl -sS -H "$accept" "$@" -w '%{http_code} %{size_download} %{time_total} %{url_effective}\n' \
    "${args[@]}"
}
echo
echo "page and its ${#files[@]} files, one connection, $accept:"
best_cold=""
best_warm=""
for r in $(seq "$repeats"); do
  cold="$(fetch_all)"
  cold_total="$(echo "$cold" | awk '{s += $3} END {printf "%.4f", s}')"
  cold_bytes="$(echo "$cold" | awk '{s += $2} END {print s}')"
  # Warm: each file revalidated with the ETag it was sent with.
  etags=()
  for u in "${urls[@]}"; do
    etags+=("$(curl -sS -H "$accept" -o /dev/null -D - "$u" | tr -d '\r' |
      sed -n 's/^[Ee][Tt][Aa][Gg]: //p')")
  done
  warm=""
  for i in "${!urls[@]}"; do
    warm+="$(curl -sS -H "$accept" -H "If-None-Match: ${etags[$i]}" -o /dev/null \
      -w '%{http_code} %{size_download} %{time_total}\n' "${urls[$i]}")"$'\n'
  done
  warm_total="$(echo "$warm" | awk 'NF {s += $3} END {printf "%.4f", s}')"
  not_modified="$(echo "$warm" | awk '$1 == 304' | wc -l)"
  [ -z "$best_cold" ] && { echo "$cold" | awk '{printf "  %s %8d bytes %6.1f ms  %s\n", $1, $2, $3 * 1000, $4}' | sed "s|$base||"; }
  printf '  run %d: cold %.1f ms for %d bytes; warm %.1f ms (%d of %d answered 304)\n' "$r" \
    "$(echo "$cold_total * 1000" | bc -l)" "$cold_bytes" "$(echo "$warm_total * 1000" | bc -l)" \
    "$not_modified" "${#urls[@]}"
  if [ -z "$best_cold" ] || (( $(echo "$cold_total < $best_cold" | bc -l) )); then best_cold="$cold_total"; fi
  if [ -z "$best_warm" ] || (( $(echo "$warm_total < $best_warm" | bc -l) )); then best_warm="$warm_total"; fi
done
printf 'page + every file: best cold %.1f ms, best warm %.1f ms (goal <= 500 ms)\n' \
  "$(echo "$best_cold * 1000" | bc -l)" "$(echo "$best_warm * 1000" | bc -l)"

# A 40-trial run: 2 agents x 20 repetitions of the paper's scenario.
echo
id="$(curl -sS -X POST -H 'Content-Type: application/json' --data-binary \
  '{"preset": "kouw2024", "agents": ["EFE1", "EFE2"], "repetitions": 20, "seed": 1}' \
  "$base/v1/runs" | sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p')"
[ -n "$id" ] || { echo "the run was not accepted" >&2; exit 1; }
for _ in $(seq 1200); do
  status="$(curl -sS "$base/v1/runs/$id" | sed -n 's/.*"status":"\([a-z]*\)".*/\1/p')"
  [ "$status" = done ] && break
  [ "$status" = failed ] && { echo "the run failed" >&2; exit 1; }
  sleep 0.25
done
[ "$status" = done ] || { echo "the run did not finish" >&2; exit 1; }

# Every page of its trajectories, following next_offset.
all_pages() {  # limit, extra curl args...
  local limit="$1"; shift
  local offset=0 total=0 bytes=0 pages=0
  while :; do
    local out
    out="$(curl -sS "$@" -D "$tmp/h" -o "$tmp/page" -w '%{time_total} %{size_download}' \
      "$base/v1/runs/$id/trajectories?limit=$limit&offset=$offset")"
    total="$(echo "$total + ${out% *}" | bc -l)"
    bytes=$((bytes + ${out#* }))
    pages=$((pages + 1))
    local body
    if grep -qi '^content-encoding: gzip' "$tmp/h"; then body="$(gzip -dc <"$tmp/page")"; else body="$(cat "$tmp/page")"; fi
    local next
    next="$(echo "$body" | sed -n 's/.*"next_offset":\([0-9]*\).*/\1/p')"
    [ -z "$next" ] && break
    offset="$next"
  done
  printf '%.1f ms, %d bytes on the wire, %d pages' "$(echo "$total * 1000" | bc -l)" "$bytes" "$pages"
}
echo "a 40-trial run's trajectories (2 agents x 20 repetitions, 30 steps):"
for r in $(seq "$repeats"); do
  printf '  run %d: default pages, gzip: %s; limit=200, gzip: %s; limit=200, identity: %s\n' "$r" \
    "$(all_pages 20 -H "$accept")" "$(all_pages 200 -H "$accept")" \
    "$(all_pages 200 -H 'Accept-Encoding: identity')"
done

awk '/^VmHWM:/ {printf "server peak RSS after it all: %.1f MiB\n", $2 / 1024}' "/proc/$pid/status"

# The cost of compressing an API answer against the bytes it saves.
curl -sS -H 'Accept-Encoding: identity' -o "$tmp/traj.json" \
  "$base/v1/runs/$id/trajectories?limit=200"
size="$(stat -c %s "$tmp/traj.json")"
echo
echo "compressing the 40 trials' JSON ($size bytes) once, on this machine:"
for level in 1 6 9; do
  t0="$(date +%s.%N)"
  for _ in $(seq 10); do gzip -"$level" -c "$tmp/traj.json" >"$tmp/traj.gz"; done
  t1="$(date +%s.%N)"
  printf '  gzip -%d: %d bytes, %.1f ms\n' "$level" "$(stat -c %s "$tmp/traj.gz")" \
    "$(echo "($t1 - $t0) * 100" | bc -l)"
done
echo "  (at 100 Mbit/s each MB sent costs 84 ms; on loopback almost nothing)"
