#!/usr/bin/env bash
# Installs what is missing, builds efeplan (dev preset: optimised, warnings as
# errors) and runs every test with CTest.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/bootstrap.sh --test
cmake --preset dev >/dev/null
cmake --build --preset dev -j "$(nproc)"
ctest --preset dev -j "$(nproc)" "$@"
