// The page's worker: the WebSocket session, protobuf encoding and decoding, JPEG
// encoding of camera frames (OffscreenCanvas), leg-mask RLE decoding and decoding of the
// server's rendered frames. Policy (when to connect, which config, when to send) lives
// on the main thread (main.js); this is a transport and codec.
//
// main -> worker: {t:'connect', gen, url, config}, {t:'close', gen},
//   {t:'frame', gen, seq, captureUs, source, width, height, quality} (an ImageBitmap at the
//     frame size or a camera VideoFrame, transferred: scaled and encoded here),
//   {t:'jpeg', gen, seq, captureUs, jpeg} (ArrayBuffer, transferred: encoded on the main thread)
// worker -> main: {t:'caps', offscreen}, {t:'open', gen}, {t:'accepted', gen, ...},
//   {t:'result', gen, ...}, {t:'ended', gen, code, codeName, message},
//   {t:'closed', gen, code, reason}, {t:'sent', gen, seq, bytes}, {t:'encodeError', gen, seq, message}
// Every message carries the counters bytesUp / bytesDown (WebSocket payload bytes).
// 'vton-proto' is the static protobuf.js module build.mjs generates from
// proto/vton/v1/tryon.proto at build time (a virtual module; nothing is written).
import { vton } from 'vton-proto';
import { orRle } from './rle.js';

const { ClientMessage, ServerMessage } = vton.v1;

const offscreen = typeof OffscreenCanvas === 'function' && typeof OffscreenCanvas.prototype.convertToBlob === 'function';
let canvas = null;
let ctx2d = null;
let ws = null;
let gen = 0;
let bytesUp = 0;
let bytesDown = 0;
let chain = Promise.resolve();  // keeps results in order while bitmaps decode

function post(msg, transfer) {
  msg.bytesUp = bytesUp;
  msg.bytesDown = bytesDown;
  self.postMessage(msg, transfer || []);
}

function closeSocket() {
  if (!ws) return;
  const old = ws;
  ws = null;
  old.onopen = old.onmessage = old.onerror = old.onclose = null;
  try {
    old.close(1000, 'client');
  } catch (e) {
    /* already closed */
  }
}

function connect(msg) {
  closeSocket();
  gen = msg.gen;
  const myGen = gen;
  let sock;
  try {
    sock = new WebSocket(msg.url, ['vton.v1']);
  } catch (e) {
    post({ t: 'closed', gen: myGen, code: 1006, reason: String(e && e.message) });
    return;
  }
  sock.binaryType = 'arraybuffer';
  ws = sock;
  sock.onopen = () => {
    const bytes = ClientMessage.encode({ config: msg.config }).finish();
    bytesUp += bytes.byteLength;
    sock.send(bytes);
    post({ t: 'open', gen: myGen, protocol: sock.protocol });
  };
  sock.onmessage = (ev) => {
    if (!(ev.data instanceof ArrayBuffer)) return;  // text messages are not part of the protocol
    bytesDown += ev.data.byteLength;
    let m;
    try {
      m = ServerMessage.decode(new Uint8Array(ev.data));
    } catch (e) {
      post({ t: 'protocolError', gen: myGen, message: 'undecodable server message: ' + e.message });
      return;
    }
    if (m.accepted) onAccepted(myGen, m.accepted);
    else if (m.result) onResult(myGen, m.result);
    else if (m.ended) {
      const e = m.ended;
      chain = chain.then(() => post({ t: 'ended', gen: myGen, code: e.code | 0, codeName: e.codeName || '', message: e.message || '' }));
    }
  };
  sock.onclose = (ev) => {
    if (ws === sock) ws = null;
    chain = chain.then(() => post({ t: 'closed', gen: myGen, code: ev.code, reason: ev.reason || '' }));
  };
  sock.onerror = () => {};  // a close event follows
}

function num(x) {
  return typeof x === 'number' ? x : Number(x || 0);
}

function onAccepted(myGen, a) {
  const k = a.intrinsics || {};
  const e = a.effectiveConfig || {};
  post({
    t: 'accepted',
    gen: myGen,
    sessionId: a.sessionId || '',
    serverId: a.serverId || '',
    intrinsics: { fx: k.fx || 0, fy: k.fy || 0, cx: k.cx || 0, cy: k.cy || 0 },
    frameWidth: e.frameWidth || 0,
    frameHeight: e.frameHeight || 0,
    shoeAssetId: e.shoeAssetId || '',
    shoeVariant: e.shoeVariant || '',
  });
}

function vec(v) {
  return v ? [v.x || 0, v.y || 0, v.z || 0] : [0, 0, 0];
}

function onResult(myGen, r) {
  const shoes = [];
  let mask = null;
  let maskError = null;
  for (const s of r.shoes || []) {
    const b = s.box || {};
    let keypoints = null;
    if (s.keypoints && s.keypoints.length) {
      keypoints = new Float32Array(s.keypoints.length * 3);
      s.keypoints.forEach((kp, i) => keypoints.set([kp.u || 0, kp.v || 0, kp.confidence || 0], 3 * i));
    }
    shoes.push({
      trackId: s.trackId || 0,
      side: s.side || 0,
      sideConfidence: s.sideConfidence || 0,
      score: s.score || 0,
      box: { x: b.x || 0, y: b.y || 0, width: b.width || 0, height: b.height || 0 },
      display: s.display || 0,
      rejection: s.rejection || 0,
      rejectionDetail: s.rejectionDetail || '',
      modelview: s.glModelview && s.glModelview.length === 16 ? Array.from(s.glModelview) : null,
      projection: s.glProjection && s.glProjection.length === 16 ? Array.from(s.glProjection) : null,
      linearVelocity: vec(s.linearVelocity),
      angularVelocity: vec(s.angularVelocity),
      keypoints,
    });
    const lm = s.legMask;
    if (lm && lm.width && lm.height && lm.rle && lm.rle.length) {
      if (!mask) mask = { width: lm.width, height: lm.height, data: new Uint8Array(lm.width * lm.height) };
      if (lm.width !== mask.width || lm.height !== mask.height) maskError = `leg masks of different sizes ${lm.width}x${lm.height}`;
      else maskError = orRle(lm.rle, mask.data) || maskError;
    }
  }
  if (maskError) mask = null;
  const st = r.status;
  const out = {
    t: 'result',
    gen: myGen,
    sequence: num(r.sequence),
    captureTimeUs: num(r.captureTimeUs),
    status: st && (st.code || st.message) ? { code: st.code || 0, message: st.message || '' } : null,
    shoes,
    mask,
    maskError,
    framesDropped: num(r.framesDropped),
    framesReceived: num(r.framesReceived),
    serverTotalUs: (r.timings && r.timings.totalUs) || 0,
    rendered: null,
  };
  const transfer = mask ? [mask.data.buffer] : [];
  const jpeg = r.renderedJpeg;
  if (jpeg && jpeg.length) {
    const decoded = createImageBitmap(new Blob([jpeg], { type: 'image/jpeg' })).catch((e) => {
      out.renderError = 'rendered_jpeg: ' + e.message;
      return null;
    });
    chain = chain.then(() => decoded).then((bmp) => {
      out.rendered = bmp;
      post(out, bmp ? [...transfer, bmp] : transfer);
    });
  } else {
    chain = chain.then(() => post(out, transfer));
  }
}

function sendFrame(seq, captureUs, jpegBytes) {
  if (!ws || ws.readyState !== WebSocket.OPEN) return false;
  const bytes = ClientMessage.encode({ frame: { sequence: seq, captureTimeUs: captureUs, jpeg: jpegBytes } }).finish();
  bytesUp += bytes.byteLength;
  ws.send(bytes);
  return true;
}

// msg.source: an ImageBitmap already at the frame size, or a VideoFrame of the camera
// picture that is scaled here; either is closed.
async function encodeAndSend(msg) {
  const src = msg.source;
  const isVideoFrame = typeof VideoFrame === 'function' && src instanceof VideoFrame;
  try {
    const w = msg.width, h = msg.height;
    if (!canvas) {
      canvas = new OffscreenCanvas(w, h);
      // A CPU-backed canvas (willReadFrequently): the JPEG encoder reads every pixel, and a
      // GPU-backed one would queue that readback behind the page's WebGL in the GPU process.
      ctx2d = canvas.getContext('2d', { alpha: false, willReadFrequently: true });
    } else if (canvas.width !== w || canvas.height !== h) {
      canvas.width = w;
      canvas.height = h;
    }
    ctx2d.drawImage(src, 0, 0, w, h);
    src.close();
    const blob = await canvas.convertToBlob({ type: 'image/jpeg', quality: msg.quality });
    const jpeg = new Uint8Array(await blob.arrayBuffer());
    if (msg.gen !== gen) return;
    const ok = sendFrame(msg.seq, msg.captureUs, jpeg);
    post({ t: 'sent', gen: msg.gen, seq: msg.seq, ok, jpegBytes: jpeg.byteLength });
  } catch (e) {
    try {
      src.close();
    } catch (e2) {
      /* closed */
    }
    post({ t: 'encodeError', gen: msg.gen, seq: msg.seq, videoFrame: isVideoFrame, message: String(e && e.message) });
  }
}

self.onmessage = (ev) => {
  const msg = ev.data;
  switch (msg.t) {
    case 'connect':
      connect(msg);
      break;
    case 'close':
      if (msg.gen >= gen) closeSocket();
      break;
    case 'frame':
      encodeAndSend(msg);
      break;
    case 'jpeg': {
      const ok = msg.gen === gen && sendFrame(msg.seq, msg.captureUs, new Uint8Array(msg.jpeg));
      post({ t: 'sent', gen: msg.gen, seq: msg.seq, ok, jpegBytes: msg.jpeg.byteLength });
      break;
    }
  }
};

post({ t: 'caps', offscreen });
