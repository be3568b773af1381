"""What a GCS (MAVProxy) found, sans sockets: sequence numbers per link, a stream
table per link, FTP answers, takeoff altitude clamping, STATUSTEXT chunks, the
capability bits and VFR_HUD."""

from __future__ import annotations

import copy
import math
import struct

from offboard.link.codec import MavCodec
from quadcore.config import field_range, load_config
from sim_bridge.config import FcSpec, SimBridgeConfig
from sim_bridge.link import ftp
from sim_bridge.link.codec import Codec, mavlink
from sim_bridge.link.server import VehicleServer
from sim_bridge.link.telemetry import NORMAL_MODE_HZ
from sim_bridge.runner import build_vehicle

M = mavlink
CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)
API = (CFG.link.peer_address, CFG.link.api_port)
GCS = (CFG.link.peer_address, CFG.link.gcs_port)
NAN = math.nan


def _seq(frame: bytes) -> int:
    assert frame[0] == 0xFD  # MAVLink 2: the sequence number is byte 4
    return frame[4]


def _from_client(*msgs, sysid: int = 255, compid: int = 190):  # noqa: ANN002, ANN202
    """Messages as the vehicle decodes them from a client's frames."""
    mav = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return Codec().decode(b"".join(m.pack(mav) for m in msgs))


def _server() -> VehicleServer:
    return VehicleServer(build_vehicle(CFG), CFG)


def test_sequence_advances_per_frame_per_link_and_wraps_at_256():
    c = Codec()
    hb = M.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3)
    api = [_seq(c.encode(hb, API)) for _ in range(300)]
    assert api == [i % 256 for i in range(300)]
    gcs = [_seq(c.encode(hb, GCS)) for _ in range(3)]
    assert gcs == [0, 1, 2]  # a link of its own: its receiver sees no gap
    assert _seq(c.encode(hb, API)) == 300 % 256
    # and a receiver's loss count (pymavlink's, as MAVProxy's) stays 0
    rx = M.MAVLink(None)
    rx.robust_parsing = True
    loss = 0
    last = None
    for _ in range(600):
        m = rx.decode(bytearray(c.encode(hb, GCS)))
        s = m.get_seq()
        if last is not None:
            loss += (s - (last + 1)) % 256
        last = s
    assert loss == 0


def test_a_frame_that_cannot_be_packed_uses_no_sequence_number():
    c = Codec()
    assert _seq(c.encode(M.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3))) == 0
    assert c.encode(M.MAVLink_heartbeat_message(2, 12, 1, 2**40, 3, 3)) is None
    assert _seq(c.encode(M.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3))) == 1
    assert c.stats.tx_encode_errors == 1


def test_offboard_codec_sequence_advances_and_wraps():
    c = MavCodec(255, 190)
    msg = c.mav.heartbeat_encode(6, 8, 0, 0, 0)
    assert [c.encode(msg)[4] for _ in range(260)] == [i % 256 for i in range(260)]


def _rates(srv: VehicleServer, addr, seconds: float = 2.0) -> dict[int, float]:  # noqa: ANN001
    sched = copy.deepcopy(srv.link(addr))  # the link's intervals, counted from t = 0
    sched.restart(0.0)
    n: dict[int, int] = {}
    for k in range(round(seconds * 1000)):
        for m in sched.due(k / 1000):
            n[m] = n.get(m, 0) + 1
    return {m: c / seconds for m, c in n.items()}


def test_api_link_onboard_defaults_gcs_link_normal_mode_defaults():
    srv = _server()
    api, gcs = _rates(srv, API), _rates(srv, GCS)
    assert api[M.MAVLINK_MSG_ID_ATTITUDE] == 100 and api[M.MAVLINK_MSG_ID_ODOMETRY] >= 30
    assert gcs[M.MAVLINK_MSG_ID_ATTITUDE] == 15  # PX4 normal mode
    assert gcs[M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT] == 5
    assert gcs[M.MAVLINK_MSG_ID_LOCAL_POSITION_NED] == 1
    assert gcs[M.MAVLINK_MSG_ID_VFR_HUD] == 4 and api[M.MAVLINK_MSG_ID_VFR_HUD] == 10
    for off in (M.MAVLINK_MSG_ID_ODOMETRY, M.MAVLINK_MSG_ID_HIGHRES_IMU):
        assert off not in gcs and NORMAL_MODE_HZ[off] == 0
    assert 30 <= sum(gcs.values()) <= 40  # ~35 msg/s on the GCS link


def _command(srv: VehicleServer, addr, command: int, *p: float, src=(255, 190)):  # noqa: ANN001, ANN202
    params = list(p) + [0.0] * (7 - len(p))
    srv.outbox.clear()
    for m in _from_client(M.MAVLink_command_long_message(1, 1, command, 0, *params), sysid=src[0],
                          compid=src[1]):  # fmt: skip
        srv.handle(m, 0.0, addr)
    acks = [m for m in srv.outbox if m.get_type() == "COMMAND_ACK"]
    return acks[-1].result


def test_set_message_interval_acts_on_the_requesters_link_even_while_offboard_is_owned():
    srv = _server()
    att, lpn = M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
    # offboard on the API link turns ATTITUDE off there ...
    assert _command(srv, API, 511, att, -1) == M.MAV_RESULT_ACCEPTED
    assert att not in _rates(srv, API) and _rates(srv, GCS)[att] == 15  # ... GCS keeps it
    # the API client owns OFFBOARD (started in it: the first setpoint claims it)
    srv.vehicle.commander.mode = srv.vehicle.commander.mode.OFFBOARD
    for m in _from_client(M.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0,
                                                                0, 0.4)):  # fmt: skip
        assert srv.handle(m, 0.0, API) is not None
    assert srv.ownership.owner == (255, 190)
    # the GCS (another source) raises LOCAL_POSITION_NED on its own link: accepted
    assert _command(srv, GCS, 511, lpn, 100_000, src=(250, 190)) == M.MAV_RESULT_ACCEPTED
    assert _rates(srv, GCS)[lpn] == 10 and _rates(srv, API)[lpn] == 30
    # ... but not on the owner's link
    assert _command(srv, API, 511, lpn, 100_000, src=(250, 190)) == M.MAV_RESULT_DENIED
    # GET_MESSAGE_INTERVAL answers for the requester's link
    srv.outbox.clear()
    _command(srv, GCS, 510, lpn)
    mi = [m for m in srv.outbox if m.get_type() == "MESSAGE_INTERVAL"]
    assert mi[0].interval_us == 100_000


def test_telemetry_goes_per_link_and_builds_a_message_once():
    srv = _server()
    srv.telemetry(0.0, [API, GCS])
    out = srv.take_streams()
    by_link = {a: [m.get_type() for m, d in out if d == a] for a in (API, GCS)}
    assert "ODOMETRY" in by_link[API] and "ODOMETRY" not in by_link[GCS]
    att = [m for m, _ in out if m.get_type() == "ATTITUDE"]
    assert len(att) == 2 and att[0] is att[1]
    srv.telemetry(0.004, [API, GCS], force=(M.MAVLINK_MSG_ID_ODOMETRY,))
    forced = [d for m, d in srv.take_streams() if m.get_type() == "ODOMETRY"]
    assert forced == [API]  # the lockstep handshake: onboard links only


def _ftp(op: int, size: int = 0, seq: int = 7, data: bytes = b"") -> list[int]:
    hdr = struct.pack("<HBBBBBBI", seq, 129, op, size, 0, 0, 0, 0)
    return list((hdr + data).ljust(251, b"\x00"))


def _ftp_reply(srv: VehicleServer, payload: list[int], src=(255, 190)):  # noqa: ANN001, ANN202
    srv.outbox.clear()
    for m in _from_client(M.MAVLink_file_transfer_protocol_message(0, 1, 1, payload),
                          sysid=src[0], compid=src[1]):  # fmt: skip
        srv.handle(m, 0.0, GCS)
    (r,) = [m for m in srv.outbox if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
    assert (r.target_system, r.target_component) == src
    b = bytes(r.payload)
    seq, session, opcode, size, req, _burst, _pad, _ofs = struct.unpack_from("<HBBBBBBI", b)
    return seq, session, opcode, req, list(b[12 : 12 + size])


def test_ftp_naks_as_px4_with_no_such_file():
    srv = _server()
    name = b"@PARAM/param.pck?withdefaults=1"
    seq, session, opcode, req, data = _ftp_reply(srv, _ftp(ftp.OP_OPEN_RO, len(name), 7, name))
    assert (seq, session, opcode, req, data) == (8, 129, ftp.RSP_NAK, ftp.OP_OPEN_RO, [10])
    assert _ftp_reply(srv, _ftp(ftp.OP_BURST_READ, 239, 8))[2:] == (129, 15, [4])
    assert _ftp_reply(srv, _ftp(ftp.OP_CREATE, 3, 9, b"a/b"))[2:] == (129, 6, [2, 30])
    assert _ftp_reply(srv, _ftp(ftp.OP_RESET, 0, 10))[2:] == (128, 2, [])
    assert _ftp_reply(srv, _ftp(99, 0, 11))[2:] == (129, 99, [7])
    # a repeated request (its reply lost) gets the same reply again
    assert _ftp_reply(srv, _ftp(99, 0, 11))[0] == 12
    # too short to be a request: no answer, no error
    assert ftp.FtpServer().reply(b"\x00" * 5, (1, 1)) is None


def _texts(srv: VehicleServer) -> list:
    return [m for m in srv.outbox if m.get_type() == "STATUSTEXT"]


def test_statustext_chunks_longer_texts():
    srv = _server()
    srv.outbox.clear()
    srv._text(6, "short")
    (t,) = _texts(srv)
    assert (t.id, t.chunk_seq, t.text) == (0, 0, "short")
    for length, chunks in ((120, 3), (100, 3), (51, 2)):
        srv.outbox.clear()
        text = "".join(chr(65 + i % 26) for i in range(length))
        srv._text(4, text)
        got = _texts(srv)
        assert len(got) == chunks and len({m.id for m in got}) == 1 and got[0].id != 0
        assert [m.chunk_seq for m in got] == list(range(chunks))
        assert "".join(m.text for m in got) == text  # the empty last chunk ends 100


def _takeoff(srv: VehicleServer, p7: float) -> tuple[int, list[tuple[int, str]]]:
    result = _command(srv, API, 22, NAN, NAN, NAN, NAN, NAN, NAN, p7)
    return result, [(m.severity, m.text) for m in _texts(srv)]


def test_takeoff_altitude_is_amsl_and_raised_to_the_minimum_as_px4():
    srv = _server()
    assert _command(srv, API, 400, 1) == M.MAV_RESULT_ACCEPTED
    home = CFG.fc.home_alt_m
    c = srv.vehicle.commander
    # MAVProxy's "takeoff 5": 5 m AMSL, far below home: raised, critical
    result, texts = _takeoff(srv, 5.0)
    assert result == M.MAV_RESULT_ACCEPTED
    assert texts == [(2, "Using minimum takeoff altitude: 2.50 m")]
    assert c.takeoff_z_ned_m == -2.5
    # within 0.1 m below the minimum: raised silently
    assert _takeoff(srv, home + 2.45) == (M.MAV_RESULT_ACCEPTED, [])
    # NaN: the minimum, with an info text
    assert _takeoff(srv, NAN) == (0, [(6, "Using minimum takeoff altitude: 2.50 m")])
    assert _takeoff(srv, home + 7.0)[0] == M.MAV_RESULT_ACCEPTED and c.takeoff_z_ned_m == -7.0
    assert _takeoff(srv, home + 150.0)[0] == M.MAV_RESULT_DENIED


def test_capabilities_name_the_bytewise_parameter_encoding_and_ftp():
    caps = _server().builder.autopilot_version().capabilities
    assert caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not caps & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert caps & M.MAV_PROTOCOL_CAPABILITY_FTP and caps & M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    # the encoding it names is the one its PARAM_VALUE uses: INT32 as the int's bytes
    srv = _server()
    srv.outbox.clear()
    for m in _from_client(M.MAVLink_param_request_read_message(1, 1, b"COM_OBL_RC_ACT", -1)):
        srv.handle(m, 0.0, API)
    (pv,) = [m for m in srv.outbox if m.get_type() == "PARAM_VALUE"]
    assert pv.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 5


def test_vfr_hud_as_px4_sends_it():
    srv = _server()
    s = srv.snapshot()
    st = srv.status()
    hud = srv.builder.stream(M.MAVLINK_MSG_ID_VFR_HUD, s, st)
    assert hud.airspeed == 0.0 and hud.throttle == 0  # disarmed
    assert hud.alt == CFG.fc.home_alt_m - s.pos_ned_m[2]
    assert hud.heading == int(math.degrees(0.5 * math.pi))  # hover.yaml: yaw east
    assert _command(srv, API, 400, 1) == M.MAV_RESULT_ACCEPTED
    srv.vehicle.step()
    st = srv.status()
    assert 0.0 <= st.thrust_norm <= 1.0
    assert srv.builder.stream(M.MAVLINK_MSG_ID_VFR_HUD, s, st).throttle == int(100 * st.thrust_norm)


def test_parameter_and_takeoff_limits_are_the_config_ranges():
    # each range is declared once (sim_bridge/config.py FcSpec); the parameter table
    # and the takeoff check read it, so a value the config accepts the parameter does
    srv = _server()
    for name, attr in (("COM_OF_LOSS_T", "offboard_loss_timeout_s"),
                       ("COM_DISARM_PRFLT", "disarm_preflight_s"),
                       ("MIS_TAKEOFF_ALT", "takeoff_altitude_m"),
                       ("MPC_LAND_SPEED", "land_speed_m_s")):  # fmt: skip
        lo, hi = field_range(FcSpec, attr)
        assert srv.params.set(name, hi)[1] is None and srv.params.set(name, lo)[1] is None
        assert "out of range" in srv.params.set(name, hi + 0.01)[1]
        assert "out of range" in srv.params.set(name, lo - 0.01)[1]
    top = field_range(FcSpec, "takeoff_altitude_m")[1]
    assert _command(srv, API, 400, 1) == M.MAV_RESULT_ACCEPTED
    home = CFG.fc.home_alt_m
    assert _takeoff(srv, home + top + 0.5)[0] == M.MAV_RESULT_DENIED
    assert _takeoff(srv, home + top - 0.5)[0] == M.MAV_RESULT_ACCEPTED
