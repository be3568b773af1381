"""Setpoint encoding (pure): a controller output -> the MAVLink message of an
output level. ENU/FLU -> NED/FRD conversion happens here and nowhere else.

- motors: HIL_ACTUATOR_CONTROLS (93), controls[0..3] = motors 1..4 (airframe
  order), u = (w - w_min) / (w_max - w_min) in [0, 1]; mode = SAFETY_ARMED;
  flags bit 0 = lockstep.
- thrust_torque: SET_ACTUATOR_CONTROL_TARGET (139) group 0, controls[0..2] =
  (U2, -U3, -U4) / (TQ_RP, TQ_RP, TQ_Y) in [-1, 1] (FRD), controls[3] =
  U1 / thrust_max in [0, 1].
- rates: SET_ATTITUDE_TARGET (82), type_mask 0x80: body rates FRD; q = [1, 0,
  0, 0] (ignored); thrust = U1 / (m g) * hover_thrust in [0, 1].
- attitude: SET_ATTITUDE_TARGET (82), type_mask 0x07: q = q_ned_frd of x1d;
  rates 0 (ignored); thrust as for rates.

The scales (TQ_RP, TQ_Y, thrust_max, the motor span, MPC_THR_HOVER) are
:mod:`quadcore.wire.scales`, the one definition the vehicle decodes with too;
``hover_thrust`` is the vehicle's MPC_THR_HOVER, read over MAVLink. The time field of
each message is the vehicle time of the state it answers (time_usec; time_boot_ms for
SET_ATTITUDE_TARGET).
"""

from __future__ import annotations

from offboard.controllers import ControlOutput
from offboard.link.autopilot import LOCKSTEP_TICK_NAME, ardupilot_thrust_sent, cos_tilt
from quadcore.rotations import flu_to_frd, q_enu_flu_to_ned_frd, quat_from_euler
from quadcore.wire.scales import (
    WireScales,
    collective_thrust_norm,
    motor_u_from_speed,
    thrust_norm_from_N,
    torque_controls_from_frd,
)

Vec3 = tuple[float, float, float]
ATT_MASK_ATTITUDE = 0x07  # ignore the three body rates: attitude + thrust
ATT_MASK_RATES = 0x80  # ignore the attitude: body rates + thrust
MAV_MODE_FLAG_SAFETY_ARMED = 128
HIL_FLAG_LOCKSTEP = 1
SETPOINT_TYPES = (
    "HIL_ACTUATOR_CONTROLS",
    "SET_ACTUATOR_CONTROL_TARGET",
    "SET_ATTITUDE_TARGET",
)


# ------------------------------------------------------------ pure conversions
def thrust_torque_norm(U: tuple[float, ...], n: WireScales) -> tuple[float, float, float, float]:
    """(U1 N, U2..U4 N m FLU) -> (roll, pitch, yaw torque FRD in [-1, 1], thrust in [0, 1])."""
    return (
        *torque_controls_from_frd(flu_to_frd((U[1], U[2], U[3])), n),
        thrust_norm_from_N(U[0], n),
    )


def attitude_q_ned_frd(x1d_rad: Vec3) -> tuple[float, float, float, float]:
    """Desired Euler (ENU/FLU, Z-Y-X) -> q of body FRD relative to NED."""
    return q_enu_flu_to_ned_frd(quat_from_euler(*x1d_rad))


# ------------------------------------------------------------------ messages
class SetpointEncoder:
    """Builds the message of one output level through pymavlink (never packs)."""

    def __init__(self, mav, level: str, norm: WireScales, target: tuple[int, int]) -> None:
        self.mav = mav
        self.level = level
        self.norm = norm
        self.target_system, self.target_component = target
        self.lockstep = False
        # ArduCopter (GUID_OPTIONS bit 3): it divides the thrust by cos(target tilt),
        # so the thrust sent is multiplied by it; for body rates the target tilt is the
        # current one (``cos_tilt_now``, set per tick from the state)
        self.ardupilot = False
        self.cos_tilt_now = 1.0

    def encode(self, out: ControlOutput, vehicle_time_usec: int):
        lvl = self.level
        if lvl == "motors":
            u = motor_u_from_speed(out.rotor_speeds_rad_s, self.norm)
            controls = [*u, *([0.0] * (16 - len(u)))]
            flags = HIL_FLAG_LOCKSTEP if self.lockstep else 0
            return self.mav.hil_actuator_controls_encode(
                vehicle_time_usec, controls, MAV_MODE_FLAG_SAFETY_ARMED, flags
            )
        if lvl == "thrust_torque":
            c = thrust_torque_norm(out.U, self.norm)
            return self.mav.set_actuator_control_target_encode(
                vehicle_time_usec,
                0,
                self.target_system,
                self.target_component,
                [*c, 0.0, 0.0, 0.0, 0.0],
            )
        thrust = collective_thrust_norm(out.U[0], self.norm)
        time_boot_ms = (vehicle_time_usec // 1000) & 0xFFFFFFFF
        if lvl == "rates":
            if self.ardupilot:
                thrust = ardupilot_thrust_sent(thrust, self.cos_tilt_now)
            r = flu_to_frd(out.rates_cmd_flu)
            return self.mav.set_attitude_target_encode(
                time_boot_ms,
                self.target_system,
                self.target_component,
                ATT_MASK_RATES,
                [1.0, 0.0, 0.0, 0.0],
                r[0],
                r[1],
                r[2],
                thrust,
            )
        if lvl == "attitude":
            q = attitude_q_ned_frd(out.x1d_rad)
            if self.ardupilot:
                thrust = ardupilot_thrust_sent(thrust, cos_tilt(q))
            return self.mav.set_attitude_target_encode(
                time_boot_ms,
                self.target_system,
                self.target_component,
                ATT_MASK_ATTITUDE,
                list(q),
                0.0,
                0.0,
                0.0,
                thrust,
            )
        raise ValueError(f"unknown output level {lvl!r}")

    def lockstep_tick(self, vehicle_time_usec: int):
        """A lockstep answer without a setpoint (ArduCopter while its own takeoff
        flies): NAMED_VALUE_FLOAT "LOCKSTEP" = the state's time [s]."""
        t_ms = (vehicle_time_usec // 1000) & 0xFFFFFFFF
        return self.mav.named_value_float_encode(t_ms, LOCKSTEP_TICK_NAME, t_ms * 1e-3)

    def idle(self, vehicle_time_usec: int, yaw_rad: float = 0.0):
        """Setpoint for 'rotors at minimum / level, zero thrust' (before arming)."""
        zero = ControlOutput(
            (0.0, 0.0, 0.0, 0.0),
            (0.0, 0.0, yaw_rad),
            (0.0, 0.0, 0.0),
            (self.norm.w_min_rad_s,) * 4,
            False,
            False,
            {},
        )
        return self.encode(zero, vehicle_time_usec)
