"""The recorder: writes what each tick did (:class:`offboard.tick.TickRecord` -> one
ticks.csv row through :class:`offboard.runlog.RunLog`) and keeps the statistics the
summary reports: timing over every streamed tick and over the flight, and the
flight's tracking error and control effort. Memory stays bounded over any flight
(running sums; :class:`~offboard.timing.latency.TimingStats` windows). It also reads
the bundled vehicle's own measurement of the same setpoints' end-to-end latency
(:func:`vehicle_measured_latency`, from the vehicle's setpoints.csv).
"""

from __future__ import annotations

import csv
import math
import time
from collections import deque
from collections.abc import Callable, Iterable
from pathlib import Path

from offboard.link.phases import Phase
from offboard.runlog import RunLog, diag_values
from offboard.tick import TickRecord
from offboard.timing.latency import TIMING_WINDOW, TimingStats
from quadcore.stats import percentile

FLUSH_EVERY_S = 0.5  # logs are flushed at least this often (at most this much lost on SIGKILL)
NAN = math.nan


def _sq(x: float) -> float:
    """x^2; a statistic of a diverged run may overflow: it is then infinite."""
    try:
        return x**2
    except OverflowError:
        return math.inf


class FlightStats:
    """Tracking error and control effort over the FLY ticks (running sums, in tick
    order, so the figures are those of the whole lists)."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.ticks = 0
        self.t_last_s = 0.0
        self.err_sq_sum = 0.0
        self.err_max = -math.inf
        self.U_sq_sum = [0.0, 0.0, 0.0, 0.0]
        self.U_abs_max = [-math.inf] * 4
        self.moments_integral = 0.0  # sum of (U2^2 + U3^2 + U4^2) dt

    def add(self, t_scenario_s: float, err_m: float, U: tuple[float, ...]) -> None:
        self.ticks += 1
        self.t_last_s = t_scenario_s
        self.err_sq_sum += err_m * err_m
        self.err_max = max(self.err_max, err_m)
        sq = [_sq(u) for u in U]
        for i in range(4):
            self.U_sq_sum[i] += sq[i]
            self.U_abs_max[i] = max(self.U_abs_max[i], abs(U[i]))
        self.moments_integral += (sq[1] + sq[2] + sq[3]) * self.period_s

    def summary(self) -> dict:
        n = self.ticks
        out = {
            "flight_ticks": n,
            "flight_time_s": self.t_last_s if n else 0.0,
            "tracking_rmse_m": math.sqrt(self.err_sq_sum / n) if n else NAN,
            "tracking_max_error_m": self.err_max if n else NAN,
        }
        if n:
            for i, name in enumerate(("U1", "U2", "U3", "U4")):
                out[f"effort_{name}_rms"] = math.sqrt(self.U_sq_sum[i] / n)
                out[f"effort_{name}_max_abs"] = self.U_abs_max[i]
            out["effort_moments_integral_N2_m2_s"] = self.moments_integral
        return out


def setpoint_columns(msg) -> tuple[float, ...]:  # noqa: ANN001 (a pymavlink message)
    """sp0..sp3, sp_thrust of ticks.csv: the numbers a setpoint message carries."""
    kind = msg.get_type()
    if kind == "HIL_ACTUATOR_CONTROLS":
        return (*msg.controls[:4], NAN)
    if kind == "SET_ACTUATOR_CONTROL_TARGET":
        return (*msg.controls[:4], msg.controls[3])
    if msg.type_mask & 0x80:
        return (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, NAN, msg.thrust)
    return (*msg.q, msg.thrust)


_NO_OUTPUT = ((NAN,) * 4, (NAN,) * 3, (NAN,) * 3, (NAN,) * 4, 0, 0, {})


def tick_row(
    r: TickRecord, period_s: float, diag_cols: list[str], phase: tuple[float, float] | None = None
) -> tuple:
    """One ticks.csv row (offboard/runlog.py names the columns); ``phase``: the phase
    lock's (phase error, slew) [s] of the tick (nan without a phase lock)."""
    err_s, slew_s = (NAN, NAN) if phase is None else phase
    s, ref, out = r.sample.state, r.plan.reference, r.out
    if out is None:
        U, x1d, rc, w, sat, fault, diag = _NO_OUTPUT
    else:
        U, x1d, rc, w = out.U, out.x1d_rad, out.rates_cmd_flu, out.rotor_speeds_rad_s
        sat, fault, diag = int(out.rotor_saturated), int(out.fault), out.diag
    t_s = r.plan.t_scenario_s
    return (
        r.k, r.plan.phase.value, r.k * period_s, NAN if t_s is None else t_s,
        r.sample.time_usec, r.lateness_s * 1e3, r.state_age_s * 1e3, r.e2e_s * 1e3,
        r.compute_s * 1e6, int(r.stale), int(r.controlled),
        *s.pos_enu, *s.vel_enu, *s.euler_rad, *s.omega_flu, s.rotor_speed_sum_rad_s,
        *ref.pos_enu, *ref.vel_enu, ref.yaw_rad,
        *U, *x1d, *rc, *w, sat, fault, *setpoint_columns(r.setpoint),
        err_s * 1e6, slew_s * 1e6, r.hold_s * 1e6, *diag_values(diag, diag_cols),
    )  # fmt: skip


def vehicle_measured_latency(
    setpoints_csv: Path, stamps_us: Iterable[int], resolution_us: int = 1
) -> dict:
    """The bundled vehicle's own measurement of the end-to-end latency of the
    setpoints answering the states stamped ``stamps_us`` (the flight ticks), read
    from its ``setpoints.csv`` (docs/sim_bridge.md): state sample -> setpoint in
    effect, on the wall clock and on the vehicle clock (simulated time in
    lockstep), p50/p99 [ms], over those that took effect in OFFBOARD.
    ``resolution_us``: 1000 when the setpoints carry time_boot_ms."""
    want = {u - u % resolution_us for u in stamps_us}
    wall: list[float] = []
    veh: list[float] = []
    unmatched = 0
    with open(setpoints_csv, newline="") as f:
        rows = csv.reader(f)  # by column index: a third of csv.DictReader's time
        header = next(rows, [])
        cols = [header.index(c) for c in ("in_offboard", "stamp_s", "e2e_wall_ms",
                                          "e2e_vehicle_ms")]  # fmt: skip
        i_off, i_stamp, i_wall, i_veh = cols
        width = max(cols) + 1
        for row in rows:
            if len(row) < width:
                raise ValueError(f"a row of {len(row)} fields (a write cut short?)")
            if row[i_off] != "1" or round(float(row[i_stamp]) * 1e6) not in want:
                continue
            w, v = float(row[i_wall]), float(row[i_veh])
            if math.isnan(w):
                unmatched += 1
                continue
            wall.append(w)
            veh.append(v)
    return {
        "setpoints": len(wall),
        "unmatched": unmatched,
        "wall_p50_ms": percentile(wall, 50),
        "wall_p99_ms": percentile(wall, 99),
        "vehicle_p50_ms": percentile(veh, 50),
        "vehicle_p99_ms": percentile(veh, 99),
    }


class Recorder:
    """``log`` is None until :meth:`open` (no run folder: statistics only)."""

    def __init__(self, period_s: float, process_time: Callable[[], float] = time.process_time):
        self.period_s = period_s
        self.process_time = process_time
        self.timing = TimingStats(period_s)  # every streamed tick
        self.timing_flight = TimingStats(period_s)  # the FLY phase only
        self.flight = FlightStats(period_s)
        self.fly_wall: list[float | None] = [None, None]  # first / last flight tick sent
        # process CPU time at the first flight tick and at the first tick after the
        # flight (a system call, ~8 us on a VM: not read on every tick)
        self.fly_cpu: list[float | None] = [None, None]
        # the state times the recent flight ticks answered (the timing window's): the
        # vehicle's measurement of the same setpoints (vehicle_measured_latency)
        self.flight_stamps_us: deque[int] = deque(maxlen=TIMING_WINDOW)
        self.log: RunLog | None = None
        self._last_flush_s = -math.inf

    def open(self, log: RunLog) -> None:
        self.log = log

    def no_state(self) -> None:
        """A tick before any state arrived (nothing sent)."""
        self.timing.no_state += 1

    def record(self, r: TickRecord, phase: tuple[float, float] | None = None) -> None:
        """``phase``: the phase lock's (phase error, slew) in seconds, None without it."""
        fly = r.plan.phase is Phase.FLY
        if not fly and self.fly_cpu[0] is not None and self.fly_cpu[1] is None:
            self.fly_cpu[1] = self.process_time()  # the flight has ended
        for st in (self.timing, self.timing_flight) if fly else (self.timing,):
            st.add(r.wake_s, r.lateness_s, r.state_age_s, r.e2e_s, r.compute_s)
            st.stale += r.stale
            if r.hold_s > 0.0:
                st.held += 1
                st.hold_max_s = max(st.hold_max_s, r.hold_s)
        if fly and r.plan.t_scenario_s is not None and r.out is not None:
            self._flight_tick(r)
        if self.log:  # after the send: off the control path
            self.log.row(tick_row(r, self.period_s, self.log.diag_cols, phase))
            self.log.drain()

    def _flight_tick(self, r: TickRecord) -> None:
        if self.fly_wall[0] is None:
            self.fly_wall[0] = r.sent_s
            self.fly_cpu[0] = self.process_time()
        self.fly_wall[1] = r.sent_s
        err = math.dist(r.sample.state.pos_enu, r.plan.reference.pos_enu)
        self.flight.add(r.plan.t_scenario_s, err, r.out.U)
        self.flight_stamps_us.append(r.sample.time_usec)

    def flight_cpu_s(self) -> float:
        """This process's CPU time over the flight (until now if it has not ended)."""
        start, end = self.fly_cpu
        if start is None:
            return 0.0
        return (self.process_time() if end is None else end) - start

    def flight_wall_s(self) -> float:
        """Wall time between the first and the last FLY tick."""
        fly = self.fly_wall
        return fly[1] - fly[0] if fly[0] is not None else 0.0

    def event(self, t_s: float, text: str) -> None:
        if self.log:
            self.log.event(t_s, text)

    def maybe_flush(self, now_s: float) -> None:
        if self.log and now_s - self._last_flush_s > FLUSH_EVERY_S:
            self.log.flush()
            self._last_flush_s = now_s
