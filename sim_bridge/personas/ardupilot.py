"""The ArduCopter persona: the one vehicle core speaking as ArduCopter does.

Written from ArduPilot/ardupilot's own source as stored in the code index (2025
master; ArduCopter 4.5/4.6 parameter names): libraries/GCS_MAVLink/GCS_Common.cpp
(HEARTBEAT, COMMAND_ACK results, SET_MESSAGE_INTERVAL / REQUEST_MESSAGE /
GET_MESSAGE_INTERVAL, arming, STATUSTEXT chunking, TIMESYNC, the mavlink id ->
ap_message map: no ODOMETRY, no ACTUATOR_OUTPUT_STATUS), GCS_MAVLink_Parameters.cpp
(commit 07874551: the SRn_ stream groups, Copter's default rates all 0),
GCS_Param.cpp (REQUEST_DATA_STREAM, PARAM_SET), GCS_Signing.cpp (unsigned
RADIO_STATUS / RADIO only, SETUP_SIGNING), ArduCopter/GCS_MAVLink_Copter.cpp (commit
00132531: base_mode, system_status, NAV_TAKEOFF, setpoint reading, capabilities,
landed_state), ArduCopter/mode*.cpp, AP_Arming_Copter.cpp (fc/ardupilot_commander.py
cites them). docs/sim_bridge.md ("ArduPilot persona") lists what a client notices
that differs from ArduCopter.
"""

from __future__ import annotations

import math

from sim_bridge.fc import ardupilot_setpoints as aps
from sim_bridge.fc import setpoints as sp
from sim_bridge.fc.ardupilot_commander import ApMode
from sim_bridge.fc.commander import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_UNSUPPORTED,
    SEVERITY_INFO,
)
from sim_bridge.fc.loops import yaw_of
from sim_bridge.link.codec import COMPID, SYSID, mavlink
from sim_bridge.link.params import ParamDef
from sim_bridge.link.telemetry import (
    PREARM_CHECK,
    SENSORS,
    Status,
    TelemetryBuilder,
    TelemetryScheduler,
)
from sim_bridge.personas import ardupilot_params as app
from sim_bridge.personas.base import Persona
from sim_bridge.vehicle import Snapshot

M = mavlink
FORCE_ARM, FORCE_ARM_DISARM = 2989, 21196  # GCS_MAVLINK magic_force_arm(_disarm)_value
SYS_STANDBY, SYS_ACTIVE, SYS_CRITICAL = 3, 4, 5
SETPOINT_TYPES = frozenset({"SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED"})
SETPOINT_IDS = frozenset({82, 84})
# the state of each lockstep period: rotor speeds, then position, then attitude
HANDSHAKE = (
    M.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
)
# GCS_Signing.cpp accept_list: unsigned RADIO_STATUS and RADIO only
UNSIGNED_ALLOWED = frozenset({109, 166})
SCHED_LOOP_RATE_HZ = 400.0

# the SRn_ groups (GCS_MAVLink_Parameters.cpp STREAM_*_msgs) of the messages this
# emulation has; the others of each group are absent (docs/sim_bridge.md)
GROUP_MSGS: dict[str, tuple[int, ...]] = {
    "RAW_SENS": (27, 29),  # RAW_IMU, SCALED_PRESSURE
    "EXT_STAT": (1, 125, 152, 24),  # SYS_STATUS, POWER_STATUS, MEMINFO, GPS_RAW_INT
    "RC_CHAN": (36, 65),  # SERVO_OUTPUT_RAW, RC_CHANNELS
    "RAW_CTRL": (),
    "POSITION": (33, 32),  # GLOBAL_POSITION_INT, LOCAL_POSITION_NED
    "EXTRA1": (30, 11030),  # ATTITUDE, ESC_TELEMETRY_1_TO_4
    "EXTRA2": (74,),  # VFR_HUD
    "EXTRA3": (2, 147, 193, 241),  # SYSTEM_TIME, BATTERY_STATUS, EKF_STATUS_REPORT, VIBRATION
    "PARAMS": (),
    "ADSB": (),
}
# REQUEST_DATA_STREAM req_stream_id -> group (GCS_Param.cpp handle_request_data_stream)
DATA_STREAM_GROUP = {1: "RAW_SENS", 2: "EXT_STAT", 3: "RC_CHAN", 4: "RAW_CTRL",
                     6: "POSITION", 10: "EXTRA1", 11: "EXTRA2", 12: "EXTRA3"}  # fmt: skip
# messages only SET_MESSAGE_INTERVAL / REQUEST_MESSAGE reach (in the ap_message map,
# in no group): HEARTBEAT, ATTITUDE_QUATERNION, GPS_GLOBAL_ORIGIN, HIGHRES_IMU,
# ATTITUDE_TARGET, HOME_POSITION, EXTENDED_SYS_STATE
INTERVAL_ONLY = (0, 31, 49, 105, 83, 242, 245)
STREAM_IDS = tuple(m for ms in GROUP_MSGS.values() for m in ms) + INTERVAL_ONLY + (111,)
REQUESTABLE = frozenset(STREAM_IDS) - {111} | {M.MAVLINK_MSG_ID_AUTOPILOT_VERSION}
GROUP_OF = {m: g for g, ms in GROUP_MSGS.items() for m in ms}
TIMESYNC_INTERVAL_S = 10.0  # GCS_MAVLINK::_timesync_request.interval_ms
# ArduCopter capabilities (GCS_MAVLink_Copter.cpp capabilities() + GCS_Common.cpp) of
# what exists here: no missions, fence, rally, terrain, flight termination
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_FTP
)
FW_VERSION = (4, 6, 0)
FW_STRING = "ArduCopter V4.6.0 (sim_bridge)"
# MAV_SYS_STATUS: gyro, accel, mag, baro, GPS, angular rate / attitude / yaw / z /
# xy control, motor outputs, AHRS (0x200000), pre-arm check
AP_CONTROL = 0x400 | 0x800 | 0x1000 | 0x2000 | 0x4000 | 0x8000 | 0x200000
EKF_FLAGS_OK = 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512  # 831: what SITL shows when healthy


def interval_ms_for_rate(rate_hz: int) -> int:
    """GCS_MAVLINK::get_interval_for_stream: 1000 / rate [ms], 0 off, at most 60 s."""
    if rate_hz == 0:
        return 0
    ret = 1000 // rate_hz if rate_hz > 0 else 60000
    return min(ret, 60000)


def cap_interval_ms(interval_ms: int, loop_rate_hz: float = SCHED_LOOP_RATE_HZ) -> int:
    """GCS_MAVLINK::cap_message_interval: no faster than 0.8 x SCHED_LOOP_RATE."""
    loop_us = 1e6 / loop_rate_hz
    if interval_ms == 0:
        return 0
    if interval_ms * 800 < loop_us:
        return int(loop_us / 800.0)
    return interval_ms


class ArduPilotBuilder(TelemetryBuilder):
    """ArduCopter's messages (GCS_Common.cpp send_*); the shared builder's where
    they agree (ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, GPS_RAW_INT,
    GLOBAL_POSITION_INT, EXTENDED_SYS_STATE, BATTERY_STATUS)."""

    status_messages = frozenset({0, 1, 74, 245, 83})
    state_messages = frozenset(
        {30, 31, 32, 33, 24, 105, 27, 29, 74, 11030, 36, 241, 2, 193, 242, 49}
    )

    def __init__(self, persona: ArduPilotPersona, *args) -> None:  # noqa: ANN002
        super().__init__(*args)
        self.persona = persona
        self.esc_count = 0
        own = ("SYS_STATUS", "VFR_HUD", "ESC_TELEMETRY_1_TO_4", "EKF_STATUS_REPORT",
               "POWER_STATUS", "MEMINFO", "SYSTEM_TIME", "VIBRATION", "RAW_IMU",
               "SCALED_PRESSURE", "SERVO_OUTPUT_RAW", "RC_CHANNELS", "GPS_GLOBAL_ORIGIN",
               "ATTITUDE_TARGET", "TIMESYNC")  # fmt: skip
        for name in own:
            self._builders[getattr(M, f"MAVLINK_MSG_ID_{name}")] = getattr(self, f"_{name.lower()}")

    def heartbeat(self, st: Status) -> M.MAVLink_message:
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA, st.base_mode,
            st.custom_mode, st.system_status, 3,
        )  # fmt: skip

    def autopilot_version(self) -> M.MAVLink_message:
        a, b, c = FW_VERSION
        version = (a << 24) | (b << 16) | (c << 8) | 255  # FIRMWARE_VERSION_TYPE_OFFICIAL
        return M.MAVLink_autopilot_version_message(
            CAPABILITIES, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18
        )

    def home_position(self, t_s: float) -> M.MAVLink_message:
        # GCS_MAVLINK::send_home_position: q NaN, approach 0, time_usec
        n, e, d = self.home_ned
        lat, lon = self.latlon_e7(n, e)
        nan4 = [math.nan] * 4
        return M.MAVLink_home_position_message(
            lat, lon, round((self.alt0 - d) * 1000), n, e, d, nan4, 0.0, 0.0, 0.0,
            int(t_s * 1e6),
        )  # fmt: skip

    # ArduCopter's own builders, over the shared ones (TelemetryBuilder._builders)
    def _sys_status(self, _s: Snapshot, st: Status) -> M.MAVLink_message:
        present = SENSORS | AP_CONTROL | PREARM_CHECK
        health = SENSORS | AP_CONTROL | (PREARM_CHECK if st.prearm_ok else 0)
        return M.MAVLink_sys_status_message(
            present, present, health, 200, 16200, -1, 100, 0, 0, 0, 0, 0, 0
        )

    def _vfr_hud(self, s: Snapshot, st: Status) -> M.MAVLink_message:
        # GCS_MAVLINK::send_vfr_hud: airspeed = GPS ground speed (no airspeed
        # sensor), heading [deg], throttle = motors' throttle x 100, AMSL, climb
        vn, ve, vd = s.vel_ned_m_s
        gs = math.hypot(vn, ve)
        hdg = int(math.degrees(yaw_of(s.q_ned_frd)) % 360.0)
        throttle = abs(int(st.thrust_norm * 100.0)) if st.armed else 0
        alt = self.alt0 - s.pos_ned_m[2]
        return M.MAVLink_vfr_hud_message(gs, gs, hdg, min(throttle, 100), alt, -vd)

    def _esc_telemetry_1_to_4(self, s: Snapshot, _st) -> M.MAVLink_message:
        rpm = [min(65535, round(w * 60.0 / (2.0 * math.pi))) for w in s.rotor_rad_s[:4]]
        self.esc_count = (self.esc_count + 1) & 0xFFFF
        return M.MAVLink_esc_telemetry_1_to_4_message(
            [0] * 4, [1620] * 4, [0] * 4, [0] * 4, rpm, [self.esc_count] * 4
        )

    def _ekf_status_report(self, _s: Snapshot, _st) -> M.MAVLink_message:
        return M.MAVLink_ekf_status_report_message(EKF_FLAGS_OK, 0.01, 0.01, 0.01, 0.01, 0.0)

    def _power_status(self, _s: Snapshot, _st) -> M.MAVLink_message:
        return M.MAVLink_power_status_message(5000, 0, 0)

    def _meminfo(self, _s: Snapshot, _st) -> M.MAVLink_message:
        return M.MAVLink_meminfo_message(0, 65535, 200000)

    def _system_time(self, s: Snapshot, _st) -> M.MAVLink_message:
        return M.MAVLink_system_time_message(0, int(s.t_s * 1000.0))

    def _vibration(self, s: Snapshot, _st) -> M.MAVLink_message:
        return M.MAVLink_vibration_message(int(round(s.t_s * 1e6)), 0.0, 0.0, 0.0, 0, 0, 0)

    def _raw_imu(self, s: Snapshot, _st) -> M.MAVLink_message:
        ax, ay, az = s.accel_frd_m_s2
        p, q, r = s.omega_frd_rad_s
        mg = 1000.0 / 9.80665
        return M.MAVLink_raw_imu_message(
            int(round(s.t_s * 1e6)), _i16(ax * mg), _i16(ay * mg), _i16(az * mg),
            _i16(p * 1000), _i16(q * 1000), _i16(r * 1000), 0, 0, 0, 0, 2500,
        )  # fmt: skip

    def _scaled_pressure(self, s: Snapshot, _st) -> M.MAVLink_message:
        alt = self.alt0 - s.pos_ned_m[2]
        press_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return M.MAVLink_scaled_pressure_message(int(s.t_s * 1000.0), press_hpa, 0.0, 2500, 0)

    def _servo_output_raw(self, s: Snapshot, _st) -> M.MAVLink_message:
        pw = self.persona.pwm_us(s.rotor_rad_s)
        t_us = int(round(s.t_s * 1e6))
        return M.MAVLink_servo_output_raw_message(
            t_us & 0xFFFFFFFF, 0, *pw, *([0] * (8 - len(pw))), *([0] * 8)
        )

    def _rc_channels(self, s: Snapshot, _st) -> M.MAVLink_message:  # no RC receiver
        return M.MAVLink_rc_channels_message(int(s.t_s * 1000.0), 0, *([0] * 18), 255)

    def _gps_global_origin(self, s: Snapshot, _st) -> M.MAVLink_message:
        lat, lon = self.latlon_e7(0.0, 0.0)
        return M.MAVLink_gps_global_origin_message(
            lat, lon, round(self.alt0 * 1000), int(round(s.t_s * 1e6))
        )

    def _attitude_target(self, s: Snapshot, _st) -> M.MAVLink_message:
        on = self.persona.server.vehicle.onboard
        q = on.q_sp if on.q_sp is not None else s.q_ned_frd
        return M.MAVLink_attitude_target_message(
            int(s.t_s * 1000.0), 0, list(q), *on.rate_sp, on.thrust_norm
        )

    def _timesync(self, s: Snapshot, _st) -> M.MAVLink_message:
        # GCS_MAVLINK::timesync_timestamp_ns: micros x 1000 + the system id
        return M.MAVLink_timesync_message(0, int(round(s.t_s * 1e9)) + SYSID)


class ArduPilotPersona(Persona):
    name = "ardupilot"
    setpoint_types = SETPOINT_TYPES
    setpoint_ids = SETPOINT_IDS
    # + HEARTBEAT, SET_MODE, REQUEST_DATA_STREAM, SETUP_SIGNING, NAMED_VALUE_FLOAT
    # (the lockstep tick)
    handled_ids = SETPOINT_IDS | {0, 11, 66, 256, 251}
    handshake_ids = HANDSHAKE
    unsigned_allowed_ids = UNSIGNED_ALLOWED

    def __init__(self, server) -> None:  # noqa: ANN001
        super().__init__(server)
        v, cfg = server.vehicle, server.cfg
        if not hasattr(v, "ap_params"):
            raise ValueError("the ArduPilot persona needs a vehicle built with persona=ardupilot")
        self.ap = v.ap_params
        self.builder = ArduPilotBuilder(
            self, M.MAVLink(None, SYSID, COMPID), cfg.fc.home_lat_deg, cfg.fc.home_lon_deg,
            cfg.fc.home_alt_m, v.home_ned_m,
        )  # fmt: skip
        self.stream_rates: list[list[int]] = [[0] * len(app.STREAM_GROUPS)
                                              for _ in range(app.N_CHANNELS)]  # fmt: skip
        self.extra = app.default_extra()
        self.params = app.build_table(self.ap, v, self.stream_rates, self.extra, SYSID)
        self.channels: dict[object, int] = {}  # link address -> channel (SRn_)
        self.pwm = (cfg.ardupilot_json.pwm_min_us, cfg.ardupilot_json.pwm_max_us)
        self.new_signing_key: tuple[bytes, int] | None = None  # SETUP_SIGNING, for the shell
        self.apply_params()

    # ------------------------------------------------------------ status
    def status(self) -> Status:
        v, c = self.server.vehicle, self.server.vehicle.commander
        # GCS_MAVLINK_Copter::vehicle_system_status: CRITICAL on a failsafe,
        # STANDBY while landed (land_complete), else ACTIVE
        if c.failsafe:
            sys_status = SYS_CRITICAL
        else:
            sys_status = SYS_STANDBY if v.landed else SYS_ACTIVE
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if c.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if c.mode.name in ("HOLD", "LAND", "TAKEOFF") or (
            c.ap_mode is ApMode.GUIDED and c.override_setpoint is None
        ):
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED  # pos_control->is_active_NE()
        prearm = c.armed or c.arming_denial(v.t_s, v.landed) is None
        thrust = v.onboard.mixer.forward(v.w_cmd)[0] / v.onboard.thrust_max_N if c.armed else 0.0
        return Status(c.armed, c.custom_mode, sys_status, v.landed_state(), prearm, thrust,
                      base)  # fmt: skip

    def _channel(self, addr: object) -> int | None:
        ch = self.channels.get(addr)
        if ch is None:
            s = self.server
            if addr is not None and addr == s.gcs_addr:
                ch = 0
            else:
                used = set(self.channels.values())
                ch = next((i for i in range(1, app.N_CHANNELS) if i not in used), None)
            if ch is not None:
                self.channels[addr] = ch
        return ch

    def link_schedule(self, gcs: bool) -> TelemetryScheduler:
        """A channel's schedule: its SRn_ group rates (ArduCopter's defaults: all 0,
        so only HEARTBEAT at 1 Hz and a TIMESYNC every 10 s until a client asks)."""
        rates = dict.fromkeys(STREAM_IDS, 0.0)
        rates[M.MAVLINK_MSG_ID_HEARTBEAT] = 1.0
        rates[M.MAVLINK_MSG_ID_TIMESYNC] = 1.0 / TIMESYNC_INTERVAL_S
        return TelemetryScheduler(rates, STREAM_IDS)

    def link_created(self, addr: object, sched: TelemetryScheduler) -> None:
        ch = self._channel(addr)
        if ch is not None:
            for gi, group in enumerate(app.STREAM_GROUPS):
                self._set_group(sched, group, self.stream_rates[ch][gi], 0.0)

    def param_set_reply(self, d: ParamDef) -> None:
        self.server._param_value(d, 65535, every_link=True)  # index -1, every link

    def apply_params(self) -> None:
        app.apply_to_loops(self.ap, self.extra, self.server.vehicle)

    def pwm_us(self, rotor_rad_s: tuple[float, ...]) -> list[int]:
        """SERVO_OUTPUT_RAW: each motor's PWM, linear in rotor speed between
        ardupilot_json.pwm_min_us (w_min) and pwm_max_us (w_max); 0 disarmed."""
        v = self.server.vehicle
        if not v.commander.armed:
            return [0] * 4
        lo, hi = v.params.rotor_speed_min_rad_s, v.params.rotor_speed_max_rad_s
        a, b = self.pwm
        return [round(a + (b - a) * min(1.0, max(0.0, (w - lo) / (hi - lo)))) for w in rotor_rad_s]

    # -------------------------------------------------------- setpoints
    def read_setpoint(self, msg: M.MAVLink_message, mtype: str) -> sp.Setpoint | None:
        v = self.server.vehicle
        c = v.commander
        if not c.in_offboard:  # GCS_MAVLink_Copter: "exit if vehicle is not in Guided"
            return None
        stats = v.setpoint_stats
        if mtype == "SET_ATTITUDE_TARGET":
            out = aps.attitude_target(
                msg.type_mask, list(msg.q), (msg.body_roll_rate, msg.body_pitch_rate,
                msg.body_yaw_rate), msg.thrust, c.use_thrust, self.ap.WPNAV_SPEED_UP * 0.01,
                self.ap.WPNAV_SPEED_DN * 0.01, v.max_rate_rad_s, stats,
            )  # fmt: skip
            if not self.extra["ATC_ANGLE_BOOST"] and getattr(out, "angle_boost", False):
                out = type(out)(**{**out.__dict__, "angle_boost": False})
            return out
        st = v.state_ned()
        return aps.position_target_local_ned(
            msg.coordinate_frame, msg.type_mask, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz),
            (msg.afx, msg.afy, msg.afz), msg.yaw, msg.yaw_rate, st.pos_ned_m, st.vel_ned_m_s,
            yaw_of(st.q_ned_frd), stats,
        )  # fmt: skip

    # --------------------------------------------------------- commands
    @property
    def _commands(self) -> dict:
        """One method per command ArduCopter answers here."""
        return {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            M.MAV_CMD_DO_SET_MODE: self._do_set_mode,
            M.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            M.MAV_CMD_NAV_LAND: self._mode_command,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._mode_command,
            M.MAV_CMD_NAV_LOITER_UNLIM: self._mode_command,
            M.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._capabilities,
            M.MAV_CMD_GET_HOME_POSITION: self._home,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_interval_command,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_interval_command,
        }

    def _state_yaw(self):  # noqa: ANN202
        st = self.server.vehicle.state_ned()
        return st, yaw_of(st.q_ned_frd)

    def _arm_disarm(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        s = self.server
        v, c = s.vehicle, s.vehicle.commander
        if p[0] == 1.0:
            if s.deny_not_owner(msg, command, "Arming"):
                return
            force = p[1] in (FORCE_ARM, FORCE_ARM_DISARM)
            s.outcome(msg, command, c.arm(t, v.landed, force))
        elif p[0] == 0.0:
            s.outcome(msg, command, c.disarm(t, v.landed, p[1] == FORCE_ARM_DISARM))
        else:
            s.ack(msg, command, MAV_RESULT_UNSUPPORTED)

    def _do_set_mode(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        # _set_mode_common: CUSTOM_MODE_ENABLED -> set_mode(custom_mode) or FAILED
        base = int(p[0]) if _finite(p[0]) else 0
        if not base & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED or not _finite(p[1]):
            self.server.ack(msg, command, MAV_RESULT_DENIED)
            return
        self._set_mode(msg, command, int(p[1]), *self._state_yaw(), t)

    def _takeoff(self, msg: M.MAVLink_message, command: int, p: tuple, t: float) -> None:
        s = self.server
        v, c = s.vehicle, s.vehicle.commander
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if not s.ownership.allows_command(src, c.in_offboard):
            s.ack(msg, command, MAV_RESULT_DENIED)
            s.refused(src, "Takeoff")
            return
        # handle_MAV_CMD_NAV_TAKEOFF: p7 = altitude above home [m] (relative frame),
        # p3 = 0: the vehicle must navigate (ALT_HOLD cannot)
        st = v.state_ned()
        s.outcome(msg, command, c.takeoff(t, p[6], st.pos_ned_m, v.landed, p[2] == 0.0))

    def _mode_command(self, msg: M.MAVLink_message, command: int, _p: tuple, t: float) -> None:
        """NAV_LAND, NAV_RETURN_TO_LAUNCH, NAV_LOITER_UNLIM: the mode of that name."""
        mode = {M.MAV_CMD_NAV_LAND: ApMode.LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH: ApMode.RTL,
                M.MAV_CMD_NAV_LOITER_UNLIM: ApMode.LOITER}[command]  # fmt: skip
        self._set_mode(msg, command, int(mode), *self._state_yaw(), t)

    def _request_message(self, msg: M.MAVLink_message, command: int, p: tuple, _t) -> None:
        s = self.server
        mid = int(p[0]) if _finite(p[0]) else -1
        if mid == M.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            self._get_interval(msg, command, int(p[1]) if _finite(p[1]) else -1)
        elif mid in REQUESTABLE:
            s.send_once(mid)
            s.ack(msg, command, MAV_RESULT_ACCEPTED)
        else:
            s.ack(msg, command, MAV_RESULT_FAILED)

    def _capabilities(self, msg: M.MAVLink_message, command: int, p: tuple, _t) -> None:
        s = self.server
        if p[0] != 1.0:
            s.ack(msg, command, MAV_RESULT_FAILED)
            return
        s.send_once(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        s.ack(msg, command, MAV_RESULT_ACCEPTED)

    def _home(self, msg: M.MAVLink_message, command: int, _p: tuple, _t) -> None:
        s = self.server
        s.send_once(M.MAVLINK_MSG_ID_HOME_POSITION)
        s.send_once(M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
        s.ack(msg, command, MAV_RESULT_ACCEPTED)

    def _set_interval_command(self, msg: M.MAVLink_message, command: int, p: tuple, t: float):
        s = self.server
        if s.on_owner_link() and s.deny_not_owner(msg, command, "Interval change"):
            return
        s.ack(msg, command, self._set_interval(p, t))

    def _get_interval_command(self, msg: M.MAVLink_message, command: int, p: tuple, _t) -> None:
        self._get_interval(msg, command, int(p[0]) if _finite(p[0]) else -1)

    def _set_mode(self, msg, command: int, number: int, st, yaw: float, t: float) -> None:  # noqa: ANN001
        s = self.server
        c = s.vehicle.commander
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        # ownership: LOITER, BRAKE, LAND, RTL stay open to everyone
        safe = number in (ApMode.LOITER, ApMode.BRAKE, ApMode.LAND, ApMode.RTL)
        if not s.ownership.allows_command(src, c.in_offboard, safe):
            s.ack(msg, command, MAV_RESULT_DENIED)
            s.refused(src, "Mode change")
            return
        was_guided = c.in_offboard
        o = c.set_mode(t, number, st.pos_ned_m, yaw)
        if o.accepted and c.in_offboard and not was_guided:
            s.claim_offboard(msg)
        s.ownership.sync(c.in_offboard)
        s.outcome(msg, command, o)

    def _set_interval(self, p: tuple, t: float) -> int:
        """GCS_MAVLINK::set_message_interval on the requester's channel."""
        s = self.server
        if _finite(p[2]) and p[2] != 0.0:  # param3 must be 0
            return MAV_RESULT_DENIED
        mid = int(p[0]) if _finite(p[0]) else -1
        if mid not in STREAM_IDS or mid == M.MAVLINK_MSG_ID_TIMESYNC or not _finite(p[1]):
            s.text(SEVERITY_INFO, f"No ap_message for mavlink id ({mid})")  # SITL only
            return MAV_RESULT_DENIED
        us = int(p[1])
        sched = s.link(s._rx_addr)
        if us == 0:
            group = GROUP_OF.get(mid)
            ch = self._channel(s._rx_addr)
            if mid == M.MAVLINK_MSG_ID_HEARTBEAT:
                ms = 1000
            elif group is not None and ch is not None:
                ms = interval_ms_for_rate(self.stream_rates[ch][app.STREAM_GROUPS.index(group)])
            else:
                ms = 0
        elif us == -1:
            ms = 0
        elif us < 0:
            return MAV_RESULT_DENIED
        elif us < 1000:
            ms = 1
        else:
            ms = min(us // 1000, 60000)
        if ms != 0 and cap_interval_ms(ms) > ms:
            s.text(
                SEVERITY_INFO,
                f"Requested rate for message ID {mid} too fast. Increase SCHED_LOOP_RATE",
            )
            return MAV_RESULT_DENIED  # fmt: skip
        sched.set_interval_s(mid, ms * 1e-3 if ms else None, t)
        return MAV_RESULT_ACCEPTED

    def _get_interval(self, msg, command: int, mid: int) -> None:  # noqa: ANN001
        s = self.server
        sched = s.link(s._rx_addr)
        if mid not in STREAM_IDS or mid == M.MAVLINK_MSG_ID_TIMESYNC:
            s.outbox.append(M.MAVLink_message_interval_message(mid & 0xFFFF, 0))
            s.ack(msg, command, MAV_RESULT_FAILED)
            return
        iv = sched.interval_s.get(mid)
        us = -1 if iv is None else round(iv * 1e3) * 1000
        s.outbox.append(M.MAVLink_message_interval_message(mid, us))
        s.ack(msg, command, MAV_RESULT_ACCEPTED)

    def _set_group(self, sched: TelemetryScheduler, group: str, rate: int, t: float) -> None:
        ms = cap_interval_ms(interval_ms_for_rate(rate))
        for mid in GROUP_MSGS[group]:
            sched.set_interval_s(mid, ms * 1e-3 if ms else None, t)

    # ------------------------------------------------------------ others
    def is_lockstep_tick(self, msg: M.MAVLink_message) -> bool:
        """NAMED_VALUE_FLOAT "LOCKSTEP": a client with no setpoint to give (while the
        autopilot flies its takeoff) answers the lockstep step with it; ArduCopter
        would only log it (docs/sim_bridge.md, lockstep)."""
        return msg.get_type() == "NAMED_VALUE_FLOAT" and _name(msg.name) == "LOCKSTEP"

    def handle_other(self, msg: M.MAVLink_message, mtype: str, t: float) -> None:
        handler = {
            "HEARTBEAT": self._on_gcs_heartbeat,
            "SET_MODE": self._on_set_mode,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "SETUP_SIGNING": self._on_setup_signing,
        }.get(mtype)
        if handler is not None:
            handler(msg, t)

    def _on_gcs_heartbeat(self, msg: M.MAVLink_message, t: float) -> None:
        self.server.vehicle.commander.on_gcs_heartbeat(t, msg.get_srcSystem())

    def _on_set_mode(self, msg: M.MAVLink_message, t: float) -> None:
        # GCS_MAVLINK::handle_set_mode: _set_mode_common, then a COMMAND_ACK whose
        # command is the message id 11 ("extraordinarily improper", says the source)
        if msg.target_system != SYSID:
            return
        if not msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.server.ack(msg, M.MAVLINK_MSG_ID_SET_MODE, MAV_RESULT_DENIED)
            return
        self._set_mode(msg, M.MAVLINK_MSG_ID_SET_MODE, int(msg.custom_mode), *self._state_yaw(), t)

    def _on_request_data_stream(self, msg: M.MAVLink_message, t: float) -> None:
        s = self.server
        if msg.target_system not in (0, SYSID) or msg.target_component not in (0, COMPID):
            return
        if msg.start_stop not in (0, 1):
            return
        rate = msg.req_message_rate if msg.start_stop == 1 else 0
        rate = rate - 65536 if rate > 32767 else rate  # an int16 in ArduPilot
        if msg.req_stream_id == 0:  # MAV_DATA_STREAM_ALL: every group but PARAMS
            groups = [g for g in app.STREAM_GROUPS if g != "PARAMS"]
        elif msg.req_stream_id in DATA_STREAM_GROUP:
            groups = [DATA_STREAM_GROUP[msg.req_stream_id]]
        else:
            return
        ch = self._channel(s._rx_addr)
        sched = s.link(s._rx_addr)
        for g in groups:
            if ch is not None:
                self.stream_rates[ch][app.STREAM_GROUPS.index(g)] = rate
            self._set_group(sched, g, rate, t)

    def _on_setup_signing(self, msg: M.MAVLink_message, _t: float) -> None:
        if msg.target_system not in (0, SYSID):
            return
        self.new_signing_key = (bytes(msg.secret_key), int(msg.initial_timestamp))


def _name(raw: str | bytes) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode(errors="replace")
    return raw.split("\x00", 1)[0]


def _finite(v: float) -> bool:
    return v is not None and math.isfinite(v)


def _i16(v: float) -> int:
    return max(-32767, min(32767, round(v)))
