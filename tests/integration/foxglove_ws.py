"""A minimal Foxglove WebSocket client (RFC 6455 framing + the foxglove.sdk.v1 JSON/binary ops).

Enough to test ``foxglove_bridge`` as a Foxglove client sees it: handshake with a chosen
subprotocol, ``advertise`` channels, ``subscribe``, binary ``messageData`` frames
(opcode 1: uint32 subscription id, uint64 log time, payload).
"""
import base64
import json
import os
import socket
import struct
import time


class HandshakeRefused(ConnectionError):
    """The server did not switch protocols (the status line is the message)."""


class FoxgloveClient:
    """Connects at construction; raises :class:`HandshakeRefused` if the server refuses."""

    def __init__(self, port, subprotocol="foxglove.sdk.v1", timeout=10.0):
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                           f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                           f"Sec-WebSocket-Protocol: {subprotocol}\r\n\r\n").encode())
        buf = b""
        while b"\r\n\r\n" not in buf:
            chunk = self.sock.recv(4096)
            if not chunk:
                break
            buf += chunk
        head, _, self.buf = buf.partition(b"\r\n\r\n")
        status = head.split(b"\r\n")[0].decode(errors="replace")
        if " 101 " not in status + " ":
            self.sock.close()
            raise HandshakeRefused(status or "connection closed")
        self.channels = {}          # topic -> channel dict
        self.by_id = {}             # channel id -> topic
        self.subs = {}              # subscription id -> topic

    def close(self):
        self.sock.close()

    def _frame(self, deadline):
        while True:
            if len(self.buf) >= 2:
                op, ln = self.buf[0] & 0x0F, self.buf[1] & 0x7F
                pos = 2
                if ln == 126 and len(self.buf) >= 4:
                    ln, pos = struct.unpack(">H", self.buf[2:4])[0], 4
                elif ln == 127 and len(self.buf) >= 10:
                    ln, pos = struct.unpack(">Q", self.buf[2:10])[0], 10
                if ln < 126 or pos > 2:
                    if len(self.buf) >= pos + ln:
                        data, self.buf = self.buf[pos:pos + ln], self.buf[pos + ln:]
                        return op, data
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.sock.settimeout(min(left, 1.0))
            try:
                chunk = self.sock.recv(1 << 16)
            except socket.timeout:
                continue
            if not chunk:
                return None
            self.buf += chunk

    def send_json(self, doc):
        payload, mask = json.dumps(doc).encode(), os.urandom(4)
        n = len(payload)
        hdr = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
        self.sock.sendall(hdr + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))

    def poll(self, timeout_s, on_message=None):
        """Read frames for ``timeout_s`` (or until ``on_message`` returns True)."""
        deadline = time.monotonic() + timeout_s
        while True:
            fr = self._frame(deadline)
            if fr is None:
                return False
            op, data = fr
            if op == 1:
                doc = json.loads(data)
                if doc.get("op") == "advertise":
                    for ch in doc["channels"]:
                        self.channels[ch["topic"]] = ch
                        self.by_id[ch["id"]] = ch["topic"]
            elif op == 2 and data and data[0] == 1:
                sub_id, stamp = struct.unpack("<IQ", data[1:13])
                if on_message is not None and on_message(self.subs.get(sub_id), stamp, data[13:]):
                    return True

    def wait_channels(self, topics, timeout_s):
        """Read until every topic of ``topics`` is advertised; returns whether they are."""
        deadline = time.monotonic() + timeout_s
        while not set(topics) <= set(self.channels) and time.monotonic() < deadline:
            fr = self._frame(min(deadline, time.monotonic() + 0.5))
            if fr is not None and fr[0] == 1:
                doc = json.loads(fr[1])
                if doc.get("op") == "advertise":
                    for ch in doc["channels"]:
                        self.channels[ch["topic"]] = ch
                        self.by_id[ch["id"]] = ch["topic"]
        return set(topics) <= set(self.channels)

    def subscribe(self, topics):
        subs = []
        for topic in topics:
            sid = len(self.subs) + 1
            self.subs[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        self.send_json({"op": "subscribe", "subscriptions": subs})
