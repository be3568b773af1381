"""The simulator backends' pure parts: sensor models, the PX4 HIL encoders, the
ArduPilot JSON codec, the motor orders, and Vehicle.step_rotors (the same plant)."""

from __future__ import annotations

import dataclasses
import math
import struct

import pytest

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.rotations import q_ned_frd_to_enu_flu, quat_from_euler
from sim_bridge.backends import ardupilot_json as aj
from sim_bridge.backends import px4_hil
from sim_bridge.backends.motor_order import (
    ardupilot_rotor_for_channel,
    px4_airframe_params,
    px4_rotor_for_motor,
)
from sim_bridge.backends.sensors import (
    ImuSample,
    RateSchedule,
    SensorModel,
    isa_altitude_m,
    isa_pressure_pa,
    isa_temperature_k,
    wmm_field_ned_gauss,
)
from sim_bridge.config import SimBridgeConfig
from sim_bridge.fc.modes import Mode
from sim_bridge.fc.setpoints import MotorsSetpoint
from sim_bridge.link.codec import mavlink
from sim_bridge.runner import build_vehicle
from sim_bridge.vehicle import Snapshot
from tests.integration.ardupilot_peer import parse_like_sim_json

M = mavlink
CFG = load_config("configs/sim_bridge/default.yaml", SimBridgeConfig)
QUAD_X = load_config("configs/vehicle/px4_quad_x.yaml", VehicleParams)
PLUS = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
HOME = (CFG.fc.home_lat_deg, CFG.fc.home_lon_deg, CFG.fc.home_alt_m)
G = QUAD_X.gravity_m_s2


def _sensors(noise_on: bool = False) -> SensorModel:
    noise = dataclasses.replace(CFG.noise, enabled=noise_on)
    return SensorModel(noise, HOME, (0.0, 0.0, 0.0), wmm_field_ned_gauss(*HOME, 2026.0))


def _snap(q=(1.0, 0.0, 0.0, 0.0), pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0),  # noqa: ANN001
          omega=(0.0, 0.0, 0.0), accel=(0.0, 0.0, -G)) -> Snapshot:  # fmt: skip
    return Snapshot(1.0, pos, vel, q, omega, accel, (0.0,) * 4)


def _roundtrip(msg: M.MAVLink_message) -> M.MAVLink_message:
    mav = M.MAVLink(None, 1, 200)
    out = M.MAVLink(None).parse_buffer(msg.pack(mav))
    assert out and len(out) == 1
    return out[0]


# ----------------------------------------------------------------- sensors
def test_stationary_level_vehicle_measures_minus_g_in_frd_and_no_rotation():
    v = build_vehicle(dataclasses.replace(CFG, start_condition="landed"))
    for _ in range(5):
        v.step_rotors(tuple(v.w_cmd))
    imu = _sensors().imu(v.snapshot())
    assert imu.accel_frd_m_s2 == pytest.approx((0.0, 0.0, -G), abs=1e-12)  # specific force, FRD
    assert imu.gyro_frd_rad_s == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    hover = build_vehicle(dataclasses.replace(CFG, start_condition="hover"))
    hover.step_rotors(tuple(hover.w_cmd))  # rotors at the hover speed: free fall balanced
    assert _sensors().imu(hover.snapshot()).accel_frd_m_s2 == pytest.approx((0, 0, -G), abs=1e-6)


def test_accelerometer_of_a_tilted_vehicle_at_rest_sees_gravity_rotated():
    pitch = math.radians(10.0)  # nose up (NED/FRD): the accelerometer's x reads +g sin(pitch)
    v = build_vehicle(dataclasses.replace(CFG, start_condition="hover"))
    v.x[6:10] = q_ned_frd_to_enu_flu(quat_from_euler(0.0, pitch, 0.3))  # the plant's q_enu_flu
    v._state_k = -1  # the cached NED state was of the level attitude
    f = _sensors().imu(v.snapshot()).accel_frd_m_s2  # at rest: velocity unchanged
    assert f == pytest.approx((G * math.sin(pitch), 0.0, -G * math.cos(pitch)), abs=1e-12)


def test_magnetometer_is_the_world_magnetic_model_at_home_rotated_into_frd():
    s = _sensors()
    b_ned = wmm_field_ned_gauss(*HOME, 2026.0)
    assert s.mag_frd_gauss(_snap()) == pytest.approx(b_ned, abs=1e-12)  # heading north
    east = s.mag_frd_gauss(_snap(q=quat_from_euler(0.0, 0.0, math.pi / 2)))  # heading east
    assert east == pytest.approx((b_ned[1], -b_ned[0], b_ned[2]), abs=1e-12)
    # against PX4's own WMM tables (src/lib/world_magnetic_model/geo_magnetic_tables.hpp,
    # PX4 @ 0754cabb833aec6f0c09ae3c9dbba17bc9ede010, WMM-2020 at 2023.57, 10 deg grid),
    # bilinear between lat 40/50, lon 0/10 as geo_mag_declination.cpp looks them up:
    # what PX4's preflight mag strength / inclination checks and EKF2 compare with
    tables = {  # (lat40 lon0, lat40 lon10, lat50 lon0, lat50 lon10)
        "strength_gauss": (0.4512, 0.4593, 0.4860, 0.4911),
        "inclination_rad": (0.9581, 0.9745, 1.1387, 1.1493),
        "declination_rad": (0.0217, 0.0579, 0.0156, 0.0659),
    }
    fy, fx = (HOME[0] - 40.0) / 10.0, (HOME[1] - 0.0) / 10.0

    def px4(k: str) -> float:
        a, b, c, d = tables[k]
        return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy

    n, e, d = b_ned
    assert math.sqrt(n * n + e * e + d * d) == pytest.approx(px4("strength_gauss"), rel=0.01)
    assert math.atan2(d, math.hypot(n, e)) == pytest.approx(px4("inclination_rad"), abs=0.01)
    assert math.atan2(e, n) == pytest.approx(px4("declination_rad"), abs=0.01)


def test_barometer_is_the_standard_atmosphere():
    # ICAO standard atmosphere table values (ISO 2533)
    assert isa_pressure_pa(0.0) == pytest.approx(101325.0, abs=1e-6)
    assert isa_pressure_pa(1000.0) == pytest.approx(89874.6, abs=0.5)
    assert isa_pressure_pa(5000.0) == pytest.approx(54019.9, abs=2.0)
    assert isa_temperature_k(1000.0) == pytest.approx(281.65, abs=1e-9)
    assert isa_altitude_m(isa_pressure_pa(488.0)) == pytest.approx(488.0, abs=1e-6)
    baro = _sensors().baro(_snap(pos=(0.0, 0.0, -2.0)))  # 2 m above home (488 m AMSL)
    assert baro.pressure_hpa == pytest.approx(isa_pressure_pa(490.0) / 100.0, abs=1e-9)
    assert baro.temperature_degc == pytest.approx(15.0 - 0.0065 * 490.0, abs=1e-9)
    assert baro.pressure_alt_m == pytest.approx(490.0, abs=1e-6)


def test_noise_follows_the_config_and_is_seeded():
    a, b = _sensors(noise_on=True), _sensors(noise_on=True)
    sa = [a.imu(a.noisy(_snap())) for _ in range(2000)]
    sb = [b.imu(b.noisy(_snap())) for _ in range(2000)]
    assert sa == sb  # seeded
    zs = [s.accel_frd_m_s2[2] + G for s in sa]
    gx = [s.gyro_frd_rad_s[0] for s in sa]
    mean = sum(zs) / len(zs)
    std = math.sqrt(sum((z - mean) ** 2 for z in zs) / len(zs))
    assert std == pytest.approx(CFG.noise.accel_std_m_s2, rel=0.1) and abs(mean) < 0.002
    gstd = math.sqrt(sum(x * x for x in gx) / len(gx))
    assert gstd == pytest.approx(CFG.noise.rate_std_rad_s, rel=0.1)  # the persona's rate noise
    biased = dataclasses.replace(
        CFG.noise, enabled=True, accel_std_m_s2=0.0, accel_bias_frd_m_s2=(0.1, 0.0, 0.0),
        gyro_bias_frd_rad_s=(0.0, 0.02, 0.0), rate_std_rad_s=0.0,
    )  # fmt: skip
    s = SensorModel(biased, HOME, (0.0, 0.0, 0.0), (0.2, 0.0, 0.4)).imu(_snap())
    assert s.accel_frd_m_s2 == pytest.approx((0.1, 0.0, -G)) and s.gyro_frd_rad_s[1] == 0.02


def test_rate_schedule_in_simulated_microseconds():
    s = RateSchedule(250.0)
    assert sum(s.due(k * 4000) for k in range(250)) == 250
    s.set_interval_us(5000, 1_000_000)  # PX4's 200 Hz request on 4 ms steps
    n = sum(s.due(1_000_000 + k * 4000) for k in range(250))
    assert n == pytest.approx(200, abs=1)
    s.set_interval_us(-1)
    assert not any(s.due(2_000_000 + k * 4000) for k in range(10))


# ------------------------------------------------------------ PX4 encoders
def test_hil_sensor_fields_updated_bits_as_px4_reads_them():
    # SimulatorMavlink.hpp enum class SensorSource (PX4 @ 002cb24e)
    assert (px4_hil.ACCEL, px4_hil.GYRO, px4_hil.MAG) == (0b111, 0b111000, 0b111000000)
    assert (px4_hil.BARO, px4_hil.DIFF_PRESS) == (0b1101000000000, 0b10000000000)
    s = _sensors()
    imu = ImuSample((0.1, -0.2, -9.7), (0.01, 0.02, -0.03))
    only = _roundtrip(px4_hil.hil_sensor(4000, imu))
    assert only.fields_updated == 0b111111 and only.id == 0 and only.time_usec == 4000
    assert (only.xacc, only.yacc, only.zacc) == pytest.approx(imu.accel_frd_m_s2, rel=1e-6)
    assert (only.xgyro, only.ygyro, only.zgyro) == pytest.approx(imu.gyro_frd_rad_s, rel=1e-6)
    mag, baro = s.mag_frd_gauss(_snap()), s.baro(_snap())
    full = _roundtrip(px4_hil.hil_sensor(8000, imu, mag, baro))
    assert full.fields_updated == 0b111111 | 0b111000000 | 0b1101000000000
    assert full.fields_updated & px4_hil.DIFF_PRESS == 0
    assert (full.xmag, full.ymag, full.zmag) == pytest.approx(mag, rel=1e-6)
    assert full.abs_pressure == pytest.approx(isa_pressure_pa(488.0) / 100.0, rel=1e-6)  # hPa
    assert full.temperature == pytest.approx(15.0 - 0.0065 * 488.0, rel=1e-6)  # degC


def test_hil_gps_units():
    s = _sensors()
    snap = _snap(pos=(10.0, 5.0, -2.0), vel=(1.0, 1.0, -0.5))
    m = _roundtrip(px4_hil.hil_gps(1_700_000_000_000_000, s.gps(snap), 0.3, 0.4, 10))
    lat = HOME[0] + math.degrees(10.0 / 6378137.0)
    lon = HOME[1] + math.degrees(5.0 / (6378137.0 * math.cos(math.radians(HOME[0]))))
    assert (m.lat, m.lon) == (round(lat * 1e7), round(lon * 1e7))  # degE7
    assert m.alt == 490_000  # mm AMSL
    assert (m.vn, m.ve, m.vd, m.vel) == (100, 100, -50, 141)  # cm/s
    assert m.cog == 4500 and m.fix_type == 3 and (m.eph, m.epv) == (30, 40)  # cdeg, cm
    assert m.time_usec == 1_700_000_000_000_000 and m.satellites_visible == 10
    still = _roundtrip(px4_hil.hil_gps(1, s.gps(_snap()), 0.3, 0.4, 10))
    assert still.cog == 65535  # unknown course when not moving


def test_hil_state_quaternion_is_ground_truth_in_px4_units():
    q = quat_from_euler(0.1, -0.2, 1.0)
    snap = _snap(q=q, vel=(2.0, -1.0, 0.5), omega=(0.3, -0.2, 0.1))
    m = _roundtrip(px4_hil.hil_state_quaternion(123456, snap, (473977420, 85455940), 490.0,
                                                (1.5, -0.5, 0.25)))  # fmt: skip
    assert list(m.attitude_quaternion) == pytest.approx(q, abs=1e-7)
    assert (m.rollspeed, m.pitchspeed, m.yawspeed) == pytest.approx((0.3, -0.2, 0.1), abs=1e-7)
    assert (m.vx, m.vy, m.vz) == (200, -100, 50) and m.alt == 490_000
    assert (m.xacc, m.yacc, m.zacc) == (1500, -500, 250)  # what PX4 divides by 1000 into m/s^2
    assert m.true_airspeed == round(math.sqrt(4 + 1 + 0.25) * 100)


def test_px4_requests_and_actuator_controls():
    req = M.MAVLink_command_long_message(0, 0, 511, 0, 115, 5000, 0, 0, 0, 0, 0)
    assert px4_hil.requested_state_interval_us(req) == 5000
    other = M.MAVLink_command_long_message(0, 0, 511, 0, 32, 5000, 0, 0, 0, 0, 0)
    assert px4_hil.requested_state_interval_us(other) is None
    msg = M.MAVLink_hil_actuator_controls_message(4000, [0.1, 0.2, 0.3, 0.4] + [0.0] * 12, 129, 1)
    u, armed = px4_hil.motor_controls(msg, px4_rotor_for_motor(QUAD_X))
    assert u == pytest.approx([0.1, 0.2, 0.3, 0.4]) and armed
    _, disarmed = px4_hil.motor_controls(
        M.MAVLink_hil_actuator_controls_message(0, [0.0] * 16, 1, 1), (0, 1, 2, 3)
    )
    assert not disarmed


# --------------------------------------------------------------- motor order
def test_motor_orders_match_the_autopilots_own_tables():
    # PX4 none_iris: 0 front-right CCW, 1 rear-left CCW, 2 front-left CW, 3 rear-right CW
    assert px4_rotor_for_motor(QUAD_X) == (0, 1, 2, 3)
    lines = px4_airframe_params(QUAD_X)
    v = {ln.split()[2]: float(ln.split()[3]) for ln in lines if ln.startswith("param set")}
    signs = [(math.copysign(1, v[f"CA_ROTOR{i}_PX"]), math.copysign(1, v[f"CA_ROTOR{i}_PY"]),
              math.copysign(1, v[f"CA_ROTOR{i}_KM"])) for i in range(4)]  # fmt: skip
    assert signs == [(1, 1, 1), (-1, -1, 1), (1, -1, -1), (-1, 1, -1)]
    assert v["THR_MDL_FAC"] == 1.0 and v["CA_ROTOR0_KM"] == pytest.approx(0.015)
    assert v["MPC_THR_HOVER"] == pytest.approx(2.25 * 9.81 / 64.8, abs=1e-4)
    # ArduPilot QUAD X = the same order; QUAD PLUS: 1 right, 2 left, 3 front, 4 back
    assert ardupilot_rotor_for_channel(QUAD_X) == (0, 1, 2, 3)
    # our plus: 1 left, 2 rear, 3 right, 4 front
    assert ardupilot_rotor_for_channel(PLUS) == (2, 0, 3, 1)


# --------------------------------------------------------- ArduPilot codec
def test_servo_packets_both_magics_and_rejects():
    p16 = struct.pack("<HHI16H", 18458, 1200, 7, *range(1000, 1016))
    p32 = struct.pack("<HHI32H", 29569, 400, 8, *range(1100, 1132))
    a, b = aj.decode_servo_packet(p16), aj.decode_servo_packet(p32)
    assert (len(p16), len(p32)) == (40, 72)
    assert (a.frame_rate_hz, a.frame_count, a.pwm_us[0], len(a.pwm_us)) == (1200, 7, 1000, 16)
    assert (b.frame_rate_hz, b.frame_count, b.pwm_us[31], len(b.pwm_us)) == (400, 8, 1131, 32)
    assert aj.decode_servo_packet(struct.pack("<HHI16H", 29569, 1, 1, *[0] * 16)) is None
    assert aj.decode_servo_packet(p16[:-1]) is None
    u = aj.pwm_to_norm((1000, 1500, 2000, 2500) + (0,) * 12, (0, 1, 2, 3), 1000.0, 2000.0)
    assert u == [0.0, 0.5, 1.0, 1.0]
    assert aj.pwm_to_norm((1900, 1100, 1500, 1500), (2, 0, 3, 1), 1100.0, 1900.0) == [
        0.0, 0.5, 1.0, 0.5]  # fmt: skip


def test_frame_count_rules():
    fc = aj.FrameCounter()
    seq = [fc.classify(n) for n in (5, 6, 6, 9, 10, 2, 3)]
    assert seq == ["step", "step", "repeat", "step", "step", "reset", "step"]
    s = fc.stats
    assert (s.frames, s.repeated, s.missed, s.resets) == (7, 1, 2, 1)


def test_state_line_reads_in_both_sitl_parsers():
    q = quat_from_euler(0.1, 0.2, 0.3)
    line = aj.state_line(1.25e-3, (0.1, -2e-7, 3.0), (0.0, 0.5, -9.81), (1.0, 2.0, -3.0),
                         (0.1, 0.2, 0.3), q)  # fmt: skip
    assert line.startswith(b"\n{") and line.endswith(b"}\n") and b" " not in line
    parsed = parse_like_sim_json(line.decode().strip())
    assert parsed["timestamp"] == 1.25e-3 and parsed["gyro"] == (0.1, -2e-7, 3.0)
    assert parsed["accel_body"] == (0.0, 0.5, -9.81) and parsed["quaternion"] == tuple(q)
    assert parsed["position"] == (1.0, 2.0, -3.0) and parsed["velocity"] == (0.1, 0.2, 0.3)
    with pytest.raises(ValueError, match="non-finite"):
        aj.state_line(math.nan, (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), (1, 0, 0, 0))


# --------------------------------------------------- one plant for all fronts
def test_step_rotors_is_the_same_plant_as_the_mavlink_vehicle():
    """A motors setpoint flown by the FC emulation and the same rotor commands given
    to step_rotors give the same trajectory bit for bit (disturbances included)."""
    cfg = dataclasses.replace(CFG, start_condition="hover",
                              scenario_config="configs/scenario/paper_helix.yaml",
                              fc=dataclasses.replace(CFG.fc, start_mode="offboard"))  # fmt: skip
    a, b = build_vehicle(cfg), build_vehicle(cfg)
    sp = MotorsSetpoint((0.595, 0.595, 0.594, 0.594))  # climbing slowly, yawing
    w = a.onboard.direct_rotor_speeds(sp)
    for _ in range(5000):  # 5 s: through the helix scenario's 4 s step disturbance
        a.submit_setpoint(sp)  # a fresh offboard setpoint every step
        a.step()
        b.step_rotors(w)
    assert a.commander.mode is Mode.OFFBOARD and not a.on_ground
    assert a.x == b.x and a.dist == b.dist and any(a.dist)
