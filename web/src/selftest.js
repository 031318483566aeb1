// ?selftest=1: draws the chosen catalog shoe at fixed, slowly turning poses (a left and
// a right shoe, one partly behind a synthetic leg mask) without a camera or a server, to
// check the three.js path: model, variant, model matrix, mirroring, occlusion.
import { glModelviewFromPose, glProjection, IDENTITY, quatFromColumns, SIDE_LEFT, SIDE_RIGHT } from './pose_math.js';

export const SELFTEST_SOURCE = { width: 640, height: 480 };

const BUILTIN = [
  {
    id: 'canonical',
    name: 'Canonical runner',
    variants: [{ id: 'white', name: 'White' }, { id: 'black', name: 'Black' }, { id: 'red', name: 'Red' }],
    defaultVariant: 'white',
    credit: '',
    modelUrl: '/assets/shoes/procedural/canonical.glb',
    nativeSide: SIDE_RIGHT,
    canonicalFromAsset: IDENTITY,
  },
];

// The catalog file beside the assets (assets/shoes/catalog.json) when it is served,
// else the canonical shoe.
export async function selftestCatalog() {
  try {
    const res = await fetch('/assets/shoes/catalog.json');
    const json = await res.json();
    return json.assets.map((a) => ({
      id: a.id,
      name: a.name,
      variants: a.variants || [],
      defaultVariant: a.default_variant || '',
      credit: a.credit || '',
      modelUrl: '/assets/shoes/' + a.file,
      nativeSide: a.native_side === 'left' ? SIDE_LEFT : SIDE_RIGHT,
      canonicalFromAsset: a.canonical_from_asset || IDENTITY,
    }));
  } catch (e) {
    return BUILTIN;
  }
}

function rotate(v, k, angle) {
  // Rodrigues: v cos + (k x v) sin + k (k . v)(1 - cos), k unit.
  const c = Math.cos(angle), s = Math.sin(angle), d = (k[0] * v[0] + k[1] * v[1] + k[2] * v[2]) * (1 - c);
  const x = [k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0]];
  return [0, 1, 2].map((i) => v[i] * c + x[i] * s + k[i] * d);
}

// One synthetic result for a frame of width x height at time tMs.
export function selftestResult(sequence, tMs, width, height, fovDeg) {
  const fx = width / 2 / Math.tan((fovDeg * Math.PI) / 360);
  const cx = (width - 1) / 2, cy = (height - 1) / 2;
  const projection = glProjection(fx, fx, cx, cy, width, height);
  const tilt = (55 * Math.PI) / 180;  // camera looks down at the floor
  const toe = [0, -Math.sin(tilt), Math.cos(tilt)];  // the floor's forward direction, camera frame
  const up = [0, -Math.cos(tilt), -Math.sin(tilt)];  // the floor's up
  const right = [1, 0, 0];                           // toe x up: the wearer's right
  const shoes = [];
  const mask = new Uint8Array(width * height);
  for (const [side, x, yaw] of [[SIDE_LEFT, -0.085, 0.2], [SIDE_RIGHT, 0.085, -0.2]]) {
    const psi = yaw + 0.15 * Math.sin(tMs / 900);
    const q = quatFromColumns(rotate(toe, up, psi), up, rotate(right, up, psi));
    const t = [x, 0.03, 0.55];
    const u = (fx * t[0]) / t[2] + cx, v = (fx * t[1]) / t[2] + cy;
    shoes.push({
      trackId: side,
      side,
      display: 1,
      box: { x: u - 70, y: v - 60, width: 140, height: 120 },
      modelview: glModelviewFromPose(q, t),
      projection,
      linearVelocity: [0, 0, 0],
      angularVelocity: [0, 0, 0],
      keypoints: null,
    });
    if (side === SIDE_RIGHT) {
      // A "leg" band over the right shoe's heel.
      const x0 = Math.round(u - 10), x1 = Math.round(u + 40), y1 = Math.round(v + 10);
      for (let r = 0; r < y1; r++) mask.fill(255, r * width + x0, r * width + x1);
    }
  }
  return { sequence, shoes, mask: { width, height, data: mask }, framesDropped: 0, status: null, rendered: null };
}
