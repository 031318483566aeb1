"""Detector decoding and AP50, shared by training and evaluation (mirrors core/metrics)."""
import numpy as np


# The same threshold as core/inference/detector.h's DetectorOptions, so the AP50 the
# training reports is the one the server gets.
SCORE_THRESHOLD = 0.3


def decode(out, input_size=128, max_shoes=4, score_threshold=SCORE_THRESHOLD):
    """N x 5 x G x G outputs -> per image a list of (x, y, w, h, score) in input pixels:
    3x3 local maxima of the centre heatmap, then box NMS at IoU 0.5. The stride is
    input_size / G, as in core/inference/detector.cc."""
    n, _, g, _ = out.shape
    stride = input_size / g
    heat = 1 / (1 + np.exp(-out[:, 0]))
    results = []
    for i in range(n):
        h = heat[i]
        padded = np.pad(h, 1, constant_values=-1)
        peaks = np.ones_like(h, bool)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                peaks &= h >= padded[1 + dy:1 + dy + g, 1 + dx:1 + dx + g]
        ys, xs = np.nonzero(peaks & (h >= score_threshold))
        order = np.argsort(-h[ys, xs])
        boxes = []
        for k in order:
            y, x = ys[k], xs[k]
            cx, cy = (x + out[i, 1, y, x]) * stride, (y + out[i, 2, y, x]) * stride
            w, hh = np.exp(out[i, 3, y, x]) * 16, np.exp(out[i, 4, y, x]) * 16
            b = (cx - w / 2, cy - hh / 2, w, hh, float(h[y, x]))
            if all(iou(b, o) < 0.5 for o in boxes):
                boxes.append(b)
            if len(boxes) == max_shoes:
                break
        results.append(boxes)
    return results


def iou(a, b):
    ix = max(0.0, min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = a[2] * a[3] + b[2] * b[3] - inter
    return inter / union if union > 0 else 0.0


def average_precision(detections, truths, threshold=0.5):
    """AP at an IoU threshold with all-point interpolation (DESIGN.md; core/metrics)."""
    total = sum(len(t) for t in truths)
    if total == 0:
        return float("nan")
    flat = [(d[4], i, d) for i, ds in enumerate(detections) for d in ds]
    flat.sort(key=lambda t: -t[0])
    used = [np.zeros(len(t), bool) for t in truths]
    tp, fp, prec, rec = 0, 0, [], []
    for _, i, d in flat:
        best, best_j = threshold, -1
        for j, t in enumerate(truths[i]):
            v = iou(d, t)
            if not used[i][j] and v >= best:
                best, best_j = v, j
        if best_j >= 0:
            used[i][best_j] = True
            tp += 1
        else:
            fp += 1
        prec.append(tp / (tp + fp))
        rec.append(tp / total)
    for k in range(len(prec) - 2, -1, -1):
        prec[k] = max(prec[k], prec[k + 1])
    ap, last = 0.0, 0.0
    for p, r in zip(prec, rec):
        ap += (r - last) * p
        last = r
    return ap
