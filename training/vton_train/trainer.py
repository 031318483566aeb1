"""The training loop the three networks share: Adam + cosine schedule, checkpoints and
resume, progress lines, loss history; and the ONNX export checked in OpenCV DNN."""
import os
import sys
import time

import cv2
import numpy as np
import torch


def add_common_args(ap, steps, batch, lr, width):
    ap.add_argument("--train", nargs="+", required=True, help="dataset index.json files")
    ap.add_argument("--val", nargs="*", default=[], help="held-out index.json files")
    ap.add_argument("--out", required=True)
    ap.add_argument("--steps", type=int, default=steps)
    ap.add_argument("--batch", type=int, default=batch)
    ap.add_argument("--lr", type=float, default=lr)
    ap.add_argument("--width", type=float, default=width, help="channel multiplier")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--no-augment", action="store_true")
    ap.add_argument("--log-every", type=int, default=50)
    ap.add_argument("--save-every", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--freeze-bn", action="store_true",
                    help="keep every BatchNorm's statistics as they are (a warm start from a shipped ONNX model "
                         "made by vton_train.from_onnx has identity batch norms)")
    ap.add_argument("--init", metavar="CHECKPOINT",
                    help="warm start a new run: copy every tensor whose name and shape match from another "
                         "run's checkpoint.pt (ignored when OUT already has a checkpoint to resume)")


DEVICE = "cuda" if torch.cuda.is_available() else "cpu"  # the same scripts on a GPU

# glibc malloc hands big blocks (a batch's activations: tens of MB) back to the kernel on
# free and faults them in, zeroed, on the next step. Measured on the 2-core CPU, same
# KeyPointLoc run (batch 32), steps 7400-7600: 23 img/s with half the CPU time in the
# kernel, 69 img/s with these settings (memory kept by the process instead).
MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": "4294967296", "MALLOC_TRIM_THRESHOLD_": "17179869184",
              "MALLOC_TOP_PAD_": "1073741824"}


def keep_freed_memory():
    """Re-executes the running script once with MALLOC_ENV (glibc reads it at start-up)."""
    if all(os.environ.get(k) for k in MALLOC_ENV):
        return
    os.execve(sys.executable, [sys.executable] + sys.argv, dict(os.environ, **MALLOC_ENV))


def warm_start(model, path):
    """Copies the tensors of path's checkpoint whose names and shapes match model's; prints
    what was copied, what starts fresh and what of the source went unused. Raises when
    nothing matches (the wrong network's checkpoint)."""
    source = torch.load(path, map_location="cpu")
    source = source.get("model", source)
    if hasattr(model, "convert_state"):  # e.g. a slim KeyPointLoc started from a base one
        source = model.convert_state(source)
    own = model.state_dict()
    copied = {k: v for k, v in source.items() if k in own and own[k].shape == v.shape}
    if not copied:
        raise SystemExit(f"--init {path}: no tensor matches this network by name and shape "
                         f"(is it another network's checkpoint?)")
    own.update(copied)
    model.load_state_dict(own)
    fresh = sorted({k.split(".")[0] for k in own if k not in copied})
    unused = sorted({k.split(".")[0] for k in source if k not in copied})
    print(f"warm start from {path}: {len(copied)} of {len(own)} tensors copied; new: {', '.join(fresh) or 'none'}; "
          f"unused from the source: {', '.join(unused) or 'none'}", flush=True)


def fit(model, data, args, loss_fn):
    """Trains on DEVICE until args.steps, resuming from OUT/checkpoint.pt. loss_fn(model,
    batch) returns (loss tensor, extra text for the progress line); batches are NumPy, so
    it moves the input to DEVICE. Returns (step, history) with the model back on the CPU."""
    model.to(DEVICE)
    opt = torch.optim.Adam(model.parameters(), lr=args.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, args.steps))
    ckpt = os.path.join(args.out, "checkpoint.pt")
    step, history = 0, []
    if os.path.exists(ckpt):
        ck = torch.load(ckpt, map_location=next(model.parameters()).device)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        step, history = ck["step"], ck["history"]
        print(f"resumed from {ckpt} at step {step}", flush=True)
        trained_for = ck.get("args", {}).get("steps", args.steps)
        if args.steps > trained_for and step >= trained_for:
            # Extending a finished run: a new cosine from half the base rate over the extra steps.
            for g in opt.param_groups:
                g["lr"] = g["initial_lr"] = 0.5 * args.lr
            sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=args.steps - step)
            print(f"extending the run from {trained_for} to {args.steps} steps: new cosine schedule from "
                  f"lr {0.5 * args.lr:g}", flush=True)
        # A resumed run keeps the warm start it began with (summary.json records it).
        if args.init and args.init != ck.get("args", {}).get("init"):
            print(f"--init {args.init} ignored: resuming {ckpt}", flush=True)
        args.init = ck.get("args", {}).get("init")
    elif args.init:
        warm_start(model, args.init)

    def save():
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                    "step": step, "history": history, "args": vars(args)}, ckpt + ".tmp")
        os.replace(ckpt + ".tmp", ckpt)

    model.train()
    if args.freeze_bn:
        for mod in model.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.eval()
    rng = np.random.default_rng(args.seed + step)
    data.rng = np.random.default_rng(args.seed + 7919 + step)  # fresh augmentations after a resume
    t0, seen, running, extra = time.time(), 0, [], ""
    while step < args.steps:
        # Batches are made in this thread: a background producer was measured slower on
        # 2 cores (it holds the GIL between PyTorch's many small ops: 66 vs ~200 img/s
        # for the detector), and the crop caches make a batch cheap (< 50 ms).
        loss, extra = loss_fn(model, data.batch(rng.integers(0, len(data), args.batch)))
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        step += 1
        seen += args.batch
        running.append(loss.item())
        if step % args.log_every == 0 or step == args.steps:
            history.append((step, float(np.mean(running))))
            rate = seen / (time.time() - t0)
            eta = (args.steps - step) * args.batch / max(rate, 1e-9)
            print(f"step {step}/{args.steps}  loss {history[-1][1]:.4f}{extra}  {rate:.1f} img/s  "
                  f"ETA {eta / 60:.1f} min", flush=True)
            running = []
        if step % args.save_every == 0:
            save()
    save()
    model.cpu()
    return step, history


def export_onnx(model, path, input_shape, output_name):
    """Exports at opset 10 with a dynamic batch, small depthwise convolutions rewritten
    for OpenCV's fast path (vton_train.fast_depthwise, exact); returns max |OpenCV DNN -
    PyTorch|."""
    import onnx
    from vton_train.fast_depthwise import widen_small_depthwise
    model.eval()
    x = torch.randn(2, *input_shape)
    torch.onnx.export(model, x, path, opset_version=10, input_names=["image"], output_names=[output_name],
                      dynamic_axes={"image": {0: "batch"}, output_name: {0: "batch"}})
    graph = onnx.load(path)
    if widen_small_depthwise(graph):
        onnx.save(graph, path)
    with torch.no_grad():
        ref = model(x).numpy()
    net = cv2.dnn.readNetFromONNX(path)
    net.setInput(x.numpy())
    diff = float(np.abs(net.forward() - ref).max())
    model.train()
    return diff


def plot_losses(history, path):
    """Loss curve as a PNG drawn with OpenCV (log scale)."""
    img = np.full((300, 600, 3), 255, np.uint8)
    if len(history) >= 2:
        steps = np.array([h[0] for h in history], np.float64)
        vals = np.log10(np.maximum([h[1] for h in history], 1e-6))
        x = 40 + (steps - steps.min()) / max(1.0, steps.max() - steps.min()) * 540
        y = 270 - (vals - vals.min()) / max(1e-6, vals.max() - vals.min()) * 240
        cv2.polylines(img, [np.stack([x, y], 1).astype(np.int32)], False, (200, 80, 0), 2, cv2.LINE_AA)
        cv2.putText(img, f"loss {history[0][1]:.3g} -> {history[-1][1]:.3g} (log scale)", (45, 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(img, f"step {int(steps.max())}", (500, 290), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1)
    cv2.imwrite(path, img)


def finish(model, args, step, history, data, *, name, title, input_desc, input_shape, output_name, evaluate=None):
    """After fit(): loss curve, ONNX export checked in OpenCV, held-out metrics (evaluate()
    returns (metrics dict, summary text)), OUT/summary.json. Returns the exit status."""
    from vton_train import write_summary
    from vton_train.models import SHIPPED_WIDTHS, count_flops, count_parameters, frame_budget
    widths = dict(SHIPPED_WIDTHS, **{name: args.width})
    this_net = ({"detector_expand": args.expand, "detector_size": args.input_size} if name == "detector" else
                {"keypointloc_size": args.input_size, "keypointloc_arch": args.arch} if name == "keypointloc" else {})
    mflops, params = frame_budget(widths, **this_net)
    print(f"per frame with two shoes (widths: detector {widths['detector']}, classifier {widths['classifier']}, "
          f"KeyPointLoc {widths['keypointloc']}): {mflops:.1f} MFLOPs, {params / 1e3:.0f} K parameters "
          f"(budget 250 MFLOPs, 2.5 M)", flush=True)
    plot_losses(history, os.path.join(args.out, "loss.png"))
    path = os.path.join(args.out, name + ".onnx")
    diff = export_onnx(model, path, input_shape, output_name)
    print(f"exported {path}; OpenCV DNN vs PyTorch max |diff| = {diff:.2e}", flush=True)
    summary = f"{title} after {step} steps: loss {history[0][1]:.4f} -> {history[-1][1]:.4f}" if history else ""
    metrics = {}
    if evaluate is not None:
        metrics, text = evaluate()
        metrics["val"] = args.val
        summary += "; " + text
    print(summary, flush=True)
    write_summary(args.out, model=name, input=input_desc, onnx=path, parameters=count_parameters(model),
                  mflops=count_flops(model, input_shape) / 1e6, steps=step, batch=args.batch, train=args.train,
                  init=args.init, **({"arch": model.arch} if hasattr(model, "arch") else {}),
                  train_samples=len(data), final_loss=history[-1][1] if history else None,
                  opencv_max_diff=diff, **metrics)
    if diff > 1e-3:
        print("error: OpenCV's output differs from PyTorch's", file=sys.stderr)
        return 1
    return 0
