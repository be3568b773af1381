"""The actuator setpoint scales: what a normalised number on the wire means in rad/s,
N and N m (pure). One definition: offboard encodes its setpoints with it, the vehicle
decodes them with it (docs/offboard.md "Output levels", docs/sim_bridge.md).

- motors (HIL_ACTUATOR_CONTROLS): u = (w - w_min) / (w_max - w_min) in [0, 1], linear
  in rotor speed (the ESC commands speed);
- thrust_torque (SET_ACTUATOR_CONTROL_TARGET): controls[0..2] = FRD torques /
  (TQ_RP, TQ_RP, TQ_Y) in [-1, 1] with TQ_RP = b l_a w_max^2 (one rotor pair's
  differential at full speed) and TQ_Y = 2 d w_max^2; controls[3] = U1 / thrust_max
  in [0, 1], thrust_max = 4 b w_max^2;
- collective thrust (SET_ATTITUDE_TARGET): the vehicle applies U1 = thrust *
  thrust_max and advertises MPC_THR_HOVER = m g / thrust_max; offboard sends
  U1 / (m g) * MPC_THR_HOVER, the vehicle's own value read over MAVLink (this is what
  makes the thrust right on a real PX4, whose thrust is normalised by its own hover
  value), else the nominal vehicle's m g / thrust_max.

A misunderstanding of a scale here is shared by both ends, so a round trip cannot
reveal it: tests/unit/test_wire_scales.py checks the numbers against the definitions
above and the vehicle's through its physics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadcore.airframe import VehicleParams

Vec3 = tuple[float, float, float]


def clamp_finite(v: float, lo: float, hi: float) -> float:
    """``v`` clamped to [lo, hi]; a non-finite value is the command closest to zero."""
    if not math.isfinite(v):
        return lo if lo >= 0.0 else 0.0
    return lo if v < lo else hi if v > hi else v


def nominal_hover_thrust_norm(v: VehicleParams) -> float:
    """MPC_THR_HOVER of a vehicle built from ``v``: m g / thrust_max."""
    return v.mass_kg * v.gravity_m_s2 / v.thrust_max_N


@dataclass(frozen=True)
class WireScales:
    """The scales of one vehicle (its parameters + its MPC_THR_HOVER)."""

    w_min_rad_s: float
    w_max_rad_s: float
    thrust_max_N: float
    torque_rp_max_N_m: float  # TQ_RP
    torque_yaw_max_N_m: float  # TQ_Y
    weight_N: float  # m g
    hover_thrust_norm: float  # MPC_THR_HOVER

    @classmethod
    def from_vehicle(cls, v: VehicleParams, hover_thrust_norm: float | None = None) -> WireScales:
        """``hover_thrust_norm``: the vehicle's MPC_THR_HOVER; None: the nominal one."""
        w2 = v.rotor_speed_max_rad_s**2
        return cls(
            v.rotor_speed_min_rad_s,
            v.rotor_speed_max_rad_s,
            v.thrust_max_N,
            v.thrust_coeff_N_s2 * v.arm_length_m * w2,
            2.0 * v.drag_coeff_N_m_s2 * w2,
            v.mass_kg * v.gravity_m_s2,
            nominal_hover_thrust_norm(v) if hover_thrust_norm is None else hover_thrust_norm,
        )


# ------------------------------------------------------------------ motors
def motor_u_from_speed(w_rad_s: tuple[float, ...], s: WireScales) -> tuple[float, ...]:
    """Rotor speeds -> u in [0, 1], linear in speed."""
    span = s.w_max_rad_s - s.w_min_rad_s
    return tuple(clamp_finite((w - s.w_min_rad_s) / span, 0.0, 1.0) for w in w_rad_s)


def motor_speed_from_u(u_norm: tuple[float, ...], s: WireScales) -> tuple[float, ...]:
    """u in [0, 1] -> rotor speeds [rad/s] (the inverse of :func:`motor_u_from_speed`)."""
    lo, hi = s.w_min_rad_s, s.w_max_rad_s
    return tuple(lo + u * (hi - lo) for u in u_norm)


# ----------------------------------------------------------- thrust_torque
def torque_controls_from_frd(tau_frd_N_m: Vec3, s: WireScales) -> Vec3:
    """FRD torques [N m] -> (roll, pitch, yaw) controls in [-1, 1]."""
    rp, y = s.torque_rp_max_N_m, s.torque_yaw_max_N_m
    return (
        clamp_finite(tau_frd_N_m[0] / rp, -1.0, 1.0),
        clamp_finite(tau_frd_N_m[1] / rp, -1.0, 1.0),
        clamp_finite(tau_frd_N_m[2] / y, -1.0, 1.0),
    )


def torque_frd_from_controls(c: Vec3, s: WireScales) -> Vec3:
    """(roll, pitch, yaw) controls -> FRD torques [N m]."""
    rp = s.torque_rp_max_N_m
    return (c[0] * rp, c[1] * rp, c[2] * s.torque_yaw_max_N_m)


def thrust_norm_from_N(U1_N: float, s: WireScales) -> float:
    """Collective thrust [N] -> the thrust control in [0, 1] (U1 / thrust_max)."""
    return clamp_finite(U1_N / s.thrust_max_N, 0.0, 1.0)


def thrust_N_from_norm(thrust_norm: float, s: WireScales) -> float:
    """The vehicle's collective thrust [N] of a thrust control (every level)."""
    return thrust_norm * s.thrust_max_N


# --------------------------------------------------------- attitude / rates
def collective_thrust_norm(U1_N: float, s: WireScales) -> float:
    """PX4 SET_ATTITUDE_TARGET thrust: U1 / (m g) * MPC_THR_HOVER, in [0, 1]."""
    return clamp_finite(U1_N / s.weight_N * s.hover_thrust_norm, 0.0, 1.0)


__all__ = [
    "WireScales",
    "clamp_finite",
    "collective_thrust_norm",
    "motor_speed_from_u",
    "motor_u_from_speed",
    "nominal_hover_thrust_norm",
    "thrust_N_from_norm",
    "thrust_norm_from_N",
    "torque_controls_from_frd",
    "torque_frd_from_controls",
]
