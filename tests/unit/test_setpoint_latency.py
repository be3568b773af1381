"""The vehicle's end-to-end latency bookkeeping (sim_bridge/setpoint_latency.py), pure."""

from __future__ import annotations

import math

import pytest

from sim_bridge.setpoint_latency import SetpointLatency

DT = 0.001  # 1 kHz physics
T0 = 100.0  # monotonic time of vehicle time 0


def _sampled(lat: SetpointLatency, k: int, late_s: float = 0.0) -> None:
    lat.sampled(k, T0 + k * DT + late_s)


def test_matches_the_sample_by_the_echoed_time_usec_and_measures_both_clocks():
    lat = SetpointLatency(DT)
    _sampled(lat, 40, late_s=0.00005)  # the loop read the state 50 us after its deadline
    a = lat.arrived(40_000, 1, "motors", T0 + 0.0404, 0.0404)
    r = lat.took_effect(a, T0 + 0.0404, 0.0404, True)  # in effect on arrival
    assert r.e2e_vehicle_ms == pytest.approx(0.4)  # from the state's time t_k
    assert r.e2e_wall_ms == pytest.approx(0.35)  # from the actual sample
    assert r.apply_delay_ms == 0.0 and r.in_offboard
    s = lat.statistics()
    assert s["setpoints"] == 1 and s["vehicle_p50_ms"] == pytest.approx(0.4)


def test_time_boot_ms_stamps_match_the_truncated_state_time():
    lat = SetpointLatency(0.0025)  # 400 Hz: state times 2.5, 5.0, 7.5 ms ...
    lat.sampled(3, T0 + 0.0075)  # t = 7.5 ms: time_boot_ms 7
    a = lat.arrived(7_000, 1000, "rates", T0 + 0.0079, 0.0079)
    r = lat.took_effect(a, T0 + 0.0100, 0.0100, True)  # the next physics step
    assert r.e2e_vehicle_ms == pytest.approx(2.5) and r.e2e_wall_ms == pytest.approx(2.5)
    # but a microsecond stamp must match exactly
    b = lat.arrived(7_400, 1, "motors", T0 + 0.0079, 0.0079)
    assert math.isnan(lat.took_effect(b, T0 + 0.0079, 0.0079, True).e2e_wall_ms)


@pytest.mark.parametrize("stamp_us", [0, 123, 10_000_000])
def test_zero_foreign_or_expired_times_are_unmatched(stamp_us):
    lat = SetpointLatency(DT, window_s=2.0)
    for k in range(0, 10_000):  # 10 s of samples: the first 8 s have left the window
        _sampled(lat, k)
    r = lat.took_effect(lat.arrived(stamp_us, 1, "motors", T0 + 10, 10.0), T0 + 10, 10.0, True)
    assert math.isnan(r.e2e_wall_ms) and math.isnan(r.e2e_vehicle_ms)
    assert lat.statistics()["unmatched"] == 1 and lat.statistics()["setpoints"] == 0


def test_superseded_and_outside_offboard_are_counted_not_measured():
    lat = SetpointLatency(DT)
    _sampled(lat, 4)
    a = lat.arrived(4000, 1000, "rates", T0 + 0.0043, 0.0043)
    r = lat.replaced(a)
    assert math.isnan(r.effect_vehicle_s) and not r.in_offboard
    b = lat.arrived(4000, 1000, "rates", T0 + 0.0044, 0.0044)
    lat.took_effect(b, T0 + 0.005, 0.005, False)  # disarmed / not OFFBOARD
    s = lat.statistics()
    assert (s["superseded"], s["outside_offboard"], s["setpoints"]) == (1, 1, 0)
    assert s["wall_p50_ms"] is None
