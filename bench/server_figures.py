#!/usr/bin/env python3
"""The serving figures of the server issue, each comparison measured in one run on this
machine: server CPU time per frame (and its stages), single-session latency at 30 fps,
the most sessions held at 15 and 30 fps with p99 <= 60 ms, frames/s at 8 sessions
with batching on and off and with detection skipping on and off, and the CPU per frame
with each inference backend (XNNPACK, OpenCV DNN), alternated.

  /usr/bin/python3 bench/server_figures.py [--build build/release] [--clip DIR] [--real-clip DIR] [--out figures.json]
  /usr/bin/python3 bench/server_figures.py --compare-models assets/models OTHER_DIR [--rounds 2]

It starts vton-server on loopback for each configuration and drives it with
vton-loadtest (the client library), reading the server's own CPU time from /proc. The
clip defaults to the demo's (scripts/demo.sh renders it; 640x480, two shoes, hfov 69); the
CPU per frame and the capacity are measured on a clip of real photos too, in the same run
(--real-clip; bench/make_real_clip.py makes it when it is missing: pans, zooms and turns over
the committed real photos, hfov 60). Every report names the CPU (lscpu's model name, and
whether it has AVX-512) and the networks' forward times on it (vton-bench-core
--benchmark_filter=NetworkForward), so that a reader can tell the code from the host. Where
the CPU goes comes from the server's /metrics (vton_network_cpu_seconds_total and
vton_network_rows_total per network; "everything else" is the rest of the process: JPEG
decode, PnP and filters, encoding, gRPC).
"""
import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid):
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK  # utime + stime, all threads


class Server:
    def __init__(self, build, flags):
        self.proc = subprocess.Popen([f"{build}/server/vton-server", "--listen", "127.0.0.1:0", "--metrics-listen",
                                      "127.0.0.1:0", "--web-listen", "", "--log-level", "warn"] + flags,
                                     stdout=subprocess.PIPE, text=True)
        self.target = self.metrics = None
        for line in self.proc.stdout:
            m = re.search(r"listening on (127\.0\.0\.1:\d+)", line)
            if m:
                self.target = m.group(1)
            m = re.search(r"metrics on (http://\S+/metrics)", line)
            if m:
                self.metrics = m.group(1)
            if self.target and self.metrics:
                # Keep reading what it prints, so that a full pipe never stalls it.
                threading.Thread(target=self.proc.stdout.read, daemon=True).start()
                return
        raise SystemExit("vton-server did not start")

    def networks(self):
        """Per network: CPU seconds of its forward passes and rows run so far (/metrics)."""
        text = urllib.request.urlopen(self.metrics, timeout=10).read().decode()
        out = {}
        for kind, net, value in re.findall(r'vton_network_(cpu_seconds|rows)_total\{network="(\w+)"\} (\S+)', text):
            out[(kind, net)] = float(value)
        return out

    def stop(self):
        self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=60)


DEMO_HFOV = 69  # the demo clip's camera (scripts/demo.sh renders it with vton-synth --hfov 69)
REAL_HFOV = 60  # the real photos' nominal camera (convert_ccp.py, convert_focus.py)


def clip_hfov(clip):
    return REAL_HFOV if os.path.exists(os.path.join(os.path.dirname(clip.rstrip("/")), "clip.json")) else DEMO_HFOV


def machine():
    """The host, as a figure must name it: lscpu's model name, AVX-512 or not, cores."""
    model, flags = "unknown CPU", ""
    try:
        for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
            if line.startswith("Flags:"):
                flags = line.split(":", 1)[1]
    except OSError:
        pass
    return {"cpu": model, "avx512": "avx512f" in flags.split(), "cores": os.cpu_count(),
            "text": f"{model}, {'AVX-512' if 'avx512f' in flags.split() else 'no AVX-512'}, {os.cpu_count()} cores"}


def network_forward(build):
    """vton-bench-core's NetworkForward on this host: ms per row per network, backend and batch."""
    exe = f"{build}/bench/vton-bench-core"
    if not os.path.exists(exe):
        return {}
    out = subprocess.run([exe, "--benchmark_filter=NetworkForward", "--benchmark_format=json",
                          "--benchmark_min_time=0.2"], capture_output=True, text=True)
    if out.returncode != 0:
        return {}
    rows = {}
    for b in json.loads(out.stdout)["benchmarks"]:
        m = re.search(r"net:(\d)/opencv:(\d)/batch:(\d)", b["name"])
        if m and "per_row" in b:
            net = ("keypointloc", "detector", "classifier")[int(m.group(1))]
            rows[f"{net} {'opencv' if m.group(2) == '1' else 'xnnpack'} batch {m.group(3)}"] = 1000 * b["per_row"]
    return rows


def loadtest(build, target, clip, args):
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        out = subprocess.run([f"{build}/loadtest/vton-loadtest", "--target", target, "--clip", clip, "--json", f.name,
                              "--hfov", str(clip_hfov(clip))] + args, capture_output=True, text=True)
        if out.returncode != 0:
            raise SystemExit(f"vton-loadtest {' '.join(args)} failed:\n{out.stderr}")
        for line in out.stdout.splitlines():
            if "sessions x" in line:
                print("   ", line.strip(), flush=True)
        return json.load(open(f.name))


def measure_level(build, server, clip, args):
    """One load level on a running server: the loadtest's level, the server's CPU ms per
    result (/proc), and per network its rows per frame, CPU ms per row and per frame
    (/metrics), with "everything else" the rest."""
    c0, n0 = cpu_seconds(server.proc.pid), server.networks()
    r = loadtest(build, server.target, clip, args)["levels"][0]
    c1, n1 = cpu_seconds(server.proc.pid), server.networks()
    results = max(1, r["results"])
    total = 1000 * (c1 - c0) / results
    split = {}
    for net in ("detector", "classifier", "keypointloc"):
        cpu = n1[("cpu_seconds", net)] - n0[("cpu_seconds", net)]
        rows = n1[("rows", net)] - n0[("rows", net)]
        split[net] = {"rows_per_frame": rows / results, "cpu_ms_per_row": 1000 * cpu / max(1, rows),
                      "cpu_ms_per_frame": 1000 * cpu / results}
    split["everything else"] = {"cpu_ms_per_frame": total - sum(v["cpu_ms_per_frame"] for v in split.values())}
    return r, total, split


def warm_up(build, server, clip):
    loadtest(build, server.target, clip, ["-c", "1", "-r", "10", "-z", "2", "--warmup", "0.5"])


def cpu_per_frame(build, clip, duration, flags):
    """One 8 x 15 fps level on a fresh server: CPU ms per result, and per network (rows per
    frame, CPU ms per row)."""
    s = Server(build, flags)
    warm_up(build, s, clip)
    r, total, split = measure_level(build, s, clip, ["-c", "8", "-r", "15", "-z", str(duration), "--warmup", "0"])
    s.stop()
    nets = {net: (split[net]["rows_per_frame"], split[net]["cpu_ms_per_row"])
            for net in ("detector", "classifier", "keypointloc")}
    return {"cpu_ms_per_frame": total, "p99_ms": r["latency_ms"]["p99"], "networks": nets}


def compare_models(a):
    """Alternates model folders (--models) at 8 x 15 fps, --rounds times each, in one run:
    noise between runs on a shared machine is larger than many differences between models."""
    for d in a.compare_models:
        if not os.path.isfile(os.path.join(d, "keypointloc.onnx")):
            sys.exit(f"--compare-models {d}: no keypointloc.onnx there (a folder like assets/models)")
    runs = {d: [] for d in a.compare_models}
    for k in range(a.rounds):
        for d in a.compare_models:
            f = cpu_per_frame(a.build, a.clip, a.duration, ["--models", d])
            runs[d].append(f)
            kpl = f["networks"]["keypointloc"]
            print(f"  round {k + 1}/{a.rounds}, {d}: {f['cpu_ms_per_frame']:.2f} ms CPU per frame, p99 {f['p99_ms']:.1f} ms,"
                  f" KeyPointLoc {kpl[0]:.2f} crops x {kpl[1]:.2f} ms", flush=True)
    print(f"\nServer CPU per 640x480 frame at 8 sessions x 15 fps ({machine()['text']}, "
          f"{time.strftime('%Y-%m-%d %H:%M')}, clip {a.clip}), alternated in one run:")
    for d, fs in runs.items():
        print(f"  {d}: " + " / ".join(f"{f['cpu_ms_per_frame']:.2f}" for f in fs) + " ms (p99 "
              + " / ".join(f"{f['p99_ms']:.1f}" for f in fs) + " ms)")
    json.dump(runs, open(a.out, "w"), indent=2)
    print(f"  wrote {a.out}")


def cpu_section(build, clip, z):
    """Server CPU per frame and where it goes (1 session at 10 fps; 8 sessions at 15 fps, the
    CPU saturated), and single-session latency at 30 fps, on one fresh server."""
    figures = {}
    s = Server(build, [])
    warm_up(build, s, clip)
    for key, args in (("1x10", ["-c", "1", "-r", "10"]), ("8x15", ["-c", "8", "-r", "15"])):
        r, total, split = measure_level(build, s, clip, args + ["-z", z, "--warmup", "0"])
        figures[f"cpu_{key}"] = {"cpu_ms_per_frame": total, "by_stage": split, "served_fps": r["served_fps"],
                                 "p99_ms": r["latency_ms"]["p99"], "stage_median_ms": r["server_stage_median_ms"]}
    figures["cpu_ms_per_frame"] = figures["cpu_1x10"]["cpu_ms_per_frame"]
    figures["stage_median_ms_10fps"] = figures["cpu_1x10"]["stage_median_ms"]
    r30 = loadtest(build, s.target, clip, ["-c", "1", "-r", "30", "-z", z])["levels"][0]
    figures["single_session_30fps"] = {k: r30[k] for k in ("latency_ms", "served_fps", "drop_rate")}
    s.stop()
    return figures


def capacity_section(build, clip, z):
    """The most sessions held with p99 <= 60 ms and <= 1 % drops, at 15 and 30 fps."""
    figures = {}
    for fps in (15, 30):
        s = Server(build, [])
        rep = loadtest(build, s.target, clip, ["--capacity", "-r", str(fps), "-z", z, "--max-sessions", "24"])
        s.stop()
        figures[f"capacity_{fps}fps"] = rep["capacity"]["sessions_held"]
        figures[f"capacity_{fps}fps_levels"] = [
            {"sessions": l["concurrency"], "p99_ms": l["latency_ms"]["p99"], "drop_rate": l["drop_rate"],
             "served_fps": l["served_fps"]} for l in rep["levels"]]
    return figures


def print_clip(name, f):
    for key, what in (("1x10", "1 session at 10 fps"), ("8x15", "8 sessions at 15 fps (saturated)")):
        c = f[f"cpu_{key}"]
        print(f"  {name}: server CPU per 640x480 frame, tracking on, {what}: {c['cpu_ms_per_frame']:.1f} ms "
              f"(p99 {c['p99_ms']:.1f} ms)")
        for net, v in c["by_stage"].items():
            rows = f"{v['rows_per_frame']:.2f} rows x {v['cpu_ms_per_row']:.2f} ms = " if "rows_per_frame" in v else ""
            print(f"      {net:16s} {rows}{v['cpu_ms_per_frame']:.2f} ms")
    st = f["stage_median_ms_10fps"]
    lat = f["single_session_30fps"]["latency_ms"]
    print(f"  {name}: stage medians at 1 session x 10 fps (wall, ms): "
          + ", ".join(f"{k} {v:.2f}" for k, v in sorted(st.items())))
    print(f"  {name}: 1 session at 30 fps: p50 {lat['p50']:.1f} ms, p99 {lat['p99']:.1f} ms, "
          f"{f['single_session_30fps']['served_fps']:.1f} frames/s served")
    if "capacity_15fps" in f:
        print(f"  {name}: sessions held with p99 <= 60 ms: {f['capacity_15fps']} at 15 fps, "
              f"{f['capacity_30fps']} at 30 fps")


def real_clip(path):
    """The real-photo clip: made by bench/make_real_clip.py when the default is missing."""
    if os.path.isdir(path):
        return path
    out = os.path.dirname(path.rstrip("/"))
    print(f"making the real-photo clip in {out} (bench/make_real_clip.py) ...", flush=True)
    subprocess.run([sys.executable, os.path.join(os.path.dirname(os.path.abspath(__file__)), "make_real_clip.py"),
                    "--out", out], check=True)
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--build", default="build/release")
    ap.add_argument("--clip", default="build/demo/clip/demo/clips/clip_000/images",
                    help="the synthetic clip (scripts/demo.sh renders it)")
    ap.add_argument("--real-clip", default="build/real_clip/images",
                    help="the real-photo clip (made by bench/make_real_clip.py when missing; '' = skip it)")
    ap.add_argument("--duration", type=float, default=8.0, help="seconds per measured level")
    ap.add_argument("--out", help="JSON written (default build/server_figures.json, with --compare-models "
                                  "build/server_models_compare.json)")
    ap.add_argument("--compare-models", nargs="+", metavar="DIR",
                    help="only compare the CPU per frame of these model folders, alternated")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of each alternation (the backends; --compare-models)")
    a = ap.parse_args()
    if not os.path.isdir(a.clip):
        sys.exit(f"--clip {a.clip}: not found (scripts/demo.sh renders it)")
    if a.rounds < 1:
        sys.exit(f"--rounds must be >= 1, got {a.rounds}")
    host = machine()
    print(f"host: {host['text']}", flush=True)
    if a.compare_models:
        a.out = a.out or "build/server_models_compare.json"
        return compare_models(a)
    a.out = a.out or "build/server_figures.json"
    z = str(a.duration)
    clips = {"synthetic": a.clip}
    if a.real_clip:
        clips["real"] = real_clip(a.real_clip)
    figures = {"machine": host, "date": time.strftime("%Y-%m-%d %H:%M"), "network_forward_ms_per_row": {},
               "clips": {name: {"path": path} for name, path in clips.items()}}

    print("0. the networks' forward passes on this host (vton-bench-core --benchmark_filter=NetworkForward)", flush=True)
    figures["network_forward_ms_per_row"] = network_forward(a.build)
    for name, path in clips.items():
        print(f"1. {name} clip ({path}): server CPU per frame, tracking on, where it goes, and single-session "
              "latency at 30 fps", flush=True)
        figures["clips"][name].update(cpu_section(a.build, path, z))
    for name, path in clips.items():
        print(f"2. {name} clip: capacity, the most sessions with p99 <= 60 ms and <= 1 % drops", flush=True)
        figures["clips"][name].update(capacity_section(a.build, path, z))

    print("3. synthetic clip, 8 sessions at 15 fps: batching on / off, detection skipping on / off", flush=True)
    for name, flags in (("batching_on", []), ("batching_off", ["--no-batching"]),
                        ("detection_every_frame", ["--track-skips-detection", "false"])):
        s = Server(a.build, flags)
        c0 = cpu_seconds(s.proc.pid)
        r = loadtest(a.build, s.target, a.clip, ["-c", "8", "-r", "15", "-z", z])["levels"][0]
        c1 = cpu_seconds(s.proc.pid)
        s.stop()
        figures[f"8x15_{name}"] = {"served_fps": r["served_fps"], "p50_ms": r["latency_ms"]["p50"],
                                   "p99_ms": r["latency_ms"]["p99"], "drop_rate": r["drop_rate"],
                                   "cpu_ms_per_result": 1000 * (c1 - c0) / max(1, r["results"])}

    print(f"4. synthetic clip, the inference backends at 8 sessions x 15 fps, alternated, {a.rounds} rounds", flush=True)
    backends = {"xnnpack": [], "opencv": []}
    for k in range(a.rounds):
        for b in backends:
            backends[b].append(cpu_per_frame(a.build, a.clip, a.duration, ["--inference-backend", b]))
    figures["backends_8x15"] = backends

    json.dump(figures, open(a.out, "w"), indent=2)
    print(f"\nServer figures ({host['text']}, {figures['date']})")
    nf = figures["network_forward_ms_per_row"]
    if nf:
        print("  networks, ms per row on one thread (xnnpack, batch 1): " + ", ".join(
            f"{net} {nf[f'{net} xnnpack batch 1']:.2f}" for net in ("keypointloc", "detector", "classifier")
            if f"{net} xnnpack batch 1" in nf))
    for name in clips:
        print_clip(name, figures["clips"][name])
    for name in ("batching_on", "batching_off", "detection_every_frame"):
        f = figures[f"8x15_{name}"]
        print(f"  synthetic, 8 sessions x 15 fps, {name.replace('_', ' ')}: {f['served_fps']:.1f} frames/s, "
              f"p50 {f['p50_ms']:.1f} ms, p99 {f['p99_ms']:.1f} ms, drops {100 * f['drop_rate']:.1f} %, "
              f"{f['cpu_ms_per_result']:.1f} ms CPU per result")
    for b, fs in backends.items():
        print(f"  synthetic, inference on {b}, 8 sessions x 15 fps: " + " / ".join(f"{f['cpu_ms_per_frame']:.2f}" for f in fs)
              + " ms CPU per frame (KeyPointLoc " + " / ".join(f"{f['networks']['keypointloc'][1]:.2f}" for f in fs)
              + " ms per crop; p99 " + " / ".join(f"{f['p99_ms']:.1f}" for f in fs) + " ms)")
    print(f"  wrote {a.out}")


if __name__ == "__main__":
    main()
