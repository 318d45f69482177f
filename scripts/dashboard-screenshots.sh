#!/usr/bin/env bash
# Regenerates the dashboard's screenshots docs/figures/dashboard-*.png:
# builds efeplan-server (dev preset) unless a binary is given, then drives
# every view in Debian's Chromium (tests/web/screenshots.mjs; npm ci in web/
# and tests/web first, as scripts/bootstrap.sh --test does).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-}
if [[ -z "$bin" ]]; then
  cmake --build --preset dev --target efeplan-server
  bin=build/dev/server/efeplan-server
fi
node tests/web/screenshots.mjs "$bin" docs/figures
