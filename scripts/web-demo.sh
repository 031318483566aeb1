#!/usr/bin/env bash
# The try-on page for a phone on the same network: builds (if needed), makes a
# self-signed certificate for this machine's LAN address (a phone grants the camera only
# to https pages), starts vton-server on that address and prints the URL to open.
#
# usage: scripts/web-demo.sh [--host IP] [--port N] [-- extra vton-server flags]
#   --host  the address to serve on (default: this machine's LAN address)
#   --port  default 8443
# Stop with Ctrl-C. For a real certificate, see deploy/README.md.
set -euo pipefail
cd "$(dirname "$0")/.."
host="" port=8443 extra=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --host) host="$2"; shift 2 ;;
    --port) port="$2"; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    -h|--help) sed -n 2,9p "$0"; exit 0 ;;
    *) echo "web-demo: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
if [[ -z "$host" ]]; then
  host=$(ip -4 route get 1.1.1.1 2>/dev/null | sed -n 's/.* src \([0-9.]*\).*/\1/p' | head -1 || true)
  [[ -n "$host" ]] || host=$(hostname -I 2>/dev/null | awk '{print $1}')
  [[ -n "$host" ]] || host=127.0.0.1
fi

bin=build/release
[[ -x "$bin/server/vton-server" && -f "$bin/web/index.html" ]] || bash scripts/build.sh release

out=build/web-demo
mkdir -p "$out"
cert="$out/cert.pem" key="$out/key.pem"
# A new certificate when there is none for this address (30 days, this address and localhost).
if ! [[ -f "$cert" ]] || ! openssl x509 -in "$cert" -noout -ext subjectAltName 2>/dev/null | grep -q "IP Address:$host\b"; then
  openssl req -x509 -newkey rsa:2048 -nodes -days 30 -subj "/CN=VTONShoes demo ($host)" \
    -addext "subjectAltName=IP:$host,IP:127.0.0.1,DNS:localhost" \
    -keyout "$key" -out "$cert" >/dev/null 2>&1
  echo "web-demo: made a self-signed certificate for $host ($cert, valid 30 days)"
fi
fingerprint=$(openssl x509 -in "$cert" -noout -fingerprint -sha256 | cut -d= -f2)

cat <<EOF

  Open on a phone on the same network (Wi-Fi):   https://$host:$port/
  Kiosk (server-rendered frames, full screen):    https://$host:$port/?mode=render&kiosk=1

  The phone will warn that the certificate is not trusted, because this script made it
  itself: Chrome says "Your connection is not private" (NET::ERR_CERT_AUTHORITY_INVALID),
  Safari "This Connection Is Not Private". Check that the certificate's SHA-256
  fingerprint is
      $fingerprint
  then tap "Advanced" -> "Proceed to $host (unsafe)" (Safari: "Show Details" -> "visit this
  website"). Then allow the camera, point it at your feet, and pick a shoe.

EOF
exec "$bin/server/vton-server" --web-listen "$host:$port" --tls-cert "$cert" --tls-key "$key" \
  --listen 127.0.0.1:50051 "${extra[@]}"
