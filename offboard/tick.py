"""One control tick (no I/O but the send it is given): the session's plan, the
staleness policy, latency compensation, the controller step, fault injection and the
setpoint; it returns a typed :class:`TickRecord` for the recorder.

- Stale state (older than ``scheduler.stale_state_s``, real time only): the
  controller does not run (its integrators and filters are not fed an old state)
  and the previous setpoint is re-sent with the new time stamp; in a controlled
  phase, no fresh state for ``session.stale_abort_s`` asks the session to stop (exit 6).
- Latency compensation (``compensation.enabled``): the state is predicted from its
  sample time to when this tick's command acts, replaying the commands in flight.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable
from typing import NamedTuple

from offboard.config import OffboardConfig
from offboard.controllers import Controller, ControlOutput
from offboard.controllers.protocol import output_problem
from offboard.link.phases import CONTROLLED_PHASES, EndReason
from offboard.link.session import Session, TickPlan
from offboard.link.setpoints import SetpointEncoder
from offboard.link.telemetry import StateSample
from offboard.timing.clock import Clock
from offboard.timing.latency import (
    LatencyCompensator,
    e2e_estimate_s,
    e2e_lockstep_estimate_s,
)

IN_FLIGHT_KEPT = 256  # commands remembered for the compensation's replay
NO_STATE = object()  # TickRunner.run: no state yet (nothing sent)


class TickRecord(NamedTuple):
    """What one streamed tick did (times on the local clock, seconds)."""

    k: int
    plan: TickPlan
    sample: StateSample  # the state answered (as received; before compensation)
    out: ControlOutput | None  # the controller output sent (None: the idle setpoint)
    setpoint: object  # the pymavlink message sent
    wake_s: float  # the tick's time: the loop's wake-up plus any hold
    lateness_s: float  # wake-up minus deadline
    hold_s: float  # waited after the wake-up for a late state (phase lock; 0: none)
    state_age_s: float  # wake-up minus the state's sample time (TIMESYNC-mapped)
    e2e_s: float  # estimated state sample -> setpoint in effect at the vehicle (latency.py)
    compute_s: float  # plan, controller, encode and send
    sent_s: float
    stale: bool
    controlled: bool  # the controller ran this tick


class TickRunner:
    def __init__(
        self,
        cfg: OffboardConfig,
        session: Session,
        ctrl: Controller,
        encoder: SetpointEncoder,
        compensator: LatencyCompensator,
        clock: Clock,
        send: Callable[[object], None],
        event: Callable[[str], None],
        controller_period_s: float,
        apply_step_s: float | None = None,
        hover: Callable[[float], ControlOutput] | None = None,
    ) -> None:
        """``controller_period_s``: the control period, the dt the controller integrates
        with (its prepare() was called with it). ``apply_step_s``: the vehicle applies
        a setpoint at its next physics step of this length (the bundled vehicle at the
        rates / attitude levels; None: on arrival, or unknown), for the e2e estimate.
        ``hover(yaw)``: the output sent after a controller fault (None: the last good
        output)."""
        self.cfg, self.session, self.ctrl = cfg, session, ctrl
        self.encoder, self.compensator = encoder, compensator
        self.clock, self.send, self.event = clock, send, event
        self.period_s = controller_period_s
        self.hover = hover
        self.faulted = False  # the controller raised or returned a bad output
        self.lockstep = cfg.lockstep
        self.apply_step_s = apply_step_s
        self.last_out: ControlOutput | None = None
        self.last_fresh_tick_s: float | None = None
        # (time the command starts to act, U) of the recent commands, control timeline
        self._in_flight: deque[tuple[float, tuple[float, ...]]] = deque(maxlen=IN_FLIGHT_KEPT)
        self._stall_pending = cfg.faults.stall_at_s is not None and cfg.faults.stall_s > 0.0

    def run(
        self,
        k: int,
        deadline_s: float,
        wake_s: float,
        latest_rx_s: float | None,
        hold_s: float = 0.0,
    ) -> TickRecord | object | None:
        """Tick ``k``: its record; :data:`NO_STATE` when no state has arrived yet, None
        when the autopilot flies by itself (ArduCopter's takeoff): nothing sent then
        (in lockstep a tick answer), nothing recorded. ``wake_s``: when the loop woke
        for the deadline (its lateness); ``hold_s``: how long it then waited for a
        late state, so the tick itself (state age, e2e) is at ``wake_s + hold_s``."""
        sess = self.session
        sample = sess.latest
        tick_s = wake_s + hold_s
        plan = sess.on_tick(k, tick_s)
        t_start = self.clock.now_s()
        if sample is None:
            return NO_STATE
        age = self._state_age_s(sample, tick_s, latest_rx_s)
        stale = (not self.lockstep) and age > self.cfg.scheduler.stale_state_s
        if not plan.send:
            if not stale:
                self.last_fresh_tick_s = tick_s
            if self.lockstep:
                self.send(self.encoder.lockstep_tick(sample.time_usec))
            return None
        controlled = plan.control and not stale
        if controlled:
            self._control(k, plan, sample, age, tick_s)
        elif stale:
            self._check_stale_abort(tick_s)
        out = self.last_out
        self._sync_encoder(sample)
        if out is None:
            msg = self.encoder.idle(sample.time_usec, plan.reference.yaw_rad)
        else:
            msg = self.encoder.encode(out, sample.time_usec)
        self.send(msg)
        t_sent = self.clock.now_s()
        rtt = sess.timesync.rtt_s or 0.0
        if self.lockstep:
            e2e = e2e_lockstep_estimate_s(latest_rx_s, t_sent, rtt)
        else:
            e2e = e2e_estimate_s(age, tick_s, t_sent, rtt, self.apply_step_s)
        return TickRecord(k, plan, sample, out, msg, tick_s, wake_s - deadline_s, hold_s, age,
                          e2e, t_sent - t_start, t_sent, stale, controlled)  # fmt: skip

    def _sync_encoder(self, sample: StateSample) -> None:
        """What the encoder must know of the vehicle: ArduCopter or not, its hover
        thrust parameter once read (MPC_THR_HOVER / MOT_THST_HOVER), the current tilt
        (ArduCopter divides the thrust by the cosine of the target tilt)."""
        enc, sess = self.encoder, self.session
        enc.ardupilot = sess.autopilot == "ardupilot"
        h = sess.hover_thrust_norm
        if h is not None and h != enc.norm.hover_thrust_norm:
            enc.norm = dataclasses.replace(enc.norm, hover_thrust_norm=h)
        phi, theta = sample.state.euler_rad[0], sample.state.euler_rad[1]
        enc.cos_tilt_now = math.cos(phi) * math.cos(theta)

    def _state_age_s(self, sample: StateSample, wake_s: float, latest_rx_s: float | None) -> float:
        """0 in lockstep; else the tick time minus the state's sample time mapped to the
        local clock through TIMESYNC (before any answer: minus its arrival time)."""
        if self.lockstep:
            return 0.0
        local = self.session.timesync.vehicle_to_local_s(sample.time_usec * 1e-6)
        return (wake_s - local) if local is not None else wake_s - latest_rx_s

    def _control(self, k: int, plan: TickPlan, sample: StateSample, age: float, wake_s: float):
        if plan.reset_controller:
            self.ctrl.reset()
        state = sample.state
        t_tick = k * self.period_s
        uplink = self.uplink_latency_s()
        if self.cfg.compensation.enabled and self._in_flight:
            # predict from the sample time to when this tick's command lands,
            # replaying the commands still in flight (eq 1-3, nominal vehicle)
            state = self.compensator.predict_piecewise(
                state, list(self._in_flight), t_tick - age, t_tick + uplink
            )
        out = self._step_checked(state, plan, wake_s)
        if out is None:
            return
        self.last_out = out
        if self._stall_pending and plan.t_scenario_s is not None:
            if plan.t_scenario_s >= self.cfg.faults.stall_at_s:
                self._stall_once(plan.t_scenario_s)
        self._in_flight.append((t_tick + uplink, out.U))
        self.last_fresh_tick_s = wake_s

    def _step_checked(self, state, plan: TickPlan, wake_s: float) -> ControlOutput | None:
        """The controller's step, checked on the level flown (controllers/protocol.py);
        on an exception or a bad output: the hover output from now on and a stop to the
        safe state (exit 11, CONTROLLER_FAULT). None then, or once faulted."""
        if self.faulted:
            return None
        try:
            out = self.ctrl.step(state, plan.reference, self.period_s)
            problem = output_problem(out, self.encoder.level)
        except Exception as exc:  # the controller is the user's code
            problem = f"step() raised {type(exc).__name__}: {exc}"
        if problem is None:
            return out
        self.faulted = True
        t = plan.t_scenario_s
        when = f"at t = {t:.3f} s" if t is not None else f"in {plan.phase.value}"
        if self.hover is not None:
            self.last_out = self.hover(plan.reference.yaw_rad)
        self.session.request_stop(
            EndReason.CONTROLLER_FAULT, f"controller fault {when}: {problem}", wake_s
        )
        return None

    def _check_stale_abort(self, wake_s: float) -> None:
        fresh = self.last_fresh_tick_s
        if self.session.phase in CONTROLLED_PHASES and fresh is not None:
            if wake_s - fresh > self.cfg.session.stale_abort_s:
                self.session.request_stop(
                    EndReason.STATE_STREAM_STOPPED,
                    f"no fresh state for {wake_s - fresh:.2f} s (state stream stopped)",
                    wake_s,
                )

    def _stall_once(self, t_scenario_s: float) -> None:
        """Fault injection (faults.stall_at_s / stall_s): this tick takes stall_s."""
        self._stall_pending = False
        stall = self.cfg.faults.stall_s
        self.event(f"fault injection: stalling the tick at t = {t_scenario_s:.3f} s for {stall} s")
        self.clock.sleep_until(self.clock.now_s() + stall)

    def uplink_latency_s(self) -> float:
        """Setpoint send -> applied at the vehicle: compensation.latency_s if set;
        else in lockstep the bundled vehicle's injected latency (simulated time,
        not measurable from here), in real time half the best TIMESYNC round trip."""
        comp = self.cfg.compensation
        if comp.latency_s is not None:
            return comp.latency_s
        if self.lockstep:
            return self.cfg.bundled.latency_s if self.cfg.vehicle == "bundled" else 0.0
        rtt = self.session.timesync.rtt_s
        return rtt / 2.0 if rtt is not None else 0.0
