"""A test peer that stands where ArduPilot SITL ``--model JSON`` stands, written from
ArduPilot's own code (ArduPilot/ardupilot libraries/SITL/SIM_JSON.h @
02965644e57c2238a4c9ab53a384c4baa3c01e2e, SIM_JSON.cpp @
b85b13bf136609fed9969770decb5dcce818798b, examples/JSON/readme.md @
0277e9cba8f4eaabb0940d967398663b3a396403).

As JSON::output_servos it sends ``servo_packet_16`` (magic 18458) or
``servo_packet_32`` (magic 29569) with ``frame_rate`` and ``frame_count``; as
JSON::recv_fdm it turns newlines into NULs, parses the text between the last two
NULs, requires timestamp, imu.gyro, imu.accel_body and velocity plus attitude or
quaternion, and increments frame_count only after a state it could parse (else it
sends the same frame again). Each reply is parsed twice: by SIM_JSON.cpp's older
strstr/sscanf parser (:func:`parse_like_sim_json`) and as JSON (the newer
AP_JSON_FieldParser); both must give the same numbers. The packet is built with
struct (it is not MAVLink), independently of sim_bridge's codec.
"""

from __future__ import annotations

import json
import math
import re
import socket
import struct

MAGIC_16, MAGIC_32 = 18458, 29569
_FLOAT = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
# SIM_JSON.h keytable (section, key, type, required); the ones a multirotor sends
KEYTABLE = (
    ("", "timestamp", "double", True),
    ("imu", "gyro", "vector3f", True),
    ("imu", "accel_body", "vector3f", True),
    ("", "position", "vector3d", False),
    ("", "attitude", "vector3f", False),
    ("", "quaternion", "quaternion", False),
    ("", "velocity", "vector3f", True),
)


def parse_like_sim_json(text: str) -> dict | None:
    """SIM_JSON.cpp parse_sensors: strstr for the section, then for the key, skip
    ``key":``, then atof / sscanf("[%f, %f, %f]"). None if a required key is missing
    or a vector does not scan (the packet is then ignored)."""
    out: dict = {}
    for section, key, kind, required in KEYTABLE:
        i = text.find(section)
        if i < 0:
            if required:
                return None
            continue
        i += len(section) + 1
        j = text.find(key, i)
        if j < 0:
            if required:
                return None
            continue
        p = text[j + len(key) + 2 :]
        if kind == "double":
            m = re.match(r"\s*" + _FLOAT, p)
            out[key] = float(m.group(0)) if m else 0.0  # atof: 0 when nothing parses
            continue
        n = 4 if kind == "quaternion" else 3
        # "[%f, %f, %f]": '[' then numbers, each followed directly by ',' (or ']'),
        # whitespace allowed only before a number
        pattern = r"\[" + r",".join([r"\s*(" + _FLOAT + r")"] * n) + r"\]"
        m = re.match(pattern, p)
        if m is None:
            return None
        out[key] = tuple(float(g) for g in m.groups())
    if "attitude" not in out and "quaternion" not in out:
        return None  # "Did not receive attitude or quaternion"
    return out


class ArduPilotPeer:
    def __init__(self, port: int, frame_rate_hz: int = 1000, channels: int = 16) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.frame_rate_hz = frame_rate_hz
        self.channels = channels
        self.frame_counter = 0  # JSON::frame_counter
        self.buffer = b""  # JSON::sensor_buffer
        self.last_timestamp_s: float | None = None
        self.replies: list[bytes] = []

    def packet(self, pwm_us: list[int], frame_count: int | None = None) -> bytes:
        pwm = list(pwm_us) + [0] * (self.channels - len(pwm_us))
        count = self.frame_counter if frame_count is None else frame_count
        if self.channels == 32:
            return struct.pack("<HHI32H", MAGIC_32, self.frame_rate_hz, count, *pwm)
        return struct.pack("<HHI16H", MAGIC_16, self.frame_rate_hz, count, *pwm)

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def receive(self, timeout_s: float = 5.0) -> dict:
        """recv_fdm: one datagram into the buffer, newlines -> NUL, the text between
        the last two NULs parsed both ways; frame_counter++ when it parsed."""
        self.sock.settimeout(timeout_s)
        data, _ = self.sock.recvfrom(65536)
        self.replies.append(data)
        self.buffer += data.replace(b"\n", b"\0")
        p2 = self.buffer.rfind(b"\0")
        p1 = self.buffer.rfind(b"\0", 0, p2) if p2 > 0 else -1
        if p1 < 0:
            raise AssertionError(f"SITL could not delimit the state: {data!r}")
        text = self.buffer[p1 + 1 : p2].decode("ascii")
        self.buffer = self.buffer[p2:]
        old = parse_like_sim_json(text)
        new = json.loads(text)
        if old is None:
            raise AssertionError(f"SIM_JSON's parser rejects the state: {text}")
        imu = new["imu"]
        pairs = (("timestamp", new["timestamp"]), ("gyro", imu["gyro"]),
                 ("accel_body", imu["accel_body"]), ("position", new["position"]),
                 ("velocity", new["velocity"]), ("quaternion", new["quaternion"]))  # fmt: skip
        for key, val in pairs:
            a = old[key] if isinstance(old[key], tuple) else (old[key],)
            b = val if isinstance(val, list) else [val]
            if len(a) != len(b) or any(x != y for x, y in zip(a, b, strict=True)):
                raise AssertionError(f"the two parsers disagree on {key}: {a} vs {b}")
            if not all(math.isfinite(x) for x in b):
                raise AssertionError(f"non-finite {key}: AP_JSON_FieldParser rejects it")
        self.last_timestamp_s = new["timestamp"]
        self.frame_counter += 1
        return new

    def exchange(self, pwm_us: list[int]) -> dict:
        """One SITL frame: output_servos, then recv_fdm."""
        self.send_raw(self.packet(pwm_us))
        return self.receive()

    def close(self) -> None:
        self.sock.close()
