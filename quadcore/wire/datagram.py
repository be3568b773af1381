"""The MAVLink frames of a UDP datagram, and the one pipeline that decodes them.

A UDP datagram from a MAVLink peer carries whole frames back to back. Splitting
it by the length byte of each header lets a codec hand each frame to
pymavlink's ``MAVLink.decode`` directly (about 7 us cheaper per message than
``parse_buffer``, which feeds the parser one byte at a time). Anything that
does not tile exactly into frames (garbage, a truncated frame) returns None
and goes to ``parse_buffer``, whose byte-wise resynchronisation is the
reference behaviour for bad input.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from quadcore.wire.fastpath import FastDecoder
from quadcore.wire.signing import ACCEPTED as _ACCEPTED

MAGIC_V2, MAGIC_V1 = 0xFD, 0xFE
_V2_OVERHEAD = 12  # magic, len, incompat, compat, seq, sysid, compid, msgid x3, crc x2
_V1_OVERHEAD = 8  # magic, len, seq, sysid, compid, msgid, crc x2
_SIGNATURE_LEN = 13
_IFLAG_SIGNED = 0x01


def split_frames(data: bytes) -> list[bytes] | None:
    """The frames of ``data`` if it is exactly a sequence of whole MAVLink 1/2
    frames (by their headers; CRCs are not checked here), else None."""
    out = []
    i, n = 0, len(data)
    while i < n:
        magic = data[i]
        if i + 3 > n:
            return None
        if magic == MAGIC_V2:
            size = _V2_OVERHEAD + data[i + 1]
            if data[i + 2] & _IFLAG_SIGNED:
                size += _SIGNATURE_LEN
        elif magic == MAGIC_V1:
            size = _V1_OVERHEAD + data[i + 1]
        else:
            return None
        if i + size > n:
            return None
        out.append(data[i : i + size] if (i or size != n) else data)
        i += size
    return out


def frame_source(data: bytes) -> tuple[int, int] | None:
    """(sysid, compid) claimed by the first frame of a datagram (header only)."""
    if len(data) >= 10 and data[0] == MAGIC_V2:
        return data[5], data[6]
    if len(data) >= 6 and data[0] == MAGIC_V1:
        return data[3], data[4]
    return None


def frame_msgid(data: bytes) -> int | None:
    """Message id of the first frame of a datagram (header only)."""
    if len(data) >= 10 and data[0] == MAGIC_V2:
        return data[7] | data[8] << 8 | data[9] << 16
    if len(data) >= 6 and data[0] == MAGIC_V1:
        return data[5]
    return None


@dataclass
class DecodeStats:
    """What :meth:`DatagramDecoder.decode` saw, by kind."""

    messages: int = 0  # accepted (returned, or dropped unparsed by the caller's rule)
    bad_frames: int = 0  # bad CRC, length, header or payload; garbage bytes
    unknown_ids: int = 0  # ids the dialect lacks (never trusted: no CRC check is possible)
    mavlink1: int = 0  # accepted MAVLink 1 frames
    fast_dropped: int = 0  # valid frames the caller's ``drop`` rule skipped unparsed


class DatagramDecoder:
    """The one decode pipeline of both processes (and of the tools' clients): one UDP
    datagram -> its accepted pymavlink messages; everything else is counted, nothing
    raises.

    1. A datagram that tiles exactly into whole frames (:func:`split_frames`) goes to
       pymavlink's ``decode`` frame by frame (about 7 us cheaper per message than the
       byte-wise ``parse_buffer``), or for an unsigned frame of one of the few hot
       messages to :class:`quadcore.wire.fastpath.FastDecoder` (the same message
       object, proven equal to pymavlink's by property tests, in a third of the time);
       anything else goes to ``parse_buffer``, whose resynchronisation is the reference
       behaviour for bad input.
    2. A MAVLink 2 frame of a known id that the caller's ``drop(msgid, sysid, compid)``
       rule would ignore, or any such frame when signing is on, is judged from its
       header *before* pymavlink parses it: CRC (with the id's CRC extra), then the
       :class:`~quadcore.wire.signing.SigningVerifier`'s verdict; a dropped frame is
       counted and kept in :attr:`dropped` for the caller (logs, counters), not parsed.
       (``check_dropped=False``: dropped frames are skipped without the CRC check, for a
       client that does not count them.)
    3. Every parsed message: ids the dialect lacks and pymavlink's BAD_DATA are counted
       and dropped; with signing, a message not judged in 2 gets its verdict now.
    4. A datagram holds whole frames: after the byte-wise parser, its partial tail is
       dropped, so that it cannot swallow the next datagram.

    ``mav`` is a keyless pymavlink ``MAVLink`` of ``dialect`` (the verifier judges
    signatures; pymavlink only strips them).
    """

    def __init__(self, dialect, mav, verifier=None, check_dropped: bool = True) -> None:  # noqa: ANN001 (pymavlink module, MAVLink object, SigningVerifier)
        self.dialect = dialect
        self.mav = mav
        mav.robust_parsing = True
        self.verifier = verifier
        self.check_dropped = check_dropped
        self.stats = DecodeStats()
        self.dropped: list[tuple[bytes, int, int, int]] = []  # (frame, msgid, sysid, compid)
        self._crc_extra = [bytes([i]) for i in range(256)]
        self.fast = FastDecoder(dialect)

    def decode(self, data: bytes, drop: Callable[[int, int, int], bool] | None = None) -> list:
        """The accepted messages of one datagram (see the class docstring)."""
        self.dropped = []
        out: list = []
        n = len(data)
        if n >= 12 and data[0] == MAGIC_V2 and n == 12 + data[1] + (13 if data[2] & 1 else 0):
            self._frame(data, drop, out)  # one whole MAVLink 2 frame: the usual datagram
            return out
        frames = split_frames(data)
        if frames is None:
            self._parse_stream(data, out)
            self._reset_parser()
        else:
            for frame in frames:
                self._frame(frame, drop, out)
        return out

    def _frame(self, frame: bytes, drop, out: list) -> None:  # noqa: ANN001
        judged = False
        if frame[0] == MAGIC_V2 and (drop is not None or self.verifier is not None):
            verdict = self._judge_header(frame, drop)
            if verdict is not True:
                return
            judged = self.verifier is not None
        m = self.fast.decode(frame)
        if m is not None:
            self._accept(m, judged, out)
            return
        try:
            m = self.mav.decode(bytearray(frame))
        except Exception:  # MAVError: bad CRC, length or payload (never trusted)
            self.stats.bad_frames += 1
            return
        self._accept(m, judged, out)

    def _judge_header(self, frame: bytes, drop) -> bool | None:  # noqa: ANN001
        """Step 2: True to parse the frame, None when it is rejected or dropped here."""
        msgid = frame[7] | frame[8] << 8 | frame[9] << 16
        cls = self.dialect.mavlink_map.get(msgid)
        if cls is None:
            return True  # pymavlink returns it as unknown: counted in _accept
        dropping = drop is not None and drop(msgid, frame[5], frame[6])
        if dropping and not self.check_dropped:
            return None
        if not (dropping or self.verifier is not None):
            return True
        n = 12 + frame[1]
        crc = self.dialect.x25crc(frame[1 : n - 2])
        crc.accumulate(self._crc_extra[cls.crc_extra])
        if crc.crc != frame[n - 2] | frame[n - 1] << 8:
            self.stats.bad_frames += 1
            return None
        v = self.verifier
        if v is not None and v.verdict(frame, msgid, frame[5], frame[6]) not in _ACCEPTED:
            return None
        if dropping:
            self.stats.messages += 1
            self.stats.fast_dropped += 1
            self.dropped.append((frame, msgid, frame[5], frame[6]))
            return None
        return True

    def _parse_stream(self, data: bytes, out: list) -> None:
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # robust parsing turns MAVError into BAD_DATA; anything else
            self.stats.bad_frames += 1  # pymavlink raises on hostile bytes is a bad frame
            return
        for m in msgs:
            self._accept(m, False, out)

    def _accept(self, m, judged: bool, out: list) -> None:  # noqa: ANN001
        d = self.dialect
        if isinstance(m, d.MAVLink_unknown):
            self.stats.unknown_ids += 1  # returned before any CRC or signature check
            return
        if isinstance(m, d.MAVLink_bad_data):
            self.stats.bad_frames += 1
            return
        v = self.verifier
        if v is not None and not judged:
            buf = m.get_msgbuf()
            verdict = v.verdict(buf, m.get_msgId(), m.get_srcSystem(), m.get_srcComponent())
            if verdict not in _ACCEPTED:
                return
        if m.get_msgbuf()[:1] == b"\xfe":
            self.stats.mavlink1 += 1
        self.stats.messages += 1
        out.append(m)

    def _reset_parser(self) -> None:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = self.dialect.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
