"""The one datagram decode pipeline (quadcore/wire/datagram.py), on hand-made datagrams.

Both codecs and the lockstep client use it; these check the pipeline itself: what it
accepts, what it counts as what, and that no datagram can leave parser state behind.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega

from quadcore.wire.datagram import DatagramDecoder, frame_msgid, frame_source, split_frames

M = ardupilotmega

HB = M.MAVLink_heartbeat_message(2, 12, 129, 0, 4, 3)
CMD = M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)


def frame(msg, sysid: int = 1, v1: bool = False) -> bytes:  # noqa: ANN001
    return bytes(msg.pack(M.MAVLink(None, sysid, 1), force_mavlink1=v1))


def decoder(**kw) -> DatagramDecoder:  # noqa: ANN003
    return DatagramDecoder(M, M.MAVLink(None, 245, 191), **kw)


def test_whole_frames_are_split_by_their_headers():
    a, b = frame(HB), frame(CMD, v1=True)
    assert split_frames(a + b) == [a, b]
    assert split_frames(a[:-1]) is None and split_frames(b"\x00" + a) is None


def test_every_kind_of_input_is_counted_and_nothing_raises():
    d = decoder()
    assert [m.get_type() for m in d.decode(frame(HB) + frame(CMD))] == ["HEARTBEAT", "COMMAND_LONG"]
    assert [m.get_type() for m in d.decode(frame(HB, v1=True))] == ["HEARTBEAT"]
    bad = bytearray(frame(HB))
    bad[-1] ^= 0xFF  # CRC
    assert d.decode(bytes(bad)) == []
    unknown = bytearray(frame(HB))
    unknown[7:10] = (60000).to_bytes(3, "little")  # an id the dialect lacks
    assert d.decode(bytes(unknown)) == []
    for junk in (b"", b"\xfd", b"\x00" * 300, bytes(range(256)) * 3):
        assert d.decode(junk) == []
    s = d.stats
    assert (s.messages, s.mavlink1, s.unknown_ids) == (3, 1, 1) and s.bad_frames >= 1


def test_a_truncated_frame_never_swallows_the_next_datagram():
    d = decoder()
    hb = frame(HB)
    assert d.decode(b"\x00" + hb[: len(hb) // 2]) == []  # garbage: the byte-wise parser
    assert [m.get_type() for m in d.decode(hb)] == ["HEARTBEAT"]


def test_the_drop_rule_skips_frames_unparsed_checked_or_not():
    drop = lambda msgid, sysid, _c: msgid == 76 and sysid == 66  # noqa: E731
    d = decoder()
    assert [m.get_type() for m in d.decode(frame(CMD, 66) + frame(HB, 66), drop)] == ["HEARTBEAT"]
    assert [x[1:] for x in d.dropped] == [(76, 66, 1)] and d.stats.fast_dropped == 1
    bad = bytearray(frame(CMD, 66))
    bad[12] ^= 0x40
    assert d.decode(bytes(bad), drop) == [] and d.dropped == [] and d.stats.bad_frames == 1
    # a client that does not count what it skips checks no CRC for it
    quiet = decoder(check_dropped=False)
    assert quiet.decode(bytes(bad), drop) == [] and quiet.stats.bad_frames == 0
    assert quiet.stats.fast_dropped == 0


def test_the_header_tells_the_source_and_the_message_id():
    hb, v1 = frame(HB, sysid=255), frame(CMD, sysid=7, v1=True)
    assert frame_source(hb) == (255, 1) and frame_msgid(hb) == 0
    assert frame_source(v1) == (7, 1) and frame_msgid(v1) == 76
    assert frame_source(b"\x00") is None and frame_msgid(b"\xfd\x00") is None
