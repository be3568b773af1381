"""MAVLink 2 signing on offboard's side (its codec, with the shared verifier of
quadcore/wire/signing.py and offboard's allowlist), with plain pymavlink as the peer."""

from __future__ import annotations

import struct
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from offboard.link.codec import MavCodec
from quadcore.wire.signing import MAX_STREAMS, signing_timestamp

KEY = bytes(range(32))
WRONG = bytes(range(1, 33))
NOW = 1.8e9  # a fixed unix time (2027)


def peer(key: bytes | None, sysid: int = 1, t: float = NOW, link_id: int = 0) -> mavlink2.MAVLink:
    """A pymavlink endpoint (the vehicle); signs with ``key`` if given and
    rejects unsigned frames (no allow callback)."""
    m = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
    m.robust_parsing = True
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.timestamp = signing_timestamp(t)
        m.signing.link_id = link_id
    return m


def ours(t: float = NOW) -> MavCodec:
    return MavCodec(245, 191, KEY, t)


def parse(mav, frame: bytes) -> list:
    """What ``mav`` (offboard's codec, or a pymavlink peer) accepts of ``frame``."""
    if isinstance(mav, MavCodec):
        return mav.decode(frame)
    return [m for m in (mav.parse_buffer(frame) or []) if m.get_type() != "BAD_DATA"]


def heartbeat(mav) -> bytes:
    if isinstance(mav, MavCodec):
        return mav.encode(mav.mav.heartbeat_encode(2, 12, 129, 6 << 16, 4))
    return mav.heartbeat_encode(2, 12, 129, 6 << 16, 4).pack(mav)


def stats(o: MavCodec) -> dict:
    return o.statistics()["signing"]


def test_offboard_frames_verify_with_the_right_key_and_fail_with_a_wrong_one():
    o = ours()
    frame = o.encode(o.mav.hil_actuator_controls_encode(1, [0.5] * 16, 128, 0))
    assert frame[2] & mavlink2.MAVLINK_IFLAG_SIGNED  # incompat flag: signed
    good = peer(KEY)
    (m,) = parse(good, frame)
    assert m.get_type() == "HIL_ACTUATOR_CONTROLS" and m._signed
    assert good.signing.goodsig_count == 1
    bad = peer(WRONG)
    assert parse(bad, frame) == [] and bad.signing.badsig_count == 1
    # every message kind offboard sends is signed: commands, TIMESYNC, params
    for msg in (
        o.mav.command_long_encode(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0),
        o.mav.timesync_encode(0, 123),
        o.mav.param_request_read_encode(1, 1, b"MPC_THR_HOVER", -1),
        o.mav.set_attitude_target_encode(0, 1, 1, 0x80, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0.4),
    ):
        f = o.encode(msg)
        assert len(parse(peer(KEY), f)) == 1 and parse(peer(WRONG), f) == []


def test_signing_timestamps_start_at_the_wall_clock_and_increase():
    o = ours()
    ts = []
    for _ in range(3):
        f = heartbeat(o)
        lo, hi = struct.unpack("<IH", f[-12:-6])
        ts.append(lo + (hi << 32))
    assert ts[0] == signing_timestamp(NOW) and ts == sorted(set(ts))
    # a restarted offboard (later wall clock) continues above its old timestamps
    assert signing_timestamp(NOW + 1.0) > ts[-1]


def test_received_frames_good_wrong_key_unsigned_replayed_each_counted():
    o = ours()
    v = peer(KEY)
    f = heartbeat(v)
    assert [m.get_type() for m in parse(o, f)] == ["HEARTBEAT"]
    assert parse(o, f) == []  # the same frame again: replayed
    assert parse(o, heartbeat(peer(WRONG))) == []  # wrong key
    assert parse(o, heartbeat(peer(None))) == []  # unsigned MAVLink 2
    v1 = peer(None)
    assert parse(o, v1.heartbeat_encode(2, 12, 129, 0, 4).pack(v1, force_mavlink1=True)) == []
    # a recording of an earlier session (stream starts 2 min in the past): replayed
    assert parse(o, heartbeat(peer(KEY, sysid=7, t=NOW - 120.0))) == []
    assert stats(o) == {"signed_ok": 1, "bad_signature": 1, "replayed": 2,
                        "unsigned_rejected": 2, "unsigned_allowed": 0, "streams_full": 0,
                        "rejected": 5}  # fmt: skip
    # the genuine stream continues
    assert len(parse(o, heartbeat(v))) == 1


def test_unsigned_allowlist_is_radio_status_only_and_never_a_bad_signature():
    o = ours()
    radio = peer(None, sysid=51)
    f = radio.radio_status_encode(200, 180, 90, 20, 10, 0, 0).pack(radio)
    assert [m.get_type() for m in parse(o, f)] == ["RADIO_STATUS"]
    assert stats(o)["unsigned_allowed"] == 1
    # a RADIO_STATUS that claims a signature and fails it is dropped
    forged = peer(WRONG, sysid=51)
    assert parse(o, forged.radio_status_encode(1, 1, 1, 1, 1, 0, 0).pack(forged)) == []
    assert stats(o)["bad_signature"] == 1
    # HEARTBEAT is not on the list: an unsigned heartbeat cannot change offboard's view
    assert parse(o, heartbeat(peer(None))) == []


def _forge_huge_timestamp(frame: bytes) -> bytes:
    """The frame with its timestamp set to the maximum and a garbage signature."""
    b = bytearray(frame)
    b[-12:-6] = b"\xff" * 6
    b[-6:] = b"\x00" * 6
    return bytes(b)


def test_a_forged_frame_cannot_poison_the_replay_window():
    v = peer(KEY)
    first = heartbeat(v)
    forged = _forge_huge_timestamp(heartbeat(v))
    genuine_next = heartbeat(v)
    o = ours()
    assert len(parse(o, first)) == 1
    assert parse(o, forged) == [] and stats(o)["bad_signature"] == 1
    assert len(parse(o, genuine_next)) == 1  # still accepted
    # (plain pymavlink 2.4.50 stores the forged timestamp before checking the
    # signature, and would drop genuine_next as an old timestamp)


def test_wall_clock_of_the_test_machine_gives_a_valid_peer():
    # both sides on the real clock: a fresh vehicle stream is inside the window
    o = ours(time.time())
    assert len(parse(o, heartbeat(peer(KEY, t=time.time())))) == 1


def test_the_stream_table_is_bounded_as_on_the_vehicle():
    # each (link, sysid, compid) is a stream; a key holder cannot grow the table
    o = ours()
    for sysid in range(1, MAX_STREAMS + 1):
        assert len(parse(o, heartbeat(peer(KEY, sysid=sysid)))) == 1
    assert parse(o, heartbeat(peer(KEY, sysid=MAX_STREAMS + 1))) == []
    assert stats(o)["streams_full"] == 1 and stats(o)["signed_ok"] == MAX_STREAMS
    assert len(parse(o, heartbeat(peer(KEY, sysid=1)))) == 0  # known stream, same ts: replay
