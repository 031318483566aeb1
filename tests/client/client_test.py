#!/usr/bin/env python3
"""vton-client end to end against the real vton-server on loopback: both modes write
their videos (one frame per result), and when the server restarts mid-stream the client
reconnects with the same config, says so, and finishes the clip.

  client_test.py VTON_SERVER VTON_CLIENT CLIP_DIR WORK_DIR
"""
import os
import re
import signal
import socket
import subprocess
import sys
import time

import cv2


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(binary, port):
    proc = subprocess.Popen([binary, "--listen", f"127.0.0.1:{port}", "--metrics-listen", "", "--web-listen", "", "--log-level", "warn"],
                            stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if "stop with" in line:
            return proc
    raise SystemExit("vton-server did not start")


def stop(proc):
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    assert proc.returncode == 0, proc.returncode


def frames(path):
    cap = cv2.VideoCapture(path)
    n = 0
    while cap.read()[0]:
        n += 1
    return n


def main():
    server_bin, client_bin, clip, work = sys.argv[1:5]
    os.makedirs(work, exist_ok=True)
    port = free_port()

    servers = [start_server(server_bin, port)]
    try:
        both_modes(client_bin, port, clip, work)
        reconnect(server_bin, client_bin, port, clip, work, servers)
    finally:
        for s in servers:  # a failed check must not leave a server running
            if s.poll() is None:
                s.kill()
    print("client: ok (both modes wrote one frame per result; reconnected after a server restart)")


def both_modes(client_bin, port, clip, work):
    # 30 frames at 10 fps; how many get a result depends on the machine's load.
    out = os.path.join(work, "both")
    run = subprocess.run([client_bin, "--server", f"127.0.0.1:{port}", "--input", clip, "--fps", "10",
                          "--mode", "both", "--out", out], capture_output=True, text=True, timeout=120)
    print(run.stdout)
    assert run.returncode == 0, run.stderr
    results = int(re.search(r"results (\d+)", run.stdout).group(1))
    assert results >= 1, run.stdout
    assert frames(out + "_client.mp4") == results and frames(out + "_server.mp4") == results
    assert "p50" in run.stdout and "p99" in run.stdout


def reconnect(server_bin, client_bin, port, clip, work, servers):
    # The server restarts while the client streams (30 frames at 10 fps: 3 s): it
    # reconnects and finishes.
    out = os.path.join(work, "reconnect")
    client = subprocess.Popen([client_bin, "--server", f"127.0.0.1:{port}", "--input", clip, "--fps", "10",
                               "--mode", "pose", "--out", out], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True)
    # Stop the server once the session is open and streaming (on a loaded machine the
    # client takes a while to start: stopping at a fixed time raced with its first open).
    head = []
    for line in client.stdout:
        head.append(line)
        if line.startswith("vton-client: session "):
            break
    time.sleep(1.0)
    stop(servers[0])
    time.sleep(0.5)
    servers.append(start_server(server_bin, port))
    client.wait(timeout=120)
    text = "".join(head) + client.stdout.read()  # read(), not communicate(): keeps what the loop buffered
    print(text)
    stop(servers[1])
    assert client.returncode == 0, text
    assert "reconnecting in" in text and re.search(r"reconnected after [0-9.]+ s: session", text), text
    assert "reconnects 1" in text, text
    sent = int(re.search(r"frames sent (\d+)", text).group(1))
    assert sent >= 25, f"only {sent} of 30 frames sent"  # the frames after the restart went too


if __name__ == "__main__":
    main()
