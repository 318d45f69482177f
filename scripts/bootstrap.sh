#!/usr/bin/env bash
# Installs what efeplan needs and is missing, idempotently: Debian packages
# (build, run, and with --test the test tools) and, when web/ has a
# package-lock.json, the dashboard's npm packages (npm ci).
# Usage: scripts/bootstrap.sh [--test]
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
want_test=0
[ "${1:-}" = "--test" ] && want_test=1

build_pkgs=(build-essential cmake ninja-build pkg-config git ca-certificates
  libeigen3-dev libnlopt-cxx-dev nlohmann-json3-dev libcpp-httplib-dev
  libssl-dev zlib1g-dev libbrotli-dev libsqlite3-dev sqlite3 curl)
test_pkgs=(libgtest-dev libgmock-dev libbenchmark-dev)
pkgs=("${build_pkgs[@]}")
[ "$want_test" = 1 ] && pkgs+=("${test_pkgs[@]}")
# Benchmarks are built with the project, so its header is needed either way.
pkgs+=(libbenchmark-dev libgtest-dev)
# Extra packages listed by other parts of the project (one name a line).
for f in "$here"/scripts/packages.d/*.txt; do
  [ -e "$f" ] || continue
  case "$(basename "$f")" in
    test-*) [ "$want_test" = 1 ] || continue ;;
  esac
  while read -r p; do
    p="${p%%#*}"; p="$(echo "$p" | tr -d '[:space:]')"
    [ -n "$p" ] && pkgs+=("$p")
  done < "$f"
done

missing=()
for p in "${pkgs[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "bootstrap: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
  echo "bootstrap: Debian packages present"
fi

# The dashboard's JavaScript libraries, pinned by web/package-lock.json.
if [ -f "$here/web/package-lock.json" ]; then
  if [ ! -d "$here/web/node_modules" ] || [ "$here/web/package-lock.json" -nt "$here/web/node_modules/.package-lock.json" ]; then
    echo "bootstrap: npm ci in web/"
    (cd "$here/web" && npm ci --no-audit --no-fund --loglevel=error)
  fi
fi
