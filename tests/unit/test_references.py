"""References: analytic derivatives agree with finite differences; eq 55."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from offboard.reference import make_trajectory
from offboard.reference.trajectories import min_jerk
from quadcore.scenario import load_scenario

REFS = {
    name: make_trajectory(load_scenario(f"configs/scenario/{name}.yaml").reference)
    for name in ("paper_helix", "hover", "point_to_point")
}


@pytest.mark.parametrize("name", sorted(REFS))
@given(t=st.floats(0.01, 19.99))
@settings(max_examples=60, deadline=None)
def test_derivatives_match_finite_differences(name, t):
    ref, h = REFS[name], 1e-5
    a, b = ref.sample(t - h), ref.sample(t + h)
    s = ref.sample(t)
    for i in range(3):
        assert (b.pos_enu[i] - a.pos_enu[i]) / (2 * h) == pytest.approx(s.vel_enu[i], abs=1e-6)
        assert (b.vel_enu[i] - a.vel_enu[i]) / (2 * h) == pytest.approx(s.acc_enu[i], abs=1e-5)
    assert (b.yaw_rad - a.yaw_rad) / (2 * h) == pytest.approx(s.yaw_rate_rad_s, abs=1e-6)


def test_helix_is_eq_55():
    sp = load_scenario("configs/scenario/paper_helix.yaml").reference.helix
    ref = REFS["paper_helix"]
    t = 3.7
    s = ref.sample(t)
    assert s.pos_enu[0] == pytest.approx(sp.radius_m * math.cos(sp.angular_rate_rad_s * t))
    assert s.pos_enu[1] == pytest.approx(sp.radius_m * math.sin(sp.angular_rate_rad_s * t))
    assert s.yaw_rad == 0.0  # psi_d = 0 (ERRATA 5)
    # starts at the climb start with zero vertical velocity/acceleration, ends at z_end
    s0, s1 = ref.sample(0.0), ref.sample(sp.climb_time_s + 1.0)
    assert s0.pos_enu[2] == sp.z_start_m and s0.vel_enu[2] == 0.0 and s0.acc_enu[2] == 0.0
    assert s1.pos_enu[2] == sp.z_end_m and s1.vel_enu[2] == 0.0
    # the helix starts with a y velocity R w (the paper's larger initial y error)
    assert s0.vel_enu[1] == pytest.approx(sp.radius_m * sp.angular_rate_rad_s)


@given(T=st.floats(0.5, 20.0))
@settings(max_examples=30, deadline=None)
def test_min_jerk_boundary_conditions_and_monotone(T):
    assert min_jerk(0.0, T) == (0.0, 0.0, 0.0)
    assert min_jerk(T, T) == (1.0, 0.0, 0.0)
    s_mid, ds_mid, dds_mid = min_jerk(T / 2, T)
    assert s_mid == pytest.approx(0.5) and dds_mid == pytest.approx(0.0, abs=1e-9)
    assert ds_mid == pytest.approx(1.875 / T)  # peak speed of the quintic
    xs = [min_jerk(T * k / 50, T)[0] for k in range(51)]
    assert xs == sorted(xs)


def test_point_to_point_rests_at_both_ends():
    sp = load_scenario("configs/scenario/point_to_point.yaml").reference.point_to_point
    ref = REFS["point_to_point"]
    a, b = ref.sample(0.0), ref.sample(sp.start_time_s + sp.duration_s + 0.1)
    assert a.pos_enu == pytest.approx(sp.start_enu_m) and b.pos_enu == pytest.approx(sp.end_enu_m)
    assert a.vel_enu == (0.0, 0.0, 0.0) and b.vel_enu == pytest.approx((0, 0, 0))
