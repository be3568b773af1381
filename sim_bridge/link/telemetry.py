"""Telemetry: per-message schedules in vehicle time and the message builders.

Each peer link has its own schedule (a stream table), as each PX4 MAVLink instance
has its own mode and rates: the API link starts from the config's rates (PX4's
"onboard" mode defaults), the GCS link from PX4's "normal" mode defaults
(:data:`NORMAL_MODE_HZ`).

Every state message is stamped with the sample time of the state it carries
(vehicle boot time: ``time_boot_ms`` / ``time_usec``). Frames: world NED,
body FRD (the plant's ENU/FLU is converted in vehicle.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadcore.rotations import euler_from_quat, quat_conj, quat_rotate
from sim_bridge.config import TelemetryRatesSpec
from sim_bridge.link.codec import mavlink
from sim_bridge.vehicle import Snapshot

M = mavlink
EARTH_RADIUS_M = 6378137.0
MAG_NED_GAUSS = (0.21, 0.015, 0.43)  # roughly Zurich

# message id -> TelemetryRatesSpec field
STREAMS: dict[int, str] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: "heartbeat_hz",
    M.MAVLINK_MSG_ID_ATTITUDE: "attitude_hz",
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: "attitude_quaternion_hz",
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "local_position_ned_hz",
    M.MAVLINK_MSG_ID_ODOMETRY: "odometry_hz",
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global_position_int_hz",
    M.MAVLINK_MSG_ID_GPS_RAW_INT: "gps_raw_int_hz",
    M.MAVLINK_MSG_ID_HIGHRES_IMU: "highres_imu_hz",
    M.MAVLINK_MSG_ID_TIMESYNC: "timesync_hz",
    M.MAVLINK_MSG_ID_SYS_STATUS: "sys_status_hz",
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: "extended_sys_state_hz",
    M.MAVLINK_MSG_ID_ALTITUDE: "altitude_hz",
    M.MAVLINK_MSG_ID_HOME_POSITION: "home_position_hz",
    M.MAVLINK_MSG_ID_BATTERY_STATUS: "battery_status_hz",
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: "actuator_output_status_hz",
    M.MAVLINK_MSG_ID_VFR_HUD: "vfr_hud_hz",
}
# PX4's "normal" mode (the GCS link) defaults of these streams [Hz]: PX4-Autopilot
# src/modules/mavlink/mavlink_main.cpp (commit 51c6bbd5), Mavlink::task_main
# (HEARTBEAT 1 Hz on every link) and configure_streams_to_default, case
# MAVLINK_MODE_NORMAL. ACTUATOR_OUTPUT_STATUS stands in for ESC_STATUS (1 Hz there);
# streams the normal mode does not list are off (ATTITUDE_QUATERNION, ODOMETRY,
# HIGHRES_IMU, TIMESYNC).
NORMAL_MODE_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 0.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    M.MAVLINK_MSG_ID_ODOMETRY: 0.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 0.0,
    M.MAVLINK_MSG_ID_TIMESYNC: 0.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 1.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
}
# the streams built from the FC status (arming, mode, landed state)
STATUS_MESSAGES = frozenset(
    {
        M.MAVLINK_MSG_ID_HEARTBEAT,
        M.MAVLINK_MSG_ID_SYS_STATUS,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        M.MAVLINK_MSG_ID_VFR_HUD,  # throttle
    }
)
STATE_MESSAGES = frozenset(
    {
        M.MAVLINK_MSG_ID_ATTITUDE,
        M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        M.MAVLINK_MSG_ID_ODOMETRY,
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        M.MAVLINK_MSG_ID_GPS_RAW_INT,
        M.MAVLINK_MSG_ID_HIGHRES_IMU,
        M.MAVLINK_MSG_ID_ALTITUDE,
        M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
        M.MAVLINK_MSG_ID_VFR_HUD,
    }
)
MAX_INTERVAL_US = 2**31 - 1
# SET_MESSAGE_INTERVAL may not raise the sum of all stream rates of all links above
# this (the API link's defaults send ~370 msg/s, the GCS link's ~35; ODOMETRY at 1 kHz
# on top stays well inside)
MAX_TOTAL_RATE_HZ = 3000.0
REQUESTABLE = frozenset(STREAMS) | {M.MAVLINK_MSG_ID_AUTOPILOT_VERSION}

# AUTOPILOT_VERSION.capabilities: what this vehicle supports, named as PX4 names it
# (src/modules/mavlink/mavlink_main.cpp send_autopilot_capabilities). PARAM_ENCODE_BYTEWISE:
# INT32 parameters travel as their bytes in the float (link/params.py), as in PX4,
# which sets this bit since PX4-Autopilot PR #19447 (2022, "mavlink: set correct param
# capability"). FTP: FILE_TRANSFER_PROTOCOL is answered (link/ftp.py). PX4's mission,
# fence, rally and flight-termination bits are left out (not supported here), and its
# SET_ACTUATOR_TARGET (1024) is RESERVED3 in the MAVLink of pymavlink 2.4.50.
AUTOPILOT_CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_FTP
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)

SENSORS = 0x1 | 0x2 | 0x4 | 0x8 | 0x20  # gyro, accel, mag, baro, GPS
CONTROL = 0x400 | 0x800 | 0x1000 | 0x2000 | 0x4000 | 0x8000 | 0x200000
PREARM_CHECK = 0x10000000


class TelemetryScheduler:
    """One link's per-message intervals; ``due(t)`` says which streams to send at t.

    ``rates``: the config's rates (the API link) or a rate per stream id (the GCS
    link: :data:`NORMAL_MODE_HZ`; a persona's own table); they are also what an
    interval of 0 restores. ``stream_ids``: the messages this link can stream (default
    :data:`STREAMS`, PX4's)."""

    def __init__(
        self,
        rates: TelemetryRatesSpec | dict[int, float],
        stream_ids: tuple[int, ...] | None = None,
    ) -> None:
        ids = tuple(STREAMS) if stream_ids is None else stream_ids
        self.default_interval_s: dict[int, float | None] = {}
        for msg_id in ids:
            hz = rates[msg_id] if isinstance(rates, dict) else getattr(rates, STREAMS[msg_id])
            self.default_interval_s[msg_id] = 1.0 / hz if hz > 0 else None
        self.interval_s = dict(self.default_interval_s)
        self.next_due = {m: 0.0 for m in ids}
        self._active = [m for m, i in self.interval_s.items() if i is not None]
        self._earliest = 0.0  # no stream is due before this time

    def set_interval_us(
        self, msg_id: int, interval_us: float, t: float, other_links_hz: float = 0.0
    ) -> bool:
        """SET_MESSAGE_INTERVAL semantics: -1 off, 0 default, > 0 interval [us].
        ``other_links_hz``: what the other links send [msg/s], for the budget."""
        if msg_id not in self.default_interval_s or not math.isfinite(interval_us):
            return False
        if interval_us > MAX_INTERVAL_US:  # MESSAGE_INTERVAL.interval_us is an int32
            return False
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT and not 0 <= interval_us <= 1e6:
            return False  # the liveness signal cannot be slowed below 1 Hz or turned off
        if interval_us < 0:
            new = None
        elif interval_us == 0:
            new = self.default_interval_s[msg_id]
        else:
            new = max(interval_us * 1e-6, 1e-4)
        old_total = self.total_rate_hz() + other_links_hz
        proposed = dict(self.interval_s)
        proposed[msg_id] = new
        if self.total_rate_hz(proposed) + other_links_hz > max(MAX_TOTAL_RATE_HZ, old_total):
            return False  # telemetry budget: a client cannot make the vehicle flood
        self.set_interval_s(msg_id, new, t)
        return True

    def set_interval_s(self, msg_id: int, interval_s: float | None, t: float) -> None:
        """Set one stream's interval [s] (None: off) from time t, no questions asked
        (the persona's rules come first)."""
        self.interval_s[msg_id] = interval_s
        self.next_due[msg_id] = t
        self._active = [m for m, i in self.interval_s.items() if i is not None]
        self._earliest = min(t, self._earliest)

    def restart(self, t: float) -> None:
        """Every stream due at t (as at start)."""
        self.next_due = dict.fromkeys(self.next_due, t)
        self._earliest = t

    def total_rate_hz(self, intervals: dict[int, float | None] | None = None) -> float:
        """Messages per second of all streams (each at most once per 1 ms tick)."""
        iv = self.interval_s if intervals is None else intervals
        return sum(1.0 / max(i, 1e-3) for i in iv.values() if i is not None)

    def interval_us(self, msg_id: int) -> int:
        i = self.interval_s.get(msg_id)
        return -1 if i is None else round(i * 1e6)

    def next_due_s(self) -> float:
        """No stream of this link is due before this vehicle time [s] (inf: none on)."""
        return self._earliest

    def due(self, t: float) -> list[int]:
        eps = 1e-9
        if t + eps < self._earliest:  # most ticks: nothing due (one comparison)
            return []
        out = []
        for m in self._active:
            nd = self.next_due[m]
            if t + eps >= nd:
                out.append(m)
                nd += self.interval_s[m]
                if nd <= t + eps:  # fell behind (or the rate exceeds the tick rate)
                    nd = t + self.interval_s[m]
                self.next_due[m] = nd
        nd = self.next_due
        self._earliest = min((nd[m] for m in self._active), default=math.inf)
        return out


@dataclass(frozen=True)
class Status:
    armed: bool
    custom_mode: int
    system_status: int
    landed_state: int
    prearm_ok: bool
    thrust_norm: float = 0.0  # collective thrust command / maximum thrust (VFR_HUD)
    base_mode: int = 0  # the HEARTBEAT's base_mode where the persona computes it


class TelemetryBuilder:
    status_messages = STATUS_MESSAGES  # built from the FC status (Status)
    state_messages = STATE_MESSAGES  # built from the state snapshot

    def __init__(
        self, mav: M.MAVLink, home_lat_deg: float, home_lon_deg: float, home_alt_m: float,
        home_ned_m: tuple[float, float, float],
    ) -> None:  # fmt: skip
        self.mav = mav
        self.lat0 = home_lat_deg
        self.lon0 = home_lon_deg
        self.alt0 = home_alt_m
        self.home_ned = home_ned_m
        self._coslat = math.cos(math.radians(home_lat_deg))
        ids = (
            "HEARTBEAT", "ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "ODOMETRY",
            "GLOBAL_POSITION_INT", "GPS_RAW_INT", "HIGHRES_IMU", "TIMESYNC", "SYS_STATUS",
            "EXTENDED_SYS_STATE", "ALTITUDE", "HOME_POSITION", "BATTERY_STATUS",
            "ACTUATOR_OUTPUT_STATUS", "VFR_HUD",
        )  # fmt: skip
        self._builders = {
            getattr(M, f"MAVLINK_MSG_ID_{name}"): getattr(self, f"_{name.lower()}") for name in ids
        }

    def latlon_e7(self, north_m: float, east_m: float) -> tuple[int, int]:
        lat = self.lat0 + math.degrees(north_m / EARTH_RADIUS_M)
        lon = self.lon0 + math.degrees(east_m / (EARTH_RADIUS_M * self._coslat))
        return round(lat * 1e7), round(lon * 1e7)

    def heartbeat(self, st: Status) -> M.MAVLink_message:
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            M.MAV_MODE_FLAG_SAFETY_ARMED if st.armed else 0
        )
        return M.MAVLink_heartbeat_message(
            M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base, st.custom_mode, st.system_status, 3
        )

    def autopilot_version(self) -> M.MAVLink_message:
        caps = AUTOPILOT_CAPABILITIES
        version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # "1.15.0 release"
        return M.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1, [0] * 18
        )

    def home_position(self, t_s: float) -> M.MAVLink_message:
        n, e, d = self.home_ned
        lat, lon = self.latlon_e7(n, e)
        return M.MAVLink_home_position_message(
            lat, lon, round((self.alt0 - d) * 1000), n, e, d, [1.0, 0.0, 0.0, 0.0],
            0.0, 0.0, 0.0, int(t_s * 1e6),
        )  # fmt: skip

    def stream(self, msg_id: int, s: Snapshot, st: Status | None) -> M.MAVLink_message:
        """The message ``msg_id`` of snapshot ``s``; ``st`` is needed (not None) only
        for STATUS_MESSAGES. KeyError for a message that is not streamed."""
        return self._builders[msg_id](s, st)

    # one builder per streamed message (self._builders)
    def _heartbeat(self, _s: Snapshot, st: Status) -> M.MAVLink_message:
        return self.heartbeat(st)

    def _attitude(self, s: Snapshot, _st) -> M.MAVLink_message:
        roll, pitch, yaw = euler_from_quat(s.q_ned_frd)
        return M.MAVLink_attitude_message(_t_ms(s), roll, pitch, yaw,
                                          *s.omega_frd_rad_s)  # fmt: skip

    def _attitude_quaternion(self, s: Snapshot, _st) -> M.MAVLink_message:
        return M.MAVLink_attitude_quaternion_message(
            _t_ms(s), *s.q_ned_frd, *s.omega_frd_rad_s, [0.0] * 4
        )

    def _local_position_ned(self, s: Snapshot, _st) -> M.MAVLink_message:
        return M.MAVLink_local_position_ned_message(_t_ms(s), *s.pos_ned_m,
                                                    *s.vel_ned_m_s)  # fmt: skip

    def _odometry(self, s: Snapshot, _st) -> M.MAVLink_message:
        n, e, d = s.pos_ned_m
        p, q, r = s.omega_frd_rad_s
        v_frd = quat_rotate(quat_conj(s.q_ned_frd), s.vel_ned_m_s)
        nan21 = [math.nan] * 21
        return M.MAVLink_odometry_message(
            _t_us(s), M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD,
            n, e, d, list(s.q_ned_frd),
            *v_frd, p, q, r, nan21, nan21, 0, M.MAV_ESTIMATOR_TYPE_NAIVE, 100,
        )  # fmt: skip

    def _global_position_int(self, s: Snapshot, _st) -> M.MAVLink_message:
        n, e, d = s.pos_ned_m
        vn, ve, vd = s.vel_ned_m_s
        lat, lon = self.latlon_e7(n, e)
        yaw = euler_from_quat(s.q_ned_frd)[2]
        hdg = round(math.degrees(yaw) * 100.0) % 36000
        return M.MAVLink_global_position_int_message(
            _t_ms(s), lat, lon, round((self.alt0 - d) * 1000), round(-d * 1000),
            _i16(vn * 100), _i16(ve * 100), _i16(vd * 100), hdg,
        )  # fmt: skip

    def _gps_raw_int(self, s: Snapshot, _st) -> M.MAVLink_message:
        n, e, d = s.pos_ned_m
        vn, ve, _vd = s.vel_ned_m_s
        lat, lon = self.latlon_e7(n, e)
        vel = round(math.hypot(vn, ve) * 100)
        cog = round(math.degrees(math.atan2(ve, vn)) * 100) % 36000 if vel > 0 else 0
        return M.MAVLink_gps_raw_int_message(
            _t_us(s), 3, lat, lon, round((self.alt0 - d) * 1000), 100, 100,
            min(vel, 65534), cog, 12,
        )  # fmt: skip

    def _highres_imu(self, s: Snapshot, _st) -> M.MAVLink_message:
        mag = quat_rotate(quat_conj(s.q_ned_frd), MAG_NED_GAUSS)
        alt = self.alt0 - s.pos_ned_m[2]
        press_hpa = 1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588
        return M.MAVLink_highres_imu_message(
            _t_us(s), *s.accel_frd_m_s2, *s.omega_frd_rad_s, *mag, press_hpa,
            0.0, alt, 25.0, 0x1FFF, 0,
        )  # fmt: skip

    def _timesync(self, s: Snapshot, _st) -> M.MAVLink_message:
        return M.MAVLink_timesync_message(0, int(round(s.t_s * 1e9)))

    def _sys_status(self, _s: Snapshot, st: Status) -> M.MAVLink_message:
        present = SENSORS | CONTROL | PREARM_CHECK
        health = SENSORS | CONTROL | (PREARM_CHECK if st.prearm_ok else 0)
        return M.MAVLink_sys_status_message(
            present, present, health, 200, 16200, -1, 100, 0, 0, 0, 0, 0, 0
        )

    def _extended_sys_state(self, _s: Snapshot, st: Status) -> M.MAVLink_message:
        return M.MAVLink_extended_sys_state_message(0, st.landed_state)

    def _altitude(self, s: Snapshot, _st) -> M.MAVLink_message:
        d = s.pos_ned_m[2]
        amsl = self.alt0 - d
        return M.MAVLink_altitude_message(_t_us(s), amsl, amsl, -d, -d,
                                          math.nan, -d)  # fmt: skip

    def _home_position(self, s: Snapshot, _st) -> M.MAVLink_message:
        return self.home_position(s.t_s)

    def _battery_status(self, _s: Snapshot, _st) -> M.MAVLink_message:
        cells = [16200] + [65535] * 9
        return M.MAVLink_battery_status_message(0, 1, 1, 32767, cells, -1, -1, -1, 100)

    def _actuator_output_status(self, s: Snapshot, _st) -> M.MAVLink_message:
        rpm = [w * 60.0 / (2.0 * math.pi) for w in s.rotor_rad_s]
        return M.MAVLink_actuator_output_status_message(
            _t_us(s), (1 << len(rpm)) - 1, rpm + [0.0] * (32 - len(rpm))
        )

    def _vfr_hud(self, s: Snapshot, st: Status) -> M.MAVLink_message:
        # as PX4's VFR_HUD stream (streams/VFR_HUD.hpp, commit 6e654789): airspeed 0
        # (no airspeed sensor), ground speed, heading [deg] in [0, 360), throttle =
        # 100 |thrust setpoint| when armed, AMSL altitude, climb rate = -vz
        vn, ve, vd = s.vel_ned_m_s
        yaw = euler_from_quat(s.q_ned_frd)[2]
        hdg = int(math.degrees(yaw % (2.0 * math.pi))) % 360
        throttle = int(100.0 * st.thrust_norm) if st.armed else 0
        return M.MAVLink_vfr_hud_message(
            0.0, math.hypot(vn, ve), hdg, max(0, min(throttle, 100)),
            self.alt0 - s.pos_ned_m[2], -vd,
        )  # fmt: skip


def _t_ms(s: Snapshot) -> int:
    """time_boot_ms of a snapshot: its sample time (k dt is not exact in binary)."""
    return int(round(s.t_s * 1000.0))


def _t_us(s: Snapshot) -> int:
    return int(round(s.t_s * 1e6))


def _i16(v: float) -> int:
    return max(-32767, min(32767, round(v)))
