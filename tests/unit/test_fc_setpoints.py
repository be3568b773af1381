"""Setpoint validation: PX4 type-mask rules, clamping and dropping, counted; anything
that passes is finite and in range (property test)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.fc import setpoints as sp

RATES = (3.8, 3.8, 3.5)
anyf = st.floats(allow_nan=True, allow_infinity=True, width=32)


def test_attitude_target_mask_rules():
    s = sp.SetpointStats()
    q = [1.0, 0.0, 0.0, 0.0]
    a = sp.from_attitude_target(0x07, q, (0.0, 0.0, 0.0), 0.5, RATES, s)
    assert isinstance(a, sp.AttitudeSetpoint) and a.thrust_norm == 0.5
    r = sp.from_attitude_target(0x80, q, (0.1, -0.2, 0.3), 0.4, RATES, s)
    assert isinstance(r, sp.RatesSetpoint) and r.omega_frd_rad_s == (0.1, -0.2, 0.3)
    assert sp.from_attitude_target(0x81, q, (0.1, 0.0, 0.0), 0.4, RATES, s) is None
    assert sp.from_attitude_target(0x47, q, (0.0, 0.0, 0.0), 0.4, RATES, s) is None
    ff = sp.from_attitude_target(0x03, q, (0.0, 0.0, 0.7), 0.4, RATES, s)
    assert ff.yaw_rate_ff_rad_s == 0.7  # yaw-rate bit clear: feed-forward
    assert s.accepted == 3 and sum(s.dropped.values()) == 2


def test_clamping_and_dropping_are_counted():
    s = sp.SetpointStats()
    a = sp.from_attitude_target(0x07, [2.0, 0, 0, 0], (0, 0, 0), 0.5, RATES, s)
    assert a is None and s.dropped == {"attitude_target_non_unit_quaternion": 1}
    a = sp.from_attitude_target(0x07, [0.0, 0, 0, 0], (0, 0, 0), 0.5, RATES, s)
    assert a is None
    a = sp.from_attitude_target(0x07, [1.0, 0, 0, 0], (0, 0, 0), 1.7, RATES, s)
    assert a.thrust_norm == 1.0 and s.clamped == 1
    m = sp.motors_from_hil_actuator_controls([-0.2, 0.5, 1.5, 0.1] + [9.0] * 12, s)
    assert m.u_norm == (0.0, 0.5, 1.0, 0.1) and s.clamped == 2  # only motors 1-4 used
    assert sp.motors_from_hil_actuator_controls([math.nan, 0, 0, 0], s) is None
    assert sp.thrust_torque_from_actuator_control_target(1, [0.0] * 8, s) is None  # group 1
    t = sp.thrust_torque_from_actuator_control_target(0, [2, -2, 0.5, 0.3, 0, 0, 0, 0], s)
    assert t.torque_norm_frd == (1.0, -1.0, 0.5) and t.thrust_norm == 0.3


def test_position_target_axes_and_frame():
    s = sp.SetpointStats()
    p = sp.from_position_target_local_ned(1, 0x09F8, (1.0, 2.0, -3.0), (0.0, 0.0, 0.0), 0.5, 0.0, s)
    assert p.pos_ned_m == (1.0, 2.0, -3.0) and p.vel_ned_m_s == (None, None, None)
    assert p.yaw_rad == 0.5 and p.yaw_rate_rad_s is None
    v = sp.from_position_target_local_ned(1, 0x0DC7, (0, 0, 0), (0.5, 0.0, -1.0), 0, 0, s)
    assert v.pos_ned_m == (None, None, None) and v.vel_ned_m_s == (0.5, 0.0, -1.0)
    assert sp.from_position_target_local_ned(8, 0x0DF8, (0, 0, 0), (0, 0, 0), 0, 0, s) is None
    assert sp.from_position_target_local_ned(1, 0x0DFF, (0, 0, 0), (0, 0, 0), 0, 0, s) is None


def _clamp(v: float, lim: float) -> float:
    return min(max(v, -lim), lim)


finite32 = st.floats(allow_nan=False, allow_infinity=False, width=32)
# a direction in R^4 (not near 0) and a norm inside the accepted (0.9, 1.1): a
# quaternion the vehicle must accept and normalise
direction = st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda v: math.hypot(*v) > 0.1)
near_unit_q = st.builds(
    lambda d, n: [x * n / math.hypot(*d) for x in d], direction, st.floats(0.905, 1.095)
)
ATTITUDE_MASKS = st.integers(0, 255).map(lambda m: m & ~(sp.ATT_IGNORE_ATTITUDE | 64))
RATE_MASKS = st.sampled_from([0, 8, 16, 24, 32, 40, 48, 56]).map(lambda m: m | 128)


@given(ATTITUDE_MASKS, near_unit_q, st.tuples(finite32, finite32, finite32), finite32)
def test_every_valid_attitude_target_is_accepted_normalised_and_clamped(mask, q, rates, thrust):
    """Attitude mode (bits 64 and 128 clear), finite values, |q| in (0.9, 1.1): accepted
    as the unit quaternion along q, thrust and yaw-rate feed-forward clamped."""
    s = sp.SetpointStats()
    out = sp.from_attitude_target(mask, q, rates, thrust, RATES, s)
    assert isinstance(out, sp.AttitudeSetpoint) and s.accepted == 1 and not s.dropped
    n = math.sqrt(sum(v * v for v in q))
    assert out.q_ned_frd == pytest.approx([v / n for v in q], abs=1e-12)
    assert abs(math.sqrt(sum(v * v for v in out.q_ned_frd)) - 1.0) < 1e-9
    assert out.thrust_norm == min(max(thrust, 0.0), 1.0)
    yaw_ff = 0.0 if mask & sp.ATT_IGNORE_YAW_RATE else _clamp(rates[2], RATES[2])
    assert out.yaw_rate_ff_rad_s == yaw_ff


@given(RATE_MASKS, st.lists(anyf, min_size=4, max_size=4),
       st.tuples(finite32, finite32, finite32), finite32)  # fmt: skip
def test_every_valid_rates_target_is_accepted_and_clamped(mask, q, rates, thrust):
    """Rates mode (bit 128 set, rate bits clear): the quaternion is ignored, whatever
    it holds; each rate is clamped to its limit, thrust to [0, 1]."""
    s = sp.SetpointStats()
    out = sp.from_attitude_target(mask, q, rates, thrust, RATES, s)
    assert isinstance(out, sp.RatesSetpoint) and s.accepted == 1 and not s.dropped
    assert out.omega_frd_rad_s == tuple(_clamp(w, lim) for w, lim in zip(rates, RATES, strict=True))
    assert out.thrust_norm == min(max(thrust, 0.0), 1.0)


@given(st.one_of(ATTITUDE_MASKS, RATE_MASKS, st.integers(0, 255)),
       st.one_of(near_unit_q, st.lists(anyf, min_size=4, max_size=4)),
       st.tuples(anyf, anyf, anyf), anyf)  # fmt: skip
def test_any_attitude_target_is_accepted_in_range_or_dropped_and_counted(mask, q, rates, thrust):
    """Hostile input (any mask, NaN, inf, any norm): each message is either accepted,
    finite and in range, or dropped, and counted exactly once either way."""
    s = sp.SetpointStats()
    out = sp.from_attitude_target(mask, q, rates, thrust, RATES, s)
    assert s.accepted + sum(s.dropped.values()) == 1
    if out is None:
        assert s.accepted == 0
        return
    assert s.accepted == 1 and 0.0 <= out.thrust_norm <= 1.0
    if isinstance(out, sp.AttitudeSetpoint):
        assert all(math.isfinite(v) for v in out.q_ned_frd)
        assert abs(math.sqrt(sum(v * v for v in out.q_ned_frd)) - 1.0) < 1e-9
        assert abs(out.yaw_rate_ff_rad_s) <= RATES[2]
    else:
        assert all(abs(w) <= lim for w, lim in zip(out.omega_frd_rad_s, RATES, strict=True))


@given(st.lists(anyf, min_size=16, max_size=16))
def test_motor_output_always_finite_and_in_range(controls):
    out = sp.motors_from_hil_actuator_controls(controls, sp.SetpointStats())
    if out is not None:
        assert all(0.0 <= u <= 1.0 for u in out.u_norm)


@given(st.integers(0, 4095), st.tuples(anyf, anyf, anyf), st.tuples(anyf, anyf, anyf), anyf, anyf)
def test_position_output_always_finite(mask, pos, vel, yaw, yaw_rate):
    out = sp.from_position_target_local_ned(1, mask, pos, vel, yaw, yaw_rate, sp.SetpointStats())
    if out is None:
        return
    vals = [*out.pos_ned_m, *out.vel_ned_m_s, out.yaw_rad, out.yaw_rate_rad_s]
    assert all(math.isfinite(v) for v in vals if v is not None)
    assert all(
        p is not None or v is not None for p, v in zip(out.pos_ned_m, out.vel_ned_m_s, strict=True)
    )
