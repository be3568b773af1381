"""Cheaper encode and decode of the few hot MAVLink 2 messages, equal to pymavlink's.

A lockstep period carries the same three or four messages every time (ODOMETRY and
ACTUATOR_OUTPUT_STATUS down, the setpoint up). pymavlink's generic paths cost
11-33 us each: ``_pack`` builds a header object, packs it, copies the frame three
times and wraps the CRC in an object; ``decode`` slices the buffer five times,
re-derives the field layout from the class on every call and runs the message's
``__init__``. :class:`FastEncoder` and :class:`FastDecoder` do the same work with
the layout precomputed once per message class, the CRC from pymavlink's own CRC
function (``fastcrc``'s ``mcrf4xx`` when installed) and the message object filled
in one dictionary.

They are not a second implementation of MAVLink: they only take the frames pymavlink
would produce (unsigned MAVLink 2, messages without char fields, numbers in range)
and defer everything else to pymavlink (``None``): signing, MAVLink 1, bad CRC or
length, out-of-range fields (pymavlink's error is then the one raised). pymavlink
stays the reference: tests/unit/test_wire_fastpath.py checks with hypothesis that
every frame is the same bytes as ``msg.pack(mav)`` and every decoded object the
same attributes as ``mav.decode(frame)``, for every message class listed in
:data:`HOT_MESSAGES`.
"""

from __future__ import annotations

import struct
from operator import attrgetter

# the messages of a lockstep period (PX4 and ArduPilot personas) and the setpoints
HOT_MESSAGES = (
    "ODOMETRY",
    "ACTUATOR_OUTPUT_STATUS",
    "HIL_ACTUATOR_CONTROLS",
    "SET_ATTITUDE_TARGET",
    "SET_ACTUATOR_CONTROL_TARGET",
    "LOCAL_POSITION_NED",
    "ATTITUDE_QUATERNION",
    "ESC_TELEMETRY_1_TO_4",
    "TIMESYNC",
    "HEARTBEAT",
)
_HEADER = struct.Struct("<BBBBBBHB")  # len, incompat, compat, seq, sysid, compid, msgid
_CRC = struct.Struct("<H")
_MAGIC_V2 = b"\xfd"


class _Layout:
    """One message class's wire layout, precomputed."""

    def __init__(self, dialect, cls) -> None:  # noqa: ANN001 (pymavlink module and class)
        self.cls = cls
        self.msgid = cls.id
        self.unpacker = cls.unpacker
        self.size = cls.unpacker.size
        self.extra = bytes([cls.crc_extra])
        self.header_tail = (cls.id & 0xFFFF, cls.id >> 16)
        # encode: the wire-ordered fields, each array's length (0: a scalar)
        self.get = attrgetter(*cls.ordered_fieldnames)
        self.array_lengths = tuple(cls.array_lengths)
        self.flat = not any(self.array_lengths)
        # decode: per declared field, its (start, length) in the unpacked tuple, as
        # pymavlink's decode derives it (a length of 1 is a scalar there)
        lengths = cls.lengths
        self.slices = tuple(
            (sum(lengths[: cls.orders[i]]), lengths[cls.orders[i]]) for i in range(len(cls.orders))
        )
        self.fieldnames = tuple(cls.fieldnames)
        proto = cls(*([0] * len(cls.fieldnames)))
        # the attributes __init__ sets that do not depend on the fields or the frame
        skip = set(cls.fieldnames) | {"_header", "_payload", "_msgbuf", "_crc", "_signed",
                                      "_link_id"}  # fmt: skip
        self.constant = {k: v for k, v in vars(proto).items() if k not in skip}
        self.header_cls = dialect.MAVLink_header


def _supported(cls) -> bool:  # noqa: ANN001
    """Numbers only: char fields (bytes, NUL-stripped on decode) stay with pymavlink."""
    return "s" not in cls.unpacker.format


def _crc_function(dialect):  # noqa: ANN001, ANN202
    """CRC-16/MCRF4XX of bytes: fastcrc's function when pymavlink uses it, else
    pymavlink's own accumulator."""
    fn = getattr(dialect, "mcrf4xx", None)
    if fn is not None:
        return lambda data: fn(data, 0xFFFF)
    x25 = dialect.x25crc
    return lambda data: x25(data).crc


def _layouts(dialect, names: tuple[str, ...]) -> dict[int, _Layout]:  # noqa: ANN001
    out = {}
    for name in names:
        msgid = getattr(dialect, f"MAVLINK_MSG_ID_{name}", None)
        cls = dialect.mavlink_map.get(msgid)
        if cls is not None and _supported(cls):  # (common lacks ArduPilot's own)
            out[cls.id] = _Layout(dialect, cls)
    return out


class FastEncoder:
    """``pack(msg, mav)``: the frame ``msg.pack(mav)`` returns, for the hot messages;
    None (use pymavlink) for any other message or when ``mav`` signs. Unlike
    pymavlink it does not store the frame on ``msg`` (no caller reads it back)."""

    def __init__(self, dialect, names: tuple[str, ...] = HOT_MESSAGES) -> None:  # noqa: ANN001
        self._layouts = _layouts(dialect, names)
        self._crc = _crc_function(dialect)
        self.enabled = float(dialect.WIRE_PROTOCOL_VERSION) == 2.0

    def pack(self, msg, mav) -> bytes | None:  # noqa: ANN001 (pymavlink message, MAVLink)
        lay = self._layouts.get(msg._header.msgId) if self.enabled else None
        if lay is None or mav.signing.sign_outgoing or type(msg) is not lay.cls:
            return None
        values = lay.get(msg)
        if lay.flat:
            flat = values
        else:
            flat = []
            for v, n in zip(values, lay.array_lengths, strict=True):
                if n:
                    seg = v[:n]  # pymavlink's pack indexes v[0] .. v[n - 1]
                    if len(seg) != n:
                        raise IndexError(f"{lay.cls.msgname}: an array of {n} is shorter")
                    flat.extend(seg)
                else:
                    flat.append(v)
        try:
            payload = lay.unpacker.pack(*flat)
        except (struct.error, OverflowError):
            return None  # pymavlink raises its own error for it
        # MAVLink 2 strips trailing zeros, keeping at least one byte
        payload = payload.rstrip(b"\x00") or b"\x00"
        body = _HEADER.pack(len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                            *lay.header_tail) + payload  # fmt: skip
        return _MAGIC_V2 + body + _CRC.pack(self._crc(body + lay.extra))


class FastDecoder:
    """``decode(frame)``: the message ``mav.decode(bytearray(frame))`` returns, for an
    unsigned MAVLink 2 frame of a hot message with a good length and CRC; None (use
    pymavlink, which also raises its errors) for anything else."""

    def __init__(self, dialect, names: tuple[str, ...] = HOT_MESSAGES) -> None:  # noqa: ANN001
        self._layouts = _layouts(dialect, names)
        self._crc = _crc_function(dialect)

    def decode(self, frame: bytes):  # noqa: ANN201 (a pymavlink message or None)
        n = len(frame)
        if n < 12 or frame[0] != 0xFD or frame[2] != 0 or n != 12 + frame[1]:
            return None  # not an unsigned MAVLink 2 frame of its stated length
        lay = self._layouts.get(frame[7] | frame[8] << 8 | frame[9] << 16)
        if lay is None:
            return None
        crc = frame[n - 2] | frame[n - 1] << 8
        if crc != self._crc(frame[1 : n - 2] + lay.extra):
            return None
        payload = frame[10 : n - 2]
        if len(payload) < lay.size:
            payload += bytes(lay.size - len(payload))  # MAVLink 2 trailing-zero truncation
        t = lay.unpacker.unpack(payload[: lay.size])
        d = dict(lay.constant)
        for name, (start, length) in zip(lay.fieldnames, lay.slices, strict=True):
            d[name] = t[start] if length == 1 else list(t[start : start + length])
        msgbuf = bytearray(frame)
        d["_signed"] = False
        d["_link_id"] = None
        d["_msgbuf"] = msgbuf
        d["_payload"] = msgbuf[6 : n - 2]
        d["_crc"] = crc
        d["_header"] = lay.header_cls(lay.msgid, 0, frame[3], frame[1], frame[4], frame[5],
                                      frame[6])  # fmt: skip
        m = lay.cls.__new__(lay.cls)
        m.__dict__ = d
        return m
