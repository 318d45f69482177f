#!/usr/bin/env bash
# Proves the Dockerfile without a Docker engine: builds it with buildah
# (chroot isolation, vfs storage) from bookworm base images made with
# debootstrap, then starts the image's entrypoint with `buildah run` on the
# host network, bound to loopback on a free port with a temporary /data, and
# checks /healthz, one POST /v1/plan (the paper's first planning step), the
# dashboard's page and its Plotly bundle, the image's HEALTHCHECK command,
# that the server runs as the image's non-root user, and a clean SIGTERM stop.
#
# Usage: tests/container/smoke.sh [--ctest]
#   --ctest  as registered in CTest: exits 77 (skipped) unless
#            EFEPLAN_CONTAINER_TEST=1 or CI=true, since it builds the whole
#            project inside the image (tens of minutes on two cores).
# Environment:
#   EFEPLAN_CONTAINER_CACHE     see lib.sh (rootfs tarballs, image store)
#   EFEPLAN_CONTAINER_LAYERS=1  build with --layers (per-step cache; more disk)
#   EFEPLAN_CONTAINER_KEEP_IMAGE=1  keep efeplan:test in the store afterwards
#   EFEPLAN_CONTAINER_DOCKERFILE, EFEPLAN_CONTAINER_CONTEXT
#                                   build another Dockerfile or context (a
#                                   variant under test; default the repository's)
# Logs: build/container/smoke-*.log in the repository.
set -euo pipefail
ct_name=smoke
repo="$(cd "$(dirname "$0")/../.." && pwd)"
# shellcheck source=tests/container/lib.sh
. "$repo/tests/container/lib.sh"

if [ "${1:-}" = "--ctest" ]; then
  if [ "${EFEPLAN_CONTAINER_TEST:-0}" != 1 ] && [ "${CI:-}" != true ]; then
    echo "container smoke test skipped: set EFEPLAN_CONTAINER_TEST=1 (CI runs it)"
    exit 77
  fi
  # What the machine must allow, told apart from a failure of the Dockerfile:
  # root, mount namespaces (buildah's chroot isolation bind-mounts) and
  # Debian's mirror (debootstrap).
  if [ "$(id -u)" -ne 0 ]; then
    echo "container smoke test skipped: needs root (debootstrap, buildah chroot isolation)"
    exit 77
  fi
  if ! unshare --mount --fork true 2>/dev/null; then
    echo "container smoke test skipped: this machine does not allow mount namespaces"
    exit 77
  fi
  if ! curl -fsSI --max-time 20 "${EFEPLAN_DEBIAN_MIRROR:-http://deb.debian.org/debian}/dists/bookworm/Release" >/dev/null 2>&1; then
    echo "container smoke test skipped: Debian's mirror does not answer"
    exit 77
  fi
fi

image=localhost/efeplan:test
dockerfile="${EFEPLAN_CONTAINER_DOCKERFILE:-$repo/Dockerfile}"
context="${EFEPLAN_CONTAINER_CONTEXT:-$repo}"
logs="$repo/build/container"
mkdir -p "$logs"
build_log="$logs/smoke-build.log"
server_log="$logs/smoke-server.log"
t_start="$(ct_now)"

container=
hc_container=
server_pid=
data=
# This script's containers and those its builds leave: every container of
# the store but fresh-setup.sh's.
ct_rm_smoke_containers() {
  local id name
  while read -r id name; do
    case "$name" in efeplan-fresh-*) continue ;; esac
    ct_buildah rm "$id" >/dev/null 2>&1
  done < <(ct_buildah containers --noheading --format '{{.ContainerID}} {{.ContainerName}}' 2>/dev/null)
}
cleanup() {
  local rc=$?
  set +e
  [ -n "$server_pid" ] && ct_stop_tree "$server_pid" 20
  [ -n "$data" ] && rm -rf "$data"
  if [ -n "${ct_conf:-}" ]; then
    # The test's containers and those a build leaves, then the image (kept
    # with EFEPLAN_CONTAINER_KEEP_IMAGE=1) and untagged images; the base
    # images stay for the next run.
    ct_rm_smoke_containers
    if [ "${EFEPLAN_CONTAINER_KEEP_IMAGE:-0}" != 1 ]; then
      ct_buildah rmi "$image" >/dev/null 2>&1
    fi
    # With EFEPLAN_CONTAINER_LAYERS=1 the untagged images are the layer cache.
    [ "${EFEPLAN_CONTAINER_LAYERS:-0}" = 1 ] || ct_buildah rmi --prune >/dev/null 2>&1
  fi
  ct_unconfigure
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

ct_prepare
# Containers an interrupted earlier run may have left (the lock is ours).
ct_rm_smoke_containers
t_prepared="$(ct_now)"

# --- build --------------------------------------------------------------
layers=()
[ "${EFEPLAN_CONTAINER_LAYERS:-0}" = 1 ] && layers=(--layers --force-rm)
ct_log "buildah bud -t $image (log: $build_log)"
if ! ct_buildah bud --isolation chroot --storage-driver vfs --format docker --pull=never \
     --network host "${ct_ca_volume[@]}" "${layers[@]}" -t "$image" -f "$dockerfile" "$context" \
     >"$build_log" 2>&1; then
  tail -n 60 "$build_log" >&2
  ct_die "the image did not build"
fi
t_built="$(ct_now)"
ct_log "built in $((t_built - t_prepared))s; size $(ct_buildah images --format '{{.Size}}' "$image")"

# --- the image's configuration -------------------------------------------
config="$(ct_buildah inspect --type image "$image" | jq '.Docker.config')"
check_config() {
  jq -e "$1" >/dev/null <<<"$config" || ct_die "image config: expected $1, got $(jq -c . <<<"$config")"
}
check_config '.User != null and .User != "" and .User != "root" and .User != "0"'
check_config '.ExposedPorts | has("8080/tcp")'
check_config '.Volumes | has("/data")'
check_config '.Env | index("EFEPLAN_HOST=0.0.0.0") != null'
check_config '.Env | index("EFEPLAN_DB=/data/efeplan.db") != null'
check_config '.Env | map(select(startswith("EFEPLAN_WEB_ROOT="))) | length == 1'
check_config '.Healthcheck.Test | length > 1'
check_config '.Entrypoint | length >= 1'
mapfile -t entrypoint < <(jq -r '.Entrypoint[]' <<<"$config")
mapfile -t healthcheck < <(jq -r '.Healthcheck.Test[]' <<<"$config")
ct_log "entrypoint ${entrypoint[*]}; user $(jq -r .User <<<"$config")"

container="$(ct_buildah from --pull=never --quiet "$image")"
# buildah run backs an image's VOLUME with a directory of its own, which hides
# a --volume at the same path; this working container drops the declaration
# (the image keeps it, checked above) so that /data is the test's folder.
ct_buildah config --volume /data- "$container"
run_in() { ct_buildah run --isolation chroot --network host "$@"; }
uid="$(run_in "$container" -- id -u)"
gid="$(run_in "$container" -- id -g)"
[ "$uid" != 0 ] || ct_die "the image's user is root"
# Only the runtime belongs in the image: no compiler, CMake or Node.js.
run_in "$container" -- sh -c '! command -v c++ && ! command -v cmake && ! command -v node' \
  >/dev/null || ct_die "build tools found in the runtime image"

# --- run the entrypoint ---------------------------------------------------
data="$(mktemp -d /tmp/efeplan-smoke-data.XXXXXX)"
chown "$uid:$gid" "$data"
ct_log "starting ${entrypoint[*]} on 127.0.0.1 (a free port), /data = $data"
run_in --volume "$data:/data" "$container" -- "${entrypoint[@]}" --host 127.0.0.1 --port 0 \
  >"$server_log" 2>&1 &
server_pid=$!
port=
for _ in $(seq 1 600); do
  port="$(sed -n 's|^listening on http://127\.0\.0\.1:\([0-9][0-9]*\).*|\1|p' "$server_log" | head -n 1)"
  [ -n "$port" ] && break
  kill -0 "$server_pid" 2>/dev/null || { cat "$server_log" >&2; ct_die "the server exited"; }
  sleep 0.1
done
[ -n "$port" ] || { cat "$server_log" >&2; ct_die "the server did not listen within 60 s"; }
base="http://127.0.0.1:$port"
ct_log "listening at $base"

# The server process itself: its user, found among the test's own children.
srv=
for p in $(ct_descendants "$server_pid"); do
  [ "$(cat "/proc/$p/comm" 2>/dev/null)" = efeplan-server ] && srv="$p"
done
[ -n "$srv" ] || ct_die "no efeplan-server process under buildah run"
srv_uid="$(awk '/^Uid:/ { print $2 }' "/proc/$srv/status")"
[ "$srv_uid" = "$uid" ] || ct_die "the server runs as uid $srv_uid, not the image's user ($uid)"

http() { curl -sS --max-time 30 "$@"; }

# /healthz
body="$(http -f "$base/healthz")" || ct_die "GET /healthz failed"
jq -e '.status == "ok"' >/dev/null <<<"$body" || ct_die "GET /healthz answered $body"
ct_log "GET /healthz: $body"
[ -f "$data/efeplan.db" ] || ct_die "no database at /data/efeplan.db (EFEPLAN_DB from the image)"

# POST /v1/plan: the paper's first step (Section 5): start [0, -1, 0, 0] with
# S0 = 0.5 I, goal prior at g([0, 1, 0, 0]) with S* = 0.5 I, range-bearing
# sensor at the origin with rho = 1e-3, ET2 with ambiguity, eta = 1e-8,
# horizon 5, controls bounded to [-1, 1].
plan_request='{
  "model": {
    "dynamics": {"preset": "double_integrator_2d", "dt": 0.5, "sigma": [0.1, 0.1]},
    "sensor": {"type": "range_bearing", "station": [0, 0], "R": [[1e-6, 0], [0, 1e-6]]}
  },
  "belief": {"mean": [0, -1, 0, 0],
             "cov": [[0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 0.5, 0], [0, 0, 0, 0.5]]},
  "goal": {"state": [0, 1, 0, 0], "cov": [[0.5, 0], [0, 0.5]]},
  "objective": {"approximation": "ET2", "ambiguity": true, "control_precision": 1e-8},
  "horizon": 5,
  "control_bounds": {"lower": [-1, -1], "upper": [1, 1]}
}'
status="$(http -o "$logs/smoke-plan.json" -w '%{http_code}' -H 'Content-Type: application/json' \
  --data-binary "$plan_request" "$base/v1/plan")" || ct_die "POST /v1/plan failed"
[ "$status" = 200 ] || ct_die "POST /v1/plan answered $status: $(head -c 600 "$logs/smoke-plan.json")"
jq -e '(.controls | length == 5)
       and all(.controls[]; length == 2 and all(.[]; . >= -1 and . <= 1))
       and (.efe.total | type == "number")
       and (.solver.status | type == "string")' "$logs/smoke-plan.json" >/dev/null ||
  ct_die "POST /v1/plan: unexpected body $(head -c 600 "$logs/smoke-plan.json")"
ct_log "POST /v1/plan: first control $(jq -c '.controls[0]' "$logs/smoke-plan.json"), EFE $(jq '.efe.total' "$logs/smoke-plan.json"), solver $(jq -c '.solver.status' "$logs/smoke-plan.json")"

# GET /: the dashboard, and the npm-installed library it loads.
ctype="$(http -o "$logs/smoke-index.html" -w '%{http_code} %{content_type}' "$base/")" || ct_die "GET / failed"
case "$ctype" in "200 text/html"*) ;; *) ct_die "GET / answered $ctype" ;; esac
grep -q '<title>efeplan dashboard</title>' "$logs/smoke-index.html" || ct_die "GET / is not the dashboard"
for asset in app.js styles.css node_modules/plotly.js-cartesian-dist-min/plotly-cartesian.min.js; do
  got="$(http -o /dev/null -w '%{http_code} %{size_download}' "$base/$asset")" || ct_die "GET /$asset failed"
  [ "${got%% *}" = 200 ] && [ "${got##* }" -gt 0 ] || ct_die "GET /$asset answered $got"
done
ct_log "GET /: the dashboard ($(wc -c <"$logs/smoke-index.html") bytes) and its Plotly bundle"

# The image's HEALTHCHECK command, run as the image would run it (in a second
# container from the image, same network), against this server and against a
# port where nothing listens.
hc_container="$(ct_buildah from --pull=never --quiet "$image")"
case "${healthcheck[0]}" in
  CMD) hc=("${healthcheck[@]:1}") ;;
  CMD-SHELL) hc=(/bin/sh -c "${healthcheck[1]}") ;;
  *) ct_die "unexpected HEALTHCHECK ${healthcheck[*]}" ;;
esac
if ! timeout 30 buildah --storage-driver vfs run --isolation chroot --network host \
     --env "EFEPLAN_PORT=$port" "$hc_container" -- "${hc[@]}"; then
  ct_die "the HEALTHCHECK command failed against a healthy server"
fi
if timeout 30 buildah --storage-driver vfs run --isolation chroot --network host \
     --env "EFEPLAN_PORT=1" "$hc_container" -- "${hc[@]}" 2>/dev/null; then
  ct_die "the HEALTHCHECK command passed with no server"
fi
ct_log "HEALTHCHECK: healthy against the server, unhealthy without one"

# SIGTERM: the server stops cleanly and buildah run returns its status 0.
kill -TERM "$srv"
stopped=0
for _ in $(seq 1 300); do
  kill -0 "$server_pid" 2>/dev/null || { stopped=1; break; }
  sleep 0.1
done
[ "$stopped" = 1 ] || ct_die "the server did not stop within 30 s of SIGTERM"
rc=0
wait "$server_pid" || rc=$?
server_pid=
[ "$rc" = 0 ] || { tail -n 20 "$server_log" >&2; ct_die "the server exited with $rc after SIGTERM"; }
ct_log "SIGTERM: stopped cleanly"

t_end="$(ct_now)"
ct_log "prepare $((t_prepared - t_start))s, build $((t_built - t_prepared))s, run and checks $((t_end - t_built))s, total $((t_end - t_start))s"
echo "container smoke test passed"
