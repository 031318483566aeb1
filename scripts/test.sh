#!/usr/bin/env bash
# Quick start, command 2: installs what is missing, builds, and runs every test.
# usage: scripts/test.sh [all|release|debug|asan|tsan|fuzz]
#   all (default): release (the whole suite), then fuzz (each libFuzzer target for a few
#   seconds, clang), then tsan (the server's concurrent parts under ThreadSanitizer; it
#   uses the release build's evaluation set). asan = ASan + UBSan over the whole suite.
set -euo pipefail
cd "$(dirname "$0")/.."
run() {
  local preset=$1
  bash scripts/build.sh "$preset"
  echo
  echo "test: running the suite (ctest --preset $preset)"
  local start=$(date +%s)
  ctest --preset "$preset"
  summary+=("$preset: passed in $(( $(date +%s) - start )) s")
}
summary=()
preset=${1:-all}
if [[ "$preset" == all ]]; then
  for p in release fuzz tsan; do
    run "$p"
    echo
  done
  echo "test: all passed"
  printf '  %s\n' "${summary[@]}"
else
  run "$preset"
fi
