#!/usr/bin/env node
// The try-on page end to end: Debian's Chromium (headless, driven by playwright-core from
// web/node_modules) with a fake camera fed from a vton-synth clip, against the real
// vton-server on loopback serving the built page. Each check prints PASS or FAIL; the
// run ends with "page e2e: ok" when all passed (CTest looks for it).
//
// usage: node tests/web/page_e2e.mjs SERVER_BINARY CLIP_IMAGES_DIR WORK_DIR [--hfov DEG]
//
// Checks: results arrive in order and frames are drawn; the drawn shoes lie where the
// server's poses put them (the screenshot's shoe pixels against the canonical shoe's 40
// keypoints projected with the result's GL matrices); render mode shows the server's
// frames; a broken WebSocket message and a wrong or missing token get their status while
// another session goes on; closing the tab frees the session (/metrics); the page
// reconnects after a server restart; it streams over HTTPS/WSS; the hints for an empty
// floor and a dark room.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';

import { clipHfov, launchBrowser, makeY4m, metric, pageState as state, root, sleep, startServer as start, waitFor } from './harness.mjs';

const [serverBin, clipDir, work] = process.argv.slice(2, 5);
if (!work) {
  console.error('usage: page_e2e.mjs SERVER_BINARY CLIP_IMAGES_DIR WORK_DIR [--hfov DEG]');
  process.exit(2);
}
const hfovArg = process.argv.indexOf('--hfov');
fs.rmSync(work, { recursive: true, force: true });
fs.mkdirSync(work, { recursive: true });

let failures = 0;
function check(name, ok, detail = '') {
  if (!ok) failures++;
  console.log(`${ok ? 'PASS' : 'FAIL'} ${name}${detail ? ': ' + detail : ''}`);
  return ok;
}

const hfov = hfovArg > 0 ? Number(process.argv[hfovArg + 1]) : clipHfov(clipDir);
// The fake camera: the clip forwards then backwards, so its loop does not jump.
const y4m = path.join(work, 'clip.y4m');
console.log(makeY4m(y4m, { images: clipDir }));

// The canonical shoe's 40 keypoints (model space of the left shoe; a right shoe: z negated).
const keypoints = JSON.parse(fs.readFileSync(path.join(root, 'assets/keypoints/canonical_shoe_40.json'), 'utf8'))
  .keypoints.map((k) => k.position_m);

const startServer = (flags = [], webPort = 0) => start(serverBin, flags, webPort);
let browser = await launchBrowser(y4m);

async function openPage(url, viewport) {
  const context = await browser.newContext({ viewport });
  await context.grantPermissions(['camera']);
  const page = await context.newPage();
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  page.on('console', (m) => {
    if (m.type() === 'error') errors.push(m.text());
  });
  await page.goto(url);
  return { page, context, errors };
}
// Pixels of a PNG screenshot, decoded by the browser itself (no image library needed):
// per pixel, whether it is lit (not the black of video=0), in a plain array.
async function litPixels(png) {
  const p = await browser.newPage();
  const result = await p.evaluate(async (b64) => {
    const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
    const bmp = await createImageBitmap(new Blob([bytes], { type: 'image/png' }));
    const c = new OffscreenCanvas(bmp.width, bmp.height);
    const g = c.getContext('2d');
    g.drawImage(bmp, 0, 0);
    const d = g.getImageData(0, 0, bmp.width, bmp.height).data;
    const lit = new Array(bmp.width * bmp.height);
    for (let i = 0; i < lit.length; i++) lit[i] = d[4 * i] + d[4 * i + 1] + d[4 * i + 2] > 3 * 40 ? 1 : 0;
    return { width: bmp.width, height: bmp.height, lit };
  }, png.toString('base64'));
  await p.close();
  return result;
}

// A shoe's 40 keypoints projected with its GL matrices onto the page (CSS pixels of the
// screenshot): the box the drawn shoe must fill.
function projectedBox(shoe, frame, place) {
  const mv = shoe.modelview, pr = shoe.projection;
  const mul = (m, v) => [0, 1, 2, 3].map((r) => m[r] * v[0] + m[4 + r] * v[1] + m[8 + r] * v[2] + m[12 + r] * v[3]);
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const k of keypoints) {
    const p = [k[0], k[1], shoe.side === 2 ? -k[2] : k[2], 1];  // SIDE_RIGHT = 2
    const c = mul(pr, mul(mv, p));
    const u = ((c[0] / c[3] + 1) / 2) * frame.width, v = ((1 - c[1] / c[3]) / 2) * frame.height;
    const x = place.x + u * place.scale, y = place.y + v * place.scale;
    x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
  }
  return { x0, y0, x1, y1 };
}

const server = await startServer();
try {
  // 1. Pose mode: results in order, frames drawn, the shoes where the poses put them.
  {
    const viewport = { width: 640, height: 900 };  // the frame letterboxed clear of the bars
    const { page, context, errors } = await openPage(
      `${server.web}/?mode=pose&fov=${hfov.toFixed(2)}&predict=0&video=0&shadow=0&fit=contain&adapt=0`, viewport);
    const streaming = await waitFor(page, () => window.vton.resultsReceived >= 20 && window.vton.drawnFrames >= 20);
    const s = await state(page);
    check('pose mode: results arrive and shoes are drawn', streaming,
      `${s.resultsReceived} results, ${s.drawnFrames} drawn frames, state ${s.state} ${s.stateText || ''}`);
    check('pose mode: results in frame order', s.resultsOutOfOrder === 0 && s.lastSequence >= s.resultsReceived,
      `${s.resultsOutOfOrder} out of order, last sequence ${s.lastSequence}`);
    check('pose mode: no frame errors', s.errors.length === 0, JSON.stringify(s.errors));
    // Hold the newest result on screen, then compare its pixels with its poses.
    let placed = 0;
    for (let attempt = 0; attempt < 5 && placed === 0; attempt++) {
      await page.evaluate(() => window.vtonDebug.hold(true));
      await sleep(400);
      const held = await state(page);
      const place = await page.evaluate(() => {
        const c = document.getElementById('gl').getBoundingClientRect();
        const W = window.vton.frameWidth, H = window.vton.frameHeight;
        const scale = Math.min(c.width / W, c.height / H);  // object-fit: contain
        return { x: c.left + (c.width - W * scale) / 2, y: c.top + (c.height - H * scale) / 2, scale };
      });
      const png = await page.screenshot();
      fs.writeFileSync(path.join(work, 'pose_held.png'), png);
      const px = await litPixels(png);
      const shoes = held.lastDrawn.shoes;
      if (shoes.length === 0) {
        await page.evaluate(() => window.vtonDebug.hold(false));
        await sleep(1000);
        continue;
      }
      const boxes = shoes.map((sh) => projectedBox(sh, { width: held.frameWidth, height: held.frameHeight }, place));
      const grow = (b, f) => {
        const dx = (b.x1 - b.x0) * f, dy = (b.y1 - b.y0) * f;
        return { x0: b.x0 - dx, y0: b.y0 - dy, x1: b.x1 + dx, y1: b.y1 + dy };
      };
      const inside = (b, x, y) => x >= b.x0 && x <= b.x1 && y >= b.y0 && y <= b.y1;
      // Only the frame's area counts (the bars above and below are the page's own).
      const frameBox = { x0: place.x, y0: place.y, x1: place.x + held.frameWidth * place.scale, y1: place.y + held.frameHeight * place.scale };
      let lit = 0, litNear = 0;
      const litIn = boxes.map(() => 0), area = boxes.map((b) => Math.max(1, (b.x1 - b.x0) * (b.y1 - b.y0)));
      for (let y = 0; y < px.height; y++) {
        for (let x = 0; x < px.width; x++) {
          if (!px.lit[y * px.width + x] || !inside(frameBox, x, y)) continue;
          lit++;
          if (boxes.some((b) => inside(grow(b, 0.15), x, y))) litNear++;
          boxes.forEach((b, i) => { if (inside(b, x, y)) litIn[i]++; });
        }
      }
      const near = litNear / Math.max(1, lit);
      check('pose mode: the drawn shoe pixels lie on the projected poses', lit > 500 && near >= 0.9,
        `${lit} shoe pixels, ${(100 * near).toFixed(1)} % within the ${shoes.length} projected keypoint boxes (+15 %)`);
      const fill = litIn.map((n, i) => n / area[i]);
      check('pose mode: each drawn shoe fills its projected box', fill.every((f) => f >= 0.2),
        fill.map((f) => `${(100 * f).toFixed(0)} %`).join(', '));
      placed = shoes.length;
      await page.evaluate(() => window.vtonDebug.hold(false));
    }
    check('pose mode: a drawn result was held and measured', placed > 0);
    check('pose mode: no page errors', errors.length === 0, errors.slice(0, 3).join(' | '));

    // 2. Closing the tab frees the session on the server.
    const before = await metric(server, 'vton_transport_sessions{transport="websocket"}');
    await context.close();
    let after = before;
    for (let i = 0; i < 50 && after !== 0; i++) {
      await sleep(200);
      after = await metric(server, 'vton_transport_sessions{transport="websocket"}');
    }
    check('closing the tab frees the session (/metrics)', before === 1 && after === 0, `websocket sessions ${before} -> ${after}`);
  }

  // 3. Render mode (the kiosk default): the server's frames are shown.
  {
    const { page, context, errors } = await openPage(`${server.web}/?kiosk=1&fov=${hfov.toFixed(2)}`, { width: 1280, height: 720 });
    const shown = await waitFor(page, () => window.vton.mode === 'render' && window.vton.renderedShown >= 10);
    const s = await state(page);
    check('render mode: the server\'s frames are shown', shown, `${s.renderedShown} frames shown, mode ${s.mode}`);
    check('render mode: results in frame order', s.resultsOutOfOrder === 0, `${s.resultsOutOfOrder} out of order`);
    const bytesPerResult = s.bytesDown / Math.max(1, s.resultsReceived);
    check('render mode: each result carries a rendered JPEG', bytesPerResult > 5000, `${bytesPerResult.toFixed(0)} bytes down per result`);
    const png = await page.screenshot();
    fs.writeFileSync(path.join(work, 'render.png'), png);
    const px = await litPixels(png);
    const litShare = px.lit.reduce((a, b) => a + b, 0) / px.lit.length;
    check('render mode: the screen shows a picture', litShare > 0.3, `${(100 * litShare).toFixed(0)} % of the screen lit`);
    // The picture keeps the frame's aspect (letterboxed, not stretched): the lit columns'
    // and rows' extent, over the middle row and column (the status line sits at the bottom).
    const row = Math.floor(px.height / 2), col = Math.floor(px.width / 2);
    let c0 = px.width, c1 = -1, r0 = px.height, r1 = -1;
    for (let x = 0; x < px.width; x++) if (px.lit[row * px.width + x]) { c0 = Math.min(c0, x); c1 = Math.max(c1, x); }
    for (let y = 0; y < px.height; y++) if (px.lit[y * px.width + col]) { r0 = Math.min(r0, y); r1 = Math.max(r1, y); }
    const aspect = (c1 - c0 + 1) / Math.max(1, r1 - r0 + 1), want = s.frameWidth / s.frameHeight;
    check('render mode: the picture keeps the frame\'s aspect', Math.abs(aspect / want - 1) < 0.05,
      `shown ${c1 - c0 + 1}x${r1 - r0 + 1} (${aspect.toFixed(3)}), frame ${s.frameWidth}x${s.frameHeight} (${want.toFixed(3)})`);
    check('render mode: no page errors', errors.length === 0, errors.slice(0, 3).join(' | '));
    await context.close();
  }

  // 4. A broken message from another tab ends only that session; the page's goes on.
  {
    const { page, context } = await openPage(`${server.web}/?mode=pose&fov=${hfov.toFixed(2)}`, { width: 360, height: 740 });
    await waitFor(page, () => window.vton.resultsReceived >= 5);
    const before = (await state(page)).resultsReceived;
    const other = await context.newPage();
    await other.goto(`${server.web}/v1/assets`);
    const closed = await other.evaluate(() => new Promise((resolve) => {
      const ws = new WebSocket(`ws://${location.host}/v1/session`, 'vton.v1');
      ws.binaryType = 'arraybuffer';
      ws.onopen = () => ws.send(new Uint8Array([0xff, 0xff, 0xff, 0xff, 1, 2, 3]));
      ws.onclose = (e) => resolve({ code: e.code, reason: e.reason });
    }));
    check('a broken WebSocket message ends its session with INVALID_ARGUMENT', closed.code === 4003, `close ${closed.code} '${closed.reason}'`);
    await sleep(2000);
    const s = await state(page);
    check('...and the page\'s own session goes on', s.resultsReceived > before + 5 && s.state === 'streaming' && s.errors.length === 0,
      `${before} -> ${s.resultsReceived} results, state ${s.state}`);
    await context.close();
  }
} finally {
  const code = await server.stop();
  check('the server drains and exits 0', code === 0, `exit ${code}`);
}

// 5. Tokens: missing or wrong -> the server's UNAUTHENTICATED message and the token form; the right one from
// the URL fragment (never the query) -> a session, and the fragment leaves the address bar.
{
  const tokens = path.join(work, 'tokens.txt');
  fs.writeFileSync(tokens, 'page-e2e-token\n');
  const secured = await startServer(['--auth-tokens', tokens]);
  try {
    // The page asks for the catalog first (GET /v1/assets, the token as a bearer header):
    // the server's 401 names what is wrong, and the page shows it with the token form.
    for (const [name, hash, words] of [['missing', '', 'no \'Authorization: Bearer'], ['wrong', '#token=nope', 'not valid']]) {
      const { page, context } = await openPage(`${secured.web}/?mode=pose${hash}`, { width: 360, height: 740 });
      const asked = await waitFor(page, () => window.vton.state === 'unauthenticated');
      const s = await state(page);
      const form = await page.evaluate(() => !document.getElementById('token').hidden);
      check(`a ${name} token gets the server's UNAUTHENTICATED message and the token form`,
        asked && form && (s.stateText || '').includes(words), `'${s.stateText}', form ${form ? 'shown' : 'hidden'}`);
      await context.close();
    }
    const { page, context } = await openPage(`${secured.web}/?mode=pose&fov=${hfov.toFixed(2)}#token=page-e2e-token`, { width: 360, height: 740 });
    const ok = await waitFor(page, () => window.vton.resultsReceived >= 3);
    const href = await page.evaluate(() => location.href);
    check('the right token (URL fragment) opens a session', ok, `${(await state(page)).resultsReceived} results`);
    check('...and leaves the address bar', !href.includes('page-e2e-token'), href);
    await context.close();
  } finally {
    await secured.stop();
  }
}

// 6. The server restarts (SIGTERM: UNAVAILABLE, "reconnect"): the page reconnects with
// backoff to the new process on the same address and streams again.
{
  const first = await startServer();
  const port = Number(first.web.split(':').pop());
  const { page, context } = await openPage(`${first.web}/?mode=pose&fov=${hfov.toFixed(2)}`, { width: 360, height: 740 });
  await waitFor(page, () => window.vton.resultsReceived >= 3);
  const before = await state(page);
  await first.stop();
  const saw = await waitFor(page, () => window.vton.state !== 'streaming');
  const second = await startServer([], port);
  const back = await waitFor(page, (n) => window.vton.resultsReceived >= n + 3 && window.vton.state === 'streaming',
    before.resultsReceived);
  const after = await state(page);
  check('after a server restart the page reconnects and streams again',
    saw && back && after.reconnects > before.reconnects && after.ended && after.ended.codeName === 'UNAVAILABLE',
    `${before.resultsReceived} -> ${after.resultsReceived} results, ${after.reconnects} reconnects, last end ${JSON.stringify(after.ended)}`);
  await context.close();
  await second.stop();
}

// 7. HTTPS and WSS on the same port (a phone needs them): the page streams over TLS, and
// plain HTTP on that port is redirected to https.
{
  const cert = path.join(work, 'cert.pem'), key = path.join(work, 'key.pem');
  const made = spawnSync('openssl', ['req', '-x509', '-newkey', 'rsa:2048', '-nodes', '-days', '1', '-subj', '/CN=127.0.0.1',
    '-addext', 'subjectAltName=IP:127.0.0.1', '-keyout', key, '-out', cert], { encoding: 'utf8' });
  check('a test certificate is made', made.status === 0, made.status === 0 ? '' : made.stderr.slice(-300));
  const tls = await startServer(['--tls-cert', cert, '--tls-key', key]);
  try {
    const context = await browser.newContext({ viewport: { width: 360, height: 740 }, ignoreHTTPSErrors: true });
    await context.grantPermissions(['camera']);
    const page = await context.newPage();
    await page.goto(`${tls.web}/?mode=pose&fov=${hfov.toFixed(2)}`);
    const ok = await waitFor(page, () => window.vton.resultsReceived >= 5 && window.vton.state === 'streaming');
    check('the page streams over HTTPS and WSS', tls.web.startsWith('https://') && ok,
      `${tls.web}, ${(await state(page)).resultsReceived} results`);
    await context.close();
    const plain = await fetch(tls.web.replace('https://', 'http://') + '/', { redirect: 'manual' });
    check('plain HTTP on the TLS port is redirected to https', plain.status === 301 &&
      (plain.headers.get('location') || '').startsWith('https://'), `${plain.status} ${plain.headers.get('location')}`);
  } finally {
    await tls.stop();
  }
}

// 8. The hints when nothing has been drawn for a while: an empty floor, a dark room.
await browser.close();
for (const [name, grey, words] of [['an empty floor', 128, 'Point the camera at your feet'], ['a dark room', 5, 'More light, please']]) {
  const camera = path.join(work, `grey${grey}.y4m`);
  makeY4m(camera, { solid: grey });
  browser = await launchBrowser(camera);
  const plain = await startServer();
  const { page, context } = await openPage(`${plain.web}/?mode=pose`, { width: 360, height: 740 });
  const hinted = await waitFor(page, (w) => window.vton.hint === w, words, 15000);
  const shown = await page.evaluate(() => document.getElementById('hint').textContent);
  check(`${name} gets the hint '${words}'`, hinted && shown === words, `hint '${shown}'`);
  if (grey === 128) fs.writeFileSync(path.join(work, 'hint.png'), await page.screenshot());
  await context.close();
  await plain.stop();
  await browser.close();
}

if (failures) {
  console.log(`page e2e: ${failures} check(s) failed (screenshots in ${work})`);
  process.exit(1);
}
console.log(`page e2e: ok (screenshots in ${work})`);
