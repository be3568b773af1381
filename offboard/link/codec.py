"""Sans-I/O MAVLink 2 codec on pymavlink: bytes <-> typed messages.

No sockets and no clock here: :meth:`MavCodec.encode` turns a pymavlink
message object into bytes (sequence numbers, CRC, MAVLink 2 framing, and the
signature when signing is on) and :meth:`MavCodec.decode` turns received
bytes into message objects. Messages are built with :attr:`MavCodec.mav`
(``codec.mav.heartbeat_encode(...)``), never hand-packed.

With a signing key (:mod:`offboard.link.signing`) every frame sent is signed
and every frame received must carry a good signature on an increasing stream
timestamp, except the unsigned allowlist; rejections are counted by kind in
:meth:`MavCodec.statistics` (``signing``), apart from ``bad_frames`` (CRC,
framing, garbage). Frames of message ids the dialect does not know are
dropped and counted (``unknown_ids``): pymavlink hands them out before any
CRC or signature check.
"""

from __future__ import annotations

# ardupilotmega = common + ArduPilot messages (ESC_TELEMETRY_1_TO_4); PyPI
# pymavlink 2.4.x has no ESC_STATUS (291) in any dialect.
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from offboard.link.signing import DEFAULT_UNSIGNED_IDS, VerifyingMAVLink
from quadcore.wire.datagram import split_frames

mavlink = mavlink2  # constants and message classes (MAV_CMD_*, MAVLink_*_message)

_SIGNATURE_REJECT = "Invalid signature"


class MavCodec:
    def __init__(
        self,
        sysid: int,
        compid: int,
        signing_key: bytes | None = None,
        unix_time_s: float = 0.0,
        unsigned_ids: tuple[int, ...] = DEFAULT_UNSIGNED_IDS,
    ) -> None:
        if signing_key is None:
            self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        else:
            self.mav = VerifyingMAVLink(
                sysid, compid, signing_key, unix_time_s, unsigned_ids=unsigned_ids
            )
        self.signing = signing_key is not None
        self.mav.robust_parsing = True
        self.bad_frames = 0
        self.unknown_ids = 0
        self.encoded = 0
        self.decoded = 0

    def encode(self, msg: mavlink2.MAVLink_message) -> bytes:
        self.encoded += 1
        frame = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256  # as MAVLink.send does
        return frame

    def decode(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        out = []
        frames = split_frames(data)
        if frames is not None:  # whole frames: each straight to pymavlink's decode
            msgs = []
            for frame in frames:
                try:
                    msgs.append(self.mav.decode(bytearray(frame)))
                except mavlink2.MAVError as exc:  # as robust parsing reports it
                    msgs.append(mavlink2.MAVLink_bad_data(frame, exc.message))
                except Exception:
                    self.bad_frames += 1
        else:  # anything else: pymavlink's byte-wise parser resynchronises
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # robust parsing turns MAVError into BAD_DATA; anything
                self.bad_frames += 1  # else pymavlink raises on hostile bytes is a bad frame
                msgs = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                if getattr(m, "reason", "") != _SIGNATURE_REJECT:  # counted by kind
                    self.bad_frames += 1
            elif isinstance(m, mavlink2.MAVLink_unknown):
                # an id the dialect lacks: pymavlink returns it before any CRC or
                # signature check, so it is never trusted (nor used)
                self.unknown_ids += 1
            else:
                out.append(m)
        self.decoded += len(out)
        # a datagram carries whole frames: drop a partial tail so that it cannot
        # swallow the next datagram
        self.mav.buf = bytearray()
        self.mav.buf_index = 0
        self.mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        return out

    def statistics(self) -> dict:
        out: dict = {
            "encoded": self.encoded,
            "decoded": self.decoded,
            "bad_frames": self.bad_frames,
            "unknown_ids": self.unknown_ids,
        }
        if self.signing:
            out["signing"] = self.mav.signing_stats.as_dict()
        return out
