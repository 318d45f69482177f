#!/usr/bin/env bash
# Installs what is missing, builds the release binaries and starts efeplan.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/bootstrap.sh
cmake --preset release >/dev/null
cmake --build --preset release -j "$(nproc)"
if [ -x build/release/server/efeplan-server ]; then
  exec build/release/server/efeplan-server "$@"
else
  exec build/release/tools/efeplan-demo "$@"
fi
