"""End-to-end latency of each setpoint, measured where it ends (pure, clock-free).

A setpoint's time field echoes the time of the state it answers (``time_usec``;
``time_boot_ms`` for SET_ATTITUDE_TARGET and SET_POSITION_TARGET_LOCAL_NED). For
every setpoint the vehicle accepts, this finds the physics sample that produced
that state and measures from it to the instant the setpoint takes effect:

- ``wall``: monotonic clock at the effect minus the monotonic clock of the sample.
  Real time: the sample is the instant the loop reached the step's deadline and
  read the state for telemetry; lockstep: the instant the state's handshake
  (ACTUATOR_OUTPUT_STATUS + ODOMETRY) left the vehicle, so that this is the
  exchange time (simulated time stands still meanwhile).
- ``vehicle``: vehicle time of the effect minus the state's time. Real time: the
  vehicle clock (boot time, the clock of every message and of TIMESYNC); it differs
  from ``wall`` by the physics loop's lateness at the sample (and, for the loop
  levels, at the effect). Lockstep: simulated time, i.e. the injected uplink
  latency quantised to the physics step (0 without impairment).

"Takes effect": a direct level (motors, thrust_torque) in OFFBOARD in real time at
its arrival (the physics step under way is split there,
``Vehicle.apply_within_last_step``); the loop levels, and every level in lockstep,
when the physics step they drive begins. A loop-level setpoint replaced by a newer
one before that step never takes effect (``superseded``). A setpoint whose time
matches no state sampled in the last ``window_s`` (a client that does not echo the
state's time, e.g. MAVSDK's 0) is ``unmatched``. Only setpoints in effect while
armed in OFFBOARD count in the percentiles (outside it they do not drive the
rotors: ``outside_offboard``).

Every setpoint's fate is also returned as a :class:`SetpointRecord` for the
``setpoints.csv`` log (sim_bridge/logs.py).
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

from quadcore.stats import percentile

NAN = math.nan


class SetpointRecord(NamedTuple):
    """One accepted setpoint (times in s, latencies in ms; NaN where not applicable)."""

    stamp_s: float  # the state time it echoes
    kind: str  # motors, thrust_torque, rates, attitude, position
    rx_vehicle_s: float  # vehicle time when the vehicle handled it
    effect_vehicle_s: float  # vehicle time it took effect (NaN: superseded)
    in_offboard: bool  # took effect armed in OFFBOARD
    e2e_wall_ms: float
    e2e_vehicle_ms: float
    apply_delay_ms: float  # handled -> in effect, wall clock


class Arrival(NamedTuple):
    """A handled setpoint waiting to take effect (opaque to the caller)."""

    stamp_s: float
    k: int | None  # the physics step index of the matched sample; None: unmatched
    kind: str
    rx_mono_s: float
    rx_vehicle_s: float


class SetpointLatency:
    def __init__(self, physics_dt_s: float, window_s: float = 2.0, keep: int = 120_000) -> None:
        self.dt = physics_dt_s
        n = max(16, math.ceil(window_s / physics_dt_s))
        self._ring_k = [-1] * n  # physics step index of each slot's sample
        self._ring_mono = [0.0] * n
        self._n = n
        self.wall_s: deque[float] = deque(maxlen=keep)
        self.vehicle_s: deque[float] = deque(maxlen=keep)
        self.apply_s: deque[float] = deque(maxlen=keep)
        self.count = 0  # in effect in OFFBOARD and matched
        self.unmatched = 0
        self.superseded = 0
        self.outside_offboard = 0

    def sampled(self, k: int, mono_s: float) -> None:
        """The state of physics step ``k`` was sampled (or sent, lockstep) at ``mono_s``."""
        i = k % self._n
        self._ring_k[i] = k
        self._ring_mono[i] = mono_s

    def arrived(
        self, stamp_us: int, resolution_us: int, kind: str, rx_mono_s: float, rx_vehicle_s: float
    ) -> Arrival:
        """A setpoint stamped ``stamp_us`` (its field's resolution ``resolution_us``:
        1 for time_usec, 1000 for time_boot_ms) was handled."""
        stamp_s = stamp_us * 1e-6
        k = round(stamp_s / self.dt)
        matched = self._matches(k, stamp_us, resolution_us)
        if not matched and resolution_us > 1:  # truncated: the step may be the next one
            k += 1
            matched = self._matches(k, stamp_us, resolution_us)
        return Arrival(stamp_s, k if matched else None, kind, rx_mono_s, rx_vehicle_s)

    def _matches(self, k: int, stamp_us: int, resolution_us: int) -> bool:
        """Step k was sampled and its time, as the field carries it (time_boot_ms
        truncates), is ``stamp_us``. Time 0 never matches (it means "no time")."""
        return (
            stamp_us > 0
            and self._ring_k[k % self._n] == k
            and 0 <= round(k * self.dt * 1e6) - stamp_us < resolution_us
        )

    def took_effect(
        self, a: Arrival, effect_mono_s: float, effect_vehicle_s: float, in_offboard: bool
    ) -> SetpointRecord:
        wall = veh = NAN
        if a.k is None:
            self.unmatched += 1
        else:
            wall = effect_mono_s - self._ring_mono[a.k % self._n]
            veh = effect_vehicle_s - a.k * self.dt
        apply = effect_mono_s - a.rx_mono_s
        if not in_offboard:
            self.outside_offboard += 1
        elif a.k is not None:
            self.count += 1
            self.wall_s.append(wall)
            self.vehicle_s.append(veh)
            self.apply_s.append(apply)
        return SetpointRecord(
            a.stamp_s, a.kind, a.rx_vehicle_s, effect_vehicle_s, in_offboard,
            wall * 1e3, veh * 1e3, apply * 1e3,
        )  # fmt: skip

    def replaced(self, a: Arrival) -> SetpointRecord:
        """``a`` was superseded by a newer setpoint before it took effect."""
        self.superseded += 1
        return SetpointRecord(a.stamp_s, a.kind, a.rx_vehicle_s, NAN, False, NAN, NAN, NAN)

    def statistics(self) -> dict:
        wall, veh, apply = sorted(self.wall_s), sorted(self.vehicle_s), sorted(self.apply_s)

        def ms(vals: list[float], p: float) -> float | None:
            return percentile(vals, p) * 1e3 if vals else None

        return {
            "setpoints": self.count,
            "unmatched": self.unmatched,
            "superseded": self.superseded,
            "outside_offboard": self.outside_offboard,
            "wall_p50_ms": ms(wall, 50),
            "wall_p99_ms": ms(wall, 99),
            "wall_max_ms": wall[-1] * 1e3 if wall else None,
            "vehicle_p50_ms": ms(veh, 50),
            "vehicle_p99_ms": ms(veh, 99),
            "vehicle_max_ms": veh[-1] * 1e3 if veh else None,
            "apply_delay_p50_ms": ms(apply, 50),
            "apply_delay_p99_ms": ms(apply, 99),
        }
