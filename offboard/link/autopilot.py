"""What offboard must know about each autopilot, as small pure tables and functions.

offboard flies PX4 (OFFBOARD) and ArduCopter (GUIDED); the session and the
application read the differences from here:

- the order of the mode switch and arming, and who flies the takeoff
  (``AutopilotProfile``); the mode numbers are in offboard/link/telemetry.py;
- the hover-thrust parameter (PX4 MPC_THR_HOVER, ArduCopter MOT_THST_HOVER);
- the state messages and how a state is assembled from them: PX4 streams
  ODOMETRY (+ ACTUATOR_OUTPUT_STATUS rotor speeds on our vehicle); ArduCopter has
  no ODOMETRY in its message map (ArduPilot/ardupilot
  libraries/GCS_MAVLink/GCS_Common.cpp ``mavlink_id_to_ap_message_id``, 2025
  master), so the state is LOCAL_POSITION_NED (position, NED velocity) +
  ATTITUDE_QUATERNION (q, body rates) of the same ``time_boot_ms``
  (:class:`ArduPilotStateAssembler`), with ESC_TELEMETRY_1_TO_4 rpm for Omega_T;
- ArduCopter's SET_ATTITUDE_TARGET thrust: with GUID_OPTIONS bit 3 it is thrust,
  which ArduCopter then divides by the cosine of the target tilt (angle boost,
  AC_AttitudeControl_Multi::get_throttle_boosted): offboard sends
  thrust x cos(target tilt) so that the vehicle applies the controller's U1
  (:func:`ardupilot_thrust_sent`);
- ArduCopter caps a stream at 0.8 x SCHED_LOOP_RATE (GCS_Common.cpp
  ``cap_message_interval``: 3 ms at the default 400 Hz) and refuses a faster
  SET_MESSAGE_INTERVAL (:func:`state_interval_us`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from offboard.controllers import VehicleState
from offboard.link.telemetry import APM_COPTER_MODES  # noqa: F401  (re-exported)
from quadcore.rotations import euler_from_quat, frd_to_flu, ned_to_enu, q_ned_frd_to_enu_flu

MSG_ODOMETRY = 331
MSG_ACTUATOR_OUTPUT_STATUS = 375
MSG_LOCAL_POSITION_NED = 32
MSG_ATTITUDE_QUATERNION = 31
MSG_ESC_TELEMETRY_1_TO_4 = 11030
MSG_EXTENDED_SYS_STATE = 245
# ArduCopter Mode::Number (ArduPilot/ardupilot ArduCopter/mode.h); the names and the
# PX4 custom_mode encoding are in offboard/link/telemetry.py
APM_STABILIZE, APM_ALT_HOLD, APM_AUTO, APM_GUIDED = 0, 2, 3, 4
APM_LOITER, APM_RTL, APM_LAND, APM_BRAKE, APM_GUIDED_NOGPS = 5, 6, 9, 17, 20
GUID_OPTIONS_THRUST_AS_THRUST = 8  # GUID_OPTIONS bit 3 (ArduCopter/Parameters.cpp)
ARDUPILOT_MIN_INTERVAL_US = 3000  # 0.8 x SCHED_LOOP_RATE 400 Hz, whole milliseconds
# the lockstep answer of a tick without a setpoint (the autopilot flies: its takeoff):
# NAMED_VALUE_FLOAT of this name (ArduCopter only logs it; docs/sim_bridge.md)
LOCKSTEP_TICK_NAME = b"LOCKSTEP"


@dataclass(frozen=True)
class AutopilotProfile:
    name: str  # "px4" | "ardupilot"
    hover_thrust_param: str
    # messages raised to the control rate (the first ones are required)
    state_msg_ids: tuple[int, ...]
    required_state_ids: tuple[int, ...]
    # the autopilot climbs to the reference start itself (NAV_TAKEOFF in GUIDED)
    autopilot_takeoff: bool
    # the mode switch precedes arming (ArduCopter arms in GUIDED; PX4 arms, then
    # switches to OFFBOARD with the stream running)
    switch_before_arm: bool
    # the setpoint levels the autopilot takes (ArduCopter GUIDED: SET_ATTITUDE_TARGET
    # only, attitude or body rates + thrust; no actuator or torque input over MAVLink)
    output_levels: tuple[str, ...] = ("motors", "thrust_torque", "rates", "attitude")


PX4 = AutopilotProfile(
    "px4",
    "MPC_THR_HOVER",
    (MSG_ODOMETRY,),
    (MSG_ODOMETRY,),
    autopilot_takeoff=False,
    switch_before_arm=False,
)
ARDUPILOT = AutopilotProfile(
    "ardupilot",
    "MOT_THST_HOVER",
    (MSG_LOCAL_POSITION_NED, MSG_ATTITUDE_QUATERNION, MSG_ESC_TELEMETRY_1_TO_4),
    (MSG_LOCAL_POSITION_NED, MSG_ATTITUDE_QUATERNION),
    autopilot_takeoff=True,
    switch_before_arm=True,
    output_levels=("rates", "attitude"),
)
PROFILES = {"px4": PX4, "ardupilot": ARDUPILOT}


def profile(autopilot: str) -> AutopilotProfile:
    """The profile of an autopilot kind ("other" and "unknown" are flown as PX4)."""
    return PROFILES.get(autopilot, PX4)


def ardupilot_in_offboard(custom_mode: int) -> bool:
    """GUIDED (or GUIDED_NOGPS): the modes that follow offboard setpoints."""
    return custom_mode in (APM_GUIDED, APM_GUIDED_NOGPS)


def state_interval_us(autopilot: str, rate_hz: float) -> float:
    """The SET_MESSAGE_INTERVAL for the state messages at the control rate (on
    ArduCopter no shorter than it accepts)."""
    us = 1e6 / rate_hz
    return max(us, ARDUPILOT_MIN_INTERVAL_US) if autopilot == "ardupilot" else us


def cos_tilt(q_ned_frd: tuple[float, float, float, float]) -> float:
    """cos of the angle between body z and world z (= cos roll cos pitch)."""
    return 1.0 - 2.0 * (q_ned_frd[1] ** 2 + q_ned_frd[2] ** 2)


def ardupilot_thrust_sent(thrust_norm: float, cos_tilt_target: float) -> float:
    """The SET_ATTITUDE_TARGET thrust for a wanted collective thrust ``thrust_norm``:
    ArduCopter multiplies by 1 / clamp(cos target tilt, 0.1, 1), so send it times
    that cosine (the fade-out past 84 deg of tilt cannot be undone)."""
    return thrust_norm * min(1.0, max(0.1, cos_tilt_target))


class ArduPilotStateAssembler:
    """One state from ArduCopter's LOCAL_POSITION_NED + ATTITUDE_QUATERNION.

    A state is complete when both carry the same ``time_boot_ms`` (the sample time
    as this persona and a lockstep step send them; a real ArduCopter stamps each with
    its send time, so in real time the newest of each is paired when their times
    are within ``pair_window_ms``). The rotor speed sum is the last
    ESC_TELEMETRY_1_TO_4's (it has no time stamp; the vehicle sends it before the
    state it belongs to). Values are checked as decode_odometry checks ODOMETRY."""

    def __init__(self, pair_window_ms: int = 25) -> None:
        self.pair_window_ms = pair_window_ms
        self._pos: tuple[int, tuple[float, ...]] | None = None
        self._att: tuple[int, tuple[float, ...]] | None = None
        self.invalid = 0

    def on_local_position(self, msg) -> tuple[int, VehicleState] | None:  # noqa: ANN001
        vals = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if not _plausible(vals[:3], 1e6) or not _plausible(vals[3:], 1e3):
            self.invalid += 1
            return None
        self._pos = (int(msg.time_boot_ms), vals)
        return self._pair()

    def on_attitude_quaternion(self, msg) -> tuple[int, VehicleState] | None:  # noqa: ANN001
        q = (msg.q1, msg.q2, msg.q3, msg.q4)
        n = math.sqrt(sum(v * v for v in q))
        rates = (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        if not (0.5 < n < 1.5) or not _plausible(rates, 1e3):  # NaN fails too
            self.invalid += 1
            return None
        self._att = (int(msg.time_boot_ms), (*(v / n for v in q), *rates))
        return self._pair()

    def _pair(self) -> tuple[int, VehicleState] | None:
        if self._pos is None or self._att is None:
            return None
        (tp, p), (ta, a) = self._pos, self._att
        if abs(tp - ta) > self.pair_window_ms:
            return None
        t_ms = max(tp, ta)
        q_ned_frd = a[:4]
        state = VehicleState(
            ned_to_enu(p[:3]),
            ned_to_enu(p[3:]),
            euler_from_quat(q_ned_frd_to_enu_flu(q_ned_frd)),
            frd_to_flu(a[4:]),
            0.0,
        )
        self._pos = self._att = None  # each pair is used once
        return t_ms, state


def _plausible(vals: tuple[float, ...], bound: float) -> bool:
    return all(math.isfinite(v) and abs(v) <= bound for v in vals)
