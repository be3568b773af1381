"""Clock offset / round trip (TIMESYNC), timing statistics and latency
compensation (pure).

TIMESYNC: we send (tc1 = 0, ts1 = local ns); the vehicle answers with tc1 =
its clock [ns] and ts1 echoed. rtt = now - ts1; offset = tc1 + rtt/2 - now
(vehicle minus local). The estimate keeps the sample with the smallest
round trip of the last ``window`` (least queueing, least asymmetry).
A vehicle time maps to local as ``t_local = t_vehicle - offset``.
"""

from __future__ import annotations

import math
from collections import deque

from offboard.controllers import VehicleState
from quadcore.airframe import VehicleParams
from quadcore.stats import percentile

TIMESYNC_RTTS_KEPT = 10_000  # round trips kept for statistics (1.4 h at 2 per second)


class TimesyncEstimator:
    def __init__(self, window: int = 20) -> None:
        self._window: deque[tuple[float, float]] = deque(maxlen=window)  # (rtt_s, offset_s)
        self.samples = 0
        self.rtt_s: float | None = None
        self.offset_s: float | None = None
        self.rtts: deque[float] = deque(maxlen=TIMESYNC_RTTS_KEPT)  # every answer's, recent

    def on_response(self, tc1_ns: int, ts1_ns: int, now_ns: int) -> None:
        rtt = (now_ns - ts1_ns) * 1e-9
        if not (0.0 <= rtt < 5.0):
            return  # not one of ours / stale
        offset = tc1_ns * 1e-9 + rtt / 2.0 - now_ns * 1e-9
        self._window.append((rtt, offset))
        self.samples += 1
        self.rtts.append(rtt)
        best = min(self._window)
        self.rtt_s, self.offset_s = best

    def vehicle_to_local_s(self, vehicle_time_s: float) -> float | None:
        if self.offset_s is None:
            return None
        return vehicle_time_s - self.offset_s


def e2e_estimate_s(
    age_s: float,
    wake_s: float,
    sent_s: float,
    rtt_s: float,
    apply_step_s: float | None = None,
) -> float:
    """Real time: the estimated time from the state's sample at the vehicle to the
    setpoint answering it taking effect there = state age at the tick (TIMESYNC
    mapped) + tick -> sent + the uplink transit (half the best round trip). Where the
    vehicle applies a setpoint at its next physics step (``apply_step_s``: the
    bundled vehicle's physics period at the rates / attitude levels) the effect is
    the first step boundary after the arrival; the state's time is itself a step
    boundary, so that is the estimate rounded up to whole steps."""
    e = age_s + (sent_s - wake_s) + 0.5 * rtt_s
    if apply_step_s:
        e = math.ceil(e / apply_step_s - 1e-9) * apply_step_s
    return e


def e2e_lockstep_estimate_s(rx_s: float, sent_s: float, rtt_s: float) -> float:
    """Lockstep, on the wall clock: from the state leaving the vehicle to the
    setpoint answering it reaching the vehicle = its downlink transit (half the best
    round trip) + state read -> setpoint sent (measured here) + the uplink transit
    (the other half). Simulated time does not advance meanwhile: the vehicle applies
    the answer at the state's own time plus any injected latency."""
    return (sent_s - rx_s) + rtt_s


TIMING_WINDOW = 65_536  # per-tick samples kept for the percentiles (4.4 min at 250 Hz)


class TimingStats:
    """Per-tick timing samples and their summary (``statistics()``). Memory is bounded
    over any flight: the tick count, span and maximum lateness cover every tick; the
    percentiles the last ``window`` ticks."""

    def __init__(self, period_s: float, window: int = TIMING_WINDOW) -> None:
        self.period_s = period_s
        self.ticks = 0
        self.first_tick_s: float | None = None
        self.last_tick_s: float | None = None
        self.lateness_max_s = -math.inf
        self.lateness_s: deque[float] = deque(maxlen=window)
        self.state_age_s: deque[float] = deque(maxlen=window)
        self.e2e_s: deque[float] = deque(maxlen=window)
        self.compute_s: deque[float] = deque(maxlen=window)
        self.stale = 0
        self.no_state = 0
        self.held = 0  # ticks that waited for a late state (phase lock hold)
        self.hold_max_s = 0.0

    def add(
        self, tick_s: float, lateness_s: float, state_age_s: float, e2e_s: float, compute_s: float
    ) -> None:
        """One served tick (local clock, seconds)."""
        self.ticks += 1
        if self.first_tick_s is None:
            self.first_tick_s = tick_s
        self.last_tick_s = tick_s
        if lateness_s > self.lateness_max_s:
            self.lateness_max_s = lateness_s
        self.lateness_s.append(lateness_s)
        self.state_age_s.append(state_age_s)
        self.e2e_s.append(e2e_s)
        self.compute_s.append(compute_s)

    def statistics(self, overruns: int = 0) -> dict[str, float]:
        n = self.ticks
        span = self.last_tick_s - self.first_tick_s if n > 1 else 0.0
        rate = (n - 1 + overruns) / span if span > 0 else math.nan
        served = (n - 1) / span if span > 0 else math.nan
        ms = 1e3
        return {
            "ticks": n,
            "target_rate_hz": 1.0 / self.period_s,
            "achieved_rate_hz": served,
            "deadline_rate_hz": rate,
            "lateness_p50_ms": percentile(self.lateness_s, 50) * ms,
            "lateness_p99_ms": percentile(self.lateness_s, 99) * ms,
            "lateness_max_ms": self.lateness_max_s * ms if n else math.nan,
            "overruns": overruns,
            "state_age_p50_ms": percentile(self.state_age_s, 50) * ms,
            "state_age_p99_ms": percentile(self.state_age_s, 99) * ms,
            "e2e_latency_p50_ms": percentile(self.e2e_s, 50) * ms,
            "e2e_latency_p99_ms": percentile(self.e2e_s, 99) * ms,
            "compute_p50_us": percentile(self.compute_s, 50) * 1e6,
            "compute_p99_us": percentile(self.compute_s, 99) * 1e6,
            "stale_ticks": self.stale,
            "no_state_ticks": self.no_state,
            "held_ticks": self.held,
            "hold_max_ms": self.hold_max_s * ms,
        }


class LatencyCompensator:
    """Predict a state forward by ``horizon_s`` with the controller's nominal
    model (eqs 1-3 without disturbances), holding the last command U.

    Explicit Euler in sub-steps of at most 1 ms; position/velocity from the
    thrust along body z, Euler angles from the body rates (eq 3), body rates
    from the moments (eq 2 without the gyroscopic term).
    """

    def __init__(self, vehicle: VehicleParams, max_substep_s: float = 1e-3) -> None:
        self.m = vehicle.mass_kg
        self.g = vehicle.gravity_m_s2
        I = vehicle.inertia_kg_m2
        self.I = (I.x, I.y, I.z)
        self.max_substep_s = max_substep_s
        self.failures = 0  # predictions that blew up (the measured state was used)

    def predict_piecewise(
        self,
        s: VehicleState,
        commands: list[tuple[float, tuple[float, ...]]],
        t_from_s: float,
        t_to_s: float,
    ) -> VehicleState:
        """The state sampled at ``t_from_s`` predicted to ``t_to_s`` under the
        commands in flight: ``commands`` = [(time it starts to act, U), ...] in
        time order; each acts until the next one starts (before the first: the
        first). A prediction that is not finite returns ``s`` (counted in
        ``failures``)."""
        if t_to_s <= t_from_s or not commands:
            return s
        try:
            p = self._piecewise(s, commands, t_from_s, t_to_s)
        except (ValueError, OverflowError):  # inf/nan angles far outside the envelope
            p = None
        if p is None or not all(math.isfinite(v) for v in (*p.pos_enu, *p.vel_enu, *p.euler_rad)):
            self.failures += 1
            return s  # a prediction that blew up is worse than the measured state
        return p

    def _piecewise(self, s, commands, t_from_s: float, t_to_s: float) -> VehicleState:
        n = len(commands)
        i = 0  # the command acting at t
        while i + 1 < n and commands[i + 1][0] <= t_from_s:
            i += 1
        t = t_from_s
        while t < t_to_s:
            t_end = min(commands[i + 1][0], t_to_s) if i + 1 < n else t_to_s
            if t_end > t:
                s = self.predict(s, commands[i][1], t_end - t)
                t = t_end
            if i + 1 >= n:
                break
            i += 1
        return s

    def predict(self, s: VehicleState, U: tuple[float, ...], horizon_s: float) -> VehicleState:
        if horizon_s <= 0.0:
            return s
        n = max(1, math.ceil(horizon_s / self.max_substep_s))
        h = horizon_s / n
        (x, y, z), (vx, vy, vz) = s.pos_enu, s.vel_enu
        (phi, th, psi), (p, q, r) = s.euler_rad, s.omega_flu
        Ix, Iy, Iz = self.I
        f = U[0] / self.m
        for _ in range(n):
            cph, sph, cth, sth = math.cos(phi), math.sin(phi), math.cos(th), math.sin(th)
            cps, sps = math.cos(psi), math.sin(psi)
            ax = (cph * sth * cps + sph * sps) * f  # eq 1
            ay = (cph * sth * sps - sph * cps) * f
            az = cph * cth * f - self.g
            x, y, z = x + h * vx, y + h * vy, z + h * vz
            vx, vy, vz = vx + h * ax, vy + h * ay, vz + h * az
            ct = max(abs(cth), 1e-3) * (1.0 if cth >= 0 else -1.0)
            dphi = p + (sph * q + cph * r) * sth / ct  # eq 3
            dth = cph * q - sph * r
            dpsi = (sph * q + cph * r) / ct
            dp = ((Iy - Iz) * q * r + U[1]) / Ix  # eq 2 (no I_pz term)
            dq = ((Iz - Ix) * p * r + U[2]) / Iy
            dr = ((Ix - Iy) * p * q + U[3]) / Iz
            phi, th, psi = phi + h * dphi, th + h * dth, psi + h * dpsi
            p, q, r = p + h * dp, q + h * dq, r + h * dr
        return VehicleState(
            (x, y, z), (vx, vy, vz), (phi, th, psi), (p, q, r), s.rotor_speed_sum_rad_s
        )
