#!/usr/bin/env bash
# Proves the README's two Quick start commands on a fresh Debian bookworm
# (the debootstrap-made debian:bookworm image of lib.sh, with nothing else
# installed), each in a container of its own so that each has to install
# what it needs by itself:
#   run   ./scripts/run.sh --host 127.0.0.1 --port 0 in the background, then
#         GET /healthz and GET / against it, then SIGTERM;
#   test  ./scripts/test.sh (every test; the container test skips itself).
# The repository is copied in as a clone would have it: the files git tracks
# or would track (git ls-files, with the uncommitted work), never build/ or
# node_modules/.
#
# Usage: tests/container/fresh-setup.sh [run|test|both]   (default both)
# Environment: EFEPLAN_CONTAINER_CACHE (lib.sh); EFEPLAN_FRESH_KEEP=1 keeps
# the containers (buildah containers lists them) for a look inside.
# Logs: build/container/fresh-*.log in the repository.
# Slow (two full builds and the whole test suite): run by hand, not by CTest.
set -euo pipefail
ct_name=fresh
repo="$(cd "$(dirname "$0")/../.." && pwd)"
# shellcheck source=tests/container/lib.sh
. "$repo/tests/container/lib.sh"

what="${1:-both}"
case "$what" in run|test|both) ;; *) echo "usage: $0 [run|test|both]" >&2; exit 2 ;; esac
# Also the lock's name: a run proof and a test proof may go side by side.
ct_name="fresh-$what"
logs="$repo/build/container"
mkdir -p "$logs"
work="$(mktemp -d /tmp/efeplan-fresh.XXXXXX)"
containers=()
bg_pid=
cleanup() {
  local rc=$? c
  set +e
  [ -n "$bg_pid" ] && ct_stop_tree "$bg_pid" 20
  if [ "${EFEPLAN_FRESH_KEEP:-0}" != 1 ]; then
    for c in "${containers[@]}"; do ct_buildah rm "$c" >/dev/null 2>&1; done
  fi
  rm -rf "$work"
  ct_unconfigure
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

t0="$(ct_now)"
ct_prepare
ct_log "base images ready in $(( $(ct_now) - t0 ))s"

# The tree a clone of the work tree would have.
(cd "$repo" && git ls-files -z --cached --others --exclude-standard |
  while IFS= read -r -d '' f; do [ -e "$f" ] && printf '%s\0' "$f"; done |
  tar --null -T - -cf "$work/tree.tar")
ct_log "repository: $(tar -tf "$work/tree.tar" | wc -l) files"

# A fresh container of debian:bookworm with the tree at /root/efeplan; its
# name in $fresh.
fresh=
fresh_container() {
  local mnt
  fresh="$(ct_buildah from --pull=never --quiet --name "efeplan-fresh-$1-$$" "$ct_full_image")"
  containers+=("$fresh")
  mnt="$(ct_buildah mount "$fresh")"
  mkdir -p "$mnt/root/efeplan"
  tar -x -C "$mnt/root/efeplan" -f "$work/tree.tar"
  ct_buildah umount "$fresh" >/dev/null
}
run_in() {
  ct_buildah run --isolation chroot --network host "${ct_ca_volume[@]}" \
    --workingdir /root/efeplan "$@"
}

prove_run() {
  local c log t port _
  log="$logs/fresh-run.log"
  fresh_container "${FUNCNAME[0]#prove_}"
  c="$fresh"
  ct_log "./scripts/run.sh on a fresh bookworm (log: $log)"
  t="$(ct_now)"
  run_in "$c" -- ./scripts/run.sh --host 127.0.0.1 --port 0 >"$log" 2>&1 &
  bg_pid=$!
  # Bootstrap and a release build first: up to 90 minutes on two busy cores.
  port=
  for _ in $(seq 1 5400); do
    port="$(sed -n 's|^listening on http://127\.0\.0\.1:\([0-9][0-9]*\).*|\1|p' "$log" | head -n 1)"
    [ -n "$port" ] && break
    kill -0 "$bg_pid" 2>/dev/null || { tail -n 60 "$log" >&2; ct_die "./scripts/run.sh exited before serving"; }
    sleep 1
  done
  [ -n "$port" ] || ct_die "./scripts/run.sh did not serve within 90 minutes"
  ct_log "run.sh serves on port $port after $(( $(ct_now) - t ))s"
  local body
  body="$(curl -fsS --max-time 30 "http://127.0.0.1:$port/healthz")" || ct_die "GET /healthz failed"
  jq -e '.status == "ok"' >/dev/null <<<"$body" || ct_die "GET /healthz answered $body"
  curl -fsS --max-time 30 "http://127.0.0.1:$port/" | grep -q '<title>efeplan dashboard</title>' ||
    ct_die "GET / is not the dashboard"
  curl -fsS --max-time 30 -o /dev/null \
    "http://127.0.0.1:$port/node_modules/plotly.js-cartesian-dist-min/plotly-cartesian.min.js" ||
    ct_die "the dashboard's Plotly bundle is not served"
  ct_log "GET /healthz: $body; GET / is the dashboard"
  # SIGTERM to the server (run.sh execs it); buildah run then returns.
  local p srv=
  for p in $(ct_descendants "$bg_pid"); do
    [ "$(cat "/proc/$p/comm" 2>/dev/null)" = efeplan-server ] && srv="$p"
  done
  [ -n "$srv" ] && kill -TERM "$srv"
  for _ in $(seq 1 300); do kill -0 "$bg_pid" 2>/dev/null || break; sleep 0.1; done
  ct_stop_tree "$bg_pid" 10
  wait "$bg_pid" 2>/dev/null || true
  bg_pid=
  ct_log "run: passed in $(( $(ct_now) - t ))s"
  if [ "${EFEPLAN_FRESH_KEEP:-0}" != 1 ]; then ct_buildah rm "$c" >/dev/null; fi
}

prove_test() {
  local c log t rc=0
  log="$logs/fresh-test.log"
  fresh_container "${FUNCNAME[0]#prove_}"
  c="$fresh"
  ct_log "./scripts/test.sh on a fresh bookworm (log: $log)"
  t="$(ct_now)"
  timeout 5400 buildah --storage-driver vfs run --isolation chroot \
    --network host "${ct_ca_volume[@]}" --workingdir /root/efeplan "$c" -- ./scripts/test.sh >"$log" 2>&1 || rc=$?
  grep -E '^bootstrap:|tests passed|tests failed|\*\*\*Failed|\(Failed\)|Not Run|Skipped|Timeout' "$log" >&2 || true
  [ "$rc" = 0 ] || ct_die "./scripts/test.sh failed ($rc) after $(( $(ct_now) - t ))s; see $log"
  ct_log "test: passed in $(( $(ct_now) - t ))s"
  if [ "${EFEPLAN_FRESH_KEEP:-0}" != 1 ]; then ct_buildah rm "$c" >/dev/null; fi
}

case "$what" in
  run) prove_run ;;
  test) prove_test ;;
  both) prove_run; prove_test ;;
esac
ct_log "fresh set-up proved ($what) in $(( $(ct_now) - t0 ))s"
echo "fresh set-up passed ($what)"
