#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora (tests/fuzz/corpus/<target>/): small valid
inputs of each format, so that libFuzzer starts from the structures the parsers expect.
Re-run it after a format changes; the files are committed.

  /usr/bin/python3 tests/fuzz/make_corpus.py
"""
import os
import random
import subprocess

import cv2
import numpy as np
import onnx
from onnx import TensorProto, helper

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
OUT = os.path.join(ROOT, "tests", "fuzz", "corpus")
PROTO = os.path.join(ROOT, "proto")


def write(target, name, data):
    d = os.path.join(OUT, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


def encode(message, text):
    return subprocess.run(["protoc", f"--encode=vton.v1.{message}", "-I", PROTO, "vton/v1/tryon.proto"],
                          input=text.encode(), capture_output=True, check=True).stdout


def jpegs():
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur((rng.random((48, 64, 3)) * 255).astype(np.uint8), (5, 5), 0)
    tail = bytes(9)  # the target reads its flags from the last 9 bytes (FuzzedDataProvider)
    full = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
    write("jpeg", "baseline_64x48.jpg", full + tail)
    write("jpeg", "region_64x48.jpg", full + bytes([0, 4, 0, 8, 0, 16, 0, 12, 1]))
    prog = cv2.imencode(".jpg", img[:32, :48], [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])[1].tobytes()
    write("jpeg", "progressive_48x32.jpg", prog + tail)
    grey = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)[:40, :40])[1].tobytes()
    write("jpeg", "grey_40x40.jpg", grey + tail)
    write("jpeg", "truncated.jpg", full[: len(full) // 2] + tail)


def configs():
    write("session_config", "minimal", b"\x00" + encode("SessionConfig", "frame_width: 640 frame_height: 480"))
    write("session_config", "fov_outputs", b"\x00" + encode("SessionConfig", """
        frame_width: 640 frame_height: 480 horizontal_fov_deg: 60 client_name: "seed"
        outputs { pose: true keypoints: true leg_mask: true } max_shoes: 2"""))
    write("session_config", "intrinsics_render", b"\x01" + encode("SessionConfig", """
        frame_width: 320 frame_height: 240 intrinsics { fx: 300 fy: 300 cx: 160 cy: 120 }
        outputs { rendered_frame: true } shoe_asset_id: "canonical" shoe_variant: "red" """))
    write("session_config", "smoothing", b"\x00" + encode("SessionConfig", """
        frame_width: 1280 frame_height: 720 horizontal_fov_deg: 70 smoothing { }"""))


def leg_masks():
    rng = random.Random(1)
    for i in range(3):
        write("leg_mask", f"random_{i}", bytes(rng.randrange(256) for _ in range(64 + 64 * i)))
    write("leg_mask", "wire_rle", b"\x01" + encode("LegMask", "width: 8 height: 4 rle: [3, 5, 10, 14]"))


def models():
    w = helper.make_tensor("w", TensorProto.FLOAT, [4, 3, 3, 3], np.linspace(-1, 1, 108).astype(np.float32))
    b = helper.make_tensor("b", TensorProto.FLOAT, [4], [0.1, -0.1, 0.2, 0.0])
    w2 = helper.make_tensor("w2", TensorProto.FLOAT, [2, 4, 1, 1], np.linspace(-1, 1, 8).astype(np.float32))
    nodes = [helper.make_node("Conv", ["input", "w", "b"], ["c1"], pads=[1, 1, 1, 1], strides=[2, 2]),
             helper.make_node("Relu", ["c1"], ["r1"]),
             helper.make_node("Conv", ["r1", "w2"], ["c2"]),
             helper.make_node("Sigmoid", ["c2"], ["output"])]
    graph = helper.make_graph(nodes, "seed", [helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 3, 16, 16])],
                              [helper.make_tensor_value_info("output", TensorProto.FLOAT, [1, 2, 8, 8])], [w, b, w2])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 10)])
    onnx.checker.check_model(model)
    write("onnx", "conv_relu_conv_sigmoid.onnx", model.SerializeToString())


def catalogs():
    write("catalog", "catalog.json", b"\x00" + open(os.path.join(ROOT, "assets", "shoes", "catalog.json"), "rb").read())
    # A one-triangle glTF with its buffer inline (positions, normals, indices).
    import base64, json, struct
    pos = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
    nrm = struct.pack("<9f", 0, 0, 1, 0, 0, 1, 0, 0, 1)
    idx = struct.pack("<3H", 0, 1, 2) + b"\x00\x00"
    buf = pos + nrm + idx
    gltf = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1}, "indices": 2}]}],
            "buffers": [{"byteLength": len(buf), "uri": "data:application/octet-stream;base64," +
                         base64.b64encode(buf).decode()}],
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": 36},
                            {"buffer": 0, "byteOffset": 72, "byteLength": 6}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]},
                          {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
                          {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"}],
            "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 1]}}]}
    gltf["meshes"][0]["primitives"][0]["material"] = 0
    text = json.dumps(gltf).encode()
    write("catalog", "triangle.gltf", b"\x01" + text)
    # The same as a binary glTF (GLB): header, JSON chunk, BIN chunk.
    gltf["buffers"] = [{"byteLength": len(buf)}]
    j = json.dumps(gltf).encode()
    j += b" " * (-len(j) % 4)
    glb = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(j) + 8 + len(buf)) + struct.pack("<II", len(j), 0x4E4F534A) + j + \
        struct.pack("<II", len(buf), 0x004E4942) + buf
    write("catalog", "triangle.glb", b"\x02" + glb)


def websocket():
    rng = np.random.default_rng(2)
    img = cv2.GaussianBlur((rng.random((48, 64, 3)) * 255).astype(np.uint8), (5, 5), 0)
    jpeg = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 80])[1].tobytes()
    octal = "".join("\\%03o" % b for b in jpeg)

    def frame(seq):
        return encode("ClientMessage", f'frame {{ sequence: {seq} capture_time_us: {seq * 33333} jpeg: "{octal}" }}')

    def string(payload):  # FuzzedDataProvider.ConsumeRandomLengthString's escaping
        return payload.replace(b"\\", b"\\\\") + b"\\q"

    # The tail is read from the end: the config flag last, then one binary flag per message.
    write("websocket", "config_then_frame", string(frame(1)) + bytes([1, 1]))
    write("websocket", "config_then_three_frames",
          string(frame(1)) + string(frame(2)) + string(frame(3)) + bytes([1, 1, 1, 1]))
    write("websocket", "frame_without_config", string(frame(1)) + bytes([1, 0]))
    write("websocket", "config_then_text", string(b"hello") + bytes([0, 1]))
    write("websocket", "second_config", string(encode("ClientMessage", "config { frame_width: 64 frame_height: 48 "
                                                                        "horizontal_fov_deg: 60 }")) + bytes([1, 1]))


if __name__ == "__main__":
    websocket()
    jpegs()
    configs()
    leg_masks()
    models()
    catalogs()
    for t in sorted(os.listdir(OUT)):
        files = os.listdir(os.path.join(OUT, t))
        print(f"{t}: {len(files)} seeds, {sum(os.path.getsize(os.path.join(OUT, t, f)) for f in files)} bytes")
