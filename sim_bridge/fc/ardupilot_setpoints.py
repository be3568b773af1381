"""GUIDED setpoints as ArduCopter reads them (pure functions of the message fields).

ArduPilot/ardupilot ArduCopter/GCS_MAVLink_Copter.cpp (commit 00132531),
``handle_message_set_attitude_target`` and
``handle_message_set_position_target_local_ned``; the caller only passes messages
received in GUIDED (outside it ArduCopter ignores them). An unusable message is
not dropped as on PX4: ArduCopter calls ``ModeGuided::init(true)``, which stops
the vehicle where it is (:class:`GuidedStop`).

SET_ATTITUDE_TARGET (type_mask bits: 1/2/4 body roll/pitch/yaw rate ignored, 64
thrust ignored, 128 attitude ignored):

- thrust ignored -> stop; attitude not ignored and |q|^2 not within 1e-3 of 1
  (``Quaternion::is_unit_length``) -> stop; some but not all rates ignored -> stop;
- attitude + rates (feed-forward), or rates only (attitude ignored);
- thrust: with GUID_OPTIONS bit 3 it is thrust in [-1, 1] (held), and ArduCopter
  boosts it by 1 / cos(tilt) (``set_throttle_out(thrust, true, ...)``); without it
  a climb rate: 0.5 hold, above up to WPNAV_SPEED_UP, below down to WPNAV_SPEED_DN
  (``(thrust - 0.5) * 2 * speed``).

SET_POSITION_TARGET_LOCAL_NED (type_mask bits 1/2/4 position, 8/16/32 velocity,
64/128/256 acceleration, 512 force, 1024 yaw, 2048 yaw rate; a group counts as
ignored if any of its bits is set): frames LOCAL_NED (1), LOCAL_OFFSET_NED (7),
BODY_NED (8), BODY_OFFSET_NED (9), others stop; force with acceleration -> stop;
|v| > 1000 m/s or NaN -> stop; position + velocity, velocity only, acceleration
only, position only; any other mix -> stop. Body frames rotate x/y by the current
yaw; the offset frames (and BODY_NED's position) add the current position; a yaw
in a body frame is relative to the current heading.
"""

from __future__ import annotations

import math

from sim_bridge.fc.setpoints import (
    AttitudeClimbSetpoint,
    AttitudeSetpoint,
    GuidedStop,
    PositionSetpoint,
    RatesSetpoint,
    SetpointStats,
    _clamp,
)

Vec3 = tuple[float, float, float]
ROLL_RATE_IGNORE, PITCH_RATE_IGNORE, YAW_RATE_IGNORE = 1, 2, 4
THROTTLE_IGNORE, ATTITUDE_IGNORE = 64, 128
POS_IGNORE, VEL_IGNORE, ACC_IGNORE = 0x007, 0x038, 0x1C0
FORCE_SET, YAW_IGNORE, YAW_RATE_IGNORE_P = 512, 1024, 2048
LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED = 1, 7, 8, 9
GUIDED_FRAMES = frozenset({LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED})


def _stop(stats: SetpointStats, reason: str) -> GuidedStop:
    stats.drop(reason)
    return GuidedStop(reason)


def constrain(v: float, lo: float, hi: float) -> float:
    """AP_Math constrain_float: NaN becomes the middle of the range."""
    if math.isnan(v):
        return 0.5 * (lo + hi)
    return lo if v < lo else hi if v > hi else v


def attitude_target(
    type_mask: int,
    q: list[float],
    body_rates: Vec3,
    thrust: float,
    use_thrust: bool,
    speed_up_m_s: float,
    speed_dn_m_s: float,
    max_rate_rad_s: Vec3,
    stats: SetpointStats,
) -> AttitudeSetpoint | RatesSetpoint | AttitudeClimbSetpoint | GuidedStop:
    if type_mask & THROTTLE_IGNORE:
        return _stop(stats, "attitude_target_thrust_ignored")
    q_sp = None
    if not type_mask & ATTITUDE_IGNORE:
        qv = tuple(float(v) for v in q)
        n2 = sum(v * v for v in qv)
        if not abs(n2 - 1.0) < 1e-3:  # also NaN
            return _stop(stats, "attitude_target_non_unit_quaternion")
        n = math.sqrt(n2)
        q_sp = (qv[0] / n, qv[1] / n, qv[2] / n, qv[3] / n)
    rate_bits = type_mask & (ROLL_RATE_IGNORE | PITCH_RATE_IGNORE | YAW_RATE_IGNORE)
    rates: Vec3 = (0.0, 0.0, 0.0)
    clamped = False
    if rate_bits == 0:
        if not all(math.isfinite(v) for v in body_rates):
            return _stop(stats, "attitude_target_non_finite")  # ArduCopter passes NaN on
        out = []
        for v, lim in zip(body_rates, max_rate_rad_s, strict=True):
            c, was = _clamp(float(v), -lim, lim)
            out.append(c)
            clamped |= was
        rates = tuple(out)
    elif rate_bits != ROLL_RATE_IGNORE | PITCH_RATE_IGNORE | YAW_RATE_IGNORE:
        return _stop(stats, "attitude_target_incomplete_rates")
    stats.clamped += clamped
    stats.accepted += 1
    if use_thrust:
        # GUID_OPTIONS bit 3: thrust in [-1, 1]; a motor gives no negative thrust
        t = max(constrain(float(thrust), -1.0, 1.0), 0.0)
        if q_sp is None:
            return RatesSetpoint(rates, t, angle_boost=True)
        return AttitudeSetpoint(q_sp, t, rates[2], angle_boost=True)
    t = constrain(float(thrust), 0.0, 1.0)
    if t == 0.5:
        climb = 0.0
    elif t > 0.5:
        climb = (t - 0.5) * 2.0 * speed_up_m_s
    else:
        climb = (0.5 - t) * 2.0 * -speed_dn_m_s
    return AttitudeClimbSetpoint(q_sp, rates, climb)


def position_target_local_ned(
    frame: int,
    type_mask: int,
    pos: Vec3,
    vel: Vec3,
    acc: Vec3,
    yaw: float,
    yaw_rate: float,
    pos_ned_m: Vec3,
    vel_ned_m_s: Vec3,
    yaw_now_rad: float,
    stats: SetpointStats,
    max_abs_pos_m: float = 10000.0,
    max_abs_vel_m_s: float = 20.0,
) -> PositionSetpoint | GuidedStop:
    if frame not in GUIDED_FRAMES:
        return _stop(stats, "position_target_frame")
    acc_ignore = bool(type_mask & ACC_IGNORE)
    if type_mask & FORCE_SET and not acc_ignore:
        return _stop(stats, "position_target_force")
    body = frame in (BODY_NED, BODY_OFFSET_NED)
    rot = _body_to_ne(yaw_now_rad) if body else (lambda v: v)
    offset = None if frame == LOCAL_NED else pos_ned_m  # LOCAL_OFFSET_NED, BODY_*
    targets = _pos_vel_acc(type_mask, pos, vel, acc, rot, offset, max_abs_pos_m,
                           max_abs_vel_m_s)  # fmt: skip
    if isinstance(targets, str):
        return _stop(stats, targets)
    yaws = _yaw_targets(type_mask, yaw, yaw_rate, yaw_now_rad if body else 0.0)
    if isinstance(yaws, str):
        return _stop(stats, yaws)
    p_sp, v_sp, a_sp, clamped = targets
    none3 = (None, None, None)
    if p_sp is not None and v_sp is not None:  # set_destination_posvelaccel
        out = PositionSetpoint(p_sp, v_sp, *yaws, a_sp)
    elif p_sp is None and v_sp is not None:  # set_velaccel
        out = PositionSetpoint(none3, v_sp, *yaws, a_sp)
    elif p_sp is None and v_sp is None and not acc_ignore:
        # set_accel: flown as the current velocity + the acceleration feed-forward
        # (ArduCopter integrates the acceleration into its velocity target)
        out = PositionSetpoint(none3, vel_ned_m_s, *yaws, a_sp)
    elif p_sp is not None and v_sp is None and acc_ignore:  # set_destination
        out = PositionSetpoint(p_sp, none3, *yaws)
    else:
        return _stop(stats, "position_target_combination")
    stats.clamped += clamped
    stats.accepted += 1
    return out


def _body_to_ne(yaw_rad: float):  # noqa: ANN202
    """Copter::rotate_body_frame_to_NE for the vehicle's current yaw."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return lambda v: (v[0] * c - v[1] * s, v[0] * s + v[1] * c, v[2])


def _clamped_all(v, lim: float) -> tuple[tuple[float, ...], bool]:  # noqa: ANN001
    out, any_clamped = [], False
    for x in v:
        x, cl = _clamp(x, -lim, lim)
        out.append(x)
        any_clamped |= cl
    return tuple(out), any_clamped


def _pos_vel_acc(type_mask: int, pos: Vec3, vel: Vec3, acc: Vec3, rot, offset, max_pos: float,
                 max_vel: float):  # noqa: ANN001, ANN202  # fmt: skip
    """(position, velocity, acceleration targets NED, clamped) of the fields not
    ignored; the stop reason (a string) if one is unusable."""
    p_sp = v_sp = None
    a_sp: Vec3 = (0.0, 0.0, 0.0)
    clamped = False
    if not type_mask & POS_IGNORE:
        if not all(math.isfinite(x) for x in pos):
            return "position_target_non_finite"
        p = rot(tuple(float(x) for x in pos))
        if offset is not None:
            p = (p[0] + offset[0], p[1] + offset[1], p[2] + offset[2])
        p_sp, clamped = _clamped_all(p, max_pos)
    if not type_mask & VEL_IGNORE:
        if not all(math.isfinite(x) and abs(x) <= 1000.0 for x in vel):  # sane_vel_or_acc
            return "position_target_velocity_insane"
        v_sp, cl = _clamped_all(rot(tuple(float(x) for x in vel)), max_vel)
        clamped |= cl
    if not type_mask & ACC_IGNORE:
        if not all(math.isfinite(x) for x in acc):
            return "position_target_non_finite"  # ArduCopter passes NaN on
        a_sp = tuple(_clamp(x, -20.0, 20.0)[0] for x in rot(tuple(float(x) for x in acc)))
    return p_sp, v_sp, a_sp, clamped


def _yaw_targets(type_mask: int, yaw: float, yaw_rate: float, yaw_offset_rad: float):  # noqa: ANN202
    """(yaw, yaw rate) targets (None: ignored); the stop reason if one is not finite."""
    yaw_sp = yaw_rate_sp = None
    if not type_mask & YAW_IGNORE:
        if not math.isfinite(yaw):
            return "position_target_non_finite"
        yaw_sp = float(yaw) + yaw_offset_rad
    if not type_mask & YAW_RATE_IGNORE_P:
        if not math.isfinite(yaw_rate):
            return "position_target_non_finite"
        yaw_rate_sp = float(yaw_rate)
    return yaw_sp, yaw_rate_sp
