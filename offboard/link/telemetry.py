"""Telemetry decoding (pure): MAVLink messages -> typed vehicle samples.

All conversions NED/FRD -> ENU/FLU happen here, at the link edge:

- ODOMETRY (331): ``time_usec`` is the sample time on the vehicle's clock;
  frame_id LOCAL_NED; position NED; ``q`` = q_ned_frd; rates FRD; the velocity
  frame is ``child_frame_id``: BODY_FRD (older PX4) -> rotated into NED with q,
  LOCAL_NED (current PX4) -> used as is. Other frames, non-unit or NaN
  quaternions, non-finite values and values beyond the plausibility bounds
  (MAX_POSITION_M, MAX_SPEED_M_S, MAX_RATE_RAD_S) are rejected.
- Rotor speeds for Omega_T (eq 2): ESC_STATUS (291, rpm per rotor, airframe
  order) when the dialect knows it (PyPI pymavlink 2.4.50 does not), else
  ESC_TELEMETRY_1_TO_4 (rpm), else ACTUATOR_OUTPUT_STATUS (375) carrying rpm
  (what sim_bridge sends); rpm -> rad/s, then ``Mixer.signed_speed_sum``.
  Without any, Omega_T = 0.
- HEARTBEAT from the autopilot component: autopilot kind (PX4 12 /
  ArduPilot 3), armed bit, custom mode decoded per autopilot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from offboard.controllers import VehicleState
from quadcore.rotations import (
    euler_from_quat,
    frd_to_flu,
    ned_to_enu,
    q_ned_frd_to_enu_flu,
    quat_rotate,
)

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
# Plausibility bounds at the link edge (far beyond any multicopter, far below
# where float arithmetic of the controllers could overflow): a state or rotor
# speed outside them is dropped and counted, like a non-finite one.
MAX_POSITION_M = 1.0e6
MAX_SPEED_M_S = 1.0e3
MAX_RATE_RAD_S = 1.0e3
MAX_ROTOR_RPM = 1.0e6

# PX4 custom_mode = main << 16 | sub << 24 (MAVLINK_PROFILE.md)
PX4_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STAB"}
PX4_AUTO_SUB = {1: "READY", 2: "TAKEOFF", 3: "HOLD", 4: "MISSION", 5: "RTL", 6: "LAND"}
PX4_OFFBOARD = 6 << 16
PX4_HOLD = (4 << 16) | (3 << 24)
PX4_LAND = (4 << 16) | (6 << 24)
APM_COPTER_MODES = {
    0: "STABILIZE",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    9: "LAND",
    20: "GUIDED_NOGPS",
}


class StateSample(NamedTuple):
    """One decoded vehicle state: vehicle time and the controller's view."""

    time_usec: int  # sample time on the vehicle clock [us]
    state: VehicleState  # ENU / FLU


@dataclass(frozen=True)
class Heartbeat:
    autopilot: str  # "px4" | "ardupilot" | "other"
    armed: bool
    custom_mode: int
    system_status: int

    @property
    def mode_name(self) -> str:
        return mode_name(self.autopilot, self.custom_mode)

    @property
    def in_offboard(self) -> bool:
        if self.autopilot == "ardupilot":
            return self.custom_mode in (4, 20)
        return (self.custom_mode >> 16) & 0xFF == 6


def mode_name(autopilot: str, custom_mode: int) -> str:
    if autopilot == "ardupilot":
        return APM_COPTER_MODES.get(custom_mode, f"MODE_{custom_mode}")
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    name = PX4_MAIN.get(main, f"MAIN_{main}")
    if main == 4:
        name += "." + PX4_AUTO_SUB.get(sub, f"SUB_{sub}")
    return name


def decode_heartbeat(msg) -> Heartbeat | None:
    """The autopilot's heartbeat; None for GCS/other components' heartbeats."""
    if msg.type == 6 or msg.autopilot == 8:  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID
        return None
    kind = {MAV_AUTOPILOT_PX4: "px4", MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot"}.get(
        msg.autopilot, "other"
    )
    return Heartbeat(
        kind, bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED), msg.custom_mode, msg.system_status
    )


def decode_odometry(msg, rotor_speed_sum_rad_s: float = 0.0) -> StateSample | None:
    """ODOMETRY -> StateSample (ENU/FLU); None if a frame or a value is unusable."""
    if msg.frame_id != MAV_FRAME_LOCAL_NED:
        return None
    qw, qx, qy, qz = msg.q
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if not (0.5 < n < 1.5):  # also catches NaN
        return None
    x, y, z, vx, vy, vz = msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz
    p, q, r = msg.rollspeed, msg.pitchspeed, msg.yawspeed
    finite = math.isfinite
    if not (
        finite(x) and finite(y) and finite(z) and finite(vx) and finite(vy) and finite(vz)
        and finite(p) and finite(q) and finite(r)
    ):  # fmt: skip
        return None
    if (
        max(abs(x), abs(y), abs(z)) > MAX_POSITION_M
        or max(abs(vx), abs(vy), abs(vz)) > MAX_SPEED_M_S
        or max(abs(p), abs(q), abs(r)) > MAX_RATE_RAD_S
    ):
        return None
    q_ned_frd = (qw / n, qx / n, qy / n, qz / n)
    if msg.child_frame_id == MAV_FRAME_BODY_FRD:
        vel_ned = quat_rotate(q_ned_frd, (vx, vy, vz))
    elif msg.child_frame_id == MAV_FRAME_LOCAL_NED:
        vel_ned = (vx, vy, vz)
    else:
        return None
    state = VehicleState(
        ned_to_enu((x, y, z)),
        ned_to_enu(vel_ned),
        euler_from_quat(q_ned_frd_to_enu_flu(q_ned_frd)),
        frd_to_flu((p, q, r)),
        rotor_speed_sum_rad_s,
    )
    return StateSample(int(msg.time_usec), state)


def decode_rotor_speeds(
    msg, n_rotors: int = 4, actuator_output_is_rpm: bool = True
) -> tuple[int, tuple[float, ...]] | None:
    """(time_usec or 0, rotor speeds [rad/s], airframe order) from ESC_STATUS,
    ESC_TELEMETRY_1_TO_4 or - if ``actuator_output_is_rpm`` (the bundled
    vehicle's convention; a real PX4 sends normalised outputs there) -
    ACTUATOR_OUTPUT_STATUS (375) with actuator[i] = rpm of rotor i."""
    kind = msg.get_type()
    if kind == "ACTUATOR_OUTPUT_STATUS" and actuator_output_is_rpm:
        rpm = msg.actuator[:n_rotors]
        t = int(msg.time_usec)
    elif kind in ("ESC_STATUS", "ESC_TELEMETRY_1_TO_4"):
        rpm = list(msg.rpm)[:n_rotors]
        t = int(getattr(msg, "time_usec", 0))
    else:
        return None
    if len(rpm) != n_rotors:
        return None
    out = []
    for r in rpm:
        if not (math.isfinite(r) and abs(r) <= MAX_ROTOR_RPM):
            return None
        out.append(abs(float(r)) * RPM_TO_RAD_S)
    return t, tuple(out)
