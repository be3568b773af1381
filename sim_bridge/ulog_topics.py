"""What sim_bridge logs in its ULog (``DIR/sim_bridge.ulg``): PX4's topics where they
exist, with PX4's names, fields, frames and units (msg/*.msg of PX4-Autopilot; a
subset of their fields), at PX4's default logging intervals (src/modules/logger/
logged_topics.cpp, commit af8d1c9c, the default profile and its SITL additions),
plus the truth.

- vehicle_local_position (100 ms), vehicle_attitude (50 ms), vehicle_angular_velocity
  (20 ms): the published state (noisy with ``--noise``), NED / FRD;
- vehicle_local_position_groundtruth (100 ms), vehicle_attitude_groundtruth (10 ms),
  vehicle_angular_velocity_groundtruth (20 ms): the plant's state, NED / FRD;
- actuator_motors (20 ms): the commanded rotor speeds as u = (w - w_min) / (w_max -
  w_min) (the HIL_ACTUATOR_CONTROLS scaling), airframe order; NaN when disarmed and
  for controls 5..12;
- vehicle_rates_setpoint (20 ms), vehicle_attitude_setpoint (50 ms): the onboard
  loops' setpoints (NaN when a direct level, motors or thrust_torque, bypasses them);
- vehicle_status (on change, and every 1 s): arming_state, nav_state (PX4's numbers),
  failsafe;
- sim_truth (every truth row): truth.csv's state, rotor command and disturbance
  columns under their names (TRUTH_STATE, TRUTH_DISTURBANCE), float64
  (world ENU / body FLU).

A published-state topic is logged at the first truth row at or after its due time
at which the vehicle had built a new published state. Timestamps are the vehicle
time [us] of the sample (boot time, as in the MAVLink messages). STATUSTEXTs are
logged strings ('L'); the MAVLink parameters are the initial parameters, and one
changed while running is logged again (checked once per second).
"""

from __future__ import annotations

import math
from pathlib import Path

from quadcore.wire.scales import WireScales, motor_u_from_speed
from sim_bridge.fc.modes import Mode
from sim_bridge.fc.setpoints import MotorsSetpoint, ThrustTorqueSetpoint
from sim_bridge.ulog import Topic, ULogWriter, logged_string, parameter

NAN = math.nan
F, D, U8, U64, B = "float", "double", "uint8_t", "uint64_t", "bool"
T0 = ((U64, "timestamp"), (U64, "timestamp_sample"))

LOCAL_POSITION_FIELDS = T0 + (
    (B, "xy_valid"), (B, "z_valid"), (B, "v_xy_valid"), (B, "v_z_valid"),
    (F, "x"), (F, "y"), (F, "z"), (F, "vx"), (F, "vy"), (F, "vz"),
    (F, "heading"), (B, "xy_global"), (B, "z_global"),
    (D, "ref_lat"), (D, "ref_lon"), (F, "ref_alt"),
)  # fmt: skip
ATTITUDE_FIELDS = T0 + (("float[4]", "q"),)
ANGULAR_VELOCITY_FIELDS = T0 + (("float[3]", "xyz"),)
TRUTH_STATE = (
    "px_enu_m",
    "py_enu_m",
    "pz_enu_m",
    "vx_enu_m_s",
    "vy_enu_m_s",
    "vz_enu_m_s",
    "qw_enu_flu",
    "qx_enu_flu",
    "qy_enu_flu",
    "qz_enu_flu",
    "p_flu_rad_s",
    "q_flu_rad_s",
    "r_flu_rad_s",
    "w1_rad_s",
    "w2_rad_s",
    "w3_rad_s",
    "w4_rad_s",
    "w1_cmd_rad_s",
    "w2_cmd_rad_s",
    "w3_cmd_rad_s",
    "w4_cmd_rad_s",
)  # fmt: skip  (truth.csv's names: sim_bridge/logs.py)
TRUTH_DISTURBANCE = (
    "dist_ax_enu_m_s2", "dist_ay_enu_m_s2", "dist_az_enu_m_s2",
    "dist_tx_flu_N_m", "dist_ty_flu_N_m", "dist_tz_flu_N_m",
)  # fmt: skip

# (topic, logging interval [us]; 0: every truth row)
_TOPICS = (
    (Topic("vehicle_local_position", LOCAL_POSITION_FIELDS), 100_000),
    (Topic("vehicle_attitude", ATTITUDE_FIELDS), 50_000),
    (Topic("vehicle_angular_velocity", ANGULAR_VELOCITY_FIELDS), 20_000),
    (Topic("vehicle_local_position_groundtruth", LOCAL_POSITION_FIELDS), 100_000),
    (Topic("vehicle_attitude_groundtruth", ATTITUDE_FIELDS), 10_000),
    (Topic("vehicle_angular_velocity_groundtruth", ANGULAR_VELOCITY_FIELDS), 20_000),
    (Topic("actuator_motors", T0 + (("uint16_t", "reversible_flags"), ("float[12]", "control"))),
     20_000),
    (Topic("vehicle_rates_setpoint", ((U64, "timestamp"), (F, "roll"), (F, "pitch"), (F, "yaw"),
                                      ("float[3]", "thrust_body"), (B, "reset_integral"))),
     20_000),
    (Topic("vehicle_attitude_setpoint", ((U64, "timestamp"), (F, "yaw_sp_move_rate"),
                                         ("float[4]", "q_d"), ("float[3]", "thrust_body"),
                                         (B, "reset_integral"))),
     50_000),
    (Topic("vehicle_status", ((U64, "timestamp"), (U64, "armed_time"), (U64, "takeoff_time"),
                              (U8, "arming_state"), (U8, "nav_state"), (B, "failsafe"),
                              (U8, "system_type"), (U8, "system_id"), (U8, "component_id"),
                              (B, "pre_flight_checks_pass"))),
     1_000_000),
    (Topic("sim_truth", ((U64, "timestamp"),) + tuple((D, n) for n in TRUTH_STATE
                                                       + TRUTH_DISTURBANCE)), 0),
)  # fmt: skip
TOPICS = tuple(t for t, _ in _TOPICS)
INTERVAL_US = tuple(i for _, i in _TOPICS)
(LPOS, ATT, RATES, LPOS_GT, ATT_GT, RATES_GT, MOTORS, RATES_SP, ATT_SP, STATUS,
 TRUTH) = range(len(TOPICS))  # fmt: skip
# vehicle_status.nav_state (PX4 msg/VehicleStatus.msg)
NAV_STATE = {Mode.HOLD: 4, Mode.OFFBOARD: 14, Mode.TAKEOFF: 17, Mode.LAND: 18}
ARMING_STATE_DISARMED, ARMING_STATE_ARMED = 1, 2
_DIRECT = (MotorsSetpoint, ThrustTorqueSetpoint)  # levels with no rate/attitude setpoint
_NAN3, _NAN4, _NAN8, _NAN12 = (NAN,) * 3, (NAN,) * 4, (NAN,) * 8, (NAN,) * 12


def _take(due: list[int], i: int, t_us: int) -> bool:
    """Is topic i due at t_us? If so its next time, on its interval's grid (so that
    the 4 ms truth rows give the topic its rate on average) unless it fell behind."""
    if t_us < due[i]:
        return False
    d = due[i] + INTERVAL_US[i]
    due[i] = d if d > t_us else t_us + INTERVAL_US[i]
    return True


def _yaw(q: tuple[float, float, float, float]) -> float:
    """Z-Y-X yaw of q_ned_frd [rad], as vehicle_local_position.heading."""
    return math.atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]))


# 'I' messages: what Flight Review and pyulog's ulog_info show; ver_sw_release is the
# version AUTOPILOT_VERSION claims (link/telemetry.py), 0xAABBCCTT = 1.15.0 release
INFOS: dict[str, str | int] = {
    "sys_name": "sim_bridge",
    "ver_hw": "SIM_BRIDGE",
    "ver_sw_release": 0x010F00FF,
    "sys_os_name": "Linux",
}


class VehicleULog:
    """The ULog of one run: :meth:`sample` queues the topics of the vehicle's current
    step (call it with the truth row); the writer packs them in ``drain``."""

    def __init__(self, path: Path, infos: dict[str, str | int] = INFOS) -> None:
        self.writer = ULogWriter(path, TOPICS, infos)
        self._params: dict[str, tuple[float, bool]] | None = None
        self._due = [0] * len(TOPICS)  # next logging time [us] per topic
        self._snap_t: float | None = None  # the published state last logged
        self._status: tuple | None = None
        self._takeoff_us = 0

    def truth_row(
        self, t_s: float, x: list[float], w_cmd: tuple[float, ...], dist: tuple[float, ...]
    ) -> None:
        """Queue sim_truth: the row truth.csv gets (the state at t_s, the rotor
        command and disturbance over the step from t_s)."""
        self.writer.write(TRUTH, (round(t_s * 1e6), *x[:17], *w_cmd, *dist))

    def sample(self, v, server) -> None:  # noqa: ANN001 - Vehicle, VehicleServer
        """Queue the topics due at the vehicle's current step (a truth row; sim_truth
        itself comes from :meth:`truth_row` once the step is integrated)."""
        t_us = round(v.t_s * 1e6)
        if self._params is None:
            self._start(v, server)
        self._groundtruth(v, t_us)
        self._published(server.last_snapshot, t_us)
        self._actuators(v, t_us)
        self._vehicle_status(v, server, t_us)
        self.texts(server, t_us)

    def texts(self, server, t_us: int) -> None:  # noqa: ANN001 - VehicleServer
        """The STATUSTEXTs said since the last sample, as logged strings (also at the
        end: what the FC said after the last step, e.g. "Disarmed" before a stop)."""
        if server.log_texts:
            for severity, text in server.drain_log_texts():
                self.writer.write_raw(logged_string(severity, t_us, text))

    def _start(self, v, server) -> None:  # noqa: ANN001
        """At the first sample: the parameters, the local frame's reference, the scales."""
        server.log_texts = []  # STATUSTEXTs from now on, for 'L' messages
        self._params = self._param_values(server)
        self.writer.parameters(
            [(n, val, is_int) for n, (val, is_int) in self._params.items()]
            + [("MAV_TYPE", 2, True)]  # quadrotor (Flight Review reads it)
        )
        b = server.builder
        self._ref = (True, True, b.lat0, b.lon0, b.alt0)
        self._scales = WireScales.from_vehicle(v.params)

    def _groundtruth(self, v, t_us: int) -> None:  # noqa: ANN001
        due, w = self._due, self.writer.write
        if t_us >= due[ATT_GT] or t_us >= due[RATES_GT] or t_us >= due[LPOS_GT]:
            st = v.state_ned()
            if _take(due, ATT_GT, t_us):
                w(ATT_GT, (t_us, t_us, *st.q_ned_frd))
            if _take(due, RATES_GT, t_us):
                w(RATES_GT, (t_us, t_us, *st.omega_frd_rad_s))
            if _take(due, LPOS_GT, t_us):
                w(LPOS_GT, (t_us, t_us, True, True, True, True, *st.pos_ned_m, *st.vel_ned_m_s,
                            _yaw(st.q_ned_frd), *self._ref))  # fmt: skip

    def _published(self, snap, t_us: int) -> None:  # noqa: ANN001
        """The newest published state (with its noise), if one was built since."""
        due, w = self._due, self.writer.write
        if snap is None or snap.t_s == self._snap_t:
            return
        if not (t_us >= due[RATES] or t_us >= due[ATT] or t_us >= due[LPOS]):
            return
        self._snap_t = snap.t_s
        s_us = round(snap.t_s * 1e6)
        if _take(due, RATES, t_us):
            w(RATES, (s_us, s_us, *snap.omega_frd_rad_s))
        if _take(due, ATT, t_us):
            w(ATT, (s_us, s_us, *snap.q_ned_frd))
        if _take(due, LPOS, t_us):
            w(LPOS, (s_us, s_us, True, True, True, True, *snap.pos_ned_m, *snap.vel_ned_m_s,
                     _yaw(snap.q_ned_frd), *self._ref))  # fmt: skip

    def _actuators(self, v, t_us: int) -> None:  # noqa: ANN001
        """actuator_motors and the setpoints the loops follow."""
        due, w = self._due, self.writer.write
        if not (t_us >= due[MOTORS] or t_us >= due[ATT_SP]):
            return
        c, ob = v.commander, v.onboard
        loops = c.armed and not (c.mode is Mode.OFFBOARD and isinstance(v.setpoint, _DIRECT))
        thrust = (0.0, 0.0, -ob.thrust_norm) if loops else _NAN3
        if _take(due, MOTORS, t_us):  # and vehicle_rates_setpoint (the same interval)
            if c.armed:
                w(MOTORS, (t_us, t_us, 0, *motor_u_from_speed(v.w_cmd, self._scales), *_NAN8))
            else:
                w(MOTORS, (t_us, t_us, 0, *_NAN12))
            w(RATES_SP, (t_us, *(ob.rate_sp if loops else _NAN3), *thrust, False))
        if _take(due, ATT_SP, t_us):
            qsp = ob.q_sp if loops and ob.q_sp is not None else _NAN4
            w(ATT_SP, (t_us, ob.yaw_ff if loops else NAN, *qsp, *thrust, False))

    def _vehicle_status(self, v, server, t_us: int) -> None:  # noqa: ANN001
        """vehicle_status on a change of arming, mode or failsafe, else once a second."""
        c, due = v.commander, self._due
        status = (c.armed, c.mode, c.failsafe)
        if status == self._status and t_us < due[STATUS]:
            return
        due[STATUS] = t_us + INTERVAL_US[STATUS]
        if c.armed and not v.landed and self._takeoff_us == 0:
            self._takeoff_us = t_us
        self._status = status
        self.writer.write(STATUS, (
            t_us, round(c.armed_at_t * 1e6) if c.armed else 0, self._takeoff_us,
            ARMING_STATE_ARMED if c.armed else ARMING_STATE_DISARMED,
            NAV_STATE[c.mode], c.failsafe, 2, 1, 1,
            c.armed or c.arming_denial(v.t_s, v.landed) is None,
        ))  # fmt: skip
        self._log_param_changes(server)

    def _log_param_changes(self, server) -> None:  # noqa: ANN001
        """A parameter changed since the last check is logged again."""
        now = self._param_values(server)
        for name, (val, is_int) in now.items():
            if self._params.get(name) != (val, is_int):
                self.writer.write_raw(parameter(name, val, is_int))
        self._params = now

    @staticmethod
    def _param_values(server) -> dict[str, tuple[float, bool]]:  # noqa: ANN001
        from sim_bridge.link.params import MAV_PARAM_TYPE_INT32

        return {d.name: (d.get(), d.ptype == MAV_PARAM_TYPE_INT32) for d in server.params.defs}

    def drain(self) -> None:
        self.writer.drain()

    def flush(self) -> None:
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()
