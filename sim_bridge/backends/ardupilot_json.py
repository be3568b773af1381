"""ArduPilot SITL's JSON physics interface, sans I/O: servo packets in, JSON state
lines out, and the frame_count rules. Not MAVLink: the packet is a C struct.

From ArduPilot/ardupilot libraries/SITL/SIM_JSON.h
(@ 02965644e57c2238a4c9ab53a384c4baa3c01e2e), SIM_JSON.cpp
(@ b85b13bf136609fed9969770decb5dcce818798b) and libraries/SITL/examples/JSON/
(readme.md @ 0277e9cba8f4eaabb0940d967398663b3a396403, pybullet/robot.py @
3a4b4451b8825e0f95e073db6183a5f9bbe4df3a, C++/libAP_JSON.cpp @
6f94b29dbcf91957047caf1a9c0cae1fe953918e):

- servo packet, little-endian, no padding: ``struct servo_packet_16 { uint16_t
  magic = 18458; uint16_t frame_rate; uint32_t frame_count; uint16_t pwm[16]; }``
  (40 bytes) or ``servo_packet_32`` with ``magic = 29569`` and ``pwm[32]`` (72
  bytes, SERVO_32_ENABLE = 1). frame_rate is SIM_RATE_HZ (the step the physics
  should take; the backend may use its own); pwm in microseconds.
- frame_count: SITL increments it after each state it has parsed; without an
  answer it re-sends the same frame after 1 s; it restarts from 0 when SITL
  restarts. The physics side (robot.py, libAP_JSON.cpp): lower than the last =
  SITL restarted, reset the vehicle; equal = a repeated frame; more than one
  above = frames missed (warn only).
- state, to the address the packet came from: one JSON object, preceded and
  followed by a newline (SITL turns newlines into NULs and parses the text
  between the last two). Required: ``timestamp`` [s] (physics time, not a step),
  ``imu.gyro`` [rad/s] body FRD, ``imu.accel_body`` [m/s^2] body FRD (specific
  force: (0, 0, -g) at rest), ``velocity`` [m/s] NED; ``position`` [m] NED from
  the origin; ``attitude`` (roll, pitch, yaw) or ``quaternion`` [q1..q4] = [w, x,
  y, z] body FRD -> NED (preferred when both). SIM_JSON.cpp's older parser finds
  ``"key":`` by strstr and reads vectors with ``sscanf("[%f, %f, %f]")``: no space
  between a key and its value, arrays written ``[a,b,c]``.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass
from typing import NamedTuple

MAGIC_16, MAGIC_32 = 18458, 29569
_PKT_16 = struct.Struct("<HHI16H")  # 40 bytes
_PKT_32 = struct.Struct("<HHI32H")  # 72 bytes
PACKET_SIZES = {MAGIC_16: _PKT_16.size, MAGIC_32: _PKT_32.size}


class ServoPacket(NamedTuple):
    magic: int
    frame_rate_hz: int
    frame_count: int
    pwm_us: tuple[int, ...]  # 16 or 32 channels


def decode_servo_packet(data: bytes) -> ServoPacket | None:
    """None unless ``data`` is exactly one 16- or 32-channel packet with its magic."""
    for layout, magic in ((_PKT_16, MAGIC_16), (_PKT_32, MAGIC_32)):
        if len(data) == layout.size:
            fields = layout.unpack(data)
            if fields[0] != magic:
                return None
            return ServoPacket(fields[0], fields[1], fields[2], tuple(fields[3:]))
    return None


def pwm_to_norm(pwm_us: tuple[int, ...], rotor_for_channel: tuple[int, ...],
                pwm_min_us: float, pwm_max_us: float) -> list[float]:  # fmt: skip
    """u in [0, 1] per rotor (our order) from the motor channels: linear between
    pwm_min_us (stopped) and pwm_max_us (full speed), clamped."""
    span = pwm_max_us - pwm_min_us
    u = [0.0] * len(rotor_for_channel)
    for ch, rotor in enumerate(rotor_for_channel):
        u[rotor] = min(1.0, max(0.0, (pwm_us[ch] - pwm_min_us) / span))
    return u


def state_line(
    timestamp_s: float,
    gyro_frd_rad_s: tuple[float, float, float],
    accel_frd_m_s2: tuple[float, float, float],
    pos_ned_m: tuple[float, float, float],
    vel_ned_m_s: tuple[float, float, float],
    q_ned_frd: tuple[float, float, float, float],
) -> bytes:
    """One state datagram: ``\\n{json}\\n``, compact (both SITL parsers read it)."""
    values = (timestamp_s, *gyro_frd_rad_s, *accel_frd_m_s2, *pos_ned_m, *vel_ned_m_s, *q_ned_frd)
    if not all(math.isfinite(v) for v in values):
        raise ValueError("non-finite state: SITL rejects it")
    obj = {
        "timestamp": timestamp_s,
        "imu": {"gyro": list(gyro_frd_rad_s), "accel_body": list(accel_frd_m_s2)},
        "position": list(pos_ned_m),
        "velocity": list(vel_ned_m_s),
        "quaternion": list(q_ned_frd),
    }
    return b"\n" + json.dumps(obj, separators=(",", ":")).encode("ascii") + b"\n"


# what to do with a servo packet, by its frame_count
STEP, REPEAT, RESET = "step", "repeat", "reset"


@dataclass
class FrameStats:
    frames: int = 0  # packets accepted
    repeated: int = 0  # same frame_count again: answered with the same state
    missed: int = 0  # frame_count numbers skipped
    resets: int = 0  # frame_count went back: SITL restarted
    bad_packets: int = 0  # wrong size or magic


class FrameCounter:
    """The physics side's frame_count rules (robot.py, libAP_JSON.cpp)."""

    def __init__(self) -> None:
        self.last: int | None = None
        self.stats = FrameStats()

    def classify(self, frame_count: int) -> str:
        s, last = self.stats, self.last
        s.frames += 1
        self.last = frame_count
        if last is None:
            return STEP
        if frame_count < last:
            s.resets += 1
            return RESET
        if frame_count == last:
            s.repeated += 1
            return REPEAT
        s.missed += frame_count - last - 1
        return STEP
