"""Offboard setpoints: validation of the four MAVLink setpoint messages into typed values.

Pure functions of the message fields; the numbers that reach the loops are
always finite and in range. ``SetpointStats`` counts what was clamped or
dropped. Semantics (docs/sim_bridge.md has the full table):

- HIL_ACTUATOR_CONTROLS: controls[0..3] = motors 1..4 (airframe order), u in [0, 1].
- SET_ACTUATOR_CONTROL_TARGET group 0: controls[0..2] roll/pitch/yaw torque in
  [-1, 1] (body FRD), controls[3] thrust in [0, 1].
- SET_ATTITUDE_TARGET: attitude + thrust (ATTITUDE bit 128 clear) or body rates +
  thrust (128 set and rate bits 1, 2, 4 clear); thrust in [0, 1].
- SET_POSITION_TARGET_LOCAL_NED (frame LOCAL_NED): per axis a position, or a
  velocity, or both (velocity as feed-forward); optional yaw or yaw rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

MAV_FRAME_LOCAL_NED = 1
ATT_IGNORE_ROLL_RATE, ATT_IGNORE_PITCH_RATE, ATT_IGNORE_YAW_RATE = 1, 2, 4
ATT_IGNORE_THRUST, ATT_IGNORE_ATTITUDE = 64, 128
POS_IGNORE = (1, 2, 4)
VEL_IGNORE = (8, 16, 32)
ACC_IGNORE = (64, 128, 256)
POS_FORCE_SET = 512
YAW_IGNORE, YAW_RATE_IGNORE = 1024, 2048


@dataclass(frozen=True)
class MotorsSetpoint:
    u_norm: tuple[float, float, float, float]  # motors 1..4, [0, 1]


@dataclass(frozen=True)
class ThrustTorqueSetpoint:
    torque_norm_frd: Vec3  # [-1, 1]
    thrust_norm: float  # [0, 1]


@dataclass(frozen=True)
class AttitudeSetpoint:
    q_ned_frd: Quat  # unit
    thrust_norm: float
    yaw_rate_ff_rad_s: float  # 0 unless given
    # ArduCopter (thrust as thrust): the collective is raised by 1 / cos(target tilt)
    # and faded out past 84 deg of tilt (AC_AttitudeControl_Multi::get_throttle_boosted)
    angle_boost: bool = False


@dataclass(frozen=True)
class RatesSetpoint:
    omega_frd_rad_s: Vec3
    thrust_norm: float
    angle_boost: bool = False  # as AttitudeSetpoint; the target tilt is the current one


@dataclass(frozen=True)
class AttitudeClimbSetpoint:
    """ArduCopter's attitude + climb rate (SET_ATTITUDE_TARGET without
    GUID_OPTIONS bit 3, ALT_HOLD, a GUIDED angle timeout): the attitude loop on
    ``q_ned_frd`` (None: body rates ``omega_frd_rad_s``) and the vertical position
    controller on a target that moves at ``climb_rate_m_s`` (up positive)."""

    q_ned_frd: Quat | None
    omega_frd_rad_s: Vec3
    climb_rate_m_s: float


@dataclass(frozen=True)
class GuidedStop:
    """ArduCopter ``ModeGuided::init(true)`` after an unusable setpoint: stop and
    hold where the vehicle is (it is not a setpoint the loops follow)."""

    reason: str


@dataclass(frozen=True)
class PositionSetpoint:
    pos_ned_m: tuple[float | None, float | None, float | None]
    vel_ned_m_s: tuple[float | None, float | None, float | None]
    yaw_rad: float | None
    yaw_rate_rad_s: float | None
    acc_ned_m_s2: Vec3 = (0.0, 0.0, 0.0)  # feed-forward (ArduCopter; PX4 ignores it)


Setpoint = (
    MotorsSetpoint
    | ThrustTorqueSetpoint
    | AttitudeSetpoint
    | RatesSetpoint
    | PositionSetpoint
    | AttitudeClimbSetpoint
    | GuidedStop
)


@dataclass
class SetpointStats:
    accepted: int = 0
    clamped: int = 0
    dropped: dict[str, int] = field(default_factory=dict)

    def drop(self, reason: str) -> None:
        self.dropped[reason] = self.dropped.get(reason, 0) + 1


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


def _clamp(v: float, lo: float, hi: float) -> tuple[float, bool]:
    if v < lo:
        return lo, True
    if v > hi:
        return hi, True
    return v, False


def motors_from_hil_actuator_controls(
    controls: list[float], stats: SetpointStats
) -> MotorsSetpoint | None:
    used = [float(c) for c in controls[:4]]
    if not _finite(*used):
        stats.drop("hil_actuator_controls_non_finite")
        return None
    out, any_clamped = [], False
    for u in used:
        c, was = _clamp(u, 0.0, 1.0)
        out.append(c)
        any_clamped |= was
    stats.clamped += any_clamped
    stats.accepted += 1
    return MotorsSetpoint(tuple(out))


def thrust_torque_from_actuator_control_target(
    group_mlx: int, controls: list[float], stats: SetpointStats
) -> ThrustTorqueSetpoint | None:
    if group_mlx != 0:
        stats.drop("actuator_control_target_group")
        return None
    used = [float(c) for c in controls[:4]]
    if not _finite(*used):
        stats.drop("actuator_control_target_non_finite")
        return None
    r, c0 = _clamp(used[0], -1.0, 1.0)
    p, c1 = _clamp(used[1], -1.0, 1.0)
    y, c2 = _clamp(used[2], -1.0, 1.0)
    t, c3 = _clamp(used[3], 0.0, 1.0)
    stats.clamped += c0 or c1 or c2 or c3
    stats.accepted += 1
    return ThrustTorqueSetpoint((r, p, y), t)


def from_attitude_target(
    type_mask: int,
    q: list[float],
    body_rates: Vec3,
    thrust: float,
    max_rate_rad_s: Vec3,
    stats: SetpointStats,
) -> AttitudeSetpoint | RatesSetpoint | None:
    """PX4 rules: attitude if bit 128 clear, else body rates if bits 1, 2, 4 all clear."""
    if type_mask & ATT_IGNORE_THRUST:
        stats.drop("attitude_target_thrust_ignored")
        return None
    if not _finite(thrust):
        stats.drop("attitude_target_non_finite")
        return None
    thrust_norm, clamped = _clamp(float(thrust), 0.0, 1.0)
    if not type_mask & ATT_IGNORE_ATTITUDE:
        qv = [float(v) for v in q]
        if not _finite(*qv):
            stats.drop("attitude_target_non_finite")
            return None
        n = math.sqrt(sum(v * v for v in qv))
        if not 0.9 < n < 1.1:
            stats.drop("attitude_target_non_unit_quaternion")
            return None
        yaw_ff = 0.0
        if not type_mask & ATT_IGNORE_YAW_RATE:
            if not _finite(body_rates[2]):
                stats.drop("attitude_target_non_finite")
                return None
            yaw_ff, c = _clamp(float(body_rates[2]), -max_rate_rad_s[2], max_rate_rad_s[2])
            clamped |= c
        stats.clamped += clamped
        stats.accepted += 1
        return AttitudeSetpoint(tuple(v / n for v in qv), thrust_norm, yaw_ff)
    if type_mask & (ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE):
        stats.drop("attitude_target_incomplete_rates")
        return None
    if not _finite(*body_rates):
        stats.drop("attitude_target_non_finite")
        return None
    rates = []
    for v, lim in zip(body_rates, max_rate_rad_s, strict=True):
        c, was = _clamp(float(v), -lim, lim)
        rates.append(c)
        clamped |= was
    stats.clamped += clamped
    stats.accepted += 1
    return RatesSetpoint(tuple(rates), thrust_norm)


def from_position_target_local_ned(
    coordinate_frame: int,
    type_mask: int,
    pos: Vec3,
    vel: Vec3,
    yaw: float,
    yaw_rate: float,
    stats: SetpointStats,
    max_abs_pos_m: float = 10000.0,
    max_abs_vel_m_s: float = 20.0,
) -> PositionSetpoint | None:
    if coordinate_frame != MAV_FRAME_LOCAL_NED:
        stats.drop("position_target_frame")
        return None
    p_out: list[float | None] = []
    v_out: list[float | None] = []
    clamped = False
    for i in range(3):
        p = None if type_mask & POS_IGNORE[i] else float(pos[i])
        v = None if type_mask & VEL_IGNORE[i] else float(vel[i])
        if p is None and v is None:
            stats.drop("position_target_axis_unset")
            return None
        if (p is not None and not _finite(p)) or (v is not None and not _finite(v)):
            stats.drop("position_target_non_finite")
            return None
        if p is not None:
            p, c = _clamp(p, -max_abs_pos_m, max_abs_pos_m)
            clamped |= c
        if v is not None:
            v, c = _clamp(v, -max_abs_vel_m_s, max_abs_vel_m_s)
            clamped |= c
        p_out.append(p)
        v_out.append(v)
    yaw_sp = None if type_mask & YAW_IGNORE else float(yaw)
    yaw_rate_sp = None if type_mask & YAW_RATE_IGNORE else float(yaw_rate)
    if (yaw_sp is not None and not _finite(yaw_sp)) or (
        yaw_rate_sp is not None and not _finite(yaw_rate_sp)
    ):
        stats.drop("position_target_non_finite")
        return None
    stats.clamped += clamped
    stats.accepted += 1
    return PositionSetpoint(tuple(p_out), tuple(v_out), yaw_sp, yaw_rate_sp)
