#!/usr/bin/env bash
# Installs what is missing, builds the release preset and runs every test; ctest prints
# the summary and the exit status is non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
ctest --preset release --parallel 2
