#!/usr/bin/env bash
# Installs what is missing, builds the release server and starts efeplan.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/bootstrap.sh
cmake --preset release >/dev/null
# Only what starts the service is built (the tests are ./scripts/test.sh's).
# Without the server's libraries the build has no server: the demo runs.
if cmake --build --preset release --target help 2>/dev/null | grep -q '^efeplan-server:'; then
  cmake --build --preset release -j "$(nproc)" --target efeplan-server
  exec build/release/server/efeplan-server "$@"
else
  cmake --build --preset release -j "$(nproc)" --target efeplan-demo
  exec build/release/tools/efeplan-demo "$@"
fi
