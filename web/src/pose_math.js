// 4x4 matrix helpers for the shoe poses the server sends. All matrices are 16 numbers,
// column-major (element (row r, column c) at index 4 * c + r), as on the wire.
//
// Frames (DESIGN.md "Conventions"): OpenCV camera x right, y down, z forward; OpenGL
// camera y up, looking down -z; gl_from_cv = diag(1, -1, -1). Shoe.gl_modelview is
// gl_from_cv * cam_from_model for the canonical shoe of the shoe's side.

export const SIDE_LEFT = 1;
export const SIDE_RIGHT = 2;
export const COVER_SCALE = 1.04;  // render/compositor.h: the drawn shoe slightly covers the real one

export const IDENTITY = Object.freeze([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]);

// out = a * b (out may not alias a or b).
export function mul4(a, b, out = new Array(16)) {
  for (let c = 0; c < 4; c++) {
    const b0 = b[4 * c], b1 = b[4 * c + 1], b2 = b[4 * c + 2], b3 = b[4 * c + 3];
    for (let r = 0; r < 4; r++) out[4 * c + r] = a[r] * b0 + a[4 + r] * b1 + a[8 + r] * b2 + a[12 + r] * b3;
  }
  return out;
}

// TryOnCompositor::ModelMatrix (render/compositor.cc): diag(s, s, s, 1), its z negated
// when the shoe's side differs from the side the asset file models, times
// canonical_from_asset. The result maps asset-file coordinates to the canonical model
// space of the shoe's side.
export function modelMatrix(canonicalFromAsset, nativeSide, side, coverScale = COVER_SCALE) {
  const m = [coverScale, 0, 0, 0, 0, coverScale, 0, 0, 0, 0, coverScale, 0, 0, 0, 0, 1];
  if (side !== nativeSide) m[10] = -m[10];
  return mul4(m, canonicalFromAsset || IDENTITY);
}

// The modelview moved from capture time to display time by the pose filter's velocities
// (client/client_main.cc PoseAt): in the OpenCV frame R' = exp(w dt) R, t' = t + v dt.
// With G = gl_from_cv (a rotation by pi about x, G = G^-1): G R' = exp([G w] dt) (G R) and
// G t' = G t + (G v) dt, so the GL modelview's rotation is left-multiplied by the rotation
// about G w and its translation moves by G v dt. v in m/s, w axis * rad/s, dt in s.
export function predictModelview(mv, v, w, dt, out = new Array(16)) {
  for (let i = 0; i < 16; i++) out[i] = mv[i];
  if (!dt) return out;
  if (v) {
    out[12] += v[0] * dt;
    out[13] -= v[1] * dt;
    out[14] -= v[2] * dt;
  }
  if (!w) return out;
  const wx = w[0], wy = -w[1], wz = -w[2];
  const n = Math.hypot(wx, wy, wz);
  const theta = n * dt;
  if (!(n > 0) || !Number.isFinite(theta)) return out;
  const x = wx / n, y = wy / n, z = wz / n;
  const s = Math.sin(theta), c = Math.cos(theta), k = 1 - c;
  // Rodrigues' rotation, row-major entries e_rc.
  const e00 = c + x * x * k, e01 = x * y * k - z * s, e02 = x * z * k + y * s;
  const e10 = y * x * k + z * s, e11 = c + y * y * k, e12 = y * z * k - x * s;
  const e20 = z * x * k - y * s, e21 = z * y * k + x * s, e22 = c + z * z * k;
  for (let col = 0; col < 3; col++) {
    const a0 = mv[4 * col], a1 = mv[4 * col + 1], a2 = mv[4 * col + 2];
    out[4 * col] = e00 * a0 + e01 * a1 + e02 * a2;
    out[4 * col + 1] = e10 * a0 + e11 * a1 + e12 * a2;
    out[4 * col + 2] = e20 * a0 + e21 * a1 + e22 * a2;
  }
  return out;
}

// gl_from_cv * [R t] for a unit quaternion (w, x, y, z) and a translation (metres).
export function glModelviewFromPose(q, t) {
  const [qw, qx, qy, qz] = q;
  const r00 = 1 - 2 * (qy * qy + qz * qz), r01 = 2 * (qx * qy - qz * qw), r02 = 2 * (qx * qz + qy * qw);
  const r10 = 2 * (qx * qy + qz * qw), r11 = 1 - 2 * (qx * qx + qz * qz), r12 = 2 * (qy * qz - qx * qw);
  const r20 = 2 * (qx * qz - qy * qw), r21 = 2 * (qy * qz + qx * qw), r22 = 1 - 2 * (qx * qx + qy * qy);
  return [r00, -r10, -r20, 0, r01, -r11, -r21, 0, r02, -r12, -r22, 0, t[0], -t[1], -t[2], 1];
}

// core/pose/gl_camera.cc GlProjection: pinhole intrinsics (pixels) to a GL projection
// whose viewport is the frame (width x height).
export function glProjection(fx, fy, cx, cy, width, height, near = 0.05, far = 20) {
  const p = new Array(16).fill(0);
  p[0] = (2 * fx) / width;
  p[8] = 1 - (2 * (cx + 0.5)) / width;
  p[5] = (2 * fy) / height;
  p[9] = (2 * (cy + 0.5)) / height - 1;
  p[10] = -(far + near) / (far - near);
  p[14] = (-2 * far * near) / (far - near);
  p[11] = -1;
  return p;
}

// Rotation matrix (row-major 3x3 given as columns a, b, c: the images of the model axes)
// to a unit quaternion (w, x, y, z).
export function quatFromColumns(a, b, c) {
  const m00 = a[0], m10 = a[1], m20 = a[2], m01 = b[0], m11 = b[1], m21 = b[2], m02 = c[0], m12 = c[1], m22 = c[2];
  const tr = m00 + m11 + m22;
  let w, x, y, z;
  if (tr > 0) {
    const s = Math.sqrt(tr + 1) * 2;
    w = s / 4; x = (m21 - m12) / s; y = (m02 - m20) / s; z = (m10 - m01) / s;
  } else if (m00 > m11 && m00 > m22) {
    const s = Math.sqrt(1 + m00 - m11 - m22) * 2;
    w = (m21 - m12) / s; x = s / 4; y = (m01 + m10) / s; z = (m02 + m20) / s;
  } else if (m11 > m22) {
    const s = Math.sqrt(1 + m11 - m00 - m22) * 2;
    w = (m02 - m20) / s; x = (m01 + m10) / s; y = s / 4; z = (m12 + m21) / s;
  } else {
    const s = Math.sqrt(1 + m22 - m00 - m11) * 2;
    w = (m10 - m01) / s; x = (m02 + m20) / s; y = (m12 + m21) / s; z = s / 4;
  }
  return [w, x, y, z];
}
