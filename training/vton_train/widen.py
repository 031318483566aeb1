"""Widens a trained detector's inverted residuals without changing what it computes (Net2WiderNet).

  /usr/bin/python3 -m vton_train.widen runs/det_cal.pt runs/det_wide.pt --expand 6

The input is a detector checkpoint (train_detector.py's, or vton_train.from_onnx
--calibrate's). Each inverted residual of the stride-16 and stride-8 stages gets
`expand` x its input channels as hidden channels instead of 4x: a new hidden channel
copies an existing one (its 1 x 1 expansion row, its depthwise filter and both batch
norms), and the projection's weights of a channel and its copies are split among them
with factors that sum to one, so the block's output is the same in eval mode and, since
the copies share their batch statistics, in training mode too (Chen, Goodfellow, Shlens,
"Net2Net", ICLR 2016). The factors differ (1/k (1 +- noise)), so the copies receive
different gradients and part from each other as training goes on. The widened network is
checked against the source on random frames; fine-tune it with train_detector.py
--expand E --init OUT.
"""
import argparse
import copy
import sys

import numpy as np
import torch

from vton_train.models import SHIPPED_WIDTHS, InvertedResidual, ShoeDetector


def widen_block(src, dst, rng, noise):
    """Copies InvertedResidual src into the wider dst (same cin/cout, more hidden)."""
    (e_s, d_s, p_s), (e_d, d_d, p_d) = src.body, dst.body
    h0, h1 = e_s[0].out_channels, e_d[0].out_channels
    mapping = np.concatenate([np.arange(h0), rng.choice(h0, h1 - h0, replace=h1 - h0 > h0)])
    counts = np.bincount(mapping, minlength=h0)
    factor = np.empty(h1)
    for c in range(h0):
        copies = np.flatnonzero(mapping == c)
        f = 1 + noise * rng.uniform(-1, 1, len(copies))
        factor[copies] = f / f.sum()  # the copies' shares of channel c sum to one
    assert np.all(counts >= 1)
    idx = torch.from_numpy(mapping)
    with torch.no_grad():
        for a, b in ((e_s, e_d), (d_s, d_d)):
            b[0].weight.copy_(a[0].weight[idx])
            for name in ("weight", "bias", "running_mean", "running_var"):
                getattr(b[1], name).copy_(getattr(a[1], name)[idx])
        p_d[0].weight.copy_(p_s[0].weight[:, idx] * torch.from_numpy(factor).float()[None, :, None, None])
        for name in ("weight", "bias", "running_mean", "running_var"):
            getattr(p_d[1], name).copy_(getattr(p_s[1], name))


def widen(src_model, expand, seed=0, noise=0.1):
    dst = ShoeDetector(width=SHIPPED_WIDTHS["detector"], expand=expand)
    own = dst.state_dict()
    # Everything outside the widened stages keeps its tensors.
    own.update({k: v for k, v in src_model.state_dict().items() if not k.startswith(("s2.", "s3."))})
    dst.load_state_dict(own)
    rng = np.random.default_rng(seed)
    for stage in ("s2", "s3"):
        for a, b in zip(getattr(src_model, stage), getattr(dst, stage)):
            assert isinstance(a, InvertedResidual) and isinstance(b, InvertedResidual)
            widen_block(a, b, rng, noise)
    return dst


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src", help="detector checkpoint (expansion 4)")
    ap.add_argument("dst")
    ap.add_argument("--expand", type=int, required=True, help="the new expansion (> 4)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.expand <= 4:
        ap.error(f"--expand must be > 4 (the source's), got {args.expand}")
    state = torch.load(args.src, map_location="cpu")
    src = ShoeDetector(width=SHIPPED_WIDTHS["detector"])
    src.load_state_dict(state.get("model", state))
    dst = widen(src, args.expand, args.seed)
    x = torch.randn(8, 3, 128, 128)
    diffs = []
    for train_mode in (False, True):  # on copies: training mode moves the running statistics
        a, b = copy.deepcopy(src).train(train_mode), copy.deepcopy(dst).train(train_mode)
        with torch.no_grad():
            diffs.append(float((a(x) - b(x)).abs().max()))
    if max(diffs) > 1e-3:
        raise SystemExit(f"the widened detector differs from the source: max |diff| {diffs}")
    src_n = sum(p.numel() for p in src.parameters())
    dst_n = sum(p.numel() for p in dst.parameters())
    torch.save({"model": dst.state_dict(), "widened_from": args.src, "expand": args.expand}, args.dst)
    print(f"{args.src} ({src_n / 1e3:.1f} K parameters) -> {args.dst} ({dst_n / 1e3:.1f} K, expansion {args.expand}); "
          f"max |diff| eval {diffs[0]:.1e}, training mode {diffs[1]:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
