#!/usr/bin/env bash
# Installs what is missing (deploy/install-deps.sh), configures and builds a CMake preset.
# usage: scripts/build.sh [release|debug|asan|tsan|fuzz]   (default release)
set -euo pipefail
cd "$(dirname "$0")/.."
preset=${1:-release}
bash deploy/install-deps.sh
echo "build: configuring preset '$preset'"
cmake --preset "$preset" >/tmp/vton-configure-"$preset".log 2>&1 || {
  cat /tmp/vton-configure-"$preset".log >&2
  exit 1
}
echo "build: compiling (build/$preset) ..."
start=$(date +%s)
cmake --build --preset "$preset" -- -k 0 2>&1 | grep -vE '^\[[0-9]+/[0-9]+\]' || true
# grep swallowed the exit status: build again (a no-op when it succeeded) to get it.
cmake --build --preset "$preset" >/dev/null 2>&1 || {
  echo "build: FAILED" >&2
  cmake --build --preset "$preset" 2>&1 | tail -40 >&2
  exit 1
}
echo "build: done in $(( $(date +%s) - start )) s"
