# Shared by tests/container/smoke.sh and tests/container/fresh-setup.sh:
# the container tools (debootstrap, buildah, podman), a contained
# containers configuration, and the two Debian bookworm base images that the
# Dockerfile's FROM lines name, made with debootstrap (no registry is reached:
# only Debian's mirror).
#
# Sourced, not run. Callers set ct_name (used in log lines) first.
#
# Environment:
#   EFEPLAN_CONTAINER_CACHE  cache root (default /var/cache/efeplan-container):
#                            rootfs/  the debootstrap tarballs, kept across runs
#                            storage/ the vfs image store (base images, layer cache)
#   EFEPLAN_DEBIAN_MIRROR    default http://deb.debian.org/debian
#   EFEPLAN_ROOTFS_REBUILD=1 make the rootfs tarballs and base images again

ct_cache="${EFEPLAN_CONTAINER_CACHE:-/var/cache/efeplan-container}"
ct_mirror="${EFEPLAN_DEBIAN_MIRROR:-http://deb.debian.org/debian}"
ct_suite=bookworm
# Bump when the way the rootfs is made changes, so cached tarballs are redone.
ct_rootfs_version=3
ct_full_image=docker.io/library/debian:bookworm
ct_slim_image=docker.io/library/debian:bookworm-slim
ct_path_env=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin

ct_log() { printf '%s [%s] %s\n' "$(date +%H:%M:%S)" "${ct_name:-container}" "$*" >&2; }
ct_die() { ct_log "FAIL: $*"; exit 1; }

# Seconds since the epoch, for the durations the scripts report.
ct_now() { date +%s; }

ct_require_root() {
  [ "$(id -u)" -eq 0 ] || ct_die "needs root (debootstrap, buildah with chroot isolation)"
}

# Installs the tools the container tests use, when missing (idempotent).
ct_install_tools() {
  local want=(debootstrap buildah podman curl jq) missing=() p
  for p in "${want[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ "${#missing[@]}" -gt 0 ]; then
    ct_log "installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  fi
}

# Points buildah and podman at configuration files of the test's own: the vfs
# store under the cache, short names resolved to docker.io (only ever found
# in the local store, since every build uses --pull=never), file events.
# Nothing under /etc/containers is changed.
ct_configure() {
  ct_conf="$(mktemp -d /tmp/efeplan-ct-conf.XXXXXX)"
  mkdir -p "$ct_cache/storage" "$ct_cache/rootfs"
  mkdir -p /run/efeplan-container
  cat >"$ct_conf/storage.conf" <<EOF
[storage]
driver = "vfs"
graphroot = "$ct_cache/storage"
runroot = "/run/efeplan-container"
EOF
  cat >"$ct_conf/registries.conf" <<'EOF'
unqualified-search-registries = ["docker.io"]
short-name-mode = "permissive"
EOF
  cat >"$ct_conf/containers.conf" <<'EOF'
[engine]
events_logger = "file"
cgroup_manager = "cgroupfs"
EOF
  export CONTAINERS_STORAGE_CONF="$ct_conf/storage.conf"
  export CONTAINERS_REGISTRIES_CONF="$ct_conf/registries.conf"
  export CONTAINERS_CONF="$ct_conf/containers.conf"
  export BUILDAH_ISOLATION=chroot
  export STORAGE_DRIVER=vfs
}

ct_unconfigure() {
  [ -n "${ct_conf:-}" ] && rm -rf "$ct_conf"
  ct_conf=
}

# This machine reaches the npm registry through a TLS proxy whose CA the host
# trusts through Debian's local CA folder. Builds and runs see that folder
# read-only at the same place, so the ca-certificates package that bootstrap
# installs there adds it to the container's trust store, which Debian's
# Node.js uses. It is a mount: nothing of it is committed to an image, and
# where the folder holds no certificate nothing is mounted.
ct_ca_volume=()
ct_find_host_ca() {
  local d=/usr/local/share/ca-certificates
  ct_ca_volume=()
  if compgen -G "$d/*.crt" >/dev/null; then
    ct_ca_volume=(--volume "$d:$d:ro")
  fi
}

# buildah and podman with the store named explicitly as well.
ct_buildah() { buildah --storage-driver vfs "$@"; }
ct_podman() { podman --storage-driver vfs "$@"; }

# Writes the apt sources of the official bookworm images into a rootfs:
# bookworm, bookworm-updates and bookworm-security, component main.
ct_write_sources() {
  local root="$1" security
  security="${ct_mirror%/debian}/debian-security"
  rm -f "$root/etc/apt/sources.list"
  cat >"$root/etc/apt/sources.list.d/debian.sources" <<EOF
Types: deb
URIs: $ct_mirror
Suites: $ct_suite $ct_suite-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: $security
Suites: $ct_suite-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
}

# Makes $ct_cache/rootfs/bookworm.tar (minbase, like debian:bookworm) and
# bookworm-slim.tar (the same without documentation, man pages and locales,
# and with dpkg told to leave them out, like debian:bookworm-slim).
ct_make_rootfs() {
  local dir="$ct_cache/rootfs" stamp full slim work t0
  full="$dir/$ct_suite.tar"
  slim="$dir/$ct_suite-slim.tar"
  stamp="$dir/version"
  if [ "${EFEPLAN_ROOTFS_REBUILD:-0}" != 1 ] && [ -s "$full" ] && [ -s "$slim" ] &&
     [ "$(cat "$stamp" 2>/dev/null)" = "$ct_rootfs_version" ]; then
    ct_log "rootfs tarballs cached in $dir"
    return 0
  fi
  t0="$(ct_now)"
  work="$(mktemp -d "$dir/work.XXXXXX")"
  ct_log "debootstrap --variant=minbase $ct_suite from $ct_mirror (log: $work/debootstrap.log)"
  if ! debootstrap --variant=minbase --components=main "$ct_suite" "$work/root" "$ct_mirror" \
       >"$work/debootstrap.log" 2>&1; then
    tail -n 30 "$work/debootstrap.log" >&2
    rm -rf "$work"
    ct_die "debootstrap failed"
  fi
  ct_write_sources "$work/root"
  # As in the official images: apt keeps no downloaded packages, and there are
  # no package lists or caches and no host names.
  cat >"$work/root/etc/apt/apt.conf.d/docker-clean" <<'EOF'
DPkg::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
APT::Update::Post-Invoke { "rm -f /var/cache/apt/archives/*.deb /var/cache/apt/archives/partial/*.deb /var/cache/apt/*.bin || true"; };
Dir::Cache::pkgcache "";
Dir::Cache::srcpkgcache "";
EOF
  rm -rf "$work/root"/var/lib/apt/lists/* "$work/root"/var/cache/apt/*.bin \
         "$work/root"/var/cache/apt/archives/*.deb "$work/root"/var/log/*.log
  : >"$work/root/etc/resolv.conf"
  : >"$work/root/etc/hostname"
  tar --numeric-owner --xattrs -C "$work/root" -cf "$work/full.tar" .

  # The slim variant.
  mkdir -p "$work/root/etc/dpkg/dpkg.cfg.d"
  cat >"$work/root/etc/dpkg/dpkg.cfg.d/efeplan-slim" <<'EOF'
# Leave documentation, man pages and translations out (as in bookworm-slim).
path-exclude /usr/share/doc/*
path-include /usr/share/doc/*/copyright
path-exclude /usr/share/man/*
path-exclude /usr/share/info/*
path-exclude /usr/share/locale/*
path-exclude /usr/share/lintian/*
path-exclude /usr/share/linda/*
EOF
  find "$work/root/usr/share/doc" -mindepth 1 -not -name copyright -not -type d -delete
  find "$work/root/usr/share/doc" -mindepth 1 -type d -empty -delete
  rm -rf "$work/root"/usr/share/man/* "$work/root"/usr/share/info/* \
         "$work/root"/usr/share/locale/* "$work/root"/usr/share/lintian/*
  tar --numeric-owner --xattrs -C "$work/root" -cf "$work/slim.tar" .

  mv -f "$work/full.tar" "$full"
  mv -f "$work/slim.tar" "$slim"
  echo "$ct_rootfs_version" >"$stamp"
  rm -rf "$work"
  ct_log "rootfs tarballs made in $(( $(ct_now) - t0 ))s: $(du -h "$full" | cut -f1) full, $(du -h "$slim" | cut -f1) slim"
}

# Imports one tarball under the fully qualified name a short FROM resolves to,
# unless the store already holds an import of this very tarball.
ct_import_one() {
  local tar="$1" image="$2" want have
  want="$(stat -c %Y "$tar")-$(stat -c %s "$tar")"
  have="$(ct_podman image inspect --format '{{index .Labels "efeplan.rootfs"}}' "$image" 2>/dev/null || true)"
  if [ "$have" = "$want" ]; then
    ct_log "$image already imported"
    return 0
  fi
  ct_log "podman import $tar as $image"
  ct_podman import --quiet \
    --change "ENV PATH=$ct_path_env" \
    --change 'CMD ["bash"]' \
    --change "LABEL efeplan.rootfs=$want" \
    "$tar" "$image" >/dev/null
}

ct_import_bases() {
  ct_import_one "$ct_cache/rootfs/$ct_suite.tar" "$ct_full_image"
  ct_import_one "$ct_cache/rootfs/$ct_suite-slim.tar" "$ct_slim_image"
}

# Locks under the cache: "prepare" while the base images are made (short),
# and one per script for its whole run, so that two runs of the same script
# do not share containers. smoke.sh and fresh-setup.sh may run side by side:
# each removes only its own containers (fresh-setup names its efeplan-fresh-*).
ct_lock() {
  local name="$1" fd
  mkdir -p "$ct_cache"
  exec {fd}>"$ct_cache/$name.lock"
  if ! flock -n "$fd"; then
    ct_log "waiting for another run to release $ct_cache/$name.lock"
    flock -w 7200 "$fd" || ct_die "$ct_cache/$name.lock stayed taken for 2 hours"
  fi
  ct_lock_fds+=("$fd")
}
ct_lock_fds=()
ct_unlock_last() {
  local fd="${ct_lock_fds[-1]}"
  flock -u "$fd"
  exec {fd}>&-
  unset 'ct_lock_fds[-1]'
}

# The set-up every container test starts with.
ct_prepare() {
  ct_require_root
  ct_lock "$ct_name"
  ct_lock prepare
  ct_install_tools
  ct_configure
  ct_find_host_ca
  ct_make_rootfs
  ct_import_bases
  ct_unlock_last
}

# Prints the pids of every descendant of a pid, deepest last.
ct_descendants() {
  local child
  for child in $(ps -o pid= --ppid "$1" 2>/dev/null); do
    echo "$child"
    ct_descendants "$child"
  done
}

# Sends SIGTERM to a process started by the test and its descendants, waits
# up to $2 seconds (default 20), then SIGKILLs what is left.
ct_stop_tree() {
  local pid="$1" wait_s="${2:-20}" pids p i
  [ -n "$pid" ] || return 0
  pids="$pid $(ct_descendants "$pid" | tr '\n' ' ')"
  for p in $pids; do kill -TERM "$p" 2>/dev/null || true; done
  for ((i = 0; i < wait_s * 10; i++)); do
    local alive=0
    for p in $pids; do kill -0 "$p" 2>/dev/null && alive=1; done
    [ "$alive" = 0 ] && return 0
    sleep 0.1
  done
  for p in $pids; do kill -KILL "$p" 2>/dev/null || true; done
}
