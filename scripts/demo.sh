#!/usr/bin/env bash
# Quick start, command 1: installs what is missing, builds, and runs the try-on demo:
# starts vton-server on loopback, streams a synthetic walking clip through the client
# library (vton-client) at 30 fps, and writes two try-on videos -- one rendered by the
# server, one drawn on the client side from the returned poses and leg masks -- then
# prints the latency summary and stops the server with SIGTERM (it drains and reports).
# Extra arguments go to vton-client (e.g. --asset court_hightop, --mode pose).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/build.sh release
bin=build/release
out=build/demo
mkdir -p "$out"

# The clip: 90 frames (3 s) rendered by vton-synth from the shipped catalog, seed fixed
# (its camera: 69 degrees horizontal field of view).
clip="$out/clip/demo/clips/clip_000/images"
if [ ! -d "$clip" ]; then
  echo "demo: rendering the 3 s input clip (vton-synth, about 10 s)"
  "$bin/tools/vton-synth" --out "$out/clip" --split demo --count 0 --clips 1 --clip-frames 90 --seed 5 \
      --assets canonical,court_hightop --floors wood,tile,concrete > "$out/synth.log" 2>&1
fi

"$bin/server/vton-server" --listen 127.0.0.1:0 --metrics-listen 127.0.0.1:0 --web-listen "" > "$out/server.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  grep -q "listening on" "$out/server.log" 2>/dev/null && break
  kill -0 $server 2>/dev/null || { cat "$out/server.log"; exit 1; }
  sleep 0.1
done
address=$(sed -nE 's/.*listening on ([0-9.]+:[0-9]+).*/\1/p' "$out/server.log" | head -1)
grep "vton-server:" "$out/server.log"
echo
"$bin/client/vton-client" --server "$address" --input "$clip" --fps 30 --hfov 69 --out "$out/tryon" "$@"
echo
kill -TERM $server
wait $server || true
trap - EXIT
tail -n 1 "$out/server.log"
echo "demo: open $out/tryon_server.mp4 and $out/tryon_client.mp4"
echo "demo: the try-on page: run $bin/server/vton-server and open http://127.0.0.1:8080/ (a phone: scripts/web-demo.sh)"
