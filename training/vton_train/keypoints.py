"""Heatmap decoding shared by training, evaluation and (mirrored in C++) the server."""
import numpy as np


def decode_heatmaps(heatmaps, stride=4):
    """N x K x H x W heatmaps -> (N x K x 2 crop-pixel keypoints, N x K confidences).

    Argmax, then a quadratic (parabola) fit through the peak and its two neighbours on
    each axis for sub-pixel precision; heatmap pixel h maps to crop pixel (h + 0.5) *
    stride - 0.5. Confidence is the peak value clipped to [0, 1].
    """
    n, k, h, w = heatmaps.shape
    flat = heatmaps.reshape(n, k, -1)
    idx = flat.argmax(-1)
    ys, xs = np.divmod(idx, w)
    conf = np.clip(np.take_along_axis(flat, idx[..., None], -1)[..., 0], 0, 1)

    def refine(c, prev, nxt):
        denom = prev - 2 * c + nxt
        return np.where(np.abs(denom) > 1e-6, 0.5 * (prev - nxt) / np.where(np.abs(denom) > 1e-6, denom, 1), 0.0)

    hm = heatmaps
    ni, ki = np.meshgrid(np.arange(n), np.arange(k), indexing="ij")
    xl, xr = np.clip(xs - 1, 0, w - 1), np.clip(xs + 1, 0, w - 1)
    yu, yd = np.clip(ys - 1, 0, h - 1), np.clip(ys + 1, 0, h - 1)
    c = hm[ni, ki, ys, xs]
    dx = np.clip(refine(c, hm[ni, ki, ys, xl], hm[ni, ki, ys, xr]), -0.5, 0.5)
    dy = np.clip(refine(c, hm[ni, ki, yu, xs], hm[ni, ki, yd, xs]), -0.5, 0.5)
    pts = np.stack([xs + dx, ys + dy], -1).astype(np.float32)
    return (pts + 0.5) * stride - 0.5, conf.astype(np.float32)
