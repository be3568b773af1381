"""Sans-I/O MAVLink 2 codec on pymavlink: bytes <-> typed messages.

No sockets and no clock here: :meth:`MavCodec.encode` turns a pymavlink
message object into bytes (sequence numbers, CRC, MAVLink 2 framing) and
:meth:`MavCodec.decode` turns received bytes into message objects. Messages
are built with :attr:`MavCodec.mav` (``codec.mav.heartbeat_encode(...)``),
never hand-packed.
"""

from __future__ import annotations

# ardupilotmega = common + ArduPilot messages (ESC_TELEMETRY_1_TO_4); PyPI
# pymavlink 2.4.x has no ESC_STATUS (291) in any dialect.
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

mavlink = mavlink2  # constants and message classes (MAV_CMD_*, MAVLink_*_message)


class MavCodec:
    def __init__(self, sysid: int, compid: int) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.bad_frames = 0
        self.encoded = 0
        self.decoded = 0

    def encode(self, msg: mavlink2.MAVLink_message) -> bytes:
        self.encoded += 1
        return msg.pack(self.mav)

    def decode(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        out = []
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mavlink2.MAVError:
            self.bad_frames += 1
            return out
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad_frames += 1
            else:
                out.append(m)
        self.decoded += len(out)
        # a datagram carries whole frames: drop a partial tail so that it cannot
        # swallow the next datagram
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        return out

    def statistics(self) -> dict[str, int]:
        return {"encoded": self.encoded, "decoded": self.decoded, "bad_frames": self.bad_frames}
