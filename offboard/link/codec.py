"""Sans-I/O MAVLink 2 codec on pymavlink: bytes <-> typed messages.

No sockets and no clock here: :meth:`MavCodec.encode` turns a pymavlink
message object into bytes (sequence numbers, CRC, MAVLink 2 framing, and the
signature when signing is on) and :meth:`MavCodec.decode` turns received
bytes into message objects (:class:`quadcore.wire.datagram.DatagramDecoder`,
the pipeline the vehicle uses too). Messages are built with :attr:`MavCodec.mav`
(``codec.mav.heartbeat_encode(...)``), never hand-packed; the few hot messages
(the state, the setpoints) are framed by :mod:`quadcore.wire.fastpath`, which
produces pymavlink's very bytes (property-tested) in a third of the time.

With a signing key (:mod:`quadcore.wire.signing`) every frame sent is signed
and every frame received must carry a good signature on an increasing stream
timestamp, except the unsigned allowlist (``link.signing_unsigned_ids``,
default RADIO_STATUS only: unlike the vehicle, offboard does not accept unsigned
HEARTBEATs, which decide its view of mode and arming); rejections are counted by
kind in :meth:`MavCodec.statistics` (``signing``), apart from ``bad_frames`` (CRC,
framing, garbage). Frames of message ids the dialect does not know are
dropped and counted (``unknown_ids``): pymavlink hands them out before any
CRC or signature check.
"""

from __future__ import annotations

# ardupilotmega = common + ArduPilot messages (ESC_TELEMETRY_1_TO_4); PyPI
# pymavlink 2.4.x has no ESC_STATUS (291) in any dialect.
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from quadcore.wire.datagram import DatagramDecoder
from quadcore.wire.fastpath import FastEncoder
from quadcore.wire.signing import MSG_ID_RADIO_STATUS, SigningVerifier

mavlink = mavlink2  # constants and message classes (MAV_CMD_*, MAVLink_*_message)
DEFAULT_UNSIGNED_IDS = (MSG_ID_RADIO_STATUS,)


class MavCodec:
    def __init__(
        self,
        sysid: int,
        compid: int,
        signing_key: bytes | None = None,
        unix_time_s: float = 0.0,
        unsigned_ids: tuple[int, ...] = DEFAULT_UNSIGNED_IDS,
    ) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.verifier: SigningVerifier | None = None
        if signing_key is not None:
            self.verifier = SigningVerifier(
                signing_key, self.mav.signing, unix_time_s, unsigned_ids
            )
        self.signing = signing_key is not None
        rx = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)  # keyless
        self.decoder = DatagramDecoder(mavlink2, rx, self.verifier)
        self.encoded = 0
        self._fast = FastEncoder(mavlink2)  # the hot messages, byte-equal to pymavlink's

    @property
    def decoded(self) -> int:
        """Messages accepted so far."""
        return self.decoder.stats.messages

    def encode(self, msg: mavlink2.MAVLink_message) -> bytes:
        self.encoded += 1
        frame = self._fast.pack(msg, self.mav) or msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256  # as MAVLink.send does
        return frame

    def decode(self, data: bytes) -> list[mavlink2.MAVLink_message]:
        """The accepted messages of one datagram; the rest is counted."""
        return self.decoder.decode(data)

    def statistics(self) -> dict:
        d = self.decoder.stats
        out: dict = {
            "encoded": self.encoded,
            "decoded": d.messages,
            "bad_frames": d.bad_frames,
            "unknown_ids": d.unknown_ids,
        }
        if self.verifier is not None:
            out["signing"] = self.verifier.stats.as_dict()
        return out
