#!/usr/bin/env node
// The try-on page's figures for low-end phones (issue 26, DESIGN.md budgets), in one run:
// headless Chromium with a fake camera against the real vton-server on loopback, each
// clip (a vton-synth render clip and the real photos of assets/real/ccp_eval held 0.5 s
// each) in pose and render mode, unthrottled and with the CPU throttled 4x (DevTools
// Emulation.setCPUThrottlingRate, the stand-in for a low-end phone).
//
// usage: node bench/web_figures.mjs [--build build/release] [--seconds 12] [--shots DIR] [--json FILE]
//
// Per row: drawn frames/s (pose: render-loop frames with a shoe drawn; render: server
// frames shown), results/s, camera-to-drawn latency p50/p99 measured inside the page,
// main-thread time per drawn frame (the renderer's main thread from DevTools'
// Performance.getMetrics TaskDuration, and the page's own callbacks), bytes up per frame
// and down per result. Then the page's transferred size (gzip) and its JavaScript share.
// Every figure names the CPU it ran on. --shots writes the README's screenshots.
import { execSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

import { clipHfov, launchBrowser, makeY4m, pageState, root, sleep, startServer, waitFor } from '../tests/web/harness.mjs';

const opt = { build: path.join(root, 'build/release'), seconds: 12, shots: '', json: '' };
const argv = process.argv.slice(2);
for (let i = 0; i < argv.length; i++) {
  const k = argv[i].replace(/^--/, '');
  if (!(k in opt)) {
    console.error(`web_figures: unknown flag ${argv[i]} (see the header of ${process.argv[1]})`);
    process.exit(2);
  }
  opt[k] = k === 'seconds' ? Number(argv[++i]) : argv[++i];
}
const cpu = (() => {
  const text = execSync('lscpu', { encoding: 'utf8' });
  const model = (text.match(/Model name:\s*(.*)/) || [])[1] || 'unknown CPU';
  return `${model.trim()}, ${os.cpus().length} cores, ${/avx512f/.test(text) ? 'AVX-512' : 'no AVX-512'}`;
})();
const work = fs.mkdtempSync(path.join(os.tmpdir(), 'vton-web-figures-'));
const synthImages = path.join(opt.build, 'tests/synth_eval/test/clips/clip_000/images');
if (!fs.existsSync(synthImages)) {
  console.error(`web_figures: no clip at ${synthImages}; run the tests once (ctest -R tools.synth_eval)`);
  process.exit(1);
}
const clips = [
  { name: 'render clip', y4m: path.join(work, 'synth.y4m'), hfov: clipHfov(synthImages), make: { images: synthImages } },
  { name: 'real photos', y4m: path.join(work, 'real.y4m'), hfov: 60, make: null },
];
console.log(makeY4m(clips[0].y4m, clips[0].make));
// Real photos (CCP, assets/real/ccp_eval: licence in its data card), 0.5 s each.
execSync(`/usr/bin/python3 ${path.join(root, 'tests/web/make_y4m.py')} ${path.join(root, 'assets/real/ccp_eval/images')} ${clips[1].y4m} --hold 15 --count 24`, { stdio: 'inherit' });
console.log(`web_figures: ${cpu}; ${opt.seconds} s per row after a 4 s warm-up`);

const server = await startServer(path.join(opt.build, 'server/vton-server'));
const rows = [];
let transfer = null;
try {
  for (const clip of clips) {
    const browser = await launchBrowser(clip.y4m);
    for (const mode of ['pose', 'render']) {
      for (const throttle of [1, 4]) {
        const viewport = mode === 'pose' ? { width: 360, height: 740 } : { width: 1280, height: 720 };
        const context = await browser.newContext({ viewport, deviceScaleFactor: 1 });
        await context.grantPermissions(['camera']);
        const page = await context.newPage();
        const sizes = [];
        page.on('requestfinished', async (req) => {
          const s = await req.sizes().catch(() => null);
          if (s) sizes.push({ url: req.url(), bytes: s.responseBodySize + s.responseHeadersSize });
        });
        const cdp = await context.newCDPSession(page);
        await cdp.send('Performance.enable');
        const url = `${server.web}/?mode=${mode}&fov=${clip.hfov.toFixed(2)}${mode === 'render' ? '&kiosk=1' : ''}`;
        await page.goto(url);
        const started = await waitFor(page, () => window.vton.resultsReceived >= 5, undefined, 60000);
        if (!started) throw new Error(`${clip.name} ${mode}: no results (${JSON.stringify(await pageState(page)).slice(0, 300)})`);
        if (!transfer && mode === 'pose') {
          await sleep(1500);
          transfer = sizes.slice();
        }
        await cdp.send('Emulation.setCPUThrottlingRate', { rate: throttle });
        await sleep(4000);
        const task = async () => (await cdp.send('Performance.getMetrics')).metrics.find((m) => m.name === 'TaskDuration').value;
        const a = await pageState(page), ta = await task(), t0 = Date.now();
        await sleep(opt.seconds * 1000);
        const b = await pageState(page), tb = await task(), dt = (Date.now() - t0) / 1000;
        const drawn = mode === 'pose' ? b.drawnFrames - a.drawnFrames : b.renderedShown - a.renderedShown;
        const sent = b.framesSent - a.framesSent, results = b.resultsReceived - a.resultsReceived;
        rows.push({
          clip: clip.name, mode, throttle, drawn_fps: drawn / dt, results_per_s: results / dt,
          latency_p50_ms: b.latencyDrawn.p50, latency_p99_ms: b.latencyDrawn.p99,
          main_thread_ms_per_frame: ((tb - ta) * 1000) / Math.max(1, drawn), page_ms_per_frame: b.mainThreadMsPerFrame,
          bytes_up_per_frame: (b.bytesUp - a.bytesUp) / Math.max(1, sent), bytes_down_per_result: (b.bytesDown - a.bytesDown) / Math.max(1, results),
          frame: `${b.frameWidth}x${b.frameHeight}`, fps_target: b.fpsTarget, encoder: b.encoder, errors: b.errors.length,
        });
        const r = rows[rows.length - 1];
        console.log(`  ${clip.name.padEnd(11)} ${mode.padEnd(6)} CPU x${throttle}: ${r.drawn_fps.toFixed(1)} drawn/s, ${r.results_per_s.toFixed(1)} results/s, ` +
          `latency p50 ${r.latency_p50_ms.toFixed(0)} p99 ${r.latency_p99_ms.toFixed(0)} ms, main thread ${r.main_thread_ms_per_frame.toFixed(1)} ms/frame ` +
          `(page ${r.page_ms_per_frame.toFixed(1)}), up ${(r.bytes_up_per_frame / 1024).toFixed(1)} KiB/frame, down ${(r.bytes_down_per_result / 1024).toFixed(1)} KiB/result, ${r.frame}`);
        await context.close();
      }
    }
    // The README's screenshots: a phone in pose mode and a kiosk in render mode, with the
    // textured Materials Variants Shoe (its credit line shows) over the render clip.
    if (opt.shots && clip === clips[0]) {
      for (const [mode, viewport, file] of [['pose', { width: 360, height: 740 }, 'web_pose.png'],
        ['render&kiosk=1', { width: 1280, height: 720 }, 'web_render.png']]) {
        const context = await browser.newContext({ viewport, deviceScaleFactor: 1 });
        await context.grantPermissions(['camera']);
        const page = await context.newPage();
        await page.goto(`${server.web}/?mode=${mode}&fov=${clip.hfov.toFixed(2)}&asset=materials_variants_shoe&variant=beach`);
        await waitFor(page, () => window.vton.resultsReceived >= 30, undefined, 60000);
        await page.screenshot({ path: path.join(opt.shots, file) });
        console.log(`  wrote ${path.join(opt.shots, file)}`);
        await context.close();
      }
    }
    await browser.close();
  }
} finally {
  await server.stop();
}

// The page's transfer on first load (gzip where the browser took it): HTML, CSS, JS, the
// catalog and the default shoe.
const kind = (u) => (/\.js$/.test(u) ? 'JavaScript' : /\.css$/.test(u) ? 'CSS' : /\/v1\/assets/.test(u) ? 'catalog (/v1/assets)'
  : /\/assets\/shoes\//.test(u) ? 'shoe model' : /\/$|\.html$/.test(u) ? 'HTML' : 'other');
const byKind = {};
for (const s of transfer || []) byKind[kind(s.url)] = (byKind[kind(s.url)] || 0) + s.bytes;
const pageBytes = (byKind.HTML || 0) + (byKind.CSS || 0) + (byKind.JavaScript || 0);

const f = (x, d = 1) => (Number.isFinite(x) ? x.toFixed(d) : '-');
console.log(`\nweb figures (${cpu}; headless Chromium ${execSync('/usr/bin/chromium --version', { encoding: 'utf8' }).trim()}, software WebGL)`);
console.log('| clip | mode | CPU | drawn frames/s | results/s | camera-to-drawn p50 / p99 ms | main thread ms per frame (page\'s own) | KiB up per frame | KiB down per result |');
console.log('|---|---|---|---|---|---|---|---|---|');
for (const r of rows) {
  console.log(`| ${r.clip} | ${r.mode} | ${r.throttle === 1 ? 'unthrottled' : '4x throttled'} | ${f(r.drawn_fps)} | ${f(r.results_per_s)} | ` +
    `${f(r.latency_p50_ms, 0)} / ${f(r.latency_p99_ms, 0)} | ${f(r.main_thread_ms_per_frame)} (${f(r.page_ms_per_frame)}) | ${f(r.bytes_up_per_frame / 1024)} | ${f(r.bytes_down_per_result / 1024)} |`);
}
console.log(`\npage transferred on first load: ${f(pageBytes / 1024)} KiB (HTML ${f((byKind.HTML || 0) / 1024)}, CSS ${f((byKind.CSS || 0) / 1024)}, ` +
  `JavaScript ${f((byKind.JavaScript || 0) / 1024)} KiB = ${f((100 * (byKind.JavaScript || 0)) / Math.max(1, pageBytes), 0)} %), ` +
  `then the catalog ${f((byKind['catalog (/v1/assets)'] || 0) / 1024)} KiB and the default shoe ${f((byKind['shoe model'] || 0) / 1024)} KiB`);
if (opt.json) {
  fs.writeFileSync(opt.json, JSON.stringify({ cpu, seconds: opt.seconds, rows, transfer: byKind }, null, 2));
  console.log(`wrote ${opt.json}`);
}
