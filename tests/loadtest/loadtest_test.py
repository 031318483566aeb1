#!/usr/bin/env python3
"""vton-loadtest end to end: a short load test against the real vton-server on loopback.
The report's counts must equal what the server's /metrics counted, the refusal of a
non-loopback target and --compare must work, and the HTML report must draw its three
plots in headless Chromium with no console error (its screenshot is kept).

  loadtest_test.py VTON_SERVER VTON_LOADTEST CLIP_DIR WORK_DIR
"""
import json
import os
import re
import signal
import subprocess
import sys
import urllib.request

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "loadtest"))
import vton_server  # noqa: E402  loadtest/vton_server.py


def metric(text, name):
    m = re.search(rf"^{re.escape(name)} ([0-9.e+]+)$", text, re.M)
    assert m, f"{name} not in /metrics"
    return float(m.group(1))


def main():
    server_bin, loadtest_bin, clip, work = sys.argv[1:5]
    os.makedirs(work, exist_ok=True)
    server, addresses = vton_server.start(server_bin, ["--listen", "127.0.0.1:0", "--metrics-listen", "127.0.0.1:0",
                                                       "--web-listen", "", "--log-level", "warn"])
    target, http = addresses.get("grpc"), addresses.get("http")
    assert target and http, "vton-server did not start"
    try:
        report_json, html = os.path.join(work, "report.json"), os.path.join(work, "report.html")
        run = subprocess.run([loadtest_bin, "--target", target, "--clip", clip, "-c", "2", "-r", "10", "-z", "3",
                              "--warmup", "0", "--schedule", "step", "--step-size", "1", "--step-every", "1",
                              "--json", report_json, "--html", html], capture_output=True, text=True, timeout=120)
        print(run.stdout)
        assert run.returncode == 0, run.stderr
        level = json.load(open(report_json))["levels"][-1]
        metrics = urllib.request.urlopen(http + "/metrics", timeout=5).read().decode()
        # With no warm-up every result is counted; the server saw exactly what was sent.
        assert level["frames_sent"] == metric(metrics, "vton_frames_received_total"), (level, metrics)
        assert level["results"] == metric(metrics, "vton_results_sent_total"), level
        assert level["frames_dropped"] == metric(metrics, "vton_frames_dropped_total"), level
        assert metric(metrics, "vton_sessions_total") == 2
        assert level["frames_sent"] == level["results"] + level["frames_dropped"], level
        assert level["timeline"][0]["sessions"] == 1 and max(p["sessions"] for p in level["timeline"]) == 2
        assert level["latency_ms"]["p50"] > 0 and level["served_fps"] > 0

        refused = subprocess.run([loadtest_bin, "--target", "198.51.100.7:50051", "--clip", clip],
                                 capture_output=True, text=True)
        assert refused.returncode == 2 and "not loopback" in refused.stderr, refused.stderr
        compared = subprocess.run([loadtest_bin, "--compare", report_json, report_json], capture_output=True, text=True)
        assert compared.returncode == 0 and "served (frames/s)" in compared.stdout, compared.stdout

        # The HTML report in headless Chromium: the page says when its charts are drawn.
        browser = ["chromium", "--headless=new", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=5000",
                   "--enable-logging=stderr", "--v=0"]
        dom = subprocess.run(browser + ["--dump-dom", "file://" + os.path.abspath(html)], capture_output=True,
                             text=True, timeout=120)
        status = re.search(r'id="status">([^<]*)<', dom.stdout)
        assert status and status.group(1) == "charts: 3 drawn", status.group(1) if status else dom.stdout[-500:]
        console = [l for l in dom.stderr.splitlines() if "CONSOLE" in l or "Uncaught" in l]
        assert not console, console
        shot = os.path.join(work, "report.png")
        subprocess.run(browser + ["--window-size=1100,1500", f"--screenshot={shot}", "file://" + os.path.abspath(html)],
                       capture_output=True, timeout=120, check=True)
        assert os.path.getsize(shot) > 20000, "the screenshot is empty"
    finally:
        server.send_signal(signal.SIGTERM)
        server.communicate(timeout=30)
    assert server.returncode == 0
    print(f"loadtest: ok (report counts equal /metrics; HTML drawn in Chromium; screenshot {shot})")


if __name__ == "__main__":
    main()
