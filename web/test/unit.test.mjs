// Unit tests of the page's pure modules: node --test web/test/unit.test.mjs
import assert from 'node:assert/strict';
import test from 'node:test';
import { Adapter, levelsBelow } from '../src/adapt.js';
import { glModelviewFromPose, glProjection, IDENTITY, modelMatrix, mul4, predictModelview, quatFromColumns, SIDE_LEFT, SIDE_RIGHT } from '../src/pose_math.js';
import { orRle } from '../src/rle.js';
import { Percentiles } from '../src/stats.js';

const close = (a, b, eps = 1e-9) => a.forEach((x, i) => assert.ok(Math.abs(x - b[i]) < eps, `[${i}] ${x} vs ${b[i]}`));

function quatMul([aw, ax, ay, az], [bw, bx, by, bz]) {
  return [aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw];
}
function axisAngle(w, dt) {
  const n = Math.hypot(...w), h = (n * dt) / 2;
  return [Math.cos(h), ...w.map((x) => (x / n) * Math.sin(h))];
}

test('predictModelview equals gl_from_cv * [exp(w dt) R | t + v dt] (client_main.cc PoseAt)', () => {
  const q = quatFromColumns([0, -0.8, 0.6], [0, -0.6, -0.8], [1, 0, 0]);
  const t = [0.05, 0.02, 0.6], v = [0.1, -0.2, 0.3], w = [0.4, -1.1, 0.7], dt = 0.08;
  const moved = glModelviewFromPose(quatMul(axisAngle(w, dt), q), t.map((x, i) => x + v[i] * dt));
  close(predictModelview(glModelviewFromPose(q, t), v, w, dt), moved);
  close(predictModelview(glModelviewFromPose(q, t), v, w, 0), glModelviewFromPose(q, t));
});

test('modelMatrix: cover scale, z mirrored for the other side, times canonical_from_asset', () => {
  const c = [2, 0, 0, 0, 0, 2, 0, 0, 0, 0, 2, 0, 0.1, 0.2, 0.3, 1];
  const same = modelMatrix(c, SIDE_RIGHT, SIDE_RIGHT, 1.04);
  const other = modelMatrix(c, SIDE_RIGHT, SIDE_LEFT, 1.04);
  close(same, [2.08, 0, 0, 0, 0, 2.08, 0, 0, 0, 0, 2.08, 0, 0.104, 0.208, 0.312, 1], 1e-12);
  close(other, [2.08, 0, 0, 0, 0, 2.08, 0, 0, 0, 0, -2.08, 0, 0.104, 0.208, -0.312, 1], 1e-12);
  close(mul4(IDENTITY, c), c);
});

test('glProjection puts a point on the pixel the intrinsics give (GL window y up)', () => {
  const w = 480, h = 360, fx = 400, cx = 239.5, cy = 179.5;
  const p = glProjection(fx, fx, cx, cy, w, h);
  const X = [0.03, -0.02, 0.5];  // OpenCV camera frame
  const g = [X[0], -X[1], -X[2], 1];
  const clip = [0, 1, 2, 3].map((r) => p[r] * g[0] + p[4 + r] * g[1] + p[8 + r] * g[2] + p[12 + r] * g[3]);
  const winX = (clip[0] / clip[3] + 1) * 0.5 * w, winY = (clip[1] / clip[3] + 1) * 0.5 * h;
  const u = (fx * X[0]) / X[2] + cx, v = (fx * X[1]) / X[2] + cy;
  assert.ok(Math.abs(winX - 0.5 - u) < 1e-9 && Math.abs(h - winY - 0.5 - v) < 1e-9);
});

test('orRle decodes alternating runs and checks the total', () => {
  const out = new Uint8Array(10);
  assert.equal(orRle([2, 3, 1, 4], out), null);
  assert.deepEqual([...out], [0, 0, 255, 255, 255, 0, 255, 255, 255, 255]);
  assert.equal(orRle([0, 1, 9], out), null);
  assert.equal(out[0], 255);
  assert.match(orRle([5, 6], new Uint8Array(10)), /more than 10/);
  assert.match(orRle([5], new Uint8Array(10)), /5 of 10/);
});

test('Adapter steps the size down under load, undoes a step that does not help', () => {
  let a = new Adapter();
  let t = 0;
  for (let i = 0; i < 400; i++) a.add((t += 40), 30 + (a.longSide / 480) ** 2 * 200);
  assert.equal(a.longSide, 320);
  a = new Adapter();
  t = 0;
  for (let i = 0; i < 300; i++) a.add((t += 190), 190);
  assert.equal(a.longSide, 480);
  assert.ok(a.floor && a.floor.rung === 0);
  assert.deepEqual(levelsBelow([30, 24, 20], 25), [25, 24, 20]);
  assert.equal(new Adapter({ fpsCap: 12, sizeCap: 640 }).fps, 12);
});

test('Percentiles', () => {
  const p = new Percentiles(4);
  [5, 1, 3, 2, 4].forEach((x) => p.add(x));  // the window keeps the newest 4
  assert.deepEqual(p.summary(), { p50: 3, p99: 4, n: 5 });
});
