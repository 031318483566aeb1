#!/usr/bin/env bash
# The geometry demo: the method's geometry on a synthetic clip (PnP, filters, tracker),
# with keypoints corrupted as a network would. Installs what is missing and builds
# first. Extra arguments go to vton-geometry-demo (--seconds, --fps, --noise, ...).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh release
echo
exec build/release/tools/vton-geometry-demo "$@"
