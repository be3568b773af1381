"""Flood a vehicle with valid MAVLink 2 messages from another system id (load test).

``python -m tools.flood_mavlink --port VEHICLE_PORT --rate 10000 --seconds 5``
sends, from sysid 66 / compid 1 by default, a repeating mix of valid messages that
need no reply: the four offboard setpoint types (towards a point 20 m away, so an
applied one would show) and HEARTBEATs (``--mix commands``: messages the vehicle
answers instead), one message per datagram, paced in 1 ms
bursts on absolute deadlines. Loopback only (the host must be 127.x.x.x), bounded in
time. Prints one JSON line: messages sent, seconds, achieved rate.
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import argparse  # noqa: E402
import ipaddress  # noqa: E402
import json  # noqa: E402
import socket  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

M = mavlink


def flood_frames(
    sysid: int = 66, compid: int = 1, n: int = 1000, mix: str = "setpoints"
) -> list[bytes]:
    """``n`` valid frames (sequence numbers advancing), cycled by the flooder.
    ``mix``: "setpoints" (the four setpoint types + HEARTBEAT: nothing to answer) or
    "commands" (COMMAND_LONG REQUEST_MESSAGE, PING, PARAM_REQUEST_READ: each answered)."""
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    if mix == "commands":
        msgs = [
            M.MAVLink_command_long_message(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0),
            M.MAVLink_ping_message(1, 2, 0, 0),
            M.MAVLink_param_request_read_message(1, 1, b"COM_OF_LOSS_T", -1),
        ]
        return [bytes(msgs[i % len(msgs)].pack(mav)) for i in range(n)]
    msgs = [
        M.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0FF8, 20.0, -20.0, -10.0, 0, 0, 0, 0, 0, 0, 0, 0
        ),
        M.MAVLink_set_attitude_target_message(0, 1, 1, 0x07, [0.9, 0.3, 0.3, 0.0], 0, 0, 0, 0.9),
        M.MAVLink_hil_actuator_controls_message(0, [1.0, 0.0, 1.0, 0.0] + [0.0] * 12, 0, 0),
        M.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, [1, 1, 1, 1, 0, 0, 0, 0]),
        M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 4),
    ]
    return [bytes(msgs[i % len(msgs)].pack(mav)) for i in range(n)]


def flood(
    host: str, port: int, rate_hz: float, seconds: float, sysid: int = 66, mix: str = "setpoints"
) -> dict:
    if not ipaddress.ip_address(host).is_loopback:
        raise ValueError("flooding is for loopback only")
    frames = flood_frames(sysid, mix=mix)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    target = (host, port)
    per_ms = rate_hz / 1000.0
    sent, errors, k = 0, 0, 0
    t0 = time.monotonic()
    while True:
        now = time.monotonic()
        if now - t0 >= seconds:
            break
        due = int((now - t0) * 1000.0 * per_ms) + 1
        while sent < due:
            try:
                sock.sendto(frames[k], target)
            except OSError:
                errors += 1
            sent += 1
            k = (k + 1) % len(frames)
        try:  # discard what the vehicle sends us
            while sock.recv(65535, socket.MSG_DONTWAIT):
                pass
        except BlockingIOError:
            pass
        deadline = t0 + (sent / per_ms) / 1000.0
        pause = deadline - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    elapsed = time.monotonic() - t0
    sock.close()
    return {"sent": sent, "errors": errors, "seconds": round(elapsed, 3),
            "rate_hz": round(sent / elapsed, 1)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, required=True, help="the vehicle's UDP port")
    ap.add_argument("--rate", type=float, default=10_000.0, help="messages per second")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--sysid", type=int, default=66)
    ap.add_argument("--mix", choices=("setpoints", "commands"), default="setpoints")
    args = ap.parse_args(argv)
    if not 0 < args.seconds <= 600 or not 0 < args.rate <= 100_000:
        ap.error("--seconds in (0, 600], --rate in (0, 100000]")
    res = flood(args.host, args.port, args.rate, args.seconds, args.sysid, args.mix)
    print(json.dumps(res), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
