#!/usr/bin/env bash
# Lays out an installed VTONShoes under DEST, as the container image holds it:
#   DEST/bin/        vton-server, vton-client, vton-loadtest, healthcheck
#   DEST/assets/     models/*.onnx, shoes/ (catalog + glTF), keypoints/
#   DEST/web/        the built page
#   DEST/etc/vton-server.yaml   deploy/vton-server.yaml with DEST's paths, listening on all addresses
# usage: deploy/container/stage.sh BUILD_DIR DEST     (BUILD_DIR: build/release)
# The container build (deploy/container/Dockerfile) runs it; so does tests/deploy/deploy_files_test.py.
set -euo pipefail
src="$(cd "$(dirname "$0")/../.." && pwd)"
build=$(realpath "$1")
dest=$2
mkdir -p "$dest"/{bin,assets,web,etc}
dest=$(realpath "$dest")
for b in server/vton-server client/vton-client loadtest/vton-loadtest; do
  [[ -x "$build/$b" ]] || { echo "stage: $build/$b is not built" >&2; exit 1; }
  install -s -m 0755 "$build/$b" "$dest/bin/"   # stripped: the image carries no debug info
done
install -m 0755 "$src/deploy/container/healthcheck" "$dest/bin/"
[[ -f "$build/web/dist/index.html" ]] || { echo "stage: the page is not built ($build/web/dist)" >&2; exit 1; }
cp -r "$build/web/dist/." "$dest/web/"
mkdir -p "$dest/assets/models"
cp "$src"/assets/models/{detector,classifier,keypointloc}.onnx "$dest/assets/models/"
cp -r "$src/assets/shoes" "$src/assets/keypoints" "$dest/assets/"
# The shipped config with this layout's paths, serving on every address.
sed -e "s|^listen: 127.0.0.1:|listen: 0.0.0.0:|" \
    -e "s|^metrics-listen: 127.0.0.1:|metrics-listen: 0.0.0.0:|" \
    -e "s|^web-listen: 127.0.0.1:|web-listen: 0.0.0.0:|" \
    -e "s|^# web-root: .*|web-root: $dest/web|" \
    -e "s|^# models: .*|models: $dest/assets/models|" \
    -e "s|^# catalog: .*|catalog: $dest/assets/shoes/catalog.json|" \
    -e "s|^# keypoints: .*|keypoints: $dest/assets/keypoints/canonical_shoe_40.json|" \
    "$src/deploy/vton-server.yaml" >"$dest/etc/vton-server.yaml"
for key in "web-root: $dest/web" "models: $dest/assets/models" "listen: 0.0.0.0:"; do
  grep -q "^$key" "$dest/etc/vton-server.yaml" || { echo "stage: '$key' not set in vton-server.yaml" >&2; exit 1; }
done
echo "stage: $dest ($(du -sh "$dest" | cut -f1)): bin/ $(ls "$dest/bin" | tr '\n' ' ')"
