#!/usr/bin/env bash
# The reverse-proxy example (docs/deploy/) run for real: Debian's nginx on a
# loopback port in front of the release efeplan-server, with the example's
# zones and locations (its TLS server block left out). Checks and prints:
# /healthz and one /v1/plan through the proxy, a 2 MiB body with and
# without Content-Length (413 from nginx), a compressed body (415), a
# REMOTE_ADDR header (dropped by nginx: underscores), and a burst of 100
# plan requests against the per-client rate limit (429s counted).
#
# Usage: tests/hardening/nginx_proxy.sh   (installs nginx-light when missing)
set -euo pipefail
. "$(dirname "$0")/lib.sh"
cleanup() {
  [ -f "$hd_tmp/nginx/nginx.pid" ] && kill -TERM "$(cat "$hd_tmp/nginx/nginx.pid")" 2>/dev/null || true
  hd_cleanup
}
trap cleanup EXIT
if ! command -v nginx >/dev/null; then
  hd_log "installing nginx-light"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends nginx-light >/dev/null
fi
nginx_bin="$(command -v nginx || echo /usr/sbin/nginx)"
hd_build
hd_start
mkdir -p "$hd_tmp/nginx"
fails=0
check() {  # check NAME EXPECTED ACTUAL
  if [ "$2" = "$3" ]; then printf '  ok    %-46s %s\n' "$1" "$3"; else
    printf '  FAIL  %-46s got %s, want %s\n' "$1" "$3" "$2"; fails=$((fails + 1)); fi
}
started=""
for attempt in $(seq 10); do
  nport=$(( 20000 + (RANDOM % 40000) ))
  {
    echo "worker_processes 1; pid $hd_tmp/nginx/nginx.pid; error_log $hd_tmp/nginx/error.log;"
    echo "events { worker_connections 512; }"
    echo "http { access_log off;"
    echo "  client_body_temp_path $hd_tmp/nginx/body; proxy_temp_path $hd_tmp/nginx/proxy;"
    echo "  fastcgi_temp_path $hd_tmp/nginx/f; uwsgi_temp_path $hd_tmp/nginx/u; scgi_temp_path $hd_tmp/nginx/s;"
    grep -E '^limit_(req|conn)_zone' "$hd_root/docs/deploy/nginx-efeplan.conf"
    echo "  upstream efeplan { server 127.0.0.1:$hd_port; keepalive 16; }"
    echo "  server { listen 127.0.0.1:$nport; include $hd_root/docs/deploy/efeplan-locations.conf; }"
    echo "}"
  } >"$hd_tmp/nginx/nginx.conf"
  "$nginx_bin" -t -q -c "$hd_tmp/nginx/nginx.conf" -p "$hd_tmp/nginx" 2>"$hd_tmp/nginx/t.log" ||
    { cat "$hd_tmp/nginx/t.log" >&2; exit 1; }
  "$nginx_bin" -c "$hd_tmp/nginx/nginx.conf" -p "$hd_tmp/nginx" 2>>"$hd_tmp/nginx/t.log" || continue
  for _ in $(seq 50); do curl -fsS "http://127.0.0.1:$nport/healthz" >/dev/null 2>&1 && { started=1; break; }; sleep 0.1; done
  [ -n "$started" ] && break
done
[ -n "$started" ] || { hd_log "nginx did not start"; cat "$hd_tmp/nginx/t.log" "$hd_tmp/nginx/error.log" >&2 || true; exit 1; }
proxy="http://127.0.0.1:$nport"
hd_log "nginx $("$nginx_bin" -v 2>&1 | sed 's/.*\///') on $proxy -> efeplan on $hd_base"
body="$hd_tmp/plan.json"
awk '/^wrk.body = \[=\[/ {on = 1; next} /^\]=\]/ {on = 0} on' "$hd_root/bench/wrk/plan.lua" >"$body"
code() { curl -s -o "$hd_tmp/last.json" -w '%{http_code}' "$@"; }

check "GET /healthz" 200 "$(code "$proxy/healthz")"
check "POST /v1/plan" 200 "$(code -X POST -H 'Content-Type: application/json' --data-binary "@$body" "$proxy/v1/plan")"
check "plan has a finite EFE" yes "$(jq -r 'if (.efe.total | type) == "number" then "yes" else "no" end' "$hd_tmp/last.json" 2>/dev/null || echo no)"
head -c 2097152 /dev/zero | tr '\0' ' ' >"$hd_tmp/big.json"
check "2 MiB body, Content-Length" 413 "$(code -X POST -H 'Content-Type: application/json' --data-binary "@$hd_tmp/big.json" "$proxy/v1/plan")"
check "2 MiB body, chunked" 413 "$(code -X POST -H 'Content-Type: application/json' -H 'Transfer-Encoding: chunked' --data-binary "@$hd_tmp/big.json" "$proxy/v1/plan")"
check "Content-Encoding: gzip" 415 "$(code -X POST -H 'Content-Type: application/json' -H 'Content-Encoding: gzip' --data-binary "@$body" "$proxy/v1/plan")"
check "REMOTE_ADDR header (dropped by nginx)" 200 "$(code -H 'REMOTE_ADDR: 10.0.0.1' "$proxy/v1/version")"
# 100 plan requests as fast as 8 parallel curls go: the 20 r/s, burst 40 limit refuses the rest.
seq 100 | xargs -P 8 -I{} curl -s -o /dev/null -w '%{http_code}\n' -X POST \
  -H 'Content-Type: application/json' --data-binary "@$body" "$proxy/v1/plan" >"$hd_tmp/burst.txt"
ok=$(grep -c '^200$' "$hd_tmp/burst.txt" || true)
limited=$(grep -c '^429$' "$hd_tmp/burst.txt" || true)
printf '  burst of 100 plans: %s served, %s refused with 429 by nginx\n' "$ok" "$limited"
check "burst: some 429" yes "$([ "$limited" -gt 0 ] && [ "$ok" -ge 40 ] && echo yes || echo no)"
check "efeplan still serving" 200 "$(code "$hd_base/healthz")"
[ "$fails" -eq 0 ] && hd_log "nginx proxy: PASS" || { hd_log "nginx proxy: $fails FAIL"; exit 1; }
