# vton-server configuration: `vton-server --config deploy/vton-server.yaml`.
# Keys are the long flag names (`vton-server --help` lists them with their defaults);
# a flag on the command line wins over the file. Every key is optional: these values
# are the embedded defaults unless a comment says otherwise.

# --- network -------------------------------------------------------------------------
listen: 127.0.0.1:50051          # gRPC address; 0.0.0.0:50051 to serve other machines; port 0 = any free port
metrics-listen: 127.0.0.1:9464   # Prometheus /metrics, /healthz, /readyz over HTTP; "" = off
# server-id: replica-1           # the name in SessionAccepted.server_id and logs (default: host name)
keepalive-time-s: 20             # HTTP/2 keepalive pings, so a dead client's stream ends
keepalive-timeout-s: 10
# TLS: both files or neither (neither = plaintext, for loopback and trusted networks).
# tls-cert: /etc/vton/server.crt
# tls-key: /etc/vton/server.key
# Bearer tokens: a file with one accepted token per line (# comments allowed). With it,
# a call without `authorization: Bearer <token>` gets UNAUTHENTICATED and reaches nothing.
# The standard health service stays open for load balancers.
# auth-tokens: /etc/vton/tokens

# --- the web page and its WebSocket sessions (server/README.md) -------------------------
# One port for the page (phones and kiosks open it), the shoes, /v1/assets and the
# sessions at /v1/session. With tls-cert/tls-key above it speaks HTTPS/WSS, which a phone
# needs before it grants the camera (deploy/README.md: a real certificate).
web-listen: 127.0.0.1:8080       # 0.0.0.0:8443 to serve phones on the network; "" = off
# web-root: /opt/vton/web        # the built page (default: the build folder's web/)
# Origins whose pages may open sessions; default: only the page's own origin.
# web-allowed-origins: [https://shop.example.com, https://kiosk.example.com]
web-threads: 1                   # I/O threads (the work runs on the workers)

# --- limits ----------------------------------------------------------------------------
max-sessions: 64                 # sessions with an accepted config; one more gets RESOURCE_EXHAUSTED
max-pending-sessions: 256        # streams that have not sent their config yet (no session slot); one more: RESOURCE_EXHAUSTED
max-sessions-per-peer: 0         # sessions one peer address may hold; 0 = no limit (behind a balancer every peer is the balancer: limit per client there)
max-sessions-per-token: 0        # sessions one bearer token may hold; 0 = no limit
max-fps-per-token: 0             # frames a second all sessions of one bearer token together; 0 = no limit
max-fps: 60                      # frames a second per session; faster frames are dropped on arrival (vton_frames_rate_limited_total); 0 = no limit
config-timeout-s: 5              # a stream without its SessionConfig this long ends with DEADLINE_EXCEEDED; 0 = never
max-frame-bytes: 2097152         # a larger JPEG gets FRAME_TOO_LARGE (the session goes on)
max-frame-pixels: 2073600        # frame_width x frame_height of a SessionConfig (1920x1080)
idle-timeout-s: 30               # a stream silent this long ends with DEADLINE_EXCEEDED; 0 = never
drain-timeout-s: 10              # SIGTERM: open streams end with UNAVAILABLE after their frame in flight

# --- engine ----------------------------------------------------------------------------
# models: /opt/vton/assets/models        # detector.onnx, classifier.onnx, keypointloc.onnx (default: the source tree's)
# catalog: /opt/vton/assets/shoes/catalog.json
# keypoints: /opt/vton/assets/keypoints/canonical_shoe_40.json
workers: 0                       # threads for decoding, crops, PnP, filters, encoding; 0 = one per core
cv-threads: 1                    # OpenCV threads per call (image operations; the networks with inference-backend opencv); XNNPACK runs on the calling thread
# Dynamic batching per network: a batch runs when it is full or its oldest request has
# waited the delay. no-batching: true makes every call a batch of one (for comparisons).
# Small on the CPU (OpenCV DNN gains nothing per row from larger batches); raise them for
# a GPU backend. KeyPointLoc waits for nothing: a frame's crops then spread over its
# instances (one per core) instead of queueing on one, and batches still form under load.
detector-batch: 4
detector-delay-us: 1000
classifier-batch: 8
classifier-delay-us: 500
keypointloc-batch: 2
keypointloc-delay-us: 0
# KeyPointLoc's threads yield to the sessions' workers (short tasks on every frame's path:
# decoding, crops, PnP, encoding), so the CPU-bound forward passes do not stretch them.
keypointloc-nice: 5
no-batching: false
# Model instances per network, each its own thread and copy of the network: one instance
# uses one core at most, and KeyPointLoc is the heaviest stage (8 sessions x 15 fps here:
# one instance served 65-90 frames/s, two 97-106). 0 = one per core.
keypointloc-instances: 0
classifier-instances: 1
detector-instances: 1
track-skips-detection: true      # reuse confident tracks instead of running the detector each frame
detect-every: 15                 # ...but run it at least every N frames (0 = only when a track is lost)
classify-settled-every: 6        # a track whose side has settled asks the classifier every Nth frame
track-max-size-change: 1.5       # re-detect a track whose box side changed this much since its detection (0 = off)
redetect-on-rejection: true      # re-detect a tracked shoe whose pose failed the plausibility rules (box off its shoe)
unsettled-two-crops: false       # true: an unsettled track gets KeyPointLoc crops as both sides (2x its cost)
roi-from-pose: true              # a shown track's next box is its model's at the drawn pose, not its keypoints' box
pnp-threshold-box-fraction: 0.06 # PnP's inlier threshold is at least this share of the shoe's box (0 = 6 px alone)
ransac-max-iterations: 100       # PnP's most RANSAC hypotheses per search (50: ~0.2 ms a frame less, 6 fewer of 358 real shoes)
inference-backend: xnnpack       # xnnpack (about twice as fast here), or opencv (OpenCV DNN)
decode-crops-only: true          # a tracked frame's JPEG is decoded only where its crops read
render: true                     # the render thread (EGL) for sessions that ask for rendered_frame

# --- logging ---------------------------------------------------------------------------
log-level: info                  # trace, debug, info, warn, error
log-format: text                 # text, or json: one object per line (time, level, logger, msg)
