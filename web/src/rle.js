// LegMask.rle decoding (tryon.proto): row-major run lengths over width * height pixels,
// starting with a run of 0s (possibly empty), then alternating 1s and 0s.

// ORs the mask into `out` (Uint8Array of width * height; 1-pixels become 255). Returns
// null, or an error text when the runs do not cover exactly out.length pixels (then
// `out` may be partly written).
export function orRle(rle, out) {
  let pos = 0;
  let one = false;
  for (let i = 0; i < rle.length; i++) {
    const end = pos + rle[i];
    if (end > out.length) return `rle covers more than ${out.length} pixels`;
    if (one && end > pos) out.fill(255, pos, end);
    pos = end;
    one = !one;
  }
  return pos === out.length ? null : `rle covers ${pos} of ${out.length} pixels`;
}
