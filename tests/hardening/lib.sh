# Shared by the scripted hardening checks (slow_clients.sh, overload.sh):
# starting the release efeplan-server on a free loopback port with a
# throw-away database, stopping it, percentiles. Sourced, not run.
#
# Environment: EFEPLAN_SERVER (the binary; default the release build, built
# when missing).

hd_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
hd_bin="${EFEPLAN_SERVER:-$hd_root/build/release/server/efeplan-server}"
hd_tmp="$(mktemp -d /tmp/efeplan-hardening.XXXXXX)"
hd_pid=""
hd_port=""
hd_host="127.0.0.1"  # the address the server listens on (hd_start)
hd_wrap=()           # a command the server runs under, e.g. (taskset -c 0)
hd_client=()         # a command the probe's curl runs under (hd_probe)

hd_log() { printf '%s %s\n' "$(date +%H:%M:%S)" "$*" >&2; }

hd_cleanup() {
  if [ -n "$hd_pid" ] && kill -0 "$hd_pid" 2>/dev/null; then
    kill -TERM "$hd_pid" 2>/dev/null || true
    for _ in $(seq 100); do kill -0 "$hd_pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$hd_pid" 2>/dev/null || true
  fi
  rm -rf "$hd_tmp"
}

hd_build() {
  if [ ! -x "$hd_bin" ]; then
    hd_log "building the release server"
    (cd "$hd_root" && cmake --preset release >/dev/null &&
      cmake --build --preset release --target efeplan-server -j "$(nproc)")
  fi
}

# hd_start [flags...]: starts the server (under hd_wrap, on hd_host); sets
# hd_pid, hd_port, hd_base.
hd_start() {
  mkdir -p "$hd_tmp/web"
  printf '<!doctype html><title>efeplan</title>\n' >"$hd_tmp/web/index.html"
  printf 'index.html\n' >"$hd_tmp/web/static-files.txt"
  "${hd_wrap[@]}" "$hd_bin" --host "$hd_host" --port 0 --db "$hd_tmp/hardening.db" --web-root "$hd_tmp/web" \
    --no-access-log "$@" >"$hd_tmp/server.out" 2>"$hd_tmp/server.err" &
  hd_pid=$!
  for _ in $(seq 300); do
    hd_port="$(sed -n "s|^listening on http://${hd_host//./\\.}:\([0-9]*\)\$|\1|p" "$hd_tmp/server.out")"
    [ -n "$hd_port" ] && break
    kill -0 "$hd_pid" 2>/dev/null || { cat "$hd_tmp/server.err" >&2; return 1; }
    sleep 0.1
  done
  [ -n "$hd_port" ] || { hd_log "the server printed no port"; return 1; }
  hd_base="http://$hd_host:$hd_port"
  for _ in $(seq 100); do curl -fsS "$hd_base/healthz" >/dev/null 2>&1 && return 0; sleep 0.1; done
  hd_log "the server does not answer /healthz"
  return 1
}

hd_rss_kib() { awk '/^VmRSS:/ {print $2}' "/proc/$hd_pid/status"; }

# hd_percentiles FILE COLUMN: "n p50 p99 max" of a column of numbers (ms).
hd_percentiles() {
  awk -v col="$2" '{print $col}' "$1" | sort -g | awk '
    { v[NR] = $1 }
    END {
      if (NR == 0) { print "0 - - -"; exit }
      i50 = int(0.50 * NR + 0.999999); if (i50 < 1) i50 = 1
      i99 = int(0.99 * NR + 0.999999); if (i99 < 1) i99 = 1
      printf "%d %.2f %.2f %.2f\n", NR, v[i50], v[i99], v[NR]
    }'
}

# hd_probe URL SECONDS INTERVAL OUT [curl args...]: one request every
# INTERVAL seconds for SECONDS, each line "status ms" in OUT. Bounded: it
# stops by itself.
hd_probe() {
  local url="$1" seconds="$2" interval="$3" out="$4"
  shift 4
  local end=$(( $(date +%s) + seconds ))
  : >"$out"
  while [ "$(date +%s)" -lt "$end" ]; do
    "${hd_client[@]}" curl -s -o /dev/null --max-time 10 -w '%{http_code} %{time_total}\n' "$@" "$url" |
      awk '{printf "%s %.3f\n", $1, $2 * 1000}' >>"$out" || echo "000 10000" >>"$out"
    sleep "$interval"
  done
}

# hd_probe_steady URL SECONDS RATE OUT [curl args...]: RATE requests a second
# for SECONDS from one curl process on one kept-alive connection (a client
# that stays connected, as a robot's planner does), each line "status ms" in
# OUT. The URL gets a "#probe=N" fragment (curl's URL globbing numbers the
# requests; the fragment is never sent, and /v1/ routes refuse query
# parameters they do not declare). Bounded: it
# stops after SECONDS * RATE requests.
hd_probe_steady() {
  local url="$1" seconds="$2" rate="$3" out="$4"
  shift 4
  "${hd_client[@]}" curl -s -o /dev/null --max-time 10 --rate "$rate/s" \
    -w '%{http_code} %{time_total}\n' "$@" "$url#probe=[1-$(( seconds * rate ))]" |
    awk '{printf "%s %.3f\n", $1, $2 * 1000}' >"$out" || true
}
