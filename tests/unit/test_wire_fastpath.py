"""The hot-message fast paths (quadcore/wire/fastpath.py) against pymavlink, the reference.

For every hot message class, hypothesis draws field values over each wire type's
whole range (floats: any float32 incl. NaN, infinities, -0.0; integers: every bit
pattern), header values and sequence numbers: the fast frame must be the very bytes
of ``msg.pack(mav)``, and the fast decode of any frame (good, truncated, corrupted in
any byte) must be None or an object with exactly the attributes of pymavlink's decode.
"""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega, common

from quadcore.wire.fastpath import HOT_MESSAGES, FastDecoder, FastEncoder

M = ardupilotmega

CLASSES = [M.mavlink_map[getattr(M, f"MAVLINK_MSG_ID_{n}")] for n in HOT_MESSAGES]
ENC, DEC = FastEncoder(M), FastDecoder(M)

_INT_RANGES = {"B": (0, 2**8 - 1), "b": (-(2**7), 2**7 - 1), "H": (0, 2**16 - 1),
               "h": (-(2**15), 2**15 - 1), "I": (0, 2**32 - 1), "i": (-(2**31), 2**31 - 1),
               "Q": (0, 2**64 - 1), "q": (-(2**63), 2**63 - 1)}  # fmt: skip


def _wire_types(cls) -> list[str]:  # noqa: ANN001
    """The struct code of each wire-ordered field (arrays: their element's)."""
    return [c for c in cls.unpacker.format[1:] if not c.isdigit()]


def _value(code: str) -> st.SearchStrategy:
    if code == "f":
        return st.floats(width=32, allow_nan=True, allow_infinity=True)
    if code == "d":
        return st.floats(allow_nan=True, allow_infinity=True)
    lo, hi = _INT_RANGES[code]
    return st.integers(lo, hi)


@st.composite
def messages(draw, cls):  # noqa: ANN001, ANN201
    """An instance of ``cls`` with every field drawn from its wire type."""
    by_name = {}
    for name, code, n in zip(cls.ordered_fieldnames, _wire_types(cls), cls.array_lengths,
                             strict=True):  # fmt: skip
        v = _value(code)
        by_name[name] = draw(st.lists(v, min_size=n, max_size=n)) if n else draw(v)
    return cls(*(by_name[f] for f in cls.fieldnames))


def _mav(draw) -> M.MAVLink:  # noqa: ANN001
    mav = M.MAVLink(
        None, srcSystem=draw(st.integers(0, 255)), srcComponent=draw(st.integers(0, 255))
    )
    mav.seq = draw(st.integers(0, 255))
    return mav


def _same(a, b) -> bool:  # noqa: ANN001
    """Equal, floats bit for bit (NaN, -0.0), lists element-wise, headers by attributes."""
    if isinstance(a, float) and isinstance(b, float):
        return struct.pack("<d", a) == struct.pack("<d", b) or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, M.MAVLink_header):
        return type(b) is M.MAVLink_header and vars(a) == vars(b)
    return type(a) is type(b) and a == b


def _assert_same_message(fast, ref) -> None:  # noqa: ANN001
    assert type(fast) is type(ref)
    fa, ra = vars(fast), vars(ref)
    assert fa.keys() == ra.keys()
    for k in ra:
        assert _same(fa[k], ra[k]), k


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.msgname)
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_fast_frame_is_pymavlinks_frame_byte_for_byte(cls, data):  # noqa: ANN001
    msg = data.draw(messages(cls))
    mav = _mav(data.draw)
    fast = ENC.pack(msg, mav)
    assert fast is not None
    assert fast == msg.pack(mav)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.msgname)
@settings(max_examples=25, deadline=None)
@given(data=st.data())
def test_fast_decode_is_pymavlinks_decode(cls, data):  # noqa: ANN001
    frame = bytes(data.draw(messages(cls)).pack(_mav(data.draw)))
    kind = data.draw(st.sampled_from(["good", "flip", "truncate"]))
    if kind == "flip":  # any byte, any bit
        i = data.draw(st.integers(0, len(frame) - 1))
        frame = frame[:i] + bytes([frame[i] ^ (1 << data.draw(st.integers(0, 7)))]) + frame[i + 1 :]
    elif kind == "truncate":
        frame = frame[: data.draw(st.integers(0, len(frame) - 1))]
    fast = DEC.decode(frame)
    try:
        ref = M.MAVLink(None, 1, 1).decode(bytearray(frame))
    except Exception:  # pymavlink refuses it: so must the fast path
        assert fast is None
        return
    if kind == "good":
        assert fast is not None  # a good frame of a hot message takes the fast path
    if fast is not None:
        _assert_same_message(fast, ref)


def test_what_the_fast_paths_leave_to_pymavlink():
    """Signing, MAVLink 1, char fields and out-of-range numbers are pymavlink's."""
    msg = M.MAVLink_timesync_message(1, 2)
    mav = M.MAVLink(None, 1, 1)
    mav.signing.sign_outgoing = True
    assert ENC.pack(msg, mav) is None
    plain = M.MAVLink(None, 1, 1)
    assert DEC.decode(bytes(msg.pack(plain, force_mavlink1=True))) is None
    nvf = M.MAVLink_named_value_float_message(0, b"LOCKSTEP", 1.0)
    assert ENC.pack(nvf, plain) is None and DEC.decode(bytes(nvf.pack(plain))) is None
    bad = M.MAVLink_heartbeat_message(300, 0, 0, 0, 0, 3)  # type: uint8
    assert ENC.pack(bad, plain) is None
    with pytest.raises(struct.error):
        bad.pack(plain)


def test_a_dialect_without_some_hot_messages_gets_the_others():
    """common lacks ESC_TELEMETRY_1_TO_4 (ArduPilot's): the rest still take the fast path."""
    msg = common.MAVLink_timesync_message(5, 6)
    mav = common.MAVLink(None, 1, 1)
    assert FastEncoder(common).pack(msg, mav) == msg.pack(mav)
    assert FastDecoder(common).decode(bytes(msg.pack(mav))).ts1 == 6
