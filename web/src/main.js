// VTONShoes try-on page: camera, session policy, drawing, UI, and the live measurements
// in window.vton. The WebSocket, protobuf and JPEG work runs in worker.js.
//
// Per frame: the camera picture is captured on demand (createImageBitmap at the frame
// size) when the previous frame's result has arrived and the frame interval has passed,
// encoded to JPEG in the worker and sent; its result is applied in the next animation
// frame: pose mode draws the shoes with three.js over the live video (render3d.js),
// render mode shows the server's rendered frame.
import { Adapter } from './adapt.js';
import { modelMatrix, mul4, predictModelview } from './pose_math.js';
import { ShoeRenderer } from './render3d.js';
import { SELFTEST_SOURCE, selftestCatalog, selftestResult } from './selftest.js';
import { Percentiles, Rate } from './stats.js';

/* global __VERSION__ */
const VERSION = typeof __VERSION__ === 'string' ? __VERSION__ : 'dev';
const CODE_NAMES = ['OK', 'CANCELLED', 'UNKNOWN', 'INVALID_ARGUMENT', 'DEADLINE_EXCEEDED', 'NOT_FOUND', 'ALREADY_EXISTS', 'PERMISSION_DENIED', 'RESOURCE_EXHAUSTED', 'FAILED_PRECONDITION', 'ABORTED', 'OUT_OF_RANGE', 'UNIMPLEMENTED', 'INTERNAL', 'UNAVAILABLE', 'DATA_LOSS', 'UNAUTHENTICATED'];
const UNAUTHENTICATED = 16;
// Session ends that reconnecting cannot fix: show the message and wait for the user.
const FATAL = new Set([3, 5, 7, 9, 12, UNAUTHENTICATED]);
const SHOWN = 1, HELD = 2;
const STALE_MS = 1000;       // results older than this are not drawn (the connection stalled)
const MAX_PREDICT_MS = 200;  // prediction horizon cap
const HINT_MS = 1500;
const STALL_MS = 3000;       // a frame without a result for this long no longer blocks the next

// ---------------------------------------------------------------- options
const query = new URLSearchParams(location.search);
function numParam(name, def, lo, hi) {
  const v = parseFloat(query.get(name));
  return Number.isFinite(v) ? Math.min(hi, Math.max(lo, v)) : def;
}
const kiosk = query.get('kiosk') === '1';
const opt = {
  kiosk,
  selftest: query.get('selftest') === '1',
  mode: query.get('mode') === 'render' || query.get('mode') === 'pose' ? query.get('mode') : kiosk ? 'render' : 'pose',
  predict: query.get('predict') !== '0',
  debug: query.get('debug') === '1',
  video: query.get('video') !== '0',
  fov: numParam('fov', 65, 10, 170),
  asset: query.get('asset') || '',
  variant: query.get('variant') || '',
  long: Math.round(numParam('long', 480, 64, 1920)),
  fps: Math.round(numParam('fps', 30, 1, 60)),
  adapt: query.get('adapt') !== '0',
  quality: numParam('quality', 0.75, 0.1, 1),
  facing: query.get('camera') === 'user' ? 'user' : 'environment',
  fit: query.get('fit') === 'contain' || query.get('fit') === 'cover' ? query.get('fit') : query.get('mode') === 'render' || kiosk ? 'contain' : 'cover',
  shadow: query.get('shadow') !== '0',
  antialias: query.get('aa') !== '0',
  maxDpr: numParam('dpr', 1.5, 0.25, 4),
};
if (opt.selftest) opt.mode = 'pose';

// ---------------------------------------------------------------- live measurements
const V = {
  version: VERSION,
  state: 'starting',
  stateText: '',
  mode: opt.mode,
  sessionId: '',
  serverId: '',
  asset: '',
  variant: '',
  frameWidth: 0,
  frameHeight: 0,
  fpsTarget: opt.fps,
  longSide: opt.long,
  fps: 0,
  framesSent: 0,
  resultsReceived: 0,
  resultsOutOfOrder: 0,
  lastSequence: 0,
  framesDropped: 0,
  errors: [],
  ended: null,
  drawnFrames: 0,
  renderedShown: 0,
  drawnFps: 0,
  latency: { p50: null, p99: null, n: 0 },
  latencyDrawn: { p50: null, p99: null, n: 0 },
  rtt: { p50: null, p99: null, n: 0 },
  encodeMs: { p50: null, p99: null, n: 0 },
  serverMs: { p50: null, p99: null, n: 0 },
  bytesUp: 0,
  bytesDown: 0,
  mainThreadMsPerFrame: 0,
  mainThreadMsPerSecond: { draw: 0, message: 0, capture: 0, tick: 0, ui: 0 },
  lastDrawn: null,
  assets: [],
  sessions: 0,
  reconnects: 0,
  encoder: 'pending',
  camera: null,
  hint: '',
  dark: false,
  gl: '',            // the WebGL implementation (pose mode)
  renderScale: 0,    // the pose canvas' drawing-buffer pixels per sent-frame pixel
  model: 'none',
};
window.vton = V;

const latency = new Percentiles();
const latencyDrawn = new Percentiles();
const rtt = new Percentiles();
const encodeMs = new Percentiles();
const serverMs = new Percentiles();
const resultRate = new Rate();
const drawnRate = new Rate();
const rafRate = new Rate();
const mainWork = new Rate();
const mainWorkBy = { draw: new Rate(), message: new Rate(), capture: new Rate(), tick: new Rate(), ui: new Rate() };

// Main-thread time of a callback, for mainThreadMsPerFrame (and mainThreadMsPerSecond by
// kind of callback).
function timed(fn, kind = 'ui') {
  return function (...args) {
    const t0 = performance.now();
    try {
      return fn.apply(this, args);
    } finally {
      const ms = performance.now() - t0;
      mainWork.add(t0, ms);
      mainWorkBy[kind].add(t0, ms);
    }
  };
}

function pushError(text) {
  V.errors.push(text);
  if (V.errors.length > 8) V.errors.shift();
}

// ---------------------------------------------------------------- DOM
const $ = (id) => document.getElementById(id);
const stage = $('stage'), video = $('video'), glCanvas = $('gl'), servedCanvas = $('served'), overlay = $('overlay');
const stateEl = $('state'), dotEl = $('dot'), statsEl = $('stats'), hintEl = $('hint'), creditEl = $('credit');
const shoeSel = $('shoe'), variantSel = $('variant'), flipBtn = $('flip'), fullBtn = $('full');
const tokenForm = $('token'), tokenInput = $('tokenInput');

document.documentElement.classList.toggle('kiosk', opt.kiosk);
document.documentElement.classList.toggle('render', opt.mode === 'render');
document.documentElement.classList.toggle('novideo', !opt.video);

function setState(state, text, tone) {
  V.state = state;
  V.stateText = text;
  stateEl.textContent = text;
  dotEl.className = tone || (state === 'streaming' || state === 'selftest' ? 'ok' : state === 'failed' || state === 'unauthenticated' ? 'bad' : 'wait');
}

// ---------------------------------------------------------------- token (#token=..., never in the query)
let token = '';
(function readToken() {
  const m = /(?:^#|&)token=([^&]*)/.exec(location.hash);
  try {
    if (m) sessionStorage.setItem('vton.token', decodeURIComponent(m[1]));
    token = sessionStorage.getItem('vton.token') || '';
  } catch (e) {
    token = m ? decodeURIComponent(m[1]) : '';
  }
  if (m) history.replaceState(null, '', location.pathname + location.search);
})();

function askToken(message) {
  setState('unauthenticated', message || 'This server needs an access token');
  tokenForm.hidden = false;
  tokenInput.focus();
}
tokenForm.addEventListener('submit', (ev) => {
  ev.preventDefault();
  token = tokenInput.value.trim();
  try {
    sessionStorage.setItem('vton.token', token);
  } catch (e) {
    /* private mode: keep it in memory */
  }
  tokenForm.hidden = true;
  fatal = false;
  if (!assetsReady) loadAssets();
  else connect();
});

// ---------------------------------------------------------------- 3D renderer (pose mode)
let renderer = null;
// The WebGL implementation's name. A software one (SwiftShader, llvmpipe: no GPU, as in
// headless Chromium here) gets no multisampling, which costs it most of a frame.
function glRendererName() {
  try {
    const gl = document.createElement('canvas').getContext('webgl2') || document.createElement('canvas').getContext('webgl');
    const ext = gl && gl.getExtension('WEBGL_debug_renderer_info');
    const name = gl ? String(gl.getParameter(ext ? ext.UNMASKED_RENDERER_WEBGL : gl.RENDERER)) : '';
    const lose = gl && gl.getExtension('WEBGL_lose_context');
    if (lose) lose.loseContext();
    return name;
  } catch (e) {
    return '';
  }
}
if (opt.mode === 'pose') {
  V.gl = glRendererName();
  if (/swiftshader|llvmpipe|software/i.test(V.gl) && !query.get('aa')) opt.antialias = false;
  try {
    renderer = new ShoeRenderer(glCanvas, { shadow: opt.shadow, antialias: opt.antialias });
  } catch (e) {
    pushError('WebGL: ' + (e && e.message));
    opt.mode = V.mode = 'render';
    document.documentElement.classList.add('render');
    if (!query.get('fit')) opt.fit = 'contain';
  }
}
if (opt.mode === 'render') {
  glCanvas.hidden = true;
  servedCanvas.hidden = false;
}
video.style.objectFit = opt.fit;
servedCanvas.style.objectFit = opt.fit;
const servedCtx = opt.mode === 'render' ? servedCanvas.getContext('bitmaprenderer') : null;
const overlayCtx = opt.debug ? ((overlay.hidden = false), overlay.getContext('2d')) : null;

// ---------------------------------------------------------------- worker (session transport)
const worker = opt.selftest ? null : new Worker('worker.js');
let workerEncode = null;  // null until the worker says whether it has OffscreenCanvas
let bitmapResize = true;  // createImageBitmap honours resizeWidth/resizeHeight
let useVideoFrame = typeof VideoFrame === 'function' && query.get('videoframe') !== '0';
const wsUrl = (() => {
  const u = new URL('v1/session', document.baseURI);
  u.protocol = u.protocol === 'https:' ? 'wss:' : 'ws:';
  return u.href;
})();

// ---------------------------------------------------------------- state
let assets = [];
let asset = null;
let variant = '';
let assetsReady = false;
let camReady = false;
let fatal = false;
let session = null;  // {gen, width, height, accepted, gotResult, prevSeq, ended}
let gen = 0;
let seqCounter = 0;
let inFlight = false, inFlightSeq = 0, inFlightSince = 0;
let lastCaptureT = -Infinity;
let captureTimer = 0, retryTimer = 0, assetsTimer = 0;
let backoff = 0, assetsBackoff = 0;
const captures = new Map();  // sequence -> capture time (performance.now())
let pending = null;          // newest result not yet applied
let current = null;          // result being drawn (pose mode)
let glDirty = false;
let lastShoeT = performance.now();
let stream = null;
let camError = '';
let facing = opt.facing;
const adapter = new Adapter({ fpsCap: opt.fps, sizeCap: opt.long, enabled: opt.adapt });
V.fpsTarget = adapter.fps;
V.longSide = adapter.longSide;

function backoffMs(attempt) {
  return Math.min(5000, 250 * 2 ** attempt);
}
const seconds = (ms) => (ms / 1000).toFixed(ms < 1000 ? 2 : 1);

// Source (camera) size and the frame size sent for it.
function sourceSize() {
  if (opt.selftest) return SELFTEST_SOURCE;
  return { width: video.videoWidth, height: video.videoHeight };
}
function frameSize(longSide) {
  const { width, height } = sourceSize();
  if (!width || !height) return null;
  const big = Math.max(width, height);
  const l = Math.min(longSide, big);
  const even = (x) => Math.max(2, 2 * Math.round(x / 2));
  return width >= height ? { width: even(l), height: even((l * height) / width) } : { width: even((l * width) / height), height: even(l) };
}

// ---------------------------------------------------------------- layout
// The WebGL and overlay canvases cover exactly the video's picture (object-fit cover or
// contain, centred), so frame pixels land on the camera picture's pixels.
let layoutKey = '';
// The pose canvas' drawing buffer, relative to the screen's resolution: it steps down
// (onTick) while the page cannot keep up with the display (animation frames under 40/s
// with shoes on screen), never below half the sent frame's own resolution.
const RENDER_SCALES = [1, 0.75, 0.5, 0.35];
let renderScale = 0, renderScaleSince = 0;
function layout() {
  const W = stage.clientWidth, H = stage.clientHeight;
  const src = sourceSize();
  const fs = session ? { width: session.width, height: session.height } : frameSize(adapter.longSide);
  const key = [W, H, src.width, src.height, fs && fs.width, fs && fs.height, devicePixelRatio].join();
  if (key === layoutKey || !src.width) return;
  layoutKey = key;
  const s = opt.fit === 'contain' ? Math.min(W / src.width, H / src.height) : Math.max(W / src.width, H / src.height);
  const w = src.width * s, h = src.height * s;
  for (const el of [glCanvas, overlay]) {
    el.style.left = `${(W - w) / 2}px`;
    el.style.top = `${(H - h) / 2}px`;
    el.style.width = `${w}px`;
    el.style.height = `${h}px`;
  }
  if (fs) {
    // Drawing buffer: the frame's aspect, about the screen's resolution (device pixel
    // ratio capped at dpr=, default 1.5), at most 1024 px long: fill rate on low-end phones.
    let k = (Math.min(devicePixelRatio || 1, opt.maxDpr) * w * RENDER_SCALES[renderScale]) / fs.width;
    k = Math.max(0.5, Math.min(k, 1024 / Math.max(fs.width, fs.height)));
    V.renderScale = k;
    const bw = Math.max(1, Math.round(fs.width * k)), bh = Math.max(1, Math.round(fs.height * k));
    if (renderer) renderer.setSize(bw, bh);
    if (overlayCtx) {
      overlay.width = fs.width;
      overlay.height = fs.height;
    }
    glDirty = true;
  }
}
window.addEventListener('resize', timed(layout));
video.addEventListener('resize', timed(() => {
  layout();
  updateCameraInfo();
}));

// ---------------------------------------------------------------- camera
function updateCameraInfo() {
  const track = stream && stream.getVideoTracks()[0];
  const settings = track && track.getSettings ? track.getSettings() : {};
  V.camera = { facingMode: settings.facingMode || facing, width: video.videoWidth, height: video.videoHeight, frameRate: settings.frameRate || null };
}

function cameraFailed(text) {
  camError = text;
  setState('failed', text);
}

async function startCamera() {
  camReady = false;
  camError = '';
  if (stream) for (const t of stream.getTracks()) t.stop();
  stream = null;
  if (!navigator.mediaDevices || !navigator.mediaDevices.getUserMedia) {
    cameraFailed(window.isSecureContext ? 'This browser gives no camera access' : 'The camera needs a secure page (https)');
    return;
  }
  if (V.state !== 'unauthenticated' && V.state !== 'retrying' && V.state !== 'failed') setState('camera', 'Starting the camera…');
  try {
    stream = await navigator.mediaDevices.getUserMedia({
      audio: false,
      video: { facingMode: { ideal: facing }, width: { ideal: 1280 }, height: { ideal: 720 }, frameRate: { ideal: 30 } },
    });
  } catch (e) {
    cameraFailed(`Camera unavailable: ${e.name === 'NotAllowedError' ? 'permission denied' : e.message || e.name}`);
    return;
  }
  stage.classList.toggle('mirror', facing === 'user');
  video.srcObject = stream;
  try {
    await video.play();
  } catch (e) {
    /* autoplay of a muted video is allowed; a later tap plays it otherwise */
  }
  if (video.readyState < 1) await new Promise((r) => video.addEventListener('loadedmetadata', r, { once: true }));
  camReady = true;
  updateCameraInfo();
  layout();
  if (V.state === 'camera') setState('starting', assetsReady ? 'Connecting…' : 'Loading the shoes…');
  connect();
}

flipBtn.addEventListener('click', timed(() => {
  facing = facing === 'user' ? 'environment' : 'user';
  if (tokenForm.hidden) fatal = false;
  closeSession();
  startCamera();
}));

// ---------------------------------------------------------------- fullscreen
const canFullscreen = !!(document.documentElement.requestFullscreen || document.documentElement.webkitRequestFullscreen);
fullBtn.hidden = !canFullscreen;
function toggleFullscreen() {
  const d = document, el = d.documentElement;
  if (d.fullscreenElement || d.webkitFullscreenElement) (d.exitFullscreen || d.webkitExitFullscreen).call(d);
  else {
    const p = (el.requestFullscreen || el.webkitRequestFullscreen).call(el);
    if (p && p.catch) p.catch(() => {});  // refused (no user gesture): stay as is
  }
}
fullBtn.addEventListener('click', toggleFullscreen);
if (opt.kiosk && canFullscreen) {
  stage.addEventListener('click', () => {
    if (!document.fullscreenElement && !document.webkitFullscreenElement) toggleFullscreen();
  });
}

// ---------------------------------------------------------------- catalog
function normalizeAsset(a) {
  const side = a.nativeSide === 'SIDE_LEFT' || a.nativeSide === 1 ? 1 : 2;  // absent (SIDE_UNKNOWN): right, as the catalog's files
  const m = Array.isArray(a.canonicalFromAsset) && a.canonicalFromAsset.length === 16 ? a.canonicalFromAsset.map(Number) : null;
  return {
    id: String(a.id || ''),
    name: String(a.name || a.id || ''),
    variants: (a.variants || []).map((v) => ({ id: String(v.id || ''), name: String(v.name || v.id || '') })),
    defaultVariant: String(a.defaultVariant || ''),
    credit: String(a.credit || ''),
    modelUrl: String(a.modelUrl || ''),
    nativeSide: side,
    canonicalFromAsset: m && m.every(Number.isFinite) ? m : null,
  };
}

async function loadAssets() {
  clearTimeout(assetsTimer);
  if (opt.selftest) {
    assets = (await selftestCatalog()).map(normalizeAsset);
  } else {
    let res;
    try {
      res = await fetch(new URL('v1/assets', document.baseURI), { headers: token ? { Authorization: `Bearer ${token}` } : {}, cache: 'no-store' });
      if (res.status === 401) {
        let message = 'This server needs an access token';
        try {
          message = (await res.json()).message || message;
        } catch (e) {
          /* not JSON */
        }
        askToken(message);
        return;
      }
      if (!res.ok) throw new Error(`GET /v1/assets: HTTP ${res.status}`);
      const json = await res.json();
      assets = (json.assets || []).map(normalizeAsset).filter((a) => a.id);
    } catch (e) {
      const delay = backoffMs(assetsBackoff++);
      pushError(String(e && e.message));
      if (!camError) setState('retrying', `Cannot reach the server, retrying in ${seconds(delay)} s`);
      assetsTimer = setTimeout(loadAssets, delay);
      return;
    }
  }
  assetsBackoff = 0;
  V.assets = assets;
  if (!assets.length) {
    setState('failed', 'The server has no shoes in its catalog');
    return;
  }
  shoeSel.replaceChildren(...assets.map((a) => new Option(a.name, a.id)));
  shoeSel.disabled = false;
  assetsReady = true;
  const first = assets.find((a) => a.id === opt.asset) || assets[0];
  selectAsset(first, first.id === opt.asset ? opt.variant : '');
}

function selectAsset(a, wantVariant) {
  asset = a;
  shoeSel.value = a.id;
  const ids = a.variants.map((v) => v.id);
  variant = ids.includes(wantVariant) ? wantVariant : ids.includes(a.defaultVariant) ? a.defaultVariant : ids[0] || '';
  variantSel.replaceChildren(...a.variants.map((v) => new Option(v.name, v.id)));
  variantSel.disabled = a.variants.length < 2;
  variantSel.value = variant;
  creditEl.textContent = a.credit;
  creditEl.title = a.credit;
  V.asset = a.id;
  V.variant = variant;
  if (renderer) loadModel();
  fatal = false;
  connect();
}

function loadModel() {
  if (!asset.modelUrl) {
    V.model = 'error';
    pushError(`asset ${asset.id}: no modelUrl`);
    return;
  }
  V.model = 'loading';
  const id = asset.id;
  renderer.setAsset(asset.modelUrl, variantNames()).then(
    () => {
      if (asset.id === id) V.model = 'ready';
      glDirty = true;
    },
    (e) => {
      V.model = 'error';
      pushError(`model ${asset.modelUrl}: ${e && e.message}`);
    },
  );
}

// glTF variants are matched by name: the catalog's variant id, else its display name.
function variantNames() {
  const v = asset.variants.find((x) => x.id === variant);
  return v ? [v.id, v.name] : [];
}

shoeSel.addEventListener('change', timed(() => {
  const a = assets.find((x) => x.id === shoeSel.value);
  if (a) selectAsset(a, '');
}));
variantSel.addEventListener('change', timed(() => {
  variant = variantSel.value;
  V.variant = variant;
  if (renderer) {
    loadModel();  // the same file (cached): only the variant's materials change
  } else {
    fatal = false;
    connect();  // render mode: the server draws the variant
  }
}));

// ---------------------------------------------------------------- session policy
function closeSession() {
  clearTimeout(captureTimer);
  clearTimeout(retryTimer);
  if (session && worker) worker.postMessage({ t: 'close', gen: session.gen });
  session = null;
  inFlight = false;
  captures.clear();
}

function connect() {
  clearTimeout(retryTimer);
  clearTimeout(captureTimer);
  if (opt.selftest || fatal || !assetsReady || !camReady || document.hidden || !worker) return;
  const fs = frameSize(adapter.longSide);
  if (!fs) return;
  if (session) worker.postMessage({ t: 'close', gen: session.gen });
  session = { gen: ++gen, width: fs.width, height: fs.height, accepted: false, gotResult: false, prevSeq: 0, ended: null };
  inFlight = false;
  captures.clear();
  V.frameWidth = fs.width;
  V.frameHeight = fs.height;
  V.sessions++;
  layout();
  const pose = opt.mode === 'pose';
  const config = {
    frameWidth: fs.width,
    frameHeight: fs.height,
    horizontalFovDeg: opt.fov,
    outputs: pose ? { pose: true, legMask: true, keypoints: opt.debug, maskEncoding: 1 } : { renderedFrame: true },
    shoeAssetId: asset ? asset.id : '',
    shoeVariant: variant,
    clientName: `web/${VERSION} (${opt.mode})`,
    maxShoes: 2,
    authToken: token,
  };
  if (!pose) config.render = { jpegQuality: 80 };
  worker.postMessage({ t: 'connect', gen: session.gen, url: wsUrl, config });
  setState('connecting', V.sessions > 1 ? 'Reconnecting…' : 'Connecting…');
}

function scheduleRetry(text) {
  const delay = backoffMs(backoff++);
  V.reconnects++;
  setState('retrying', `${text}, retrying in ${seconds(delay)} s`);
  retryTimer = setTimeout(connect, delay);
}

function onClosed(m) {
  const s = session;
  session = null;
  inFlight = false;
  clearTimeout(captureTimer);
  let ended = s.ended;
  if (!ended && m.code >= 4000 && m.code < 4100) {
    const code = m.code - 4000;
    ended = { code, codeName: CODE_NAMES[code] || String(code), message: m.reason || '' };
    V.ended = ended;
  }
  if (ended && ended.code === UNAUTHENTICATED) {
    fatal = true;
    askToken(ended.message || 'This server needs an access token');
  } else if (ended && FATAL.has(ended.code)) {
    fatal = true;
    setState('failed', `${ended.message || ended.codeName}`);
  } else if (document.hidden) {
    setState('paused', 'Paused');
  } else {
    const why = ended && ended.code === 14 ? 'The server is restarting' : s.accepted ? 'Connection lost' : 'Cannot reach the server';
    scheduleRetry(why);
  }
}

function onWorkerMessage(ev) {
  const m = ev.data;
  V.bytesUp = m.bytesUp;
  V.bytesDown = m.bytesDown;
  if (m.t === 'caps') {
    workerEncode = m.offscreen;
    V.encoder = m.offscreen ? (useVideoFrame ? 'worker+videoframe' : 'worker') : 'main';
    return;
  }
  if (!session || m.gen !== session.gen) {
    if (m.rendered) m.rendered.close();
    return;
  }
  switch (m.t) {
    case 'open':
      setState('open', 'Starting the session…');
      break;
    case 'accepted':
      session.accepted = true;
      V.sessionId = m.sessionId;
      V.serverId = m.serverId;
      adapter.reset(performance.now());
      setState('streaming', opt.mode === 'render' ? 'Live (server render)' : 'Live');
      scheduleCapture();
      break;
    case 'result':
      onResult(m);
      break;
    case 'ended':
      session.ended = V.ended = { code: m.code, codeName: m.codeName || CODE_NAMES[m.code] || '', message: m.message };
      if (m.code !== 0) pushError(`${V.ended.codeName}: ${m.message}`);
      break;
    case 'closed':
      onClosed(m);
      break;
    case 'sent':
      if (m.ok) {
        V.framesSent++;
        const t0 = captures.get(m.seq);
        if (t0 !== undefined) encodeMs.add(performance.now() - t0);
      }
      else if (m.seq === inFlightSeq) inFlight = false;
      break;
    case 'encodeError':
      pushError(`${m.videoFrame ? 'VideoFrame' : 'JPEG encoding'} in the worker: ${m.message}`);
      if (m.videoFrame) useVideoFrame = false;
      else workerEncode = false;
      V.encoder = workerEncode ? (useVideoFrame ? 'worker+videoframe' : 'worker') : 'main';
      if (m.seq === inFlightSeq) inFlight = false;
      scheduleCapture();
      break;
    case 'protocolError':
      pushError(m.message);
      break;
  }
}
if (worker) {
  worker.onmessage = timed(onWorkerMessage, 'message');
  worker.onerror = (e) => {
    pushError('worker: ' + (e.message || 'failed to start'));
    setState('failed', 'The page failed to start its worker');
  };
}

function onResult(m) {
  const now = performance.now();
  V.resultsReceived++;
  if (session.prevSeq && m.sequence <= session.prevSeq) V.resultsOutOfOrder++;
  session.prevSeq = m.sequence;
  V.lastSequence = m.sequence;
  V.framesDropped = m.framesDropped;
  resultRate.add(now);
  if (m.serverTotalUs) serverMs.add(m.serverTotalUs / 1000);
  const t0 = captures.get(m.sequence);
  for (const k of captures.keys()) {
    if (k > m.sequence) break;
    captures.delete(k);
  }
  if (m.status) pushError(`frame ${m.sequence}: ${m.status.message || 'status ' + m.status.code}`);
  if (m.maskError) pushError(`frame ${m.sequence}: leg mask: ${m.maskError}`);
  if (m.renderError) pushError(`frame ${m.sequence}: ${m.renderError}`);
  m.captureT = t0 === undefined ? null : t0;
  if (t0 !== undefined) {
    rtt.add(now - t0);
    const changed = adapter.add(now, now - t0);
    if (changed) {
      V.fpsTarget = adapter.fps;
      V.longSide = adapter.longSide;
    }
    if (changed === 'size') {
      connect();  // a new frame size needs a new session
      return;
    }
  }
  if (!session.gotResult) {
    session.gotResult = true;
    backoff = 0;
  }
  if (m.shoes.some((s) => s.display === SHOWN || s.display === HELD)) lastShoeT = now;
  if (pending && pending.rendered) pending.rendered.close();
  pending = m;
  if (m.sequence >= inFlightSeq) inFlight = false;
  scheduleCapture();
}

// ---------------------------------------------------------------- capture
function scheduleCapture() {
  clearTimeout(captureTimer);
  if (!session || !session.accepted || inFlight) return;
  const wait = lastCaptureT + 1000 / adapter.fps - performance.now();
  if (wait > 1) captureTimer = setTimeout(timedScheduleCapture, wait);
  else capture();
}

const timedScheduleCapture = timed(() => scheduleCapture(), 'capture');

let mainCanvas = null;
function encodeOnMain(g, seq, captureUs, w, h) {
  if (!mainCanvas) mainCanvas = document.createElement('canvas');
  if (mainCanvas.width !== w || mainCanvas.height !== h) {
    mainCanvas.width = w;
    mainCanvas.height = h;
  }
  mainCanvas.getContext('2d', { alpha: false }).drawImage(video, 0, 0, w, h);
  mainCanvas.toBlob(
    (blob) => {
      if (!blob) {
        if (seq === inFlightSeq) inFlight = false;
        return;
      }
      blob.arrayBuffer().then((buf) => worker.postMessage({ t: 'jpeg', gen: g, seq, captureUs, jpeg: buf }, [buf]));
    },
    'image/jpeg',
    opt.quality,
  );
}

function capture() {
  if (video.readyState < 2 || !video.videoWidth || workerEncode === null) {
    captureTimer = setTimeout(timedScheduleCapture, 50);
    return;
  }
  const fs = frameSize(adapter.longSide);
  if (!fs || fs.width !== session.width || fs.height !== session.height) {
    connect();  // the camera's size changed (rotation, another camera)
    return;
  }
  const seq = ++seqCounter;
  const t0 = performance.now();
  const captureUs = Math.round((performance.timeOrigin + t0) * 1000);
  lastCaptureT = t0;
  inFlight = true;
  inFlightSeq = seq;
  inFlightSince = t0;
  captures.set(seq, t0);
  const g = session.gen, w = fs.width, h = fs.height;
  if (workerEncode && useVideoFrame) {
    // WebCodecs: a VideoFrame references the camera frame without a copy; the worker
    // scales and encodes it, so the main thread does no pixel work.
    let frame = null;
    try {
      frame = new VideoFrame(video, { timestamp: Math.round(t0 * 1000) });
    } catch (e) {
      useVideoFrame = false;
      V.encoder = 'worker';
    }
    if (frame) {
      worker.postMessage({ t: 'frame', gen: g, seq, captureUs, source: frame, width: w, height: h, quality: opt.quality }, [frame]);
      return;
    }
  }
  if (workerEncode && bitmapResize) {
    createImageBitmap(video, { resizeWidth: w, resizeHeight: h, resizeQuality: 'low' }).then(
      timed((bitmap) => {
        if (bitmap.width !== w || bitmap.height !== h) {
          bitmap.close();
          bitmapResize = false;
          encodeOnMain(g, seq, captureUs, w, h);
          return;
        }
        worker.postMessage({ t: 'frame', gen: g, seq, captureUs, source: bitmap, width: w, height: h, quality: opt.quality }, [bitmap]);
      }, 'capture'),
      () => {
        bitmapResize = false;
        encodeOnMain(g, seq, captureUs, w, h);
      },
    );
  } else {
    encodeOnMain(g, seq, captureUs, w, h);
  }
}

// ---------------------------------------------------------------- drawing
const modelMatrices = new Map();  // side -> ModelMatrix for the current asset
let modelMatricesFor = null;
function modelMatrixFor(side) {
  if (modelMatricesFor !== asset) {
    modelMatrices.clear();
    modelMatricesFor = asset;
  }
  let m = modelMatrices.get(side);
  if (!m) modelMatrices.set(side, (m = modelMatrix(asset.canonicalFromAsset, asset.nativeSide, side)));
  return m;
}

// The canvas is drawn again only when its picture changes: a new result, the prediction
// moving the shoes, a new model or variant, a new layout (glDirty), or shoes to clear.
const lastDrawnKey = { r: null, slots: null };
// For tests (tests/web/page_e2e.mjs): hold(true) keeps the current result on screen, as it
// is, so that a screenshot and window.vton.lastDrawn describe the same picture.
let debugHold = false;
window.vtonDebug = { hold(on) { debugHold = !!on; } };
let glShowing = false;  // the canvas shows shoes
function drawPose(now) {
  let fresh = false;
  if (pending && !debugHold) {
    current = pending;
    pending = null;
    fresh = true;
    if (renderer) renderer.setMask(current.mask);
  }
  const r = current;
  const objects = [];
  let drawnShoes = null;
  let projection = null;
  const age = r && r.captureT !== null ? now - r.captureT : 0;
  const model = renderer && renderer.model;
  if (r && asset && model && model.url === asset.modelUrl && (age < STALE_MS || debugHold)) {
    const dt = opt.predict ? Math.min(age, MAX_PREDICT_MS) / 1000 : 0;
    const moving = dt > 0 && r.shoes.some((s) => s.angularVelocity.some((x) => x) || s.linearVelocity.some((x) => x));
    if (!fresh && !moving && !glDirty && lastDrawnKey.r === r && lastDrawnKey.slots === renderer.slots) return;
    lastDrawnKey.r = r;
    lastDrawnKey.slots = renderer.slots;
    drawnShoes = [];
    for (const s of r.shoes) {
      if ((s.display !== SHOWN && s.display !== HELD) || !s.modelview || !s.projection) continue;
      const mv = predictModelview(s.modelview, s.linearVelocity, s.angularVelocity, dt);
      const obj = mul4(mv, modelMatrixFor(s.side));
      objects.push(obj);
      projection = s.projection;
      drawnShoes.push({ trackId: s.trackId, side: s.side, display: s.display, box: s.box, modelview: mv, projection: s.projection, object: obj });
    }
  }
  if (renderer && (objects.length || glShowing || glDirty)) {
    renderer.draw(objects, projection);
    glShowing = objects.length > 0;
    glDirty = false;
  }
  if (fresh && r.captureT !== null) {
    latency.add(now - r.captureT);
    if (objects.length) latencyDrawn.add(now - r.captureT);
  }
  if (objects.length) {
    V.drawnFrames++;
    drawnRate.add(now);
    lastShoeT = now;
    V.lastDrawn = { sequence: r.sequence, shoes: drawnShoes };
  }
  if (fresh && overlayCtx) drawOverlay(r);
}

function drawRender(now) {
  if (!pending) return;
  const r = pending;
  pending = null;
  if (r.rendered) {
    if (servedCtx) {
      // The canvas shows the bitmap scaled to its own size (300x150 by default): keep
      // that the frame's, so object-fit keeps the frame's aspect.
      if (servedCanvas.width !== r.rendered.width || servedCanvas.height !== r.rendered.height) {
        servedCanvas.width = r.rendered.width;
        servedCanvas.height = r.rendered.height;
      }
      servedCtx.transferFromImageBitmap(r.rendered);
    }
    else r.rendered.close();
    V.renderedShown++;
    drawnRate.add(now);
    if (r.captureT !== null) latency.add(now - r.captureT);
    if (r.captureT !== null && r.shoes.some((s) => s.display === SHOWN || s.display === HELD)) latencyDrawn.add(now - r.captureT);
  }
  if (overlayCtx) drawOverlay(r);
}

// debug=1: boxes (and keypoints when sent) in frame pixels.
function drawOverlay(r) {
  const c = overlayCtx;
  c.clearRect(0, 0, overlay.width, overlay.height);
  c.lineWidth = 2;
  c.font = '12px sans-serif';
  for (const s of r.shoes) {
    c.strokeStyle = c.fillStyle = s.display === SHOWN ? '#3c6' : s.display === HELD ? '#fb3' : '#f55';
    c.strokeRect(s.box.x, s.box.y, s.box.width, s.box.height);
    c.fillText(`${s.trackId} ${s.side === 1 ? 'L' : s.side === 2 ? 'R' : '?'} ${s.rejectionDetail || ''}`, s.box.x + 2, s.box.y - 4);
    if (s.keypoints) for (let i = 0; i < s.keypoints.length; i += 3) if (s.keypoints[i + 2] > 0.3) c.fillRect(s.keypoints[i] - 1.5, s.keypoints[i + 1] - 1.5, 3, 3);
  }
}

function onFrame() {
  requestAnimationFrame(timedFrame);
  const now = performance.now();
  rafRate.add(now);
  if (opt.mode === 'pose') drawPose(now);
  else drawRender(now);
}
const timedFrame = timed(onFrame, 'draw');

// ---------------------------------------------------------------- hint and stats (4 Hz)
let lumaCanvas = null;
function darkVideo() {
  if (!camReady || video.readyState < 2) return false;
  if (!lumaCanvas) {
    lumaCanvas = document.createElement('canvas');
    lumaCanvas.width = 8;
    lumaCanvas.height = 6;
  }
  const c = lumaCanvas.getContext('2d', { willReadFrequently: true });
  c.drawImage(video, 0, 0, 8, 6);
  const d = c.getImageData(0, 0, 8, 6).data;
  let sum = 0;
  for (let i = 0; i < d.length; i += 4) sum += 0.299 * d[i] + 0.587 * d[i + 1] + 0.114 * d[i + 2];
  return sum / (d.length / 4) < 40;
}

let tick = 0;
function onTick() {
  const now = performance.now();
  if (inFlight && now - inFlightSince > STALL_MS) {
    inFlight = false;
    pushError(`frame ${inFlightSeq}: no result after ${STALL_MS} ms`);
    scheduleCapture();
  }
  const streaming = opt.selftest || (session && session.accepted);
  // A session that cannot go on says why in the middle of the screen, too.
  let hint = V.state === 'failed' ? V.stateText : '';
  if (!hint && streaming && now - lastShoeT > HINT_MS) {
    if (tick % 4 === 0 || !V.hint) V.dark = !opt.selftest && darkVideo();
    hint = V.dark ? 'More light, please' : 'Point the camera at your feet';
  }
  if (hint !== V.hint) {
    V.hint = hint;
    hintEl.textContent = hint;
    hintEl.hidden = !hint;
  }
  V.fps = Math.round(resultRate.perSecond(now) * 10) / 10;
  V.drawnFps = Math.round(drawnRate.perSecond(now) * 10) / 10;
  V.latency = latency.summary();
  V.latencyDrawn = latencyDrawn.summary();
  V.rtt = rtt.summary();
  V.encodeMs = encodeMs.summary();
  V.serverMs = serverMs.summary();
  const frames = drawnRate.count(now) || rafRate.count(now);
  V.mainThreadMsPerFrame = frames ? Math.round((mainWork.sum(now) / frames) * 100) / 100 : 0;
  for (const k in mainWorkBy) V.mainThreadMsPerSecond[k] = Math.round((mainWorkBy[k].sum(now) * 10000) / mainWorkBy[k].windowMs) / 10;
  if (renderer && opt.adapt && glShowing && now - renderScaleSince > 3000 && renderScale < RENDER_SCALES.length - 1 &&
      rafRate.perSecond(now) < 40) {
    renderScale++;
    renderScaleSince = now;
    layoutKey = '';
    layout();
  }
  const p50 = V.latency.p50;
  statsEl.textContent = streaming ? `${Math.round(opt.mode === 'pose' ? V.fps : V.drawnFps)} fps · ${p50 === null ? '–' : Math.round(p50)} ms` : '';
  tick++;
}

document.addEventListener('visibilitychange', () => {
  if (opt.selftest) return;
  if (document.hidden) {
    closeSession();
    setState('paused', 'Paused');
  } else {
    connect();
  }
});

// ---------------------------------------------------------------- selftest
let selftestSeq = 0;
function selftestTick() {
  const fs = frameSize(adapter.longSide);
  const r = selftestResult(++selftestSeq, performance.now(), fs.width, fs.height, opt.fov);
  r.captureT = performance.now();
  V.resultsReceived++;
  V.lastSequence = r.sequence;
  resultRate.add(r.captureT);
  pending = r;
}

// ---------------------------------------------------------------- start
requestAnimationFrame(timedFrame);
setInterval(timed(onTick, 'tick'), 250);
if (opt.selftest) {
  const fs = frameSize(adapter.longSide);
  V.frameWidth = fs.width;
  V.frameHeight = fs.height;
  camReady = true;
  flipBtn.hidden = true;
  setState('selftest', 'Self-test: no camera, no server');
  layout();
  loadAssets();
  setInterval(timed(selftestTick, 'message'), 1000 / adapter.fps);
} else {
  loadAssets();
  startCamera();
}
