"""Turns a shipped ONNX model back into a PyTorch checkpoint, to warm-start from it.

The shipped models are ONNX files whose batch norms the export folded into the
convolutions, so their weights no longer carry the PyTorch names. This maps the ONNX
graph's convolutions, in execution order, onto the network's convolutions in the order
its forward pass runs them (checked shape by shape), puts each folded bias into the
following BatchNorm's bias, and makes every BatchNorm the identity (mean 0, variance
1 - eps, scale 1). A run that starts from it must keep its batch norms' statistics
frozen (--freeze-bn), or batch statistics would replace the identity at the first step.

With --calibrate INDEX (the detector's training data) the batch norms are instead
re-calibrated so that training with live batch statistics starts from the same function:
each BatchNorm's input mean m and variance v are measured on 512 frames, and it becomes
weight sqrt(v + eps), bias m + b, running statistics (m, v): in training mode
(x - m_batch) / s_batch * sqrt(v + eps) + m + b ~ x + b, the folded layer.

  /usr/bin/python3 -m vton_train.from_onnx detector assets/models/detector.onnx runs/shipped_detector.pt \
      [--calibrate data/train/index.json]
"""
import sys

import numpy as np
import onnx
import onnx.numpy_helper
import torch
import torch.nn as nn


def convs_in_forward_order(model, input_shape):
    order = []
    hooks = [m.register_forward_hook(lambda mod, i, o: order.append(mod))
             for m in model.modules() if isinstance(m, nn.Conv2d)]
    model.eval()
    with torch.no_grad():
        model(torch.zeros(1, *input_shape))
    for h in hooks:
        h.remove()
    return order


def load_onnx_into(model, onnx_path, input_shape):
    """Copies onnx_path's weights into model (in place); returns the number of convolutions."""
    graph = onnx.load(onnx_path).graph
    weights = {i.name: onnx.numpy_helper.to_array(i) for i in graph.initializer}
    onnx_convs = [n for n in graph.node if n.op_type == "Conv"]
    torch_convs = convs_in_forward_order(model, input_shape)
    if len(onnx_convs) != len(torch_convs):
        raise SystemExit(f"{onnx_path}: {len(onnx_convs)} convolutions, the network has {len(torch_convs)}")
    bn_after = {}
    for mod in model.modules():  # conv -> the BatchNorm that follows it in a Sequential
        if isinstance(mod, nn.Sequential):
            kids = list(mod)
            for a, b in zip(kids, kids[1:]):
                if isinstance(a, nn.Conv2d) and isinstance(b, nn.BatchNorm2d):
                    bn_after[a] = b
    with torch.no_grad():
        for k, (node, conv) in enumerate(zip(onnx_convs, torch_convs)):
            w = weights[node.input[1]]
            if tuple(w.shape) != tuple(conv.weight.shape):
                raise SystemExit(f"{onnx_path}: convolution {k} is {w.shape}, the network's is {tuple(conv.weight.shape)}")
            conv.weight.copy_(torch.from_numpy(np.array(w)))
            b = weights[node.input[2]] if len(node.input) > 2 else np.zeros(w.shape[0], np.float32)
            if conv.bias is not None:
                conv.bias.copy_(torch.from_numpy(np.array(b)))
            elif conv in bn_after:
                bn = bn_after[conv]
                bn.weight.fill_(1)
                bn.bias.copy_(torch.from_numpy(np.array(b)))
                bn.running_mean.zero_()
                bn.running_var.fill_(1 - bn.eps)
            elif np.abs(b).max() > 0:
                raise SystemExit(f"{onnx_path}: convolution {k} has a bias but neither a bias nor a BatchNorm here")
        # Fully connected layers (the side classifier's head): Gemm nodes in order.
        gemms = [n for n in graph.node if n.op_type == "Gemm"]
        linears = [m for m in model.modules() if isinstance(m, nn.Linear)]
        if len(gemms) != len(linears):
            raise SystemExit(f"{onnx_path}: {len(gemms)} Gemm nodes, the network has {len(linears)} linear layers")
        for node, lin in zip(gemms, linears):
            w = np.array(weights[node.input[1]])
            trans_b = next((a.i for a in node.attribute if a.name == "transB"), 0)
            lin.weight.copy_(torch.from_numpy(w if trans_b else w.T))
            if lin.bias is not None and len(node.input) > 2:
                lin.bias.copy_(torch.from_numpy(np.array(weights[node.input[2]])))
    return len(onnx_convs)


def calibrate_batch_norms(model, images):
    """Re-calibrates the identity batch norms of load_onnx_into (see the module text) on
    images (N x 3 x H x W); the function in eval mode is unchanged."""
    stats = {}
    hooks = []
    for mod in model.modules():
        if isinstance(mod, nn.BatchNorm2d):
            def hook(m, inp, out):
                x = inp[0].detach()
                stats[m] = (x.mean(dim=(0, 2, 3)), x.var(dim=(0, 2, 3), unbiased=False))
            hooks.append(mod.register_forward_hook(hook))
    model.eval()
    with torch.no_grad():
        model(images)
        for h in hooks:
            h.remove()
        for m, (mean, var) in stats.items():
            b = m.bias.clone()  # the folded bias; the identity's scale is 1 and mean 0
            m.running_mean.copy_(mean)
            m.running_var.copy_(var)
            m.weight.copy_(torch.sqrt(var + m.eps))
            m.bias.copy_(mean + b)
    return len(stats)


def main():
    from vton_train.models import KeyPointLoc, ShoeDetector, SideClassifier, SHIPPED_WIDTHS
    import argparse
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("network", choices=["detector", "classifier", "keypointloc"])
    ap.add_argument("onnx")
    ap.add_argument("out")
    ap.add_argument("--calibrate", metavar="INDEX", help="re-fit the batch norms on this dataset (live batch norms)")
    ap.add_argument("--expand", type=int, default=4, help="detector: its stages' expansion (train_detector.py --expand)")
    args = ap.parse_args()
    name, src, out, calibrate = args.network, args.onnx, args.out, args.calibrate
    make, shape = {"detector": (ShoeDetector, (3, 128, 128)), "classifier": (SideClassifier, (3, 96, 96)),
                   "keypointloc": (KeyPointLoc, (3, 160, 160))}[name]
    graph = onnx.load(src).graph
    # The input size is the one the file declares (detector 144 and KeyPointLoc 128 since
    # 2026-12-16); the sizes above are for files that declare none.
    dims = [d.dim_value for d in graph.input[0].type.tensor_type.shape.dim]
    if len(dims) == 4 and dims[2] > 0:
        shape = (3, dims[2], dims[3])
    # A factored side classifier (models.SideClassifier) ends in the composition's Log.
    factored = name == "classifier" and any(n.op_type == "Log" for n in graph.node)
    extra = {"factored": True} if factored else {"expand": args.expand} if name == "detector" else {}
    model = make(width=SHIPPED_WIDTHS[name], **extra)
    n = load_onnx_into(model, src, shape)
    if calibrate:
        from vton_train.dataset import DetectionData, KeyPointLocData
        if name == "detector":
            data = DetectionData([calibrate], stride=ShoeDetector.STRIDE, size=shape[1], augment=False)
        else:
            data = KeyPointLocData([calibrate], size=shape[1], augment=False)
        idx = np.random.default_rng(0).permutation(len(data))[:512]
        k = calibrate_batch_norms(model, torch.from_numpy(data.batch(idx)["image"]))
        print(f"re-calibrated {k} batch norms on {len(idx)} samples of {calibrate} (train with live batch norms)")
    # Check: the rebuilt network computes what the ONNX file does.
    import cv2
    x = torch.randn(2, *shape)
    net = cv2.dnn.readNetFromONNX(src)
    net.setInput(x.numpy())
    model.eval()
    with torch.no_grad():
        diff = float(np.abs(net.forward() - model(x).numpy()).max())
    if diff > 1e-3:
        raise SystemExit(f"{src}: the rebuilt network differs from the ONNX file (max |diff| {diff:.2e})")
    torch.save({"model": model.state_dict(), "source_onnx": src}, out)
    kind = "re-calibrated batch norms" if calibrate else "identity batch norms; fine-tune with --freeze-bn"
    print(f"{src}: {n} convolutions -> {out} ({kind}); max |diff| vs OpenCV {diff:.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
