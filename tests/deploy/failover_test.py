#!/usr/bin/env python3
"""Four vton-server replicas behind nginx (deploy/nginx, TLS). First gRPC: vton-loadtest
through the balancer, one replica killed mid-run. Then the WebSocket transport: sessions
through the balancer's web listener (tests/deploy/ws_session.py), another replica killed.

Checks, for each transport: the sessions spread over the replicas (each replica's
/metrics); every session on the killed replica reconnects through the balancer to another
one and goes on, losing no more frames than were in flight; no session on the other
replicas is disturbed. Also: the page and /v1/assets through the balancer's TLS listener,
and nginx -t on the config.

  failover_test.py VTON_SERVER VTON_LOADTEST CLIP_DIR WORK_DIR [--duration S]
Prints a summary and "failover: ok".
"""
import argparse
import json
import os
import shutil
import signal
import socket
import ssl
import statistics
import subprocess
import sys
import time
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))
RENDER = os.path.join(HERE, "..", "..", "deploy", "nginx", "render-config")
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "..", "loadtest"))
import vton_server  # noqa: E402  loadtest/vton_server.py


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Replica:
    def __init__(self, server_bin, name, log_dir):
        self.name = name
        self.log = open(os.path.join(log_dir, f"{name}.log"), "w")
        self.proc, addresses = vton_server.start(server_bin, [
            "--listen", "127.0.0.1:0", "--metrics-listen", "127.0.0.1:0", "--web-listen", "127.0.0.1:0",
            "--server-id", name, "--workers", "1", "--log-level", "warn"], log=self.log)
        self.grpc, self.http, self.web = addresses.get("grpc"), addresses.get("http"), addresses.get("web")
        assert self.grpc and self.http and self.web, f"{name} did not start"

    def sessions(self):
        return int(vton_server.metric(self.http, "vton_sessions"))

    def stop(self, sig=signal.SIGTERM):
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            rest, _ = self.proc.communicate(timeout=30)
            self.log.write(rest or "")
        self.log.close()


def ws_sessions(replica):
    return int(vton_server.metric(replica.http, 'vton_transport_sessions{transport="websocket"}') or 0)


def websocket_failover(a, replicas, web_port, tls, sessions=6, seconds=3.0):
    """The WebSocket transport through nginx: `sessions` lockstep sessions (one frame out,
    its result back, at a.fps); after `seconds` one replica is killed; each affected
    session reconnects through the balancer (new connection, its config again). The
    sessions run until every one is counted on a survivor and `seconds` more have passed,
    so a slow machine (an ASan build) stretches the run instead of ending it before the
    sample."""
    import threading
    import cv2
    from ws_session import Closed, WsSession
    gen = os.path.join(a.work, "gen")
    os.makedirs(gen, exist_ok=True)
    subprocess.run(["protoc", f"-I{os.path.join(HERE, '..', '..', 'proto')}", f"--python_out={gen}", "vton/v1/tryon.proto"],
                   check=True)
    sys.path.insert(0, gen)
    from vton.v1 import tryon_pb2 as pb
    files = sorted(f for f in os.listdir(a.clip) if f.endswith((".jpg", ".png")))[:10]
    frames = [cv2.imread(os.path.join(a.clip, f)) for f in files]
    jpegs = [cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes() for f in frames]
    h, w = frames[0].shape[:2]
    config = pb.ClientMessage(config=pb.SessionConfig(frame_width=w, frame_height=h, horizontal_fov_deg=60,
                                                      outputs=pb.OutputOptions(pose=True, leg_mask=True),
                                                      client_name="ws-failover")).SerializeToString()
    start = time.monotonic()
    stop = threading.Event()
    records = [dict(replicas=[], reconnect_ms=[], sent=0, results=0, lost=0, errors=[]) for _ in range(sessions)]

    def run(i):
        rec, seq, broke = records[i], 0, None
        while not stop.is_set():
            try:
                ws = WsSession("127.0.0.1", web_port, tls_context=tls)
                ws.send(config)
                m = pb.ServerMessage.FromString(ws.recv())
                if not m.HasField("accepted"):
                    raise Closed(f"no SessionAccepted: {m}")
            except (Closed, OSError) as e:
                rec["errors"].append(str(e)[:80])
                time.sleep(0.05)
                continue
            rec["replicas"].append(m.accepted.server_id)
            if broke is not None:
                rec["reconnect_ms"].append((time.monotonic() - broke) * 1000)
            in_flight = 0
            try:
                while not stop.is_set():
                    time.sleep(max(0.0, start + (seq + 1) / a.fps - time.monotonic()))
                    seq += 1
                    frame = pb.ClientMessage(frame=pb.Frame(sequence=seq, capture_time_us=seq * 100000,
                                                            jpeg=jpegs[seq % len(jpegs)]))
                    ws.send(frame.SerializeToString())
                    rec["sent"] += 1
                    in_flight = 1
                    while True:
                        m = pb.ServerMessage.FromString(ws.recv())
                        if m.HasField("result") and m.result.sequence >= seq:
                            break
                    rec["results"] += 1
                    in_flight = 0
                ws.close()
                return
            except Closed:
                broke = time.monotonic()
                rec["lost"] += in_flight

    threads = [threading.Thread(target=run, args=(i,), daemon=True) for i in range(sessions)]
    for t in threads:
        t.start()
        time.sleep(1 / (a.fps * sessions))
    time.sleep(max(0.0, start + seconds - time.monotonic()))
    before = {r.name: ws_sessions(r) for r in replicas}
    print("WebSocket sessions per replica before the kill:", before)
    assert sum(before.values()) == sessions, before
    assert sum(1 for v in before.values() if v > 0) >= 2, f"the balancer did not spread the sessions: {before}"
    victim = max(replicas, key=lambda r: before[r.name])
    killed_at = time.monotonic() - start
    victim.proc.send_signal(signal.SIGKILL)
    victim.proc.wait()
    print(f"killed {victim.name} (SIGKILL) at {killed_at:.1f} s, holding {before[victim.name]} WebSocket sessions")
    survivors = [r for r in replicas if r is not victim]
    # The survivors' sessions once every affected one is back (polled; 60 s at most).
    give_up = time.monotonic() + 60
    while True:
        after = {r.name: ws_sessions(r) for r in survivors}
        if sum(after.values()) == sessions or time.monotonic() > give_up:
            break
        time.sleep(0.05)
    print("WebSocket sessions per replica after the kill:", after)
    time.sleep(seconds)  # the sessions go on on the survivors
    stop.set()
    for t in threads:
        t.join(timeout=30)
    assert not any(t.is_alive() for t in threads), "a WebSocket session did not stop within 30 s"
    assert sum(after.values()) == sessions, f"WebSocket sessions lost with the replica: {after}"
    affected = [r for r in records if r["replicas"] and r["replicas"][0] == victim.name]
    others = [r for r in records if r not in affected]
    assert len(affected) == before[victim.name], (records, before)
    for r in affected:
        assert len(r["replicas"]) == 2 and r["replicas"][1] != victim.name and len(r["reconnect_ms"]) == 1, r
        assert r["lost"] <= 1, r  # lockstep: at most the frame in flight
    for r in others:
        assert len(r["replicas"]) == 1 and r["lost"] == 0 and not r["errors"], f"a session elsewhere was disturbed: {r}"
    for r in records:
        assert r["sent"] == r["results"] + r["lost"], r
    ms = [x for r in affected for x in r["reconnect_ms"]]
    print(f"  WebSocket: {sessions} lockstep sessions x {a.fps:g} fps through nginx (TLS, upgrade) to {len(replicas)} "
          f"replicas; before the kill {before}, after {after}")
    print(f"  {len(affected)} sessions on {victim.name} reconnected: median {statistics.median(ms):.0f} ms, "
          f"max {max(ms):.0f} ms (connection closed to the next SessionAccepted); frames lost "
          f"{[r['lost'] for r in affected]}; {len(others)} sessions elsewhere undisturbed")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("server")
    p.add_argument("loadtest")
    p.add_argument("clip")
    p.add_argument("work")
    p.add_argument("--duration", type=float, default=14)
    p.add_argument("--sessions", type=int, default=6)
    p.add_argument("--fps", type=float, default=10)
    a = p.parse_args()
    nginx = shutil.which("nginx") or "/usr/sbin/nginx"
    assert os.path.exists(nginx), "nginx is not installed (deploy/install-deps.sh installs it)"
    shutil.rmtree(a.work, ignore_errors=True)
    os.makedirs(a.work)

    # A certificate the test makes: the clients trust it, nginx serves it.
    cert, key = os.path.join(a.work, "cert.pem"), os.path.join(a.work, "key.pem")
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1", "-subj", "/CN=localhost",
                    "-addext", "subjectAltName=DNS:localhost,IP:127.0.0.1", "-keyout", key, "-out", cert],
                   check=True, capture_output=True)

    replicas = [Replica(a.server, f"replica-{i + 1}", a.work) for i in range(4)]
    proc = None
    try:
        import importlib.machinery
        render = importlib.machinery.SourceFileLoader("render_config", RENDER).load_module()
        grpc_port, web_port = free_port(), free_port()
        prefix = os.path.join(a.work, "nginx")
        conf = os.path.join(a.work, "nginx.conf")
        with open(conf, "w") as f:
            f.write(render.render([r.grpc for r in replicas], [r.web for r in replicas], f"127.0.0.1:{grpc_port}",
                                  f"127.0.0.1:{web_port}", cert, key, prefix))
        t = subprocess.run([nginx, "-t", "-c", conf, "-p", prefix], capture_output=True, text=True)
        assert t.returncode == 0, t.stderr
        print(f"nginx -t: {t.stderr.strip().splitlines()[-1]}")
        proc = subprocess.Popen([nginx, "-c", conf, "-p", prefix, "-g", "daemon off;"], stderr=subprocess.PIPE, text=True)
        for _ in range(100):
            try:
                socket.create_connection(("127.0.0.1", grpc_port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.05)

        # The page and the catalog through the balancer's TLS listener.
        tls = ssl.create_default_context(cafile=cert)
        page = urllib.request.urlopen(f"https://localhost:{web_port}/", context=tls, timeout=10).read().decode()
        assert "<html" in page.lower(), page[:200]
        assets = json.loads(urllib.request.urlopen(f"https://localhost:{web_port}/v1/assets", context=tls,
                                                   timeout=10).read())
        print(f"through nginx (TLS): the page ({len(page)} bytes) and /v1/assets ({len(assets['assets'])} shoes)")

        report = os.path.join(a.work, "report.json")
        start = time.monotonic()
        load = subprocess.Popen([a.loadtest, "--target", f"127.0.0.1:{grpc_port}", "--tls-ca", cert,
                                 "--tls-server-name", "localhost", "--clip", a.clip, "-c", str(a.sessions), "-r",
                                 str(a.fps), "-z", str(a.duration), "--warmup", "0", "--json", report],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        # Every session has started (the constant schedule starts them within a frame period).
        deadline = start + a.duration / 3
        while time.monotonic() < deadline and sum(r.sessions() for r in replicas) < a.sessions:
            time.sleep(0.1)
        time.sleep(max(0.0, deadline - time.monotonic()))
        before = {r.name: r.sessions() for r in replicas}
        print("sessions per replica before the kill:", before)
        assert sum(before.values()) == a.sessions, before
        assert sum(1 for v in before.values() if v > 0) >= 2, f"the balancer did not spread the streams: {before}"
        victim = max(replicas, key=lambda r: before[r.name])
        killed_at = time.monotonic() - start
        victim.proc.send_signal(signal.SIGKILL)
        victim.proc.wait()
        print(f"killed {victim.name} (SIGKILL) at {killed_at:.1f} s, holding {before[victim.name]} sessions")
        survivors = [r for r in replicas if r is not victim]
        # The sessions on the survivors once every affected one is back (polled, not after a
        # fixed wait: on a slow machine, an ASan build say, the run may end first).
        after = {}
        while load.poll() is None:
            after = {r.name: r.sessions() for r in survivors}
            if sum(after.values()) == a.sessions:
                break
            time.sleep(0.1)
        print("sessions per replica after the kill:", after)
        out, _ = load.communicate(timeout=a.duration + 60)
        print(out)
        assert load.returncode == 0, out
        level = json.load(open(report))["levels"][-1]

        assert sum(after.values()) == a.sessions, f"sessions lost with the replica: {after}"
        affected = [s for s in level["sessions"] if s["replicas"] and s["replicas"][0] == victim.name]
        others = [s for s in level["sessions"] if s not in affected]
        assert len(affected) == before[victim.name], (affected, before)
        for s in affected:
            assert s["reconnects"] == 1 and len(s["replicas"]) == 2, s
            assert s["replicas"][1] != victim.name, s
        for s in others:
            assert s["reconnects"] == 0 and len(s["replicas"]) == 1 and not s["break_codes"], \
                f"a session on another replica was disturbed: {s}"
        reconnect_ms = [ms for s in affected for ms in s["reconnect_ms"]]
        lost = [s["frames_lost"] for s in affected]
        # Lost with the replica: only frames in flight when it died, those sent after the last
        # one it answered (it answers in order; older ones were answered or counted dropped),
        # however many a loaded machine had in flight; and frames the client library skipped
        # while the link was busy (none unless the level reports some).
        in_flight = [sum(s["in_flight_at_break"]) for s in affected]
        skipped = level["dropped_by_reason"]["client_link_busy"]
        for n_lost, n_in_flight in zip(lost, in_flight):
            assert n_lost <= n_in_flight + skipped, f"frames lost {lost} > in flight at the break {in_flight} (+ {skipped} skipped)"
        bound = in_flight
        assert level["errors_by_code"] == {}, level["errors_by_code"]
        # Nothing more was lost: every frame sent was answered, counted dropped or lost on the break.
        assert level["frames_sent"] == level["results"] + level["frames_dropped"] + level["frames_lost_on_broken_streams"], level

        print("Summary")
        print(f"  gRPC: {a.sessions} sessions x {a.fps:g} fps for {a.duration:g} s through nginx (TLS, grpc_pass) to "
              f"{len(replicas)} replicas")
        print(f"  sessions per replica: before the kill {before}, after {after}")
        print(f"  {len(affected)} sessions on {victim.name} reconnected: median {statistics.median(reconnect_ms):.0f} ms, "
              f"max {max(reconnect_ms):.0f} ms (stream end to the next SessionAccepted)")
        print(f"  frames lost per affected session: {lost} (in flight at the break: {bound}); not sent while reconnecting: "
              f"{[s['frames_not_sent'] for s in affected]}")
        print(f"  {len(others)} sessions on the other replicas: no break, no reconnect")
        websocket_failover(a, survivors, web_port, tls)
        print("failover: ok")
    finally:
        if proc:
            proc.terminate()
            proc.wait(timeout=10)
        for r in replicas:
            r.stop()


if __name__ == "__main__":
    main()
