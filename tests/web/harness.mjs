// What the page's end-to-end test (tests/web/page_e2e.mjs) and its benchmark
// (bench/web_figures.mjs) share: the real vton-server on loopback, headless Chromium with
// a fake camera, fake-camera clips from vton-synth renders, and /metrics.
import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
export const root = path.resolve(here, '../..');
export const { chromium } = await import(path.join(root, 'web/node_modules/playwright-core/index.mjs'));

// vton-server on loopback (any free ports unless `webPort`); resolves once it listens.
export async function startServer(serverBin, flags = [], webPort = 0) {
  const child = spawn(serverBin, ['--listen', '127.0.0.1:0', '--metrics-listen', '127.0.0.1:0', '--web-listen', `127.0.0.1:${webPort}`,
    '--log-level', 'warn', ...flags], { stdio: ['ignore', 'pipe', 'inherit'] });
  let out = '';
  const ports = await new Promise((resolve, reject) => {
    child.stdout.on('data', (d) => {
      out += d;
      const web = out.match(/try-on page on (https?:\/\/127\.0\.0\.1:\d+)\//), metrics = out.match(/metrics on (http:\/\/127\.0\.0\.1:\d+)/);
      if (web && metrics && out.includes('stop with')) resolve({ web: web[1], metrics: metrics[1] });
    });
    child.on('exit', (code) => reject(new Error(`vton-server exited (${code}): ${out}`)));
  });
  const stop = () => new Promise((resolve) => {
    child.removeAllListeners('exit');
    child.on('exit', (code) => resolve(code));
    child.kill('SIGTERM');
  });
  return { ...ports, pid: child.pid, stop };
}

// One sample of /metrics (`series` with its labels, as the text shows it); NaN if absent.
export async function metric(server, series) {
  const text = await (await fetch(`${server.metrics}/metrics`)).text();
  const line = text.split('\n').find((l) => l.startsWith(series + ' '));
  return line ? Number(line.slice(series.length + 1)) : NaN;
}

// Headless Chromium whose camera plays `camera` (a Y4M file).
export const launchBrowser = (camera, extraArgs = []) => chromium.launch({
  executablePath: '/usr/bin/chromium',
  headless: true,
  args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run', '--disable-background-networking',
    '--disable-component-update', '--disable-sync', '--use-fake-device-for-media-stream', '--use-fake-ui-for-media-stream',
    `--use-file-for-fake-video-capture=${camera}`, ...extraArgs],
});

// A Y4M clip for the fake camera from a folder of frames (played forwards then backwards,
// so its loop does not jump), or of one grey level (`{solid: 128}`).
export function makeY4m(out, { images, solid } = {}) {
  const args = solid !== undefined ? ['--solid', String(solid), out, '--frames', '10'] : [images, out, '--pingpong'];
  const made = spawnSync('/usr/bin/python3', [path.join(here, 'make_y4m.py'), ...args], { encoding: 'utf8' });
  if (made.status !== 0) throw new Error(`make_y4m: ${made.stdout}${made.stderr}`);
  return made.stdout.trim();
}

// A vton-synth clip's horizontal field of view in degrees, from its index.json (the
// page sends it in the SessionConfig).
export function clipHfov(imagesDir) {
  const index = JSON.parse(fs.readFileSync(path.join(imagesDir, '..', 'index.json'), 'utf8'));
  const im = index.images[0];
  return (2 * Math.atan(im.width / 2 / im.intrinsics[0]) * 180) / Math.PI;
}

// window.vton, as plain data (without the catalog).
export const pageState = (page) => page.evaluate(() => JSON.parse(JSON.stringify(window.vton, (k, v) => (k === 'assets' ? undefined : v))));

export async function waitFor(page, fn, arg, timeout = 30000) {
  try {
    await page.waitForFunction(fn, arg, { timeout, polling: 200 });
    return true;
  } catch {
    return false;
  }
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
