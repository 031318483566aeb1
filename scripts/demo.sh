#!/usr/bin/env bash
# Quick start, command 1: installs what is missing, builds, and runs the demo.
# For now the demo is the geometry of the method on a synthetic clip (PnP, filters,
# tracker); later it becomes the full try-on demo. Extra arguments go to the demo.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh release
echo
exec build/release/tools/vton-geometry-demo "$@"
