"""An exact ONNX rewrite that makes OpenCV 4.6 DNN run small depthwise convolutions fast.

OpenCV 4.6's CPU depthwise 3 x 3 kernel takes its vectorized path only when the map it
is given is at least 18 pixels wide, its implicit padding not counted; narrower maps (the 8-16 pixel maps of the late
stages of the detector and KeyPointLoc; the side classifier's small maps are stride 2) fall back to a scalar loop about 5x slower per output
(`training/README.md` has the measurements). The rewrite gives each such convolution
its padding as an explicit Pad node, with extra zero columns on the right where the
padded map is still narrower than 18, runs the convolution unpadded and slices the extra output columns off again
(after the ReLU that follows, so OpenCV still fuses it). The function is unchanged: the
extra columns are computed from zeros and dropped, the others see the same inputs.
The slice's end is counted from the right, so the graph stays correct for any input size.

  /usr/bin/python3 -m vton_train.fast_depthwise IN.onnx OUT.onnx --input-size 160
"""
import argparse
import sys
import time

import numpy as np
import onnx
import onnx.helper
import onnx.numpy_helper
import onnx.shape_inference

MIN_WIDTH = 18  # the input width from which OpenCV 4.6 vectorizes a depthwise 3 x 3


def _attr(node, name, default):
    for a in node.attribute:
        if a.name == name:
            return onnx.helper.get_attribute_value(a)
    return default


def _set_attr(node, name, value):
    for a in list(node.attribute):
        if a.name == name:
            node.attribute.remove(a)
    node.attribute.append(onnx.helper.make_attribute(name, value))


def _slice(tag, src, dst):
    """The Slice that drops the extra columns of the convolution `tag` (its initializers)."""
    return onnx.helper.make_node("Slice", [src, f"{tag}_slice_starts", f"{tag}_slice_ends", f"{tag}_slice_axes"],
                                 [dst], name=tag + "_slice")


def widen_small_depthwise(model, min_width=MIN_WIDTH):
    """Rewrites `model` (an onnx.ModelProto with fixed spatial input sizes) in place;
    returns the number of convolutions rewritten."""
    shapes = {}
    inferred = onnx.shape_inference.infer_shapes(model)
    for vi in list(inferred.graph.value_info) + list(inferred.graph.input) + list(inferred.graph.output):
        dims = vi.type.tensor_type.shape.dim
        shapes[vi.name] = [d.dim_value if d.HasField("dim_value") else None for d in dims]
    weights = {i.name: i for i in model.graph.initializer}
    consumers = {}
    for n in model.graph.node:
        for x in n.input:
            consumers.setdefault(x, []).append(n)
    graph_outputs = {o.name for o in model.graph.output}
    new_nodes, rewritten = [], 0
    slice_after_relu = {}  # a conv output (its ReLU's input) -> the conv's tag, for the Slice after the ReLU
    for node in model.graph.node:
        if node.op_type == "Relu" and node.input[0] in slice_after_relu:
            out = node.output[0]
            node.output[0] = out + "_wide"
            new_nodes += [node, _slice(slice_after_relu.pop(node.input[0]), out + "_wide", out)]
            continue
        w = weights.get(node.input[1]) if node.op_type == "Conv" and len(node.input) > 1 else None
        shape = shapes.get(node.input[0]) if w is not None else None
        group = _attr(node, "group", 1) if w is not None else 0
        if (w is None or shape is None or len(shape) != 4 or shape[3] is None or
                list(w.dims[1:]) != [1, 3, 3] or group != w.dims[0] or group != shape[1] or
                list(_attr(node, "strides", [1, 1])) != [1, 1] or list(_attr(node, "dilations", [1, 1])) != [1, 1] or
                list(_attr(node, "pads", [0, 0, 0, 0])) != [1, 1, 1, 1] or shape[3] >= min_width):
            new_nodes.append(node)
            continue
        extra = max(0, min_width - (shape[3] + 2))
        tag = node.output[0]
        new_nodes.append(onnx.helper.make_node("Pad", [node.input[0]], [tag + "_padded"], name=tag + "_pad",
                                               mode="constant", pads=[0, 0, 1, 1, 0, 0, 1, 1 + extra], value=0.0))
        node.input[0] = tag + "_padded"
        _set_attr(node, "pads", [0, 0, 0, 0])
        new_nodes.append(node)
        rewritten += 1
        if extra == 0:  # the explicit padding alone reaches the width: nothing to slice off
            continue
        for k, v in (("starts", 0), ("ends", -extra), ("axes", 3)):
            model.graph.initializer.append(onnx.numpy_helper.from_array(np.array([v], np.int64), f"{tag}_slice_{k}"))
        users = consumers.get(tag, [])
        if len(users) == 1 and users[0].op_type == "Relu" and tag not in graph_outputs:
            slice_after_relu[tag] = tag  # the conv's own output keeps its name, wide
        else:
            node.output[0] = tag + "_wide"
            new_nodes.append(_slice(tag, tag + "_wide", tag))
    if slice_after_relu:
        raise RuntimeError(f"internal: slices not placed after {sorted(slice_after_relu)}")
    del model.graph.node[:]
    model.graph.node.extend(new_nodes)
    # Shapes inferred before the rewrite would be stale for the renamed tensors.
    del model.graph.value_info[:]
    onnx.checker.check_model(model)
    return rewritten


def opencv_time_ms(path, input_shape, batch=1, repeats=200):
    import cv2
    cv2.setNumThreads(1)
    net = cv2.dnn.readNetFromONNX(path)
    x = np.random.default_rng(0).standard_normal((batch, *input_shape)).astype(np.float32)
    for _ in range(10):
        net.setInput(x)
        net.forward()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        net.setInput(x)
        net.forward()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def max_opencv_diff(a_path, b_path, input_shape, batch=2):
    import cv2
    x = np.random.default_rng(1).standard_normal((batch, *input_shape)).astype(np.float32)
    outs = []
    for p in (a_path, b_path):
        net = cv2.dnn.readNetFromONNX(p)
        net.setInput(x)
        outs.append(net.forward())
    return float(np.abs(outs[0] - outs[1]).max())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--input-size", type=int, required=True, help="the network's square input, e.g. 128, 96, 160")
    args = ap.parse_args()
    model = onnx.load(args.src)
    n = widen_small_depthwise(model)
    onnx.save(model, args.dst)
    shape = (3, args.input_size, args.input_size)
    diff = max_opencv_diff(args.src, args.dst, shape)
    before, after = opencv_time_ms(args.src, shape), opencv_time_ms(args.dst, shape)
    print(f"{args.dst}: {n} depthwise convolutions given explicit padding; OpenCV DNN output max |diff| "
          f"{diff:.2e}; one thread, batch 1, median of 200: {before:.2f} -> {after:.2f} ms")
    return 0 if diff < 1e-4 else 1


if __name__ == "__main__":
    sys.exit(main())
