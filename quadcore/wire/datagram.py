"""Whole MAVLink frames in a datagram, found from their headers (no decoding).

A UDP datagram from a MAVLink peer carries whole frames back to back. Splitting
it by the length byte of each header lets a codec hand each frame to
pymavlink's ``MAVLink.decode`` directly (about 7 us cheaper per message than
``parse_buffer``, which feeds the parser one byte at a time). Anything that
does not tile exactly into frames (garbage, a truncated frame) returns None
and goes to ``parse_buffer``, whose byte-wise resynchronisation is the
reference behaviour for bad input.
"""

from __future__ import annotations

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
