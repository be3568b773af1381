"""Cross-check against RotorPy (PyPI ``rotorpy`` 3.0.0), a simulator PX4's docs list
among its simulators: its ``rotorpy.vehicles.px4_multirotor.PX4Multirotor`` (HIL
messages for PX4 SITL, over a real pymavlink UDP connection here) and
``rotorpy.vehicles.ardupilot_multirotor.Ardupilot`` (the state for ArduPilot's JSON
backend) are fed the same vehicle state as sim_bridge's backends; the fields both
send must agree in units, frames, signs and bits. Where they do not, the test pins
the exact relation and docs/autopilots.md says which side follows the firmware.

RotorPy is the optional ``bench`` extra (``pip install -e '.[bench]'``: about 50 s
and 160 MB with pandas, cvxopt, gymnasium); without it this module is skipped.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import numpy as np
import pytest

rotorpy = pytest.importorskip(
    "rotorpy", reason="RotorPy not installed: pip install -e '.[bench]' (the optional peer)"
)

from pymavlink import mavutil  # noqa: E402
from rotorpy.sensors.imu import Imu  # noqa: E402
from rotorpy.vehicles.ardupilot_multirotor import Ardupilot  # noqa: E402
from rotorpy.vehicles.hummingbird_params import quad_params as hummingbird  # noqa: E402
from rotorpy.vehicles.px4_multirotor import PX4Multirotor  # noqa: E402
from rotorpy.vehicles.px4_sihsim_quadx_params import quad_params as sih_quadx  # noqa: E402

from quadcore.airframe import VehicleParams, rotor_geometry  # noqa: E402
from quadcore.config import load_config  # noqa: E402
from quadcore.rotations import flu_to_frd, ned_to_enu  # noqa: E402
from sim_bridge.backends import ardupilot_json as aj  # noqa: E402
from sim_bridge.backends.ardupilot_sitl import ArduPilotJsonRunner  # noqa: E402
from sim_bridge.backends.motor_order import ardupilot_rotor_for_channel  # noqa: E402
from sim_bridge.backends.px4_sitl import Px4SitlRunner  # noqa: E402
from sim_bridge.config import SimBridgeConfig  # noqa: E402
from sim_bridge.link.codec import mavlink  # noqa: E402
from tests.helpers import free_tcp_port, free_udp_port  # noqa: E402
from tests.integration.ardupilot_peer import parse_like_sim_json  # noqa: E402

pytestmark = pytest.mark.slow  # importing RotorPy alone takes seconds

CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)
# RotorPy's PX4Multirotor projects positions from lat0 40.0, lon0 -74.3, alt0 0 (its
# enu_to_geodetic defaults): put sim_bridge's home there
CFG = dataclasses.replace(
    CFG, start_condition="hover",
    fc=dataclasses.replace(CFG.fc, home_lat_deg=40.0, home_lon_deg=-74.3, home_alt_m=0.0),
)  # fmt: skip
T_S = 1.25
POS_ENU = np.array([3.0, -4.0, 2.5])
VEL_ENU = np.array([1.2, -0.7, 0.4])
Q_XYZW = np.array([0.08, -0.15, 0.35, 0.0])  # body FLU -> world ENU, normalised below
Q_XYZW[3] = math.sqrt(1.0 - float(Q_XYZW[:3] @ Q_XYZW[:3]))
W_FLU = np.array([0.6, -0.4, 0.9])
A_ENU = np.array([0.8, 1.5, -2.0])  # kinematic acceleration


def _rotorpy_state() -> tuple[dict, dict]:
    state = {"x": POS_ENU.copy(), "v": VEL_ENU.copy(), "q": Q_XYZW.copy(), "w": W_FLU.copy(),
             "wind": np.zeros(3), "rotor_speeds": np.zeros(4)}  # fmt: skip
    return state, {"vdot": A_ENU.copy(), "wdot": np.zeros(3)}


def _set_state(vehicle) -> None:  # noqa: ANN001
    """The same physical state in sim_bridge's plant (ENU/FLU, scalar-first q), with the
    velocity one physics step ago such that the finite-difference acceleration is A_ENU."""
    x = vehicle.x
    x[0:3] = POS_ENU.tolist()
    x[3:6] = VEL_ENU.tolist()
    x[6:10] = [float(Q_XYZW[3]), *Q_XYZW[:3].tolist()]
    x[10:13] = W_FLU.tolist()
    vehicle._vel_prev = tuple((VEL_ENU - A_ENU * vehicle.dt).tolist())
    vehicle.k = round(T_S * vehicle.physics_rate_hz)
    vehicle._state_k = -1


@pytest.fixture(scope="module")
def rotorpy_px4():
    """PX4Multirotor connected over UDP (udpin; it waits for a heartbeat, as with PX4)."""
    port = free_udp_port()
    probe = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1)
    done = threading.Event()

    def beat() -> None:
        while not done.is_set():
            probe.mav.heartbeat_send(2, 12, 0, 0, 3)
            time.sleep(0.05)

    th = threading.Thread(target=beat, daemon=True)
    th.start()
    vehicle = PX4Multirotor(sih_quadx, mavlink_url=f"udpin:127.0.0.1:{port}")
    done.set()
    th.join()
    vehicle._enable_imu_noise = False  # compare the models, not two noise generators
    yield vehicle, probe
    vehicle.conn.close()
    probe.close()


def _recv(conn, mtype: str):  # noqa: ANN001, ANN202
    msg = conn.recv_match(type=mtype, blocking=True, timeout=5.0)
    assert msg is not None, f"no {mtype} from RotorPy"
    return msg


def _ours_px4() -> dict:
    cfg = dataclasses.replace(CFG, px4_sitl=dataclasses.replace(CFG.px4_sitl,
                              tcp_port=free_tcp_port()))  # fmt: skip
    runner = Px4SitlRunner(cfg)
    try:
        _set_state(runner.vehicle)
        data = runner._frames()  # the bytes sim_bridge sends PX4 at this step
    finally:
        runner.close()
    return {m.get_type(): m for m in mavlink.MAVLink(None).parse_buffer(data)}


def test_px4_hil_messages_agree_with_rotorpy(rotorpy_px4):
    rp, probe = rotorpy_px4
    state, statedot = _rotorpy_state()
    rp.t = T_S
    rp._send_hil_sensor(state, statedot)
    rp._send_hil_state_quaternion(state, statedot)
    theirs_sensor = _recv(probe, "HIL_SENSOR")
    theirs_state = _recv(probe, "HIL_STATE_QUATERNION")
    ours = _ours_px4()
    s, t = ours["HIL_SENSOR"], theirs_sensor
    assert s.time_usec == t.time_usec == round(T_S * 1e6)
    assert s.id == t.id == 0
    # accelerometer: specific force, body FRD, m/s^2; gyro: body FRD rad/s
    assert (s.xacc, s.yacc, s.zacc) == pytest.approx((t.xacc, t.yacc, t.zacc), rel=1e-6)
    assert (s.xgyro, s.ygyro, s.zgyro) == pytest.approx((t.xgyro, t.ygyro, t.zgyro), rel=1e-6)
    # RotorPy flags ACCEL | GYRO (0x3F) only; sim_bridge's bits are a superset, whole groups
    assert t.fields_updated == 0b111111 and s.fields_updated & 0b111111 == 0b111111
    # HIL_STATE_QUATERNION: the fields both fill
    a, b = ours["HIL_STATE_QUATERNION"], theirs_state
    assert a.time_usec == b.time_usec
    qa, qb = np.array(a.attitude_quaternion), np.array(b.attitude_quaternion)
    assert min(np.abs(qa - qb).max(), np.abs(qa + qb).max()) < 1e-6  # same rotation FRD->NED
    assert (a.lat, a.lon, a.alt) == (b.lat, b.lon, b.alt)  # degE7, degE7, mm: same projection
    assert (a.vx, a.vy, a.vz) == (b.vx, b.vy, b.vz)  # cm/s NED
    # where they differ (RotorPy 3.0.0 px4_multirotor.py _send_hil_state_quaternion):
    # body rates: RotorPy sends its FLU state['w']; PX4 reads FRD ground truth
    assert (a.rollspeed, a.pitchspeed, a.yawspeed) == pytest.approx(
        flu_to_frd(tuple(W_FLU)), rel=1e-6)  # fmt: skip
    assert (b.rollspeed, b.pitchspeed, b.yawspeed) == pytest.approx(tuple(W_FLU), rel=1e-6)
    # xacc..zacc: RotorPy the FRD specific force in mG (the MAVLink unit); sim_bridge
    # what PX4 reads (x / 1000 into vehicle_local_position ax, ay, az [m/s^2], NED)
    a_ned = ned_to_enu(tuple(A_ENU))  # the involution maps ENU -> NED too
    assert (a.xacc, a.yacc, a.zacc) == tuple(round(v * 1000.0) for v in a_ned)
    f_frd = (t.xacc, t.yacc, t.zacc)
    assert (b.xacc, b.yacc, b.zacc) == tuple(round(v / 9.80665 * 1000.0) for v in f_frd)


def test_hil_actuator_controls_mean_the_same_rotors(rotorpy_px4):
    rp, probe = rotorpy_px4
    u = [0.61, 0.52, 0.47, 0.38]
    probe.mav.hil_actuator_controls_send(1, u + [0.0] * 12, 129, 1)
    theirs = rp._fetch_latest_px4_control(blocking=True)
    assert theirs is not None, "RotorPy did not get HIL_ACTUATOR_CONTROLS"
    cfg = dataclasses.replace(CFG, px4_sitl=dataclasses.replace(CFG.px4_sitl,
                              tcp_port=free_tcp_port()))  # fmt: skip
    runner = Px4SitlRunner(cfg)
    try:
        w = runner.rotor_command(u)
        w_max = runner.vehicle.params.rotor_speed_max_rad_s
        params = runner.vehicle.params
    finally:
        runner.close()
    # both: rotor speed linear in u with u = 1 at the maximum speed (w_min = 0 here)
    assert [x / w_max for x in w] == pytest.approx(
        [x / rp.rotor_speed_max for x in theirs["cmd_motor_speeds"]], rel=1e-6)  # fmt: skip
    # and controls[i] drives the rotor at the same place, spinning the same way
    ours_geo = rotor_geometry(params.layout, params.arm_length_m)
    for i, key in enumerate(("r1", "r2", "r3", "r4")):
        x, y, spin = ours_geo[i]
        rx, ry, _ = sih_quadx["rotor_pos"][key]
        assert (np.sign(rx), np.sign(ry)) == (np.sign(x), np.sign(y))  # FLU quadrant
        assert spin == -sih_quadx["rotor_directions"][i]  # RotorPy: + CW, - CCW


def test_ardupilot_json_state_agrees_with_rotorpy():
    state, statedot = _rotorpy_state()
    theirs = Ardupilot._create_sensor_data(state, statedot, Imu(), False)
    cfg = dataclasses.replace(CFG, ardupilot_json=dataclasses.replace(CFG.ardupilot_json,
                              udp_port=free_udp_port()))  # fmt: skip
    runner = ArduPilotJsonRunner(cfg)
    try:
        _set_state(runner.vehicle)
        ours = parse_like_sim_json(runner._state().decode().strip())
    finally:
        runner.close()
    assert ours["gyro"] == pytest.approx((theirs.xgyro, theirs.ygyro, theirs.zgyro), rel=1e-9)
    assert ours["accel_body"] == pytest.approx((theirs.xacc, theirs.yacc, theirs.zacc), rel=1e-9)
    qa, qb = np.array(ours["quaternion"]), np.array(theirs.sim_attitude)
    assert min(np.abs(qa - qb).max(), np.abs(qa + qb).max()) < 1e-9  # [w, x, y, z] FRD->NED
    # RotorPy hands its plugin ENU position and velocity; SIM_JSON reads NED: sim_bridge
    # sends NED (the position from home, which is the ENU origin here)
    assert ned_to_enu(ours["position"]) == pytest.approx(tuple(theirs.sim_position), rel=1e-12)
    assert ned_to_enu(ours["velocity"]) == pytest.approx(tuple(theirs.sim_velocity_inertial))


def test_ardupilot_pwm_reaches_the_same_rotors_as_rotorpys_mapping():
    """RotorPy's Ardupilot._motor_cmd_to_omega (PWM 1100..1900 -> 838 rad/s, reordered
    for its Hummingbird rotor numbering) and sim_bridge's QUAD X channel order must
    send each servo channel to the rotor at the same place."""
    pwm = [1300, 1500, 1700, 1900]
    theirs = Ardupilot._motor_cmd_to_omega(pwm)
    params = load_config("configs/vehicle/px4_quad_x.yaml", VehicleParams)
    ours_u = aj.pwm_to_norm(tuple(pwm), ardupilot_rotor_for_channel(params), 1100.0, 1900.0)
    ours_geo = rotor_geometry(params.layout, params.arm_length_m)
    for j, key in enumerate(("r1", "r2", "r3", "r4")):  # RotorPy's rotor j at rotor_pos[key]
        rx, ry, _ = hummingbird["rotor_pos"][key]
        i = next(i for i, (x, y, _s) in enumerate(ours_geo)
                 if np.sign(x) == np.sign(rx) and np.sign(y) == np.sign(ry))  # fmt: skip
        assert ours_u[i] == pytest.approx(theirs[j] / 838.0, rel=1e-9)
        assert ours_geo[i][2] == -hummingbird["rotor_directions"][j]  # same spin
