"""Sans-I/O MAVLink 2 codec through pymavlink (bytes <-> pymavlink messages).

The vehicle speaks as sysid 1 / compid 1 (PX4 autopilot). Every peer link has its
own sequence number, advanced per frame sent on it and wrapping at 256, as PX4 keeps
one per MAVLink channel: receivers (MAVProxy, QGroundControl, pymavlink's mavutil)
count a gap in it as lost frames. Decoding is robust:
garbage, bad CRCs, truncated frames and MAVLink 1 frames never raise; they
are counted in :class:`CodecStats`. With a signing key, every frame sent is
signed and received frames go through the signing policy (link/signing.py).
"""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402

# ardupilotmega: common plus ArduPilot's own messages (EKF_STATUS_REPORT,
# ESC_TELEMETRY_1_TO_4, MEMINFO, ...) that the ArduPilot persona sends
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from quadcore.frames import split_frames  # noqa: E402
from sim_bridge.link.signing import ACCEPTED, SigningPolicy  # noqa: E402

SYSID, COMPID = 1, 1
_CRC_EXTRA = [bytes([i]) for i in range(256)]


@dataclass
class CodecStats:
    rx_messages: int = 0
    rx_bad: int = 0  # bad CRC, unknown id, garbage bytes
    rx_mavlink1: int = 0  # MAVLink 1 frames (accepted)
    tx_messages: int = 0
    tx_encode_errors: int = 0  # a message that could not be packed (a bug; never sent)
    rx_fast_dropped: int = 0  # valid frames dropped unparsed by the caller's ``drop`` rule


class _Sink:
    """pymavlink wants a file; the codec never writes through it."""

    def write(self, _data: bytes) -> None:  # pragma: no cover - unused
        pass


class Codec:
    """``signing_key``: sign every frame sent and pass received frames through
    :class:`sim_bridge.link.signing.SigningPolicy` (rejected ones are dropped and
    counted there); None: no signing (signatures on received frames are ignored)."""

    def __init__(
        self,
        sysid: int = SYSID,
        compid: int = COMPID,
        signing_key: bytes | None = None,
        unix_time_s: float = 0.0,
        unsigned_allowed: frozenset[int] | None = None,
    ) -> None:
        self.mav = mavlink.MAVLink(_Sink(), srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.rx = mavlink.MAVLink(_Sink(), srcSystem=sysid, srcComponent=compid)
        self.rx.robust_parsing = True  # keyless: decodes signed frames, the policy judges
        self.stats = CodecStats()
        self.signing: SigningPolicy | None = None
        self._tx_seq: dict[object, int] = {}  # link -> sequence number of its next frame
        # (frame, msgid, sysid, compid) the last decode() fast-dropped, else None
        self.fast_dropped: tuple[bytes, int, int, int] | None = None
        self._unsigned_allowed = unsigned_allowed
        if signing_key is not None:
            kw = {} if unsigned_allowed is None else {"unsigned_allowed": unsigned_allowed}
            self.signing = SigningPolicy(signing_key, self.mav.signing, unix_time_s, **kw)

    def set_signing_key(self, key: bytes, initial_timestamp: int, unix_time_s: float) -> None:
        """SETUP_SIGNING (ArduPilot GCS_Signing.cpp): sign with ``key`` from now on, the
        timestamp at least ``initial_timestamp``; an all-zero key and timestamp turn
        signing off."""
        if initial_timestamp == 0 and not any(key):
            self.signing = None
            self.mav.signing.sign_outgoing = False
            return
        allowed = self._unsigned_allowed
        kw = {} if allowed is None else {"unsigned_allowed": allowed}
        self.signing = SigningPolicy(key, self.mav.signing, unix_time_s, **kw)
        self.signing.tx.timestamp = max(self.signing.tx.timestamp, initial_timestamp)

    def encode(self, msg: mavlink.MAVLink_message, link: object = None) -> bytes | None:
        """One MAVLink 2 frame of ``msg`` for ``link`` (any hashable naming the peer
        link, e.g. its address; None: one default link). The link's sequence number is
        written into the frame and then advanced modulo 256: pymavlink's ``pack()``
        uses ``mav.seq`` but never advances it (only ``MAVLink.send`` does). None
        (counted, no sequence number used) if the message cannot be packed, so that
        one bad field never stops the vehicle."""
        seq = self._tx_seq.get(link, 0)
        self.mav.seq = seq
        try:
            frame = msg.pack(self.mav)
        except Exception:  # struct.error / OverflowError on an out-of-range field
            self.stats.tx_encode_errors += 1
            return None
        self._tx_seq[link] = (seq + 1) & 0xFF
        self.stats.tx_messages += 1
        return frame

    def decode(
        self, data: bytes, drop: Callable[[int, int, int], bool] | None = None
    ) -> list[mavlink.MAVLink_message]:
        """All valid MAVLink 2 messages in ``data``; everything else is counted.

        Fast path (load): a datagram that is exactly one MAVLink 2 frame of a known
        id is CRC-checked and, with signing, judged by the policy *before* pymavlink
        parses it, so rejected frames cost a few us instead of ~30 us. If ``drop`` (a
        pure predicate on msgid, sysid, compid) says the caller would ignore it, it
        is not parsed at all: counted, kept in ``fast_dropped`` for the caller (log,
        counters) and not returned."""
        self.fast_dropped = None
        judged = False  # the signing verdict of this (single-frame) datagram is made
        if (drop is not None or self.signing is not None) and len(data) >= 12 and (data[0] == 0xFD):
            n = 12 + data[1]
            if len(data) == (n + 13 if data[2] & 1 else n):
                msgid = data[7] | data[8] << 8 | data[9] << 16
                cls = mavlink.mavlink_map.get(msgid)
                dropping = cls is not None and drop is not None and drop(msgid, data[5], data[6])
                if cls is not None and (dropping or self.signing is not None):
                    crc = mavlink.x25crc(data[1 : n - 2])
                    crc.accumulate(_CRC_EXTRA[cls.crc_extra])
                    if crc.crc != data[n - 2] | data[n - 1] << 8:
                        self.stats.rx_bad += 1
                        return []
                    if self.signing is not None:
                        if self.signing.verdict(data, msgid, data[5], data[6]) not in ACCEPTED:
                            return []
                        judged = True
                    if dropping:
                        self.stats.rx_messages += 1
                        self.stats.rx_fast_dropped += 1
                        self.fast_dropped = (data, msgid, data[5], data[6])
                        return []
        out = []
        frames = split_frames(data)
        if frames is not None:  # whole frames: each straight to pymavlink's decode
            msgs = []
            for frame in frames:
                try:
                    msgs.append(self.rx.decode(bytearray(frame)))
                except Exception:  # MAVError: bad CRC, length or payload
                    self.stats.rx_bad += 1
        else:  # anything else: pymavlink's byte-wise parser resynchronises
            try:
                msgs = self.rx.parse_buffer(data) or []
            except Exception:  # pymavlink raises on some malformed input; never crash
                self.stats.rx_bad += 1
                self._reset_parser()
                return out
        for m in msgs:
            if isinstance(m, mavlink.MAVLink_bad_data) or m.get_type() in ("BAD_DATA", "UNKNOWN"):
                self.stats.rx_bad += 1
                continue
            if (
                self.signing is not None
                and not judged
                and self.signing.verdict(
                    m.get_msgbuf(), m.get_msgId(), m.get_srcSystem(), m.get_srcComponent()
                )
                not in ACCEPTED
            ):
                continue
            if m.get_msgbuf()[:1] == b"\xfe":
                self.stats.rx_mavlink1 += 1  # accepted, as PX4 does, but counted
            self.stats.rx_messages += 1
            out.append(m)
        # A datagram holds whole frames: drop any partial tail so it cannot
        # swallow the next datagram.
        self._reset_parser()
        return out

    def _reset_parser(self) -> None:
        self.rx.buf = bytearray()
        self.rx.buf_index = 0
        self.rx.expected_length = mavlink.HEADER_LEN_V1 + 2
        self.rx.have_prefix_error = False
