#!/usr/bin/env python3
"""The wire contract, checked by a client that shares no code with the server: Python
gRPC (Debian's python3-grpcio) with code generated here from proto/vton/v1/tryon.proto
alone (protoc and grpc_python_plugin), against the real vton-server on loopback.

  wire_test.py VTON_SERVER PROTO_DIR DATASET_INDEX WORK_DIR
"""
import json
import os
import queue
import re
import signal
import subprocess
import sys

import cv2
import grpc


def generate(proto_dir, out):
    os.makedirs(out, exist_ok=True)
    subprocess.run(["protoc", f"-I{proto_dir}", f"--python_out={out}", f"--grpc_python_out={out}",
                    "--plugin=protoc-gen-grpc_python=/usr/bin/grpc_python_plugin", "vton/v1/tryon.proto"],
                   check=True)
    sys.path.insert(0, out)


def start_server(binary):
    proc = subprocess.Popen([binary, "--listen", "127.0.0.1:0", "--metrics-listen", "", "--web-listen", "", "--log-level", "warn"],
                            stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:
        m = re.search(r"listening on 127\.0\.0\.1:(\d+)", line)
        if m:
            return proc, int(m.group(1))
    raise SystemExit("vton-server did not say where it listens")


def main():
    binary, proto_dir, index, work = sys.argv[1:5]
    generate(proto_dir, os.path.join(work, "gen"))
    from vton.v1 import tryon_pb2 as pb  # noqa: E402
    from vton.v1 import tryon_pb2_grpc as rpc  # noqa: E402

    ds = json.load(open(index))
    image = ds["images"][0]
    frame = cv2.imread(os.path.join(os.path.dirname(index), image["file"]))
    ok, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    h, w = frame.shape[:2]

    proc, port = start_server(binary)
    try:
        channel = grpc.insecure_channel(f"127.0.0.1:{port}")
        grpc.channel_ready_future(channel).result(timeout=10)
        stub = rpc.TryOnStub(channel)

        assets = stub.ListAssets(pb.ListAssetsRequest(), timeout=5)
        ids = [a.id for a in assets.assets]
        assert "canonical" in ids, ids

        # The standard health service, by its wire format (no generated code for it here).
        check = channel.unary_unary("/grpc.health.v1.Health/Check")
        service = b"vton.v1.TryOn"
        answer = check(b"\x0a" + bytes([len(service)]) + service, timeout=5)
        assert answer == b"\x08\x01", f"health: {answer!r} (want SERVING)"

        # Server reflection (grpcurl and friends): ServerReflectionRequest{list_services: ""}.
        reflect = channel.stream_stream("/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo")
        listing = b"".join(reflect(iter([b"\x3a\x00"]), timeout=5))
        assert b"vton.v1.TryOn" in listing and b"grpc.health.v1.Health" in listing, listing

        config = pb.SessionConfig(frame_width=w, frame_height=h, horizontal_fov_deg=60.0,
                                  outputs=pb.OutputOptions(pose=True, keypoints=True, leg_mask=True),
                                  client_name="python-wire-test")

        # Lockstep: each frame goes after the previous reply (the server drops frames that
        # arrive while one is in flight and one queued).
        turn = queue.Queue()

        def messages():
            yield pb.ClientMessage(config=config)
            for seq in (1, 2, 3, 4):
                turn.get(timeout=30)
                data = jpeg.tobytes() if seq < 4 else b"not a jpeg"
                yield pb.ClientMessage(frame=pb.Frame(sequence=seq, capture_time_us=seq * 33333, jpeg=data))
            turn.get(timeout=30)

        replies = []
        for reply in stub.Session(messages(), timeout=30):
            replies.append(reply)
            turn.put(True)
        assert replies[0].HasField("accepted"), replies[0]
        accepted = replies[0].accepted
        assert accepted.effective_config.frame_width == w and accepted.intrinsics.fx > 0, accepted
        results = [r.result for r in replies[1:]]
        assert [r.sequence for r in results] == [1, 2, 3, 4], [r.sequence for r in results]
        for r in results[:3]:
            assert r.status.code == pb.FRAME_OK, r.status
            assert len(r.shoes) >= 1, "no shoe found on a synthetic frame"
            for s in r.shoes:
                assert len(s.keypoints) == 40
                assert s.leg_mask.width == w and sum(s.leg_mask.rle) == w * h
                if s.display == pb.POSE_DISPLAY_SHOWN:
                    assert len(s.gl_modelview) == 16 and s.cam_from_model.translation.z > 0
        assert results[3].status.code == pb.FRAME_DECODE_ERROR and "frame.jpeg" in results[3].status.message
        assert results[3].frames_received == 4

        # A bad config ends the stream with the field and value in the status.
        bad = pb.SessionConfig(frame_width=w, frame_height=h, horizontal_fov_deg=float("nan"))
        try:
            list(stub.Session(iter([pb.ClientMessage(config=bad)]), timeout=10))
            raise AssertionError("a NaN field of view was accepted")
        except grpc.RpcError as e:
            assert e.code() == grpc.StatusCode.INVALID_ARGUMENT, e
            assert "config.horizontal_fov_deg = nan" in e.details(), e.details()
    finally:
        proc.send_signal(signal.SIGTERM)
        rest = proc.communicate(timeout=30)[0]
    assert proc.returncode == 0, f"vton-server exited {proc.returncode}: {rest}"
    print("wire contract: ok (ListAssets, health, reflection, Session with 4 frames, a bad frame and a bad config)")


if __name__ == "__main__":
    main()
