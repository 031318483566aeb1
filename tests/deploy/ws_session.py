"""A minimal WebSocket client for the try-on sessions (RFC 6455, client side, binary
messages only), for tests that drive /v1/session through a proxy without a browser:
the handshake, masked binary frames out, unmasked frames in, ping/pong and close.
Stdlib only; every message is one ClientMessage / ServerMessage (tryon.proto)."""
import base64
import os
import socket
import ssl
import struct


class Closed(Exception):
    """The connection ended (a close frame, or the socket)."""


class WsSession:
    def __init__(self, host, port, path="/v1/session", tls_context=None, server_name="localhost", timeout=10):
        raw = socket.create_connection((host, port), timeout=timeout)
        self.sock = tls_context.wrap_socket(raw, server_hostname=server_name) if tls_context else raw
        key = base64.b64encode(os.urandom(16)).decode()
        scheme = "https" if tls_context else "http"
        self.sock.sendall((f"GET {path} HTTP/1.1\r\nHost: {server_name}:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                           f"Origin: {scheme}://{server_name}:{port}\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(4096)
            if not chunk:
                raise Closed("the connection closed during the handshake")
            head += chunk
        status, self.buffer = head.split(b"\r\n\r\n", 1)
        if b" 101 " not in status.split(b"\r\n")[0]:
            raise Closed(f"handshake refused: {status.decode(errors='replace')}")

    def send(self, payload: bytes, opcode=0x2):
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x80 | opcode])
        if n < 126:
            head += bytes([0x80 | n])
        elif n < 65536:
            head += bytes([0x80 | 126]) + struct.pack(">H", n)
        else:
            head += bytes([0x80 | 127]) + struct.pack(">Q", n)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        try:
            self.sock.sendall(head + mask + masked)
        except OSError as e:
            raise Closed(str(e))

    def _read(self, n):
        while len(self.buffer) < n:
            try:
                chunk = self.sock.recv(65536)
            except OSError as e:
                raise Closed(str(e))
            if not chunk:
                raise Closed("the connection closed")
            self.buffer += chunk
        out, self.buffer = self.buffer[:n], self.buffer[n:]
        return out

    def recv(self) -> bytes:
        """The next binary message; answers pings; raises Closed at the end."""
        message = b""
        while True:
            b0, b1 = self._read(2)
            opcode, n = b0 & 0x0F, b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._read(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._read(8))[0]
            payload = self._read(n)
            if opcode == 0x8:
                raise Closed(f"close frame {payload[:2].hex()} {payload[2:].decode(errors='replace')}")
            if opcode == 0x9:
                self.send(payload, opcode=0xA)
                continue
            if opcode in (0x0, 0x1, 0x2):
                message += payload
                if b0 & 0x80:
                    return message

    def close(self):
        try:
            self.send(struct.pack(">H", 1000), opcode=0x8)
        except Closed:
            pass
        self.sock.close()
