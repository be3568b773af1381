"""Scheduler (fake clock), TIMESYNC estimation, statistics, latency compensation."""

from __future__ import annotations

import math

import pytest

from offboard.controllers import VehicleState
from offboard.timing.clock import FakeClock
from offboard.timing.latency import LatencyCompensator, TimesyncEstimator, TimingStats
from offboard.timing.scheduler import TickScheduler
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.stats import percentile
from tests.helpers import REPO

VEHICLE = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)


def run_loop(clock: FakeClock, sched: TickScheduler, work_s, n: int):
    """The app's loop shape: plan, sleep until the deadline, work."""
    ran = []
    for i in range(n):
        k, deadline = sched.next_tick(clock.now_s())
        clock.sleep_until(deadline)
        ran.append((k, clock.now_s()))
        clock.advance(work_s(i))
    return ran


def test_deadlines_are_absolute_and_do_not_drift():
    clock = FakeClock(100.0)
    sched = TickScheduler(0.004, clock.now_s())
    ran = run_loop(clock, sched, lambda i: 0.0013, 1000)
    assert [k for k, _ in ran] == list(range(1000))
    # tick k runs exactly at t0 + k T: the work time does not accumulate
    assert ran[-1][1] == pytest.approx(100.0 + 999 * 0.004, abs=1e-9)
    assert sched.overruns == 0


def test_overrun_skips_and_counts_never_bursts():
    clock = FakeClock(0.0)
    sched = TickScheduler(0.01, 0.0)
    # tick 3 takes 35 ms: deadlines 4, 5, 6 pass (3.5 periods); resume at 6, skip 4 and 5
    ran = run_loop(clock, sched, lambda i: 0.035 if i == 3 else 0.001, 8)
    ks = [k for k, _ in ran]
    assert ks == [0, 1, 2, 3, 6, 7, 8, 9]
    assert sched.overruns == 2 and sched.overrun_events == 1
    times = [t for _, t in ran]
    # the late tick runs at once (less than a period late), the next ones at their
    # own deadlines: never two ticks for one period (no burst)
    assert 0.06 <= times[4] < 0.07
    assert times[5:] == pytest.approx([0.07, 0.08, 0.09], abs=1e-12)


def test_a_tick_slightly_late_is_not_an_overrun():
    clock = FakeClock(0.0)
    sched = TickScheduler(0.01, 0.0)
    ran = run_loop(clock, sched, lambda i: 0.0105 if i == 0 else 0.001, 3)
    assert [k for k, _ in ran] == [0, 1, 2]
    assert sched.overruns == 0


def test_shift_moves_every_later_deadline_and_keeps_the_count():
    sched = TickScheduler(0.004, 0.0)
    sched.next_tick(0.0)
    sched.shift(-0.0003)
    k, d = sched.next_tick(0.001)
    assert k == 1 and d == pytest.approx(0.0037)
    assert sched.deadline_s(10) == pytest.approx(0.0397)


def test_timesync_offset_and_rtt_with_symmetric_delay():
    est = TimesyncEstimator()
    offset = 12.5  # vehicle clock = local + 12.5 s
    for i, one_way in enumerate((0.004, 0.0002, 0.001)):
        t_send = 1.0 + i
        tc1 = (t_send + one_way + offset) * 1e9
        est.on_response(int(tc1), int(t_send * 1e9), int((t_send + 2 * one_way) * 1e9))
    assert est.rtt_s == pytest.approx(0.0004, abs=1e-9)  # the best sample is kept
    assert est.offset_s == pytest.approx(offset, abs=1e-6)
    assert est.vehicle_to_local_s(20.0) == pytest.approx(7.5, abs=1e-6)


def test_timesync_ignores_foreign_or_stale_answers():
    est = TimesyncEstimator()
    est.on_response(5, 10 * 10**9, 1 * 10**9)  # negative rtt
    assert est.samples == 0 and est.vehicle_to_local_s(1.0) is None


def test_statistics_rate_lateness_and_ages():
    st_ = TimingStats(0.004)
    for k in range(251):
        late = 0.0001 if k % 2 else 0.0
        st_.add(k * 0.004 + late, late, 0.001, 0.0015, 50e-6)
    s = st_.statistics(overruns=0)
    assert s["ticks"] == 251 and s["achieved_rate_hz"] == pytest.approx(250.0, rel=1e-3)
    assert s["lateness_max_ms"] == pytest.approx(0.1)
    assert s["state_age_p50_ms"] == pytest.approx(1.0)
    assert s["e2e_latency_p99_ms"] == pytest.approx(1.5)


def test_statistics_memory_is_bounded_over_a_long_flight():
    # an hour at 500 Hz keeps 64 of the last samples; count, span and max cover all
    st_ = TimingStats(0.002, window=64)
    for k in range(1_800_000 // 100):
        st_.add(k * 0.2, 0.005 if k == 7 else 0.0001 * (k % 3), 0.001 * (k >= 17_900), 0.0, 0.0)
    assert len(st_.lateness_s) == len(st_.state_age_s) == 64
    s = st_.statistics()
    assert s["ticks"] == 18_000 and s["achieved_rate_hz"] == pytest.approx(5.0)
    assert s["lateness_max_ms"] == pytest.approx(5.0)  # tick 7, long out of the window
    assert s["state_age_p50_ms"] == pytest.approx(1.0)  # the last 64 ticks'

    assert percentile([3, 1, 2], 50) == 2
    assert math.isnan(percentile([], 50))


def test_compensation_zero_horizon_and_hover_are_fixed_points():
    comp = LatencyCompensator(VEHICLE)
    s = VehicleState((1.0, 2.0, 3.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.4), (0.0, 0.0, 0.0), 0.0)
    assert comp.predict(s, (22.0, 0, 0, 0), 0.0) is s
    hover_U = (VEHICLE.mass_kg * VEHICLE.gravity_m_s2, 0.0, 0.0, 0.0)
    p = comp.predict(s, hover_U, 0.05)
    assert p.pos_enu == pytest.approx(s.pos_enu, abs=1e-12)
    assert p.euler_rad == pytest.approx(s.euler_rad, abs=1e-12)


def test_compensation_predicts_motion_forward():
    comp = LatencyCompensator(VEHICLE)
    s = VehicleState((0.0, 0.0, 5.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.5, 0.0, 0.0), 0.0)
    h = 0.02
    p = comp.predict(s, (0.0, 0.0, 0.0, 0.0), h)  # no thrust: ballistic
    assert p.pos_enu[0] == pytest.approx(h, rel=1e-9)
    assert p.vel_enu[2] == pytest.approx(-VEHICLE.gravity_m_s2 * h, rel=1e-9)
    assert p.pos_enu[2] == pytest.approx(5.0 - 0.5 * 9.81 * h * h, rel=1e-3)
    assert p.euler_rad[0] == pytest.approx(0.5 * h, rel=1e-9)  # roll rate integrates
    # a roll moment accelerates the roll rate by U2 / Ix
    p = comp.predict(s, (0.0, 0.1, 0.0, 0.0), h)
    assert p.omega_flu[0] == pytest.approx(0.5 + 0.1 / VEHICLE.inertia_kg_m2.x * h, rel=1e-9)


def test_piecewise_prediction_replays_the_commands_in_flight():
    comp = LatencyCompensator(VEHICLE)
    s = VehicleState((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
    mg = VEHICLE.mass_kg * VEHICLE.gravity_m_s2
    hover, off = (mg, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)
    # one command for the whole horizon = predict()
    a = comp.predict_piecewise(s, [(-1.0, off)], 0.0, 0.02)
    assert a == comp.predict(s, off, 0.02)
    # hover until 0.01, then no thrust: falls for 0.01 s only
    b = comp.predict_piecewise(s, [(-0.5, hover), (0.01, off), (0.5, hover)], 0.0, 0.02)
    assert b.vel_enu[2] == pytest.approx(-VEHICLE.gravity_m_s2 * 0.01, rel=1e-9)
    # a command starting after the horizon is not used; empty history: unchanged
    c = comp.predict_piecewise(s, [(-0.5, hover), (0.03, off)], 0.0, 0.02)
    assert c.vel_enu[2] == pytest.approx(0.0, abs=1e-12)
    assert comp.predict_piecewise(s, [], 0.0, 0.02) is s


def test_a_prediction_that_blows_up_returns_the_measured_state():
    comp = LatencyCompensator(VEHICLE)
    s = VehicleState((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1e3, 1e3, 0.0), 0.0)
    out = comp.predict_piecewise(s, [(0.0, (60.0, 1e9, 1e9, 1e9))], 0.0, 0.5)
    assert out is s and comp.failures == 1
