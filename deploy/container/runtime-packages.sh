#!/usr/bin/env bash
# The Debian packages that hold the shared libraries BINARY... load (ldd + dpkg -S), one
# per line: what the container's runtime stage installs, no compiler, no -dev packages.
# usage: deploy/container/runtime-packages.sh BINARY...
set -euo pipefail
paths=()
while read -r lib; do
  real=$(readlink -f "$lib")
  # dpkg knows a library by the path its package shipped: /lib or /usr/lib (merged /usr).
  for p in "$lib" "$real"; do
    paths+=("$p" "/usr${p#/usr}" "${p#/usr}")
  done
done < <(for b in "$@"; do ldd "$b" | awk '/=> \// {print $3}'; done | sort -u)
# One dpkg call for all of them; paths no package owns are skipped.
dpkg -S "${paths[@]}" 2>/dev/null | cut -d: -f1 | sort -u || true
