"""The networks of the paper (VTONShoes), sized for the budgets of DESIGN.md.

ReLU, not ReLU6: OpenCV 4.6's ONNX importer refuses Clip with min/max inputs (ReLU6
at opset >= 11). Upsampling is nearest-neighbour, exported at opset 10 as Resize.
"""
import torch
from torch import nn


def conv_bn(cin, cout, k=3, stride=1, groups=1, act=True):
    layers = [nn.Conv2d(cin, cout, k, stride, k // 2, groups=groups, bias=False), nn.BatchNorm2d(cout)]
    if act:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class InvertedResidual(nn.Module):
    """MobileNetV2 block: 1x1 expand, k x k depthwise (3, or 5 as in MnasNet), 1x1 linear
    bottleneck (+ residual)."""

    def __init__(self, cin, cout, stride, expand, kernel=3):
        super().__init__()
        hidden = cin * expand
        self.residual = stride == 1 and cin == cout
        layers = [] if expand == 1 else [conv_bn(cin, hidden, 1)]
        layers += [conv_bn(hidden, hidden, kernel, stride, groups=hidden), conv_bn(hidden, cout, 1, act=False)]
        self.body = nn.Sequential(*layers)

    def forward(self, x):
        y = self.body(x)
        return x + y if self.residual else y


class KeyPointLoc(nn.Module):
    """Joint keypoint localization and leg silhouette segmentation (paper sec. 3.4).

    In:  N x 3 x S x S (S = 160, or any multiple of 16; the shipped model takes 128), BGR
    normalized as (x / 255 - 0.5) / 0.25.
    Out: N x 41 x S/4 x S/4 (40 x 40 at 160): 40 keypoint heatmaps (paper eq. 4 targets)
    and one leg-mask logit map, at stride 4 of the crop.

    The leg mask has a branch of its own off the shared decoder (two depthwise 3 x 3 +
    pointwise layers, +6.3 MFLOPs): with one 1 x 1 conv shared with the heatmaps' features
    the mask stalled at mIoU 0.72 while the 40 x 40 grid itself allows 0.945 (the true
    mask taken down to it and back up).

    arch "slim" is the same network less four pieces, for the server's CPU budget: no
    stage 1 block, expansion 3 (not 4) in stages 2 and 3, no middle stage-4 block, one
    depthwise + pointwise pair in the leg branch. At a 128 crop, width 0.75: 37.8 against
    49.3 MFLOPs, 1.51 against 2.01 ms per crop in OpenCV DNN (one thread, batch 2).
    arch "lite" makes only the two middle cuts (expansion 3, no middle stage-4 block).
    arch "trim" drops only the two residual blocks (stage 1 and the middle stage-4 one) and
    cuts no channels (44.6 MFLOPs, 1.84 against 2.10 ms per crop); its warm start is still
    far from the base network (held-out MPJPE 35 px before fine-tuning).
    slim_state_from_base() starts any of them from a trained base network.
    """

    # Per arch, its cuts: no stage-1 block, expansion 3 in stages 2-3, no middle stage-4
    # block, one depthwise + pointwise pair in the leg branch.
    CUTS = {"base": set(), "lite": {"expansion", "stage4"}, "slim": {"stage1", "expansion", "stage4", "leg"},
            "trim": {"stage1", "stage4"}}
    ARCHS = tuple(CUTS)

    def __init__(self, num_keypoints=40, width=1.0, arch="base"):
        super().__init__()
        if arch not in self.ARCHS:
            raise ValueError(f"KeyPointLoc arch = {arch!r}: must be one of {', '.join(self.ARCHS)}")
        self.arch = arch
        cuts = self.CUTS[arch]
        c = lambda n: max(8, int(n * width))  # noqa: E731
        e = 3 if "expansion" in cuts else 4  # stage 2 and 3 expansion
        self.stem = conv_bn(3, c(16), 3, 2)                                    # 80
        self.stage1 = nn.Identity() if "stage1" in cuts else InvertedResidual(c(16), c(16), 1, 1)  # 80
        self.stage2 = nn.Sequential(InvertedResidual(c(16), c(24), 2, e),
                                    InvertedResidual(c(24), c(24), 1, e))      # 40
        self.stage3 = nn.Sequential(InvertedResidual(c(24), c(32), 2, e),
                                    InvertedResidual(c(32), c(32), 1, e))      # 20
        self.stage4 = nn.Sequential(*[InvertedResidual(c(32), c(64), 2, 4)] +
                                    ([] if "stage4" in cuts else [InvertedResidual(c(64), c(64), 1, 4)]) +
                                    [InvertedResidual(c(64), c(96), 1, 4)])    # 10
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.lat3 = conv_bn(c(32), c(96), 1, act=False)
        self.dec3 = nn.Sequential(conv_bn(c(96), c(96), 3, groups=c(96)), conv_bn(c(96), c(64), 1))  # 20
        self.lat2 = conv_bn(c(24), c(64), 1, act=False)
        self.dec2 = nn.Sequential(conv_bn(c(64), c(64), 3, groups=c(64)), conv_bn(c(64), c(48), 1))  # 40
        self.heatmaps = nn.Conv2d(c(48), num_keypoints, 1)
        self.leg = nn.Sequential(*[conv_bn(c(48), c(48), 3, groups=c(48)), conv_bn(c(48), c(32), 1)] +
                                 ([] if "leg" in cuts else [conv_bn(c(32), c(32), 3, groups=c(32)), conv_bn(c(32), c(32), 1)]) +
                                 [nn.Conv2d(c(32), 1, 1)])
        # Heads start near their targets' background: heatmaps ~0, leg logit at a ~25 % prior.
        nn.init.normal_(self.heatmaps.weight, std=0.001)
        nn.init.zeros_(self.heatmaps.bias)
        nn.init.constant_(self.leg[-1].bias, -1.0)

    def convert_state(self, state):
        """A warm start's source state in this network's layout (a base network's state
        cut down for a cut arch; anything else unchanged)."""
        if self.arch != "base" and "stage4.2.body.0.0.weight" in state:  # a base network's
            return slim_state_from_base(state, arch=self.arch)
        return state

    def forward(self, x):
        x = self.stage1(self.stem(x))
        s2 = self.stage2(x)
        s3 = self.stage3(s2)
        s4 = self.stage4(s3)
        d3 = self.dec3(self.up(s4) + self.lat3(s3))
        d2 = self.dec2(self.up(d3) + self.lat2(s2))
        return torch.cat([self.heatmaps(d2), self.leg(d2)], 1)


def slim_state_from_base(base_state, arch="slim"):
    """A state dict for a cut KeyPointLoc (arch "slim", "lite" or "trim") from a trained base
    one: the removed blocks dropped (stage 1 and the middle stage-4 block are residual, so
    the rest still fits together), with "expansion" the stage-2/3 blocks' hidden channels
    cut to the three quarters that matter most (by the L1 norm of their weights into the
    block's output), with "leg" the leg branch closed by its last 1 x 1 conv. Fine-tuning
    then recovers what the cuts cost."""
    cuts = KeyPointLoc.CUTS[arch]
    src = base_state
    out = {}

    def take(dst_prefix, src_prefix):
        for k, v in src.items():
            if k.startswith(src_prefix + "."):
                out[dst_prefix + k[len(src_prefix):]] = v

    for name in ("stem", "lat3", "dec3", "lat2", "dec2", "heatmaps"):
        take(name, name)
    if "stage1" not in cuts:
        take("stage1", "stage1")
    take("stage4.0", "stage4.0")
    if "stage4" in cuts:
        take("stage4.1", "stage4.2")
    else:
        take("stage4.1", "stage4.1")
        take("stage4.2", "stage4.2")
    if "leg" in cuts:
        take("leg.0", "leg.0")
        take("leg.1", "leg.1")
        take("leg.2", "leg.4")
    else:
        take("leg", "leg")
    for stage in ("stage2", "stage3"):
        if "expansion" not in cuts:
            take(stage, stage)
            continue
        for b in ("0", "1"):
            p = f"{stage}.{b}.body"
            expand_w, dw_w, proj_w = src[f"{p}.0.0.weight"], src[f"{p}.1.0.weight"], src[f"{p}.2.0.weight"]
            hidden = expand_w.shape[0]
            keep = hidden * 3 // 4
            score = proj_w.abs().sum(dim=(0, 2, 3)) * dw_w.abs().sum(dim=(1, 2, 3))
            idx = torch.sort(torch.topk(score, keep).indices).values
            for k, v in src.items():
                if k.startswith((f"{p}.0.", f"{p}.1.")):  # expand and depthwise: their output channels
                    out[k] = v[idx] if v.dim() >= 1 and v.shape[0] == hidden else v  # not num_batches_tracked
                elif k.startswith(f"{p}.2."):  # the projection: its input channels
                    out[k] = v[:, idx] if k == f"{p}.2.0.weight" else v
    return out


def count_parameters(model):
    return sum(p.numel() for p in model.parameters())


def count_flops(model, input_shape):
    """Multiply-adds x 2 of the convolutions and linear layers for one input."""
    flops = [0]

    def hook(module, inputs, output):
        if isinstance(module, nn.Conv2d):
            k = module.kernel_size[0] * module.kernel_size[1] * (module.in_channels // module.groups)
            flops[0] += 2 * k * output.numel() // output.shape[0]
        elif isinstance(module, nn.Linear):
            flops[0] += 2 * module.in_features * module.out_features

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, (nn.Conv2d, nn.Linear))]
    was_training = model.training
    model.eval()
    with torch.no_grad():
        model(torch.zeros(1, *input_shape))
    model.train(was_training)
    for h in handles:
        h.remove()
    return flops[0]


class SideClassifier(nn.Module):
    """Left/right classifier (paper sec. 3.3), MnasNet-style: inverted residual blocks
    shaped by measured latency on the target runtime, global pooling, one linear layer.

    MnasNet searches kernel sizes and depths for the phone it runs on; this one is shaped
    for OpenCV 4.6's DNN on one CPU thread, where depthwise convolutions are fast only as
    3 x 3 on maps of about 18 px and up (measured on the 2-core CPU: the three 5 x 5
    depthwise layers of an earlier design took 0.37 of its 0.66 ms; a stride-1 3 x 3
    depthwise layer with 60 channels took 0.083 ms on 12 x 12 and 0.137 ms on 16 x 16, but
    0.019 ms on 18 x 18). So: 3 x 3 kernels only; at 48 px only the stem and one
    unexpanded stride-2 block (the 48 x 48 layers were the largest cost after that); the
    stride-1 blocks at 24 px; only stride-2 blocks below. assets/models/classifier.md has
    the timings.

    In:  N x 3 x 96 x 96 (same normalization as KeyPointLoc).
    Out: N x 2 logits (0 = left, 1 = right).

    Factored (the shipped design): a crop shows which foot a shoe is for only through
    two things at once, which side of the shoe faces the camera (the outer side carries
    the logo) and which way the toe turns from the shoe's up direction in the image; the
    side is their XNOR (see SideData.parts). Learnt as one label, that XOR is slow to find
    (the loss sat at ln 2 for 9000 steps). So the head predicts the two parts, each taught
    by its own label, and composes them: p(right) = p_o p_t + (1 - p_o)(1 - p_t), given
    out as logits log(1 - p), log(p) so that a softmax downstream gives p back.
    """

    def __init__(self, width=1.0, factored=False):
        super().__init__()
        self.factored = factored
        c = lambda n: max(8, int(n * width))  # noqa: E731
        self.features = nn.Sequential(
            conv_bn(3, c(16), 3, 2),                                   # 48
            InvertedResidual(c(16), c(24), 2, 1),                      # 24
            InvertedResidual(c(24), c(24), 1, 3),
            InvertedResidual(c(24), c(40), 1, 3),
            InvertedResidual(c(40), c(40), 2, 3),                      # 12
            InvertedResidual(c(40), c(96), 2, 4),                      # 6
            conv_bn(c(96), c(192), 1))
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.fc = nn.Linear(c(192), 2)

    def parts(self, x):
        """Factored head: N x 2 logits of (outer side facing the camera, toe turned
        clockwise from up in the image)."""
        return self.fc(torch.flatten(self.pool(self.features(x)), 1))

    def forward(self, x):
        z = self.parts(x)
        return self.compose(z) if self.factored else z

    @staticmethod
    def compose(z):
        """The side logits from the two part logits (see the class comment)."""
        p = torch.sigmoid(z)
        po, pt = p[:, 0:1], p[:, 1:2]
        right = po * pt + (1 - po) * (1 - pt)
        eps = 1e-6
        return torch.log(torch.cat([1 - right, right], 1) * (1 - 2 * eps) + eps)


class ShoeDetector(nn.Module):
    """Shoe detector (paper sec. 3.2), 128 x 128 input, anchor-free (CenterNet-style) head.

    Why anchor-free rather than FSSD: at most 4 shoes per frame, one output map holds them
    all; there are no anchor sizes to tune for shoes seen from 0.3 to 1.5 m, decoding is a
    3 x 3 peak search plus box NMS, and the graph exports to ONNX opset 10 without priors
    or concatenated multi-scale outputs.

    The head is at stride 4 (32 x 32), fed top-down from stride 16 through 8 and 4 as in
    an FPN: at stride 8 most missed shoes were small (median 14 px of the 128 input, under
    two cells) or badly placed (AP75 0.37), and two shoes side by side shared cells.

    In:  N x 3 x S x S, the frame letterboxed (top-left aligned, grey padding),
         normalized like the other networks; S = 128 for the first stages, 144 for the
         shipped model (fully convolutional: the same weights run at any S).
    Out: N x 5 x S/4 x S/4 (36 x 36 shipped): centre-heatmap logit, sub-cell offset
         (x, y), box size (log of width and height in input pixels / 16).
    """

    STRIDE = 4

    def __init__(self, width=1.0, expand=4):
        """expand: the inverted residuals' expansion in the stride-16 and stride-8 stages
        (their hidden channels are cheap on 16 x 16 and 8 x 8 maps); vton_train.widen
        turns a trained model into a wider one that computes the same."""
        super().__init__()
        c = lambda n: max(8, int(n * width))  # noqa: E731
        self.stem = conv_bn(3, c(16), 3, 2)                                        # 64
        self.s1 = nn.Sequential(InvertedResidual(c(16), c(24), 2, 4),
                                InvertedResidual(c(24), c(24), 1, 4))              # 32
        self.s2 = nn.Sequential(InvertedResidual(c(24), c(40), 2, expand),
                                InvertedResidual(c(40), c(40), 1, expand))         # 16
        self.s3 = nn.Sequential(InvertedResidual(c(40), c(80), 2, expand),
                                InvertedResidual(c(80), c(80), 1, expand),
                                InvertedResidual(c(80), c(96), 1, expand))         # 8
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.lat = conv_bn(c(40), c(96), 1, act=False)
        self.fuse = nn.Sequential(conv_bn(c(96), c(96), 3, groups=c(96)), conv_bn(c(96), c(64), 1))
        self.lat4 = conv_bn(c(24), c(64), 1, act=False)
        self.fuse4 = nn.Sequential(conv_bn(c(64), c(64), 3, groups=c(64)), conv_bn(c(64), c(32), 1))
        self.head4 = nn.Conv2d(c(32), 5, 1)
        with torch.no_grad():  # CenterNet's prior: centre logits start at p = 0.1
            self.head4.bias[0] = -2.19

    def forward(self, x):
        s1 = self.s1(self.stem(x))
        s2 = self.s2(s1)
        s3 = self.s3(s2)
        p8 = self.fuse(self.up(s3) + self.lat(s2))
        return self.head4(self.fuse4(self.up(p8) + self.lat4(s1)))


SHIPPED_WIDTHS = {"detector": 0.75, "classifier": 0.5, "keypointloc": 0.75}  # assets/models
SHIPPED_DETECTOR_EXPAND = 4
SHIPPED_DETECTOR_SIZE = 144  # the letterboxed frame of assets/models/detector.onnx


SHIPPED_KEYPOINTLOC_SIZE = 128  # the crop of assets/models/keypointloc.onnx (160 before its stage 3)
SHIPPED_KEYPOINTLOC_ARCH = "base"


def frame_budget(widths=SHIPPED_WIDTHS, detector_expand=SHIPPED_DETECTOR_EXPAND, detector_size=SHIPPED_DETECTOR_SIZE,
                 keypointloc_size=SHIPPED_KEYPOINTLOC_SIZE, keypointloc_arch=SHIPPED_KEYPOINTLOC_ARCH):
    """(MFLOPs, parameters) of one frame with two shoes: the detector once, the side
    classifier and KeyPointLoc per shoe (DESIGN.md budget: 250 MFLOPs, 2.5 M)."""
    det = ShoeDetector(widths["detector"], expand=detector_expand)
    cls = SideClassifier(widths["classifier"])
    kpl = KeyPointLoc(width=widths["keypointloc"], arch=keypointloc_arch)
    mflops = (count_flops(det, (3, detector_size, detector_size)) + 2 * (count_flops(cls, (3, 96, 96)) + count_flops(kpl, (3, keypointloc_size, keypointloc_size)))) / 1e6
    return mflops, count_parameters(det) + count_parameters(cls) + count_parameters(kpl)
