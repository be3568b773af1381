"""Sans-I/O link pieces: codec robustness, impairment, and the server's replies."""

from __future__ import annotations

import dataclasses
import random

import pytest

from quadcore.config import ConfigError, load_config
from sim_bridge.cli import build_parser, load
from sim_bridge.config import DirectionImpairment, SimBridgeConfig
from sim_bridge.link.codec import Codec, mavlink
from sim_bridge.link.impairment import Impairment
from sim_bridge.link.server import VehicleServer
from sim_bridge.runner import build_vehicle

M = mavlink
CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)


def _client_frames(*msgs, sysid: int = 42, compid: int = 7) -> bytes:  # noqa: ANN002
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return b"".join(m.pack(mav) for m in msgs)


def test_codec_never_raises_and_counts():
    c = Codec()
    rng = random.Random(0)
    for _ in range(2000):
        c.decode(bytes(rng.randrange(256) for _ in range(rng.randrange(0, 100))))
    good = _client_frames(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    assert len(c.decode(good)) == 1
    assert c.decode(good[:-1]) == [] and c.decode(good) != []  # partial tail dropped
    assert c.stats.rx_bad > 0


def test_impairment_seeded_ordered_and_lossy():
    spec = DirectionImpairment(latency_s=0.01, jitter_s=0.005, loss_prob=0.2)
    a = Impairment(spec, random.Random(5))
    b = Impairment(spec, random.Random(5))
    for i in range(1000):
        a.push(i * 0.001, i)
        b.push(i * 0.001, i)
    out_a = a.pop_due(10.0)
    assert out_a == b.pop_due(10.0) and out_a == sorted(out_a)
    assert 150 <= a.lost <= 250
    c = Impairment(spec, random.Random(1))
    c.push(0.0, "x")
    assert c.pop_due(0.0099) == [] or c.lost == 1


def test_server_ack_addressing_unknown_and_foreign():
    v = build_vehicle(CFG)
    srv = VehicleServer(v, CFG)
    codec = Codec()
    frames = _client_frames(
        M.MAVLink_command_long_message(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),  # other system
        M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
    )
    for m in codec.decode(frames):
        srv.handle(m, 0.0)
    acks = [m for m in srv.outbox if m.get_type() == "COMMAND_ACK"]
    assert [(a.command, a.result) for a in acks] == [(31000, 3), (400, 0)]
    assert all((a.target_system, a.target_component) == (42, 7) for a in acks)
    assert srv.stats.ignored_other_target == 1
    hbs = [m for m in srv.outbox if m.get_type() == "HEARTBEAT"]
    assert hbs and hbs[-1].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED  # shown at once


def test_all_sim_bridge_configs_load_and_cli_overrides_validate():
    import glob

    for path in glob.glob("configs/sim_bridge/*.yaml"):
        load_config(path, SimBridgeConfig)
    cfg = load(build_parser().parse_args(["--udp", "15000", "--lockstep", "--latency-s", "0.02"]))
    assert cfg.link.api_port == 15000 and cfg.lockstep.enabled
    assert cfg.impairment.uplink.latency_s == cfg.impairment.downlink.latency_s == 0.02
    try:
        load(build_parser().parse_args(["--loss-prob", "1.5"]))
    except ConfigError as exc:
        assert "impairment.uplink.loss_prob" in str(exc)
    else:
        raise AssertionError("out-of-range override accepted")


def test_state_noise_is_seeded_and_only_on_the_published_state():
    import dataclasses

    from sim_bridge.link.server import StateNoise

    noise = dataclasses.replace(CFG.noise, enabled=True)
    v = build_vehicle(CFG)
    truth = v.snapshot()
    a = StateNoise(noise).apply(truth)
    b = StateNoise(noise).apply(truth)
    assert a == b  # same seed, same noise
    assert a.pos_ned_m != truth.pos_ned_m and a.omega_frd_rad_s != truth.omega_frd_rad_s
    assert abs(sum(q * q for q in a.q_ned_frd) - 1.0) < 1e-12
    assert max(abs(x - y) for x, y in zip(a.pos_ned_m, truth.pos_ned_m, strict=True)) < 0.1
    assert v.snapshot() == truth  # the vehicle's own state is untouched
    off = StateNoise(CFG.noise)  # default config: disabled
    assert off.apply(truth) is truth


@pytest.mark.parametrize(
    ("persona", "extra"),
    [
        ("px4", ()),
        (
            "ardupilot",
            ("HEARTBEAT", "SET_MODE", "REQUEST_DATA_STREAM", "SETUP_SIGNING", "NAMED_VALUE_FLOAT"),
        ),
    ],
)
def test_fast_drop_ids_match_the_handled_message_types(persona, extra):
    from sim_bridge.link.server import SHARED_HANDLED_IDS
    from sim_bridge.personas import make_persona

    cfg = dataclasses.replace(CFG, persona=persona)
    server = VehicleServer(build_vehicle(cfg), cfg)
    p = make_persona(persona, server)
    ids = {getattr(mavlink, f"MAVLINK_MSG_ID_{t}") for t in p.setpoint_types}
    assert ids == p.setpoint_ids
    names = ("COMMAND_LONG", "COMMAND_INT", "TIMESYNC", "PING", "PARAM_REQUEST_LIST",
             "PARAM_REQUEST_READ", "PARAM_SET", "FILE_TRANSFER_PROTOCOL")  # fmt: skip
    assert SHARED_HANDLED_IDS == {getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in names}
    extra_ids = {getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in extra}
    assert server.handled_ids == SHARED_HANDLED_IDS | ids | extra_ids


def _frame(msg, sysid: int = 66, key: bytes | None = None) -> bytes:  # noqa: ANN001
    mav = mavlink.MAVLink(None, sysid, 1)
    if key is not None:
        mav.signing.secret_key, mav.signing.sign_outgoing = key, True
        mav.signing.timestamp = int((1.7e9 - 1420070400) * 100_000)
    return bytes(msg.pack(mav))


def test_codec_fast_path_drops_only_checked_frames_the_caller_would_ignore():
    sp = M.MAVLink_set_attitude_target_message(0, 1, 1, 0x07, [1, 0, 0, 0], 0, 0, 0, 0.5)
    cmd = M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    c = Codec()
    drop = lambda msgid, sysid, compid: msgid == 82 and sysid == 66  # noqa: E731
    assert c.decode(_frame(sp), drop) == [] and c.fast_dropped[0][1:] == (82, 66, 1)
    assert c.stats.rx_fast_dropped == 1 and c.stats.rx_messages == 1
    bad = bytearray(_frame(sp))
    bad[12] ^= 0x40  # payload bit: CRC no longer matches
    assert c.decode(bytes(bad), drop) == [] and c.fast_dropped == []
    assert c.stats.rx_bad == 1
    (m,) = c.decode(_frame(sp, sysid=255), drop)  # not dropped: parsed normally
    assert m.get_type() == "SET_ATTITUDE_TARGET" and c.fast_dropped == []
    (m,) = c.decode(_frame(cmd), drop)
    assert m.get_type() == "COMMAND_LONG"
    two = _frame(sp) + _frame(cmd) + _frame(sp, sysid=255)  # judged frame by frame
    assert [m.get_type() for m in c.decode(two, drop)] == ["COMMAND_LONG", "SET_ATTITUDE_TARGET"]
    assert len(c.fast_dropped) == 1 and c.stats.rx_fast_dropped == 2


def test_codec_fast_path_respects_signing():
    key = bytes(range(32))
    sp = M.MAVLink_set_attitude_target_message(0, 1, 1, 0x07, [1, 0, 0, 0], 0, 0, 0, 0.5)
    c = Codec(signing_key=key, unix_time_s=1.7e9)
    always = lambda *_: True  # noqa: E731
    assert c.decode(_frame(sp), always) == [] and c.fast_dropped == []  # unsigned
    assert c.signing.stats.unsigned_rejected == 1
    assert c.decode(_frame(sp, key=bytes(32)), always) == [] and c.fast_dropped == []
    assert c.signing.stats.bad_signature == 1
    assert c.decode(_frame(sp, key=key), always) == [] and len(c.fast_dropped) == 1
    assert c.signing.stats.signed_ok == 1


def test_outage_windows_in_vehicle_time():
    spec = DirectionImpairment(0.0, 0.0, 0.0, outages=())
    assert not Impairment(spec, random.Random(1)).in_outage(1.0)
    args = ["--uplink-outage", "1.0:0.5", "--uplink-outage", "3:1", "--downlink-outage", "2:2"]
    cfg = load(build_parser().parse_args(args))
    up = Impairment(cfg.impairment.uplink, random.Random(1))
    assert [up.in_outage(t) for t in (0.99, 1.0, 1.49, 1.5, 3.5, 4.0)] == [
        False, True, True, False, True, False,
    ]  # fmt: skip
    assert Impairment(cfg.impairment.downlink, random.Random(1)).in_outage(3.9)


def test_codec_signing_verdict_once_per_frame_on_both_paths():
    key = bytes(range(32))
    cmd = M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    c = Codec(signing_key=key, unix_time_s=1.7e9)
    (m,) = c.decode(_frame(cmd, key=key))  # a whole frame: judged from its header
    assert m.get_type() == "COMMAND_LONG"
    both = _frame(cmd, sysid=70, key=key) + _frame(cmd, sysid=71, key=key)
    assert len(c.decode(both)) == 2
    garbage_then_frame = b"\x00\x01" + _frame(cmd, sysid=72, key=key)
    assert len(c.decode(garbage_then_frame)) == 1  # byte-wise parser: judged after parsing
    assert c.signing.stats.as_dict()["signed_ok"] == 4
    assert c.signing.stats.replayed == 0
    assert c.decode(_frame(cmd)) == [] and c.signing.stats.unsigned_rejected == 1


def test_answer_rate_limit_per_source_and_total():
    from quadcore.wire.datagram import frame_msgid
    from sim_bridge.link.transport import AnswerRateLimit

    lim = AnswerRateLimit(per_source_hz=10, total_hz=15)
    a = sum(lim.allow("a", 0.0) for _ in range(30))
    assert a == 10  # a one-second bucket
    assert sum(lim.allow("b", 0.0) for _ in range(30)) == 5  # the total is spent
    assert lim.limited == 45
    assert lim.allow("a", 0.5)  # refilled by half a second at 10/s
    assert sum(lim.allow("a", 0.5) for _ in range(10)) == 4
    cmd = M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    assert frame_msgid(_frame(cmd)) == 76 and frame_msgid(b"") is None
