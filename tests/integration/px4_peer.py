"""A test peer that stands where PX4 SITL's simulator_mavlink stands, written from
PX4's own code (PX4/PX4-Autopilot src/modules/simulation/simulator_mavlink/
SimulatorMavlink.cpp and .hpp @ 002cb24e474fef08ba0c0fe47d656b4c4146ea41;
pwm_out_sim/PWMSim.cpp @ 171b2508c5c21bedfaa18c2efcdbd4629ff313c7; the SITL airframe
init.d-posix/airframes/10016_none_iris @ ce5991dca3178deb6998dfbb614b0b94b07a2688;
px4-rc.simulator @ 00a588bf61175d83a68a966bb368cfc8c4a486e7).

It connects as ``simulator_mavlink start -c 4560`` does (TCP client, TCP_NODELAY),
sends a HEARTBEAT (autopilot 12) and SET_MESSAGE_INTERVAL(HIL_STATE_QUATERNION,
5000 us) as SimulatorMavlink::run() / send() do, answers every HIL_SENSOR with one
HIL_ACTUATOR_CONTROLS (time_usec = the sensor's, the lockstep clock; mode 1 | 128
when armed, flags 1; motors in [0, 1], all 0 disarmed, as pwm_out_sim publishes),
and checks every field PX4 reads (:class:`Px4Checks`). It flies on the sensor
data alone, as PX4 would: a complementary attitude filter (gyro, accelerometer,
magnetometer), a position/velocity filter (accelerometer, HIL_GPS, barometer),
a cascade position -> velocity -> attitude -> rate controller, and PX4's control
allocation for the rotor geometry given as CA_ROTOR parameters (thrust model
THR_MDL_FAC = 1: u = sqrt(thrust / max thrust)).
"""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

import math  # noqa: E402
import socket  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from quadcore.rotations import quat_from_euler  # noqa: E402

M = mavlink

# SimulatorMavlink.hpp, enum class SensorSource
ACCEL, GYRO, MAG, BARO, DIFF_PRESS = 0b111, 0b111000, 0b111000000, 0b1101000000000, 0b10000000000
ACCEL_COUNT_MAX = 3
G = 9.80665  # CONSTANTS_ONE_G
ACCEL_FIFO_RANGE = 16.0 * G  # update_sensors: id 0 is a FIFO sensor, +-16 g
GYRO_FIFO_RANGE = math.radians(2000.0)
# src/lib/world_magnetic_model/geo_magnetic_tables.hpp
# (PX4 @ 0754cabb833aec6f0c09ae3c9dbba17bc9ede010): the weakest and strongest field on earth
WMM_STRENGTH_MIN_GS, WMM_STRENGTH_MAX_GS = 0.223, 0.669
EKF2_REQ_EPH_M, EKF2_REQ_EPV_M, EKF2_REQ_NSATS = 3.0, 5.0, 6  # EKF2 GPS check defaults
EARTH_RADIUS_M = 6378137.0


def isa_altitude_m(p_pa: float) -> float:
    """PX4's pressure altitude (ISA, QNH 1013.25 hPa)."""
    return (288.15 / 0.0065) * (1.0 - (p_pa / 101325.0) ** (1.0 / 5.25588))


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])  # fmt: skip


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors: np.cross's arithmetic (the same floats) without its
    per-call overhead (three calls a step, 17,000 steps in the 60 s hover)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def norm(v: np.ndarray) -> float:
    """|v|: np.linalg.norm's sqrt(v . v) for a 1-D vector, without its overhead."""
    return math.sqrt(float(v @ v))


def dcm(q: np.ndarray) -> np.ndarray:
    """R(q): body FRD -> NED."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def parse_ca_rotor_params(lines: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """(positions FRD (n, 2) [m], KM (n,)) from PX4 ``param set CA_ROTORi_*`` lines."""
    vals: dict[str, float] = {}
    for line in lines:
        parts = line.split("#")[0].split()
        if len(parts) >= 4 and parts[0] == "param" and parts[1] == "set":
            vals[parts[2]] = float(parts[3])
    n = int(vals["CA_ROTOR_COUNT"])
    pos = np.array([[vals[f"CA_ROTOR{i}_PX"], vals[f"CA_ROTOR{i}_PY"]] for i in range(n)])
    km = np.array([vals[f"CA_ROTOR{i}_KM"] for i in range(n)])
    return pos, km


@dataclass
class Px4Checks:
    """What PX4 reads, checked on every message; ``violations`` must stay empty."""

    step_us: int
    home_lat_deg: float
    home_lon_deg: float
    violations: list[str] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=dict)
    last_sensor_us: int | None = None
    last_gps_utc_us: int | None = None
    sensors_since_answer: int = 0
    answered: int = 0
    first_state_us: int | None = None  # HIL_STATE_QUATERNION after our interval request
    state_after_request: int = 0
    mag_samples: int = 0
    baro_samples: int = 0
    gps_samples: int = 0
    heartbeats: int = 0

    def bad(self, what: str) -> None:
        if len(self.violations) < 50:
            self.violations.append(what)

    def hil_sensor(self, m: M.MAVLink_hil_sensor_message) -> None:
        f = m.fields_updated
        if m.id >= ACCEL_COUNT_MAX or m.id != 0:
            self.bad(f"HIL_SENSOR id {m.id}: only id 0 drives PX4's clock and lockstep")
        if f & ACCEL != ACCEL or f & GYRO != GYRO:
            self.bad(f"HIL_SENSOR t={m.time_usec}: ACCEL/GYRO bits incomplete: {f:#x}")
        for name, bits in (("MAG", MAG), ("BARO", BARO)):
            if f & bits not in (0, bits):
                self.bad(f"HIL_SENSOR t={m.time_usec}: partial {name} bits {f:#x} (ignored)")
        if f & DIFF_PRESS:
            self.bad("HIL_SENSOR: DIFF_PRESS set for a multirotor without airspeed sensor")
        if f & ~(ACCEL | GYRO | MAG | BARO | DIFF_PRESS):
            self.bad(f"HIL_SENSOR: unknown fields_updated bits {f:#x}")
        if m.time_usec <= 0:
            self.bad("HIL_SENSOR time_usec 0: PX4's 'never'")
        if self.last_sensor_us is not None and m.time_usec != self.last_sensor_us + self.step_us:
            self.bad(f"HIL_SENSOR time {m.time_usec} after {self.last_sensor_us}: not one step")
        self.last_sensor_us = m.time_usec
        acc = (m.xacc, m.yacc, m.zacc)
        gyr = (m.xgyro, m.ygyro, m.zgyro)
        if not all(math.isfinite(v) and abs(v) < ACCEL_FIFO_RANGE for v in acc):
            self.bad(f"HIL_SENSOR accel {acc} outside the FIFO range +-16 g")
        if not all(math.isfinite(v) and abs(v) < GYRO_FIFO_RANGE for v in gyr):
            self.bad(f"HIL_SENSOR gyro {gyr} outside +-2000 deg/s")
        if f & MAG:
            self.mag_samples += 1
            b = math.sqrt(m.xmag**2 + m.ymag**2 + m.zmag**2)
            if not WMM_STRENGTH_MIN_GS <= b <= WMM_STRENGTH_MAX_GS:
                self.bad(f"HIL_SENSOR mag {b:.3f} gauss: no such field on earth (WMM table)")
        if f & BARO:
            self.baro_samples += 1
            if not 300.0 < m.abs_pressure < 1100.0:
                self.bad(f"HIL_SENSOR abs_pressure {m.abs_pressure} hPa out of range")
            if not -60.0 < m.temperature < 60.0:
                self.bad(f"HIL_SENSOR temperature {m.temperature} degC out of range")
            if abs(isa_altitude_m(m.abs_pressure * 100.0) - m.pressure_alt) > 0.5:
                self.bad("HIL_SENSOR pressure_alt is not the ISA altitude of abs_pressure")
        # lockstep order: after our first answer, exactly one HIL_SENSOR per answer
        self.sensors_since_answer += 1
        if self.answered > 1 and self.sensors_since_answer > 1:
            self.bad(f"HIL_SENSOR t={m.time_usec}: a second sensor before our answer")

    def answer_sent(self) -> None:
        self.answered += 1
        self.sensors_since_answer = 0

    def hil_gps(self, m: M.MAVLink_hil_gps_message, baro_alt_m: float | None) -> None:
        self.gps_samples += 1
        if m.fix_type != 3:
            self.bad(f"HIL_GPS fix_type {m.fix_type}")
        if m.satellites_visible < EKF2_REQ_NSATS:
            self.bad(f"HIL_GPS {m.satellites_visible} satellites < EKF2_REQ_NSATS")
        if m.eph * 1e-2 > EKF2_REQ_EPH_M or m.epv * 1e-2 > EKF2_REQ_EPV_M:
            self.bad(f"HIL_GPS eph/epv {m.eph}/{m.epv} cm fail EKF2's GPS checks")
        if abs(math.hypot(m.vn, m.ve) - m.vel) > 1.0:
            self.bad(f"HIL_GPS vel {m.vel} != |vn, ve| ({m.vn}, {m.ve}) cm/s")
        if not (m.cog == 65535 or 0 <= m.cog < 36000):
            self.bad(f"HIL_GPS cog {m.cog} cdeg")
        if max(abs(m.lat * 1e-7 - self.home_lat_deg), abs(m.lon * 1e-7 - self.home_lon_deg)) > 0.01:
            self.bad(f"HIL_GPS lat/lon {m.lat}, {m.lon} far from home")
        if baro_alt_m is not None and abs(m.alt * 1e-3 - baro_alt_m) > 0.5:
            self.bad(f"HIL_GPS alt {m.alt} mm disagrees with the barometer {baro_alt_m:.2f} m")
        if self.last_gps_utc_us is not None and m.time_usec <= self.last_gps_utc_us:
            self.bad("HIL_GPS time_usec (UTC) not increasing")
        self.last_gps_utc_us = m.time_usec

    def hil_state_quaternion(self, m: M.MAVLink_hil_state_quaternion_message) -> None:
        if abs(math.sqrt(sum(c * c for c in m.attitude_quaternion)) - 1.0) > 1e-5:
            self.bad(f"HIL_STATE_QUATERNION q not unit: {m.attitude_quaternion}")
        if self.last_sensor_us is not None and m.time_usec != self.last_sensor_us:
            self.bad("HIL_STATE_QUATERNION not stamped with the sensor time it goes with")
        if self.answered > 0:
            if self.first_state_us is None:
                self.first_state_us = m.time_usec
            self.state_after_request += 1


class Px4Peer:
    """One PX4-like session against ``sim_bridge --backend px4-sitl``.

    ``ca_rotor_lines``: PX4 parameters of the rotor geometry (FRD, KM > 0 CCW);
    ``mass_kg``, ``inertia_kg_m2`` (x, y, z), ``thrust_max_per_rotor_N``: what a PX4
    user sets for the airframe. ``profile(t_s)`` -> (armed, pos_sp_ned_m) is the
    flight plan in the peer's clock (the HIL_SENSOR time)."""

    def __init__(
        self,
        port: int,
        ca_rotor_lines: list[str],
        mass_kg: float,
        inertia_kg_m2: tuple[float, float, float],
        thrust_max_per_rotor_N: float,
        home_lat_deg: float,
        home_lon_deg: float,
        declination_rad: float,
        step_us: int = 4000,
    ) -> None:
        self.port = port
        self.pos_xy, self.km = parse_ca_rotor_params(ca_rotor_lines)
        self.mass = mass_kg
        self.J = np.array(inertia_kg_m2)
        self.t_max = thrust_max_per_rotor_N
        self.decl = declination_rad
        self.checks = Px4Checks(step_us, home_lat_deg, home_lon_deg)
        self.mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self.rx = M.MAVLink(None)
        self.rx.robust_parsing = True
        # allocation: rows thrust (-z), roll, pitch, yaw torque (FRD) per rotor thrust
        px, py = self.pos_xy[:, 0], self.pos_xy[:, 1]
        self.B = np.vstack([np.ones(len(px)), -py, px, self.km])
        self.B_inv = np.linalg.pinv(self.B)
        # estimator state
        self.q: np.ndarray | None = None
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.origin: tuple[float, float] | None = None  # mean fix while disarmed [deg]
        self._fixes: list[tuple[float, float]] = []
        self.alt0: float | None = None  # height reference (mean baro while disarmed)
        self._alt0_samples: list[float] = []
        self.baro_alt: float | None = None
        self.mag_ref: np.ndarray | None = None  # horizontal field direction, NED
        self.vel_i = np.zeros(3)
        self.sensor_count = 0
        self.log: list[tuple[float, np.ndarray, np.ndarray]] = []  # (t, p_est, sp)

    # ------------------------------------------------------------ session
    def connect(self, timeout_s: float = 10.0) -> socket.socket:
        """Retry as simulator_mavlink does (connect, close, sleep) until it connects."""
        deadline = time.monotonic() + timeout_s
        while True:
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            try:
                s.connect(("127.0.0.1", self.port))
                return s
            except OSError:
                s.close()
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def fly(self, profile, duration_s: float, timeout_s: float = 300.0) -> None:  # noqa: ANN001
        s = self.connect()
        s.settimeout(5.0)
        self.sock = s
        # SimulatorMavlink::send() sends a heartbeat first, run() asks for ground truth
        self._send(
            M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0, 3)
        )
        self._send(M.MAVLink_command_long_message(0, 0, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                   M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 5000, 0, 0, 0, 0, 0))  # fmt: skip
        self.profile = profile
        deadline = time.monotonic() + timeout_s
        self.t_s = 0.0
        try:
            while self.t_s < duration_s:
                if time.monotonic() > deadline:
                    raise TimeoutError(f"peer: {duration_s} s of flight not done in {timeout_s} s")
                data = s.recv(65536)
                if not data:
                    break
                for m in self.rx.parse_buffer(data) or []:
                    self._handle(m)
        finally:
            s.close()

    def _send(self, msg: M.MAVLink_message) -> None:
        self.sock.sendall(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def _handle(self, m: M.MAVLink_message) -> None:
        t = m.get_type()
        self.checks.counts[t] = self.checks.counts.get(t, 0) + 1
        if t == "HIL_SENSOR":
            self.checks.hil_sensor(m)
            self._sensor(m)
        elif t == "HIL_GPS":
            self.checks.hil_gps(m, self.baro_alt)
            self._gps(m)
        elif t == "HIL_STATE_QUATERNION":
            self.checks.hil_state_quaternion(m)
        elif t == "HEARTBEAT":
            self.checks.heartbeats += 1

    # ---------------------------------------------------------- estimator
    def _sensor(self, m: M.MAVLink_hil_sensor_message) -> None:
        dt = self.checks.step_us * 1e-6
        self.t_s = m.time_usec * 1e-6
        f = np.array([m.xacc, m.yacc, m.zacc])
        w = np.array([m.xgyro, m.ygyro, m.zgyro])
        armed, sp = self.profile(self.t_s)
        if m.fields_updated & BARO == BARO:
            self.baro_alt = isa_altitude_m(m.abs_pressure * 100.0)
            if self.alt0 is None:
                self._alt0_samples.append(self.baro_alt)
        if armed and self.alt0 is None and self._alt0_samples:
            # height reference: the mean of the barometer while disarmed on the ground
            self.alt0 = sum(self._alt0_samples) / len(self._alt0_samples)
            self.p[2] = 0.0
        mag = np.array([m.xmag, m.ymag, m.zmag]) if m.fields_updated & MAG == MAG else None
        if self.q is None:
            if mag is None:
                return self._answer(np.zeros(4), False)
            self.q = self._initial_attitude(f, mag)
        # complementary filter (Mahony): gravity from the accelerometer, heading from the mag
        R = dcm(self.q)
        err = np.zeros(3)
        fn = norm(f)
        if fn > 1e-3:
            err += 1.0 * cross(-f / fn, R.T @ np.array([0.0, 0.0, 1.0]))
        if mag is not None:
            m_ned = R @ mag
            m_h = np.array([m_ned[0], m_ned[1], 0.0])
            if norm(m_h) > 1e-6:
                ref = np.array([math.cos(self.decl), math.sin(self.decl), 0.0])
                err += 0.5 * (R.T @ cross(m_h / norm(m_h), ref))
        wc = w + err
        dq = np.array([1.0, *(0.5 * wc * dt)])
        self.q = qmul(self.q, dq)
        self.q /= norm(self.q)
        # position/velocity: IMU prediction, GPS and baro corrections
        R = dcm(self.q)
        a_ned = R @ f + np.array([0.0, 0.0, G])
        self.v += a_ned * dt
        self.p += self.v * dt
        if self.baro_alt is not None and self.alt0 is not None and m.fields_updated & BARO == BARO:
            self.p[2] += 0.2 * (-(self.baro_alt - self.alt0) - self.p[2])
        u = self._control(w, sp, dt, R) if armed else np.zeros(4)
        self.log.append((self.t_s, self.p.copy(), np.array(sp)))
        self._answer(u, armed)

    def _initial_attitude(self, f: np.ndarray, mag: np.ndarray) -> np.ndarray:
        roll = math.atan2(-f[1], -f[2])
        pitch = math.atan2(f[0], math.hypot(f[1], f[2]))
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        mx = mag[0] * cp + mag[1] * sr * sp + mag[2] * cr * sp
        my = mag[1] * cr - mag[2] * sr
        yaw = math.atan2(-my, mx) + self.decl
        return np.array(quat_from_euler(roll, pitch, yaw))

    def _gps(self, m: M.MAVLink_hil_gps_message) -> None:
        lat, lon = m.lat * 1e-7, m.lon * 1e-7
        if self.alt0 is None:  # disarmed: the origin is the mean of the fixes so far
            self._fixes.append((lat, lon))
            self.origin = (sum(f[0] for f in self._fixes) / len(self._fixes),
                           sum(f[1] for f in self._fixes) / len(self._fixes))  # fmt: skip
        north = math.radians(lat - self.origin[0]) * EARTH_RADIUS_M
        coslat = math.cos(math.radians(self.origin[0]))
        east = math.radians(lon - self.origin[1]) * EARTH_RADIUS_M * coslat
        v_gps = np.array([m.vn, m.ve, m.vd]) * 0.01
        self.p[0] += 0.3 * (north - self.p[0])
        self.p[1] += 0.3 * (east - self.p[1])
        self.v += 0.4 * (v_gps - self.v)

    # ---------------------------------------------------------- controller
    def _control(self, w: np.ndarray, sp: tuple, dt: float, R: np.ndarray) -> np.ndarray:
        """Motor outputs from the estimate (R: dcm of the attitude estimate)."""
        pos_err = np.array(sp) - self.p
        vel_sp = np.clip(1.0 * pos_err, -1.0, 1.0)
        vel_err = vel_sp - self.v
        self.vel_i = np.clip(self.vel_i + vel_err * dt, -2.0, 2.0)
        acc_sp = 2.0 * vel_err + 0.6 * self.vel_i
        thrust_ned = self.mass * (acc_sp - np.array([0.0, 0.0, G]))  # force the rotors must make
        body_z = -thrust_ned / norm(thrust_ned)
        collective = float(-thrust_ned @ R[:, 2])  # along -z_body
        # attitude setpoint: body z from the thrust, yaw kept at its initial value (0 here)
        yaw_sp = self._yaw0 if hasattr(self, "_yaw0") else self._set_yaw0(R)
        x_c = np.array([math.cos(yaw_sp), math.sin(yaw_sp), 0.0])
        y_b = cross(body_z, x_c)
        y_b /= norm(y_b)
        x_b = cross(y_b, body_z)
        R_sp = np.column_stack([x_b, y_b, body_z])
        E = R_sp.T @ R - R.T @ R_sp  # attitude error (SO(3), Lee et al.)
        e_r = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])
        rate_sp = -6.0 * e_r
        alpha = 20.0 * (rate_sp - w)
        tau = self.J * alpha
        t_rotor = self.B_inv @ np.array([collective, *tau])
        t_rotor = np.clip(t_rotor, 0.0, self.t_max)
        return np.sqrt(t_rotor / self.t_max)  # THR_MDL_FAC 1: thrust ~ u^2

    def _set_yaw0(self, R: np.ndarray) -> float:
        self._yaw0 = math.atan2(R[1, 0], R[0, 0])
        return self._yaw0

    def _answer(self, u: np.ndarray, armed: bool) -> None:
        controls = [float(x) for x in u] + [0.0] * (16 - len(u))
        mode = 1 | (128 if armed else 0)
        self._send(M.MAVLink_hil_actuator_controls_message(
            self.checks.last_sensor_us or 0, controls, mode, 1))  # fmt: skip
        self.checks.answer_sent()
