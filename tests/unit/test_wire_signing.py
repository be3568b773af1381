"""The signature verifier both processes use (quadcore/wire/signing.py) on hand-made frames,
with the vehicle's allowlist (HEARTBEAT and RADIO_STATUS unsigned)."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

M = mavlink

from quadcore.wire.signing import (  # noqa: E402
    NEW_STREAM_WINDOW,
    SigningVerifier,
    signing_timestamp,
)

KEY, OTHER = bytes(range(32)), bytes(range(1, 33))
NOW = 1.8e9


def _policy(**kw) -> SigningVerifier:  # noqa: ANN003
    return SigningVerifier(KEY, M.MAVLink(None, 1, 1).signing, NOW, {0, 109}, **kw)


def _signed(key: bytes, ts: int, msg=None, sysid=255, link_id=3) -> tuple:  # noqa: ANN001
    mav = M.MAVLink(None, sysid, 190)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.link_id, mav.signing.timestamp = link_id, ts
    msg = msg or M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    return msg.pack(mav), msg.get_msgId(), sysid, 190


def test_verdicts_in_order_and_counted():
    p = _policy()
    ts = signing_timestamp(NOW)
    assert p.verdict(*_signed(KEY, ts)) == "signed_ok"
    assert p.verdict(*_signed(KEY, ts)) == "replayed"  # same timestamp again
    assert p.verdict(*_signed(KEY, ts - 5)) == "replayed"
    assert p.verdict(*_signed(KEY, ts + 1)) == "signed_ok"
    assert p.verdict(*_signed(OTHER, ts + 10)) == "bad_signature"
    unsigned = M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    frame = unsigned.pack(M.MAVLink(None, 255, 190))
    assert p.verdict(frame, unsigned.get_msgId(), 255, 190) == "unsigned_rejected"
    hb = M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    assert p.verdict(hb.pack(M.MAVLink(None, 255, 190)), 0, 255, 190) == "unsigned_allowed"
    # a signed frame that fails is never let through by the allowlist
    assert p.verdict(*_signed(OTHER, ts + 20, hb)) == "bad_signature"
    tampered = bytearray(_signed(KEY, ts + 30)[0])
    tampered[12] ^= 1  # a payload byte
    assert p.verdict(bytes(tampered), 76, 255, 190) == "bad_signature"
    assert p.stats.as_dict() == {
        "signed_ok": 2, "unsigned_allowed": 1, "unsigned_rejected": 1, "bad_signature": 3,
        "replayed": 2, "streams_full": 0, "rejected": 6,
    }  # fmt: skip


def test_forged_huge_timestamp_does_not_lock_out_the_genuine_stream():
    p = _policy()
    ts = signing_timestamp(NOW)
    assert p.verdict(*_signed(OTHER, 2**47)) == "bad_signature"
    assert p.verdict(*_signed(KEY, ts)) == "signed_ok"
    assert p.tx.timestamp == ts  # our own clock not dragged forward either


def test_streams_are_per_link_sysid_compid_and_new_ones_must_be_recent():
    p = _policy(max_streams=2)
    ts = signing_timestamp(NOW)
    assert p.verdict(*_signed(KEY, ts, link_id=1)) == "signed_ok"
    assert p.verdict(*_signed(KEY, ts, link_id=2)) == "signed_ok"  # another stream
    assert p.verdict(*_signed(KEY, ts, sysid=9)) == "streams_full"
    q = _policy()
    assert q.verdict(*_signed(KEY, ts - NEW_STREAM_WINDOW - 1)) == "replayed"  # old recording
    assert q.verdict(*_signed(KEY, ts - NEW_STREAM_WINDOW + 100)) == "signed_ok"


def test_own_timestamp_follows_wall_clock_and_received_streams():
    p = _policy()
    t0 = p.tx.timestamp
    p.advance_clock(NOW + 1.0)
    assert p.tx.timestamp == t0 + 100_000
    p.advance_clock(NOW)  # never backwards
    assert p.tx.timestamp == t0 + 100_000
    assert p.verdict(*_signed(KEY, t0 + 500_000)) == "signed_ok"
    assert p.tx.timestamp == t0 + 500_000
