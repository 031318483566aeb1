#!/usr/bin/env python3
"""Soak: a fixed load on one vton-server for a long time, in rounds of vton-loadtest (its
sessions open and close every round), sampling the server's memory, threads and file
descriptors. Between rounds, when no client is connected, they must come back to what
they were after the first round, and no session may be left open.

  /usr/bin/python3 loadtest/soak.py --server build/release/server/vton-server \\
      --loadtest build/release/loadtest/vton-loadtest --clip CLIP_DIR \\
      [--minutes 10] [--round-s 10] [--sessions 8] [--fps 15] [--json soak.json]

Prints one line a round and a summary; exits 1 when a figure grew past its allowance.
CTest runs a short version (loadtest.soak, three rounds); docs/serving.md has a long run.
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import time

import vton_server  # loadtest/vton_server.py, beside this file


def proc_figures(pid):
    with open(f"/proc/{pid}/status") as f:
        status = f.read()
    rss_kb = int(re.search(r"^VmRSS:\s+(\d+) kB", status, re.M).group(1))
    return {"rss_mb": rss_kb / 1024, "threads": len(os.listdir(f"/proc/{pid}/task")),
            "fds": len(os.listdir(f"/proc/{pid}/fd"))}


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--server", required=True)
    p.add_argument("--loadtest", required=True)
    p.add_argument("--clip", required=True, help="folder of frames for vton-loadtest")
    p.add_argument("--minutes", type=float, default=10)
    p.add_argument("--round-s", type=float, default=10, help="seconds of load a round")
    p.add_argument("--rounds", type=int, default=0, help="rounds (overrides --minutes)")
    p.add_argument("--sessions", type=int, default=8)
    p.add_argument("--fps", type=float, default=15)
    p.add_argument("--rss-allowance-mb", type=float, default=24,
                   help="idle RSS may exceed the first round's by this much")
    p.add_argument("--json", help="write every sample here")
    a = p.parse_args()
    rounds = a.rounds or max(2, int(a.minutes * 60 / (a.round_s + 1)))

    server, addresses = vton_server.start(a.server, ["--listen", "127.0.0.1:0", "--metrics-listen", "127.0.0.1:0",
                                                     "--web-listen", "", "--log-level", "warn"])
    target, http = addresses.get("grpc"), addresses.get("http")
    if not (target and http):
        sys.exit("soak: vton-server did not start")
    # Keep reading the server's output so that its pipe never fills.
    import threading
    threading.Thread(target=lambda: [None for _ in server.stdout], daemon=True).start()

    start = time.monotonic()
    idle, busy, failures = [], [], []
    print(f"soak: {rounds} rounds of {a.sessions} sessions x {a.fps:g} fps for {a.round_s:g} s on {target} "
          f"(vton-server pid {server.pid})", flush=True)
    baseline = proc_figures(server.pid)
    try:
        for r in range(1, rounds + 1):
            load = subprocess.Popen([a.loadtest, "--target", target, "--clip", a.clip, "-c", str(a.sessions), "-r",
                                     str(a.fps), "-z", str(a.round_s), "--warmup", "0"], stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True)
            peak = None
            while load.poll() is None:
                time.sleep(0.5)
                f = proc_figures(server.pid)
                peak = f if peak is None or f["rss_mb"] > peak["rss_mb"] else peak
            out = load.stdout.read()
            if load.returncode != 0 or "stream errors: none" not in out:
                failures.append(f"round {r}: vton-loadtest failed:\n{out}")
                break
            served = re.search(r"served\s+([0-9.]+) frames/s", out)
            # No client now: every session must be gone, and the figures back to rest.
            left = None
            for _ in range(50):
                left = vton_server.metric(http, "vton_sessions")
                if left == 0:
                    break
                time.sleep(0.1)
            time.sleep(0.5)
            rest = proc_figures(server.pid)
            rest.update(round=r, t_s=round(time.monotonic() - start, 1), sessions_left=left)
            idle.append(rest)
            busy.append(peak or rest)
            print(f"  round {r:3d}/{rounds}: served {served.group(1) if served else '?'} frames/s; at rest: "
                  f"RSS {rest['rss_mb']:.1f} MB, {rest['threads']} threads, {rest['fds']} fds, "
                  f"{left:.0f} sessions left; peak RSS {busy[-1]['rss_mb']:.1f} MB", flush=True)
            if left != 0:
                failures.append(f"round {r}: {left} sessions still open after the clients left")
    finally:
        server.terminate()
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
    if not idle:
        sys.exit("soak: no round finished\n" + "\n".join(failures))
    first, last = idle[0], idle[-1]
    rss = [s["rss_mb"] for s in idle]
    # The first round warms caches and pools; from then on the figures at rest stay flat.
    if last["rss_mb"] > first["rss_mb"] + a.rss_allowance_mb:
        failures.append(f"RSS at rest grew {first['rss_mb']:.1f} -> {last['rss_mb']:.1f} MB "
                        f"(allowance {a.rss_allowance_mb:g} MB)")
    if max(s["threads"] for s in idle[1:] or idle) > first["threads"] + 2:
        failures.append(f"threads at rest grew: {[s['threads'] for s in idle]}")
    if max(s["fds"] for s in idle[1:] or idle) > first["fds"] + 2:
        failures.append(f"file descriptors at rest grew: {[s['fds'] for s in idle]}")
    minutes = (time.monotonic() - start) / 60
    print("\nSummary")
    print(f"  {len(idle)} rounds in {minutes:.1f} min, {a.sessions} sessions x {a.fps:g} fps each round")
    print(f"  at start: RSS {baseline['rss_mb']:.1f} MB, {baseline['threads']} threads, {baseline['fds']} fds")
    print(f"  at rest after round 1: RSS {first['rss_mb']:.1f} MB, {first['threads']} threads, {first['fds']} fds; "
          f"after round {last['round']}: RSS {last['rss_mb']:.1f} MB, {last['threads']} threads, {last['fds']} fds")
    print(f"  RSS at rest over the rounds: min {min(rss):.1f}, median {statistics.median(rss):.1f}, max {max(rss):.1f} MB; "
          f"peak under load {max(s['rss_mb'] for s in busy):.1f} MB")
    print(f"  sessions left after the clients: {[s['sessions_left'] for s in idle][-5:]} (last rounds)")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"rounds": idle, "peaks": busy, "baseline": baseline, "failures": failures}, f, indent=1)
    if failures:
        print("soak: FAILED\n  " + "\n  ".join(failures))
        sys.exit(1)
    print("soak: ok (memory, threads and descriptors flat; no session left)")


if __name__ == "__main__":
    main()
