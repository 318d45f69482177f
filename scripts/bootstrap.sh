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

# A name that an installed package provides counts as present (NodeSource's
# nodejs provides and conflicts with npm: installing Debian's npm would fail).
provided=" $(dpkg-query -W -f='${Status}\t${Provides}\n' 2>/dev/null |
  awk -F'\t' '$1 == "install ok installed" { print $2 }' |
  tr ',' '\n' | sed -E 's/\(.*\)//; s/:any//' | tr -s ' \n' ' ') "
missing=()
for p in "${pkgs[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" &&
     [[ "$provided" != *" $p "* ]]; then
    missing+=("$p")
  fi
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "bootstrap: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -ne 0 ] && sudo_cmd=(sudo)
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get -o Acquire::Retries=3 update -qq
  "${sudo_cmd[@]}" apt-get -o Acquire::Retries=3 install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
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

# The browser test's driver (playwright-core), pinned by tests/web/package-lock.json.
if [ "$want_test" = 1 ] && [ -f "$here/tests/web/package-lock.json" ]; then
  if [ ! -d "$here/tests/web/node_modules" ] || [ "$here/tests/web/package-lock.json" -nt "$here/tests/web/node_modules/.package-lock.json" ]; then
    echo "bootstrap: npm ci in tests/web/"
    (cd "$here/tests/web" && npm ci --no-audit --no-fund --loglevel=error)
  fi
fi

# The api tests' OpenAPI validator (@apidevtools/swagger-parser, Ajv), pinned
# by tests/api/openapi/package-lock.json (Node.js and npm: packages.d/test-api.txt).
if [ "$want_test" = 1 ] && [ -f "$here/tests/api/openapi/package-lock.json" ]; then
  if [ ! -d "$here/tests/api/openapi/node_modules" ] || [ "$here/tests/api/openapi/package-lock.json" -nt "$here/tests/api/openapi/node_modules/.package-lock.json" ]; then
    echo "bootstrap: npm ci in tests/api/openapi/"
    (cd "$here/tests/api/openapi" && npm ci --no-audit --no-fund --loglevel=error)
  fi
fi
