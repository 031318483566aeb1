#!/usr/bin/env bash
# Installs, with apt only, every Debian 12 package VTONShoes needs to build, run,
# train and test. Idempotent: packages already present are left alone, and the
# script says what it installed.
#
# usage: deploy/install-deps.sh [--check]
#   --check  only report what is missing (exit 1 if anything is)
set -euo pipefail

# Grouped by what needs them; keep this list the single source of truth.
BUILD=(cmake ninja-build g++ pkg-config git clang-format openssl)
# The fuzz preset: clang with libFuzzer and the sanitizers' runtimes (tests/fuzz).
FUZZ=(clang libclang-rt-14-dev)
LIBS=(libopencv-dev libeigen3-dev libabsl-dev libspdlog-dev libfmt-dev
      libgrpc++-dev libgrpc-dev protobuf-compiler protobuf-compiler-grpc libprotobuf-dev
      libtinygltf-dev nlohmann-json3-dev libgtest-dev libgmock-dev libbenchmark-dev
      libcli11-dev libyaml-cpp-dev libcpp-httplib-dev libjpeg62-turbo-dev
      libxnnpack-dev libpthreadpool-dev libboost-dev libssl-dev)
RENDER=(libegl-dev libgles-dev libegl-mesa0 libgl1-mesa-dri libgbm1)
# The wire-contract test talks to the server from Python (code generated from the proto);
# the load tester's HTML report is checked in headless Chromium; the deployment files'
# test parses YAML.
WIRE=(python3-grpcio python3-protobuf python3-yaml chromium)
# The web page (web/) is bundled with Node; its npm packages are pinned by
# web/package-lock.json and installed below with `npm ci`. Node.js and npm come from
# Debian when the machine has no node of its own.
TRAIN=(python3 python3-numpy python3-scipy python3-torch python3-onnx python3-opencv libopenblas0-pthread)
# Scale-out: the failover test runs three replicas behind Debian's nginx (grpc_pass,
# WebSocket proxying, TLS); deploy/nginx/ is its configuration.
SCALE=(nginx)
# Background pictures for vton-synth's domain randomization (CC BY-SA 3.0 / GPL-2+,
# see /usr/share/doc/gnome-backgrounds/copyright).
DATA=(gnome-backgrounds)
PACKAGES=("${BUILD[@]}" "${FUZZ[@]}" "${LIBS[@]}" "${RENDER[@]}" "${WIRE[@]}" "${SCALE[@]}" "${TRAIN[@]}" "${DATA[@]}")

# The web page's bundler runs on Node.js; a machine without node gets Debian's.
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  PACKAGES+=(nodejs npm)
fi

missing=()
for p in "${PACKAGES[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done

# web/'s npm packages, exactly as web/package-lock.json pins them (npm ci), again only
# when the lockfile changed since the last install.
web_dir="$(cd "$(dirname "$0")/.." && pwd)/web"
web_stamp="$web_dir/node_modules/.vton-package-lock.json"
web_missing=0
if [[ -f "$web_dir/package-lock.json" ]] && ! cmp -s "$web_dir/package-lock.json" "$web_stamp"; then
  web_missing=1
fi

if [[ "${1:-}" == "--check" ]]; then
  status=0
  if [[ ${#missing[@]} -gt 0 ]]; then echo "install-deps: missing ${#missing[@]} packages: ${missing[*]}"; status=1; fi
  if [[ $web_missing -eq 1 ]]; then echo "install-deps: web/node_modules is not what web/package-lock.json pins"; status=1; fi
  [[ $status -eq 0 ]] && echo "install-deps: all ${#PACKAGES[@]} packages and web/node_modules present"
  exit $status
fi

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "install-deps: all ${#PACKAGES[@]} packages already installed"
else
  if [[ $(id -u) -ne 0 ]]; then
    echo "install-deps: missing ${missing[*]}; run as root (or with sudo) to install them" >&2
    exit 1
  fi
  echo "install-deps: installing ${#missing[@]} packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  start=$(date +%s)
  apt-get update -qq
  # Packages with a service (nginx) are installed, not started: the tests start their own.
  made_policy=0
  if [[ ! -e /usr/sbin/policy-rc.d ]]; then
    printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d && chmod +x /usr/sbin/policy-rc.d && made_policy=1
  fi
  trap '[[ $made_policy -eq 1 ]] && rm -f /usr/sbin/policy-rc.d' EXIT
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/tmp/vton-install-deps.log 2>&1 || {
    echo "install-deps: apt-get install failed; last lines of /tmp/vton-install-deps.log:" >&2
    tail -n 30 /tmp/vton-install-deps.log >&2
    exit 1
  }
  echo "install-deps: installed ${missing[*]} in $(( $(date +%s) - start )) s"
fi

if [[ $web_missing -eq 1 ]]; then
  echo "install-deps: installing web/'s npm packages (npm ci, pinned by web/package-lock.json) ..."
  start=$(date +%s)
  (cd "$web_dir" && npm ci --no-audit --no-fund --loglevel=error >/tmp/vton-npm-ci.log 2>&1) || {
    echo "install-deps: npm ci in web/ failed; last lines of /tmp/vton-npm-ci.log:" >&2
    tail -n 30 /tmp/vton-npm-ci.log >&2
    exit 1
  }
  cp "$web_dir/package-lock.json" "$web_stamp"
  echo "install-deps: web/node_modules installed in $(( $(date +%s) - start )) s ($(ls "$web_dir/node_modules" | wc -l) packages)"
else
  echo "install-deps: web/node_modules matches web/package-lock.json"
fi
