#!/usr/bin/env bash
# Quick start, command 2: installs what is missing, builds, and runs every test.
# usage: scripts/test.sh [release|debug|asan]   (default release; asan = ASan + UBSan)
set -euo pipefail
cd "$(dirname "$0")/.."
preset=${1:-release}
bash scripts/build.sh "$preset"
echo
echo "test: running the suite (ctest --preset $preset)"
ctest --preset "$preset"
