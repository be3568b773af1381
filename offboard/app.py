"""The composition root of ``offboard``: builds clock, transport, codec, session,
scheduler, controller and logs from the config, composes them and runs the loop.

The pieces (each testable with the in-memory transport and the fake clock):

- :class:`offboard.link.pump.LinkPump`: MAVLink between the transport and the
  session (decode, .tlog, the peer, states with their rotor speeds);
- :class:`offboard.link.session.Session`: the phases, commands and ends;
- :class:`offboard.tick.TickRunner`: one control tick -> a :class:`~offboard.tick.TickRecord`;
- :class:`offboard.recorder.Recorder`: writes the record, keeps the statistics.

Two loops share one per-tick routine (:meth:`OffboardApp.tick`):

- real time (:meth:`OffboardApp.run_realtime`): ticks on absolute deadlines
  of the scheduler on the wall clock; between deadlines the loop waits on the
  socket (select with the time left) and decodes what arrives, stamping each
  state with its arrival time. Each tick uses the newest state.
- lockstep (:meth:`OffboardApp.run_lockstep`): the vehicle owns time; every
  new ODOMETRY (with the ACTUATOR_OUTPUT_STATUS of the same time, once the
  vehicle sends them) is answered by exactly one setpoint; the control time
  is the count of answered states x period.

Only this module (and cli.py) reads the wall clock.
"""

from __future__ import annotations

import dataclasses
import gc
import math
import resource
import signal
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from offboard.config import OffboardConfig
from offboard.controllers.protocol import hover_output
from offboard.launch import (
    BundledVehicle,
    Launch,
    Resolved,
    control_period_s,
    new_run_dir,
    resolve_configs,
    start_bundled_vehicle,
)
from offboard.link.codec import MavCodec
from offboard.link.phases import EndReason, ExitCode, Phase
from offboard.link.pump import LinkPump
from offboard.link.session import Session
from offboard.link.setpoints import SetpointEncoder
from offboard.link.transport import Transport
from offboard.recorder import Recorder, vehicle_measured_latency
from offboard.runlog import RunLog, read_ticks
from offboard.tick import NO_STATE, TickRecord, TickRunner
from offboard.timing.clock import Clock, WallClock
from offboard.timing.latency import LatencyCompensator
from offboard.timing.phase_lock import PhaseLock
from offboard.timing.scheduler import TickScheduler
from offboard.vehicle_process import VehicleProcess
from quadcore.airframe import Mixer
from quadcore.config import to_dict
from quadcore.io.realtime import set_fifo_priority, set_normal_scheduling
from quadcore.stats import percentile
from quadcore.wire.scales import WireScales

GOLDEN = 0.6180339887  # the mid-wait poll's phase sequence (fractions of a period)
# lockstep: the longest wait for a datagram before the session is polled again (its
# wall-clock timeouts: heartbeat, command retries, link loss)
LOCKSTEP_POLL_S = 0.05


@dataclass
class RunResult:
    exit_code: ExitCode
    reason: str
    run_dir: Path | None
    summary: dict


class OffboardApp:
    def __init__(
        self,
        cfg: OffboardConfig,
        clock: Clock,
        transport: Transport,
        run_dir: Path | None,
        unix_time=time.time,
        printer=print,
        signing_key: bytes | None = None,
        resolved: Resolved | None = None,
        bundled: BundledVehicle | None = None,
    ) -> None:
        """``resolved``, ``bundled``: the configs and the vehicle offboard.launch settled
        (None: loaded here, started by :meth:`start_vehicle`)."""
        self.cfg, self.clock, self.transport = cfg, clock, transport
        self.unix_time, self.print, self.run_dir = unix_time, printer, run_dir
        self._load_configs(resolved or resolve_configs(cfg))
        self.ctrl = self.controller_cls(self.vehicle, self.controller_params)
        self.ctrl.prepare(self.period_s)
        link = cfg.link
        self.codec = MavCodec(link.sysid, link.compid, signing_key, unix_time(),
                              link.signing_unsigned_ids)  # fmt: skip
        self.session = self._build_session()
        self.session.output_level = cfg.output  # checked per autopilot
        target = (link.target_sysid, link.target_compid)
        encoder = SetpointEncoder(
            self.codec.mav, cfg.output, WireScales.from_vehicle(self.vehicle), target
        )
        encoder.lockstep = cfg.lockstep
        self.compensator = LatencyCompensator(self.vehicle)
        self.pump = LinkPump(transport, self.codec, self.session, clock, Mixer(self.vehicle),
                             link, unix_time)  # fmt: skip
        self.ticks = TickRunner(
            cfg, self.session, self.ctrl, encoder, self.compensator, clock, self.pump.send,
            self._event, controller_period_s=self.period_s,
            apply_step_s=self._vehicle_apply_step_s(),
            hover=lambda yaw: hover_output(self.vehicle, Mixer(self.vehicle), yaw),
        )  # fmt: skip
        self.recorder = Recorder(self.period_s)
        self.bundled = bundled
        self.vehicle_proc: VehicleProcess | None = None
        # the bundled vehicle's (wall time, CPU time) as the FLY phase begins / ends
        self._fly_vehicle_cpu: list[tuple[float, float] | None] = [None, None]
        self.lockstep_spin_s = 0.0  # > 0 once offboard and the vehicle have CPUs of their own
        self.scheduler: TickScheduler | None = None
        self.phase_lock = self._phase_lock()
        self._reported_lock_changes = 0
        self._last_tick_usec = -1  # time_usec of the state the last real-time tick used
        self.overruns = 0
        self._flight_overruns = 0
        self._signal: int | None = None
        self._reported_events = 0
        self._t_start = 0.0
        # real time: time spent polling before deadlines; the loop's wall and CPU
        # seconds; what set_fifo_priority gave the loop
        self.spin_total_s, self._loop_wall_cpu, self.scheduling = 0.0, (0.0, 0.0), "SCHED_OTHER"

    def _phase_lock(self) -> PhaseLock | None:
        """Real time with ``scheduler.align_to_state``: the tick grid's phase lock."""
        sc = self.cfg.scheduler
        if not sc.align_to_state or self.cfg.lockstep:
            return None
        return PhaseLock(self.period_s, sc.align_margin_s, sc.phase_slew_max_s_per_s,
                         sc.phase_min_gap_fraction)  # fmt: skip

    def _load_configs(self, r: Resolved) -> None:
        self.scenario_path, self.scenario, self.vehicle = r.scenario_path, r.scenario, r.vehicle
        self.controller_cls, self.controller_params = r.controller_cls, r.controller_params
        self.controller_params_path = r.controller_params_path
        self.rate_hz, self.period_s = r.rate_hz, r.period_s

    def _vehicle_apply_step_s(self) -> float | None:
        """The bundled vehicle applies a rates / attitude setpoint at its next physics
        step (its physics rate is the scenario's); None: on arrival, or unknown."""
        cfg = self.cfg
        if cfg.vehicle == "bundled" and cfg.output in ("rates", "attitude"):
            return 1.0 / self.scenario.physics_rate_hz
        return None

    def _build_session(self) -> Session:
        cfg = self.cfg
        spec = cfg.session
        if cfg.vehicle == "bundled":  # the child needs time to start (imports)
            spec = dataclasses.replace(
                spec,
                heartbeat_timeout_s=max(spec.heartbeat_timeout_s, cfg.bundled.startup_timeout_s),
            )
        return Session(
            spec,
            self.codec.mav,
            self.scenario.reference,
            self.scenario.duration_s,
            self.period_s,
            self.rate_hz,
            (cfg.link.target_sysid, cfg.link.target_compid),
            lockstep=cfg.lockstep,
            # the nominal m g / thrust_max is the vehicle's only if it is built from the
            # same vehicle file, or the level does not use the hover thrust
            hover_thrust_fallback=cfg.vehicle == "bundled"
            or cfg.output in ("motors", "thrust_torque"),
        )

    # ------------------------------------------------------------ lifecycle
    def open_logs(self) -> None:
        if self.run_dir is None:
            return
        log = RunLog(self.run_dir, self.ctrl.diag_columns(), self.cfg.log.tlog)
        log.write_config(
            {
                "offboard": to_dict(self.cfg),
                "resolved": {
                    "rate_hz": self.rate_hz,
                    "period_s": self.period_s,
                    "scenario_path": str(self.scenario_path),
                    "controller_config_path": str(self.controller_params_path),
                },
                "scenario": to_dict(self.scenario),
                "controller": to_dict(self.controller_params),
                "nominal_vehicle": to_dict(self.vehicle),
            }
        )
        self.recorder.open(log)
        self.pump.tlog = log.tlog

    def start_vehicle(self) -> None:
        """The bundled vehicle: the one :class:`~offboard.launch.Launch` started, or one
        started now; its start is logged."""
        if self.cfg.vehicle != "bundled":
            return
        assert self.run_dir is not None
        if self.bundled is None:
            self.bundled = start_bundled_vehicle(self.cfg, self._resolved(), self.run_dir)
        self.vehicle_proc = self.bundled.proc
        self.lockstep_spin_s = self.bundled.lockstep_spin_s
        for note in self.bundled.notes:
            self._event(note)

    def _resolved(self) -> Resolved:
        return Resolved(self.scenario_path, self.scenario, self.vehicle, self.controller_cls,
                        self.controller_params_path, self.controller_params, self.rate_hz,
                        self.period_s)  # fmt: skip

    def install_signal_handlers(self) -> None:
        def handler(signum: int, _frame: object) -> None:
            if self._signal is not None:  # second signal: leave now
                raise KeyboardInterrupt
            self._signal = signum

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)

    # ------------------------------------------------------------ helpers
    def _event(self, text: str) -> None:
        self.print(f"offboard: {text}", flush=True)
        self.recorder.event(self.clock.now_s(), text)

    def _report_session_events(self) -> None:
        ev = self.session.events.lines
        while self._reported_events < len(ev):
            _t, text = ev[self._reported_events]
            self._reported_events += 1
            self._event(text)

    def _check_signals_and_child(self) -> None:
        now = self.clock.now_s()
        if self._signal is not None and self._signal != -1:
            sigint = self._signal == signal.SIGINT
            reason = EndReason.SIGINT if sigint else EndReason.SIGTERM
            name = "SIGINT (Ctrl-C)" if sigint else "SIGTERM"
            self.session.request_stop(reason, f"{name}: going to the safe state", now)
            self._signal = -1
        if self.vehicle_proc is not None and self.session.heartbeat is None:
            rc = self.vehicle_proc.exited()
            if rc is not None:
                self.session.vehicle_exited(
                    f"the bundled vehicle exited with code {rc} before its first heartbeat:\n"
                    + self.vehicle_proc.log_tail(),
                    now,
                )

    # ------------------------------------------------------------ one tick
    def tick(
        self, k: int, deadline_s: float, wake_s: float, hold_s: float = 0.0
    ) -> TickRecord | None:
        """Control tick ``k``: run it, record it (None: no state yet, nothing sent)."""
        rec = self.ticks.run(k, deadline_s, wake_s, self.pump.latest_rx_s, hold_s)
        if rec is NO_STATE:
            self.recorder.no_state()
            return None
        if rec is not None:
            lock = self.phase_lock
            self.recorder.record(rec, (lock.phase_error_s, lock.slew_s) if lock else None)
        return rec

    # ------------------------------------------------------------ loops
    def run_realtime(self) -> None:
        sched = TickScheduler(self.period_s, self.clock.now_s())
        self.scheduler = sched
        # No cyclic garbage is made per tick (tuples, floats, messages): a gen-2
        # collection would only add millisecond pauses to the loop.
        gc.collect()
        gc.freeze()
        gc.disable()
        # SCHED_FIFO when allowed: other load then no longer lengthens the wake-up tail
        self.scheduling = set_fifo_priority(self.cfg.scheduler.fifo_priority)
        if self.cfg.scheduler.fifo_priority:
            self._event(f"real-time loop under {self.scheduling}")
        wall0, cpu0 = self.clock.now_s(), time.process_time()
        try:
            self._realtime_loop(sched)
        finally:
            self._loop_wall_cpu = (self.clock.now_s() - wall0, time.process_time() - cpu0)
            set_normal_scheduling()
            gc.enable()
            gc.unfreeze()

    def _realtime_loop(self, sched: TickScheduler) -> None:
        sess, clock = self.session, self.clock
        poll_phase = 0.5
        while not sess.done:
            before = sched.overruns
            k, deadline = sched.next_tick(clock.now_s())
            if sess.phase is Phase.FLY:
                self._flight_overruns += sched.overruns - before
            self.overruns = sched.overruns
            # poll the session once mid-wait at a varying phase (golden-ratio sequence):
            # its TIMESYNC requests then sample every phase of the vehicle's input
            # polling, and the best of them is the link's transit time (never in the
            # spin before the deadline: the tick's state arrives then)
            early = max(poll_phase * self.period_s, self.cfg.scheduler.spin_s)
            self._wait_for(deadline, deadline - early)
            poll_phase = (poll_phase + GOLDEN) % 1.0
            wake = clock.now_s()
            self.pump.receive()
            self._check_signals_and_child()
            self.pump.poll_session()
            if sess.done:
                break
            if sess.streaming:
                self.realtime_tick(sched, k, deadline, wake, self._hold_for_late_state(deadline))
            self.recorder.maybe_flush(clock.now_s())

    def _hold_for_late_state(self, deadline: float) -> float:
        """Phase-locked, and the state this tick expects has not come (none newer than
        the last tick's): wait for it, polling, until the deadline + the lock's
        ``hold_max_s`` (no two ticks then come closer than the gap). The time waited
        after now (0: the state was here, or no lock)."""
        lock, s, clock = self.phase_lock, self.session.latest, self.clock
        if lock is None or not lock.locked or s is None or s.time_usec != self._last_tick_usec:
            return 0.0
        start = now = clock.now_s()
        until = deadline + lock.hold_max_s
        while now < until:  # poll (bounded: hold_max_s), the state is due any moment
            if not self.transport.wait_readable(until - now, until - now):
                break
            new_state = self.pump.receive()
            now = clock.now_s()
            if new_state:
                break
        return clock.now_s() - start

    def realtime_tick(
        self, sched: TickScheduler, k: int, deadline: float, wake: float, hold: float = 0.0
    ) -> None:
        """A streaming real-time tick (``hold``: waited after ``wake`` for its late
        state): run it, then phase-lock the grid to the state arrivals
        (``scheduler.align_to_state``; offboard/timing/phase_lock.py): the next
        deadlines move by the lock's bounded slew."""
        rec = self.tick(k, deadline, wake, hold)
        if rec is not None:
            self._last_tick_usec = rec.sample.time_usec
        self._note_vehicle_cpu()
        self._report_session_events()
        lock = self.phase_lock
        if lock is not None:
            sched.shift(lock.update(self.pump.arrivals, sched.deadline_s(k + 1), wake))
            while self._reported_lock_changes < len(lock.changes):
                self._event(lock.changes[self._reported_lock_changes])
                self._reported_lock_changes += 1

    def _wait_for(self, deadline: float, mid_poll: float | None) -> None:
        """Until ``deadline``, decode what arrives; poll the session once at ``mid_poll``.
        The last ``scheduler.spin_s`` before the deadline polls the socket without
        sleeping (a sleep's wake-up is tens of us late, its tail hundreds): the time
        spent so is summed in :attr:`spin_total_s` (its CPU cost)."""
        clock = self.clock
        spin_from = deadline - self.cfg.scheduler.spin_s
        spun_since: float | None = None
        while True:
            now = clock.now_s()
            left = deadline - now
            if left <= 0.0:
                if spun_since is not None:
                    self.spin_total_s += now - spun_since
                return
            if mid_poll is not None and now >= mid_poll:
                self.pump.poll_session()
                mid_poll = None
                continue
            if now >= spin_from:  # the last stretch: poll, never sleep
                if spun_since is None:
                    spun_since = now
                if self.transport.wait_readable(0.0):
                    self.pump.receive()
                continue
            wait = spin_from - now if mid_poll is None else min(spin_from, mid_poll) - now
            if self.transport.wait_readable(wait):
                self.pump.receive()

    def run_lockstep(self) -> None:
        sess, pump = self.session, self.pump
        self.overruns = 0
        k = 0
        last_answered_usec: int | None = None
        wait_s = LOCKSTEP_POLL_S
        while not sess.done:
            phase = sess.phase
            if self.transport.wait_readable(wait_s, self.lockstep_spin_s):
                pump.receive(1)  # one datagram: no empty read after it
            self._check_signals_and_child()
            pump.poll_session()
            if sess.done:
                break
            s = sess.latest
            if (
                sess.streaming
                and s is not None
                and s.time_usec != last_answered_usec
                and (
                    not pump.rotor_seen
                    or not pump.rotor_stamped
                    or pump.rotor_time_usec == s.time_usec
                )
            ):
                now = self.clock.now_s()
                self.tick(k, now, now)
                self._note_vehicle_cpu()
                last_answered_usec = s.time_usec
                k += 1
            # a new phase acts at its first poll (its commands, its checks): poll again
            # at once, not after waiting for a datagram that may not come
            wait_s = 0.0 if sess.phase is not phase else LOCKSTEP_POLL_S
            self._report_session_events()  # at once: the events log times the phases
            self.recorder.maybe_flush(self.clock.now_s())

    def run(self) -> RunResult:
        """Everything: logs, vehicle, loop, safe end, summary. Never raises for
        vehicle/link problems: they become an exit code."""
        self._t_start = self.clock.now_s()
        self.open_logs()
        code, reason = ExitCode.INTERNAL_ERROR, "internal error"
        try:
            self.start_vehicle()
            self._event(
                f"{self.cfg.controller} -> {self.cfg.output} at {self.rate_hz:g} Hz "
                f"({'lockstep' if self.cfg.lockstep else 'real time'}); waiting for an "
                f"autopilot heartbeat on udp {self.cfg.link.bind_address}:{self.cfg.link.port}"
            )
            self._fly()
            code = self.session.exit_code if self.session.exit_code is not None else ExitCode.OK
            reason = self.session.exit_reason
            if code is ExitCode.NO_VEHICLE:
                reason = self._no_vehicle_message()
        finally:
            summary = self._close(code, reason)
        return RunResult(code, reason, self.run_dir, summary)

    def _fly(self) -> None:
        """The loop; a second signal or a bug still leaves the vehicle safe (the safe
        mode asked for once) and the logs complete."""
        try:
            if self.cfg.lockstep:
                self.run_lockstep()
            else:
                self.run_realtime()
        except KeyboardInterrupt:  # second signal: one last safe-mode request, then leave
            self.session.abort(EndReason.INTERRUPTED_TWICE, "interrupted twice", self.clock.now_s())
            self.pump.send(self.session.safe_mode_command())
        except Exception:  # a bug
            detail = "internal error:\n" + traceback.format_exc()
            self.session.abort(EndReason.INTERNAL_ERROR, detail, self.clock.now_s())
            self.pump.send(self.session.safe_mode_command())
        self._report_session_events()

    def _close(self, code: ExitCode, reason: str) -> dict:
        """Stop the vehicle, write the summary and the figures, close the logs."""
        self._note_vehicle_cpu(end=True)
        if self.bundled is not None:
            rc = self.bundled.stop()
            self._event(f"bundled vehicle stopped (exit code {rc})")
        try:
            summary = self.summary(code, reason)
        except Exception:  # never lose the logs over a statistic
            summary = {"exit_code": int(code), "exit_name": code.name, "reason": reason,
                       "summary_error": traceback.format_exc()}  # fmt: skip
        summary["wall_s"] = self.clock.now_s() - self._t_start
        summary["phase_wall_s"] = self._phase_wall_s()
        summary["flight_wall_s"] = self.recorder.flight_wall_s()
        summary["flight_cpu_offboard_s"] = self.recorder.flight_cpu_s()
        summary.update(self._vehicle_flight_cpu())
        ru_self = resource.getrusage(resource.RUSAGE_SELF)
        ru_child = resource.getrusage(resource.RUSAGE_CHILDREN)
        summary["cpu_offboard_s"] = ru_self.ru_utime + ru_self.ru_stime
        summary["cpu_vehicle_s"] = ru_child.ru_utime + ru_child.ru_stime
        log = self.recorder.log
        if log:
            log.write_summary(summary)
            log.close()
            if self.cfg.log.figures and self.run_dir is not None:
                self._figures()
        return summary

    def _phase_wall_s(self) -> dict[str, float]:
        """Wall seconds spent in each phase (summed when one recurs), in the order first
        entered: ``start`` (from :meth:`run` to the session's first poll: logs, the
        vehicle's adoption), then the session's phases, ``done`` until now (the vehicle
        stopped, the summary made). Where a lockstep command's time goes (docs/timing.md)."""
        sess = self.session
        if sess.start_s is None:
            return {}
        out = {"start": sess.start_s - self._t_start}
        t, phase = sess.start_s, Phase.WAIT_HEARTBEAT
        for tr in sess.transitions:
            out[phase.value] = out.get(phase.value, 0.0) + tr.t_s - t
            t, phase = tr.t_s, tr.new
        out[phase.value] = out.get(phase.value, 0.0) + self.clock.now_s() - t
        return out

    def _note_vehicle_cpu(self, end: bool = False) -> None:
        """The bundled vehicle's CPU time after the first FLY tick and after the
        first tick past the FLY phase (or at the end of the loop, ``end``): its CPU
        share while flying, measured from outside it (summary.json
        ``flight_cpu_vehicle_s`` over ``flight_cpu_vehicle_window_s``). One read of
        /proc/PID/stat at each end of the flight, after the tick's send."""
        v, fly = self.vehicle_proc, self._fly_vehicle_cpu
        if v is None or self.recorder.fly_wall[0] is None or fly[1] is not None:
            return
        if fly[0] is None:
            if end:
                return
            cpu = v.cpu_s()
            if cpu is not None:
                fly[0] = (self.clock.now_s(), cpu)
        elif end or self.session.phase is not Phase.FLY:
            cpu = v.cpu_s()
            if cpu is not None:
                fly[1] = (self.clock.now_s(), cpu)

    def _vehicle_flight_cpu(self) -> dict:
        a, b = self._fly_vehicle_cpu
        if a is None or b is None:
            return {"flight_cpu_vehicle_s": None, "flight_cpu_vehicle_window_s": None}
        return {"flight_cpu_vehicle_s": b[1] - a[1], "flight_cpu_vehicle_window_s": b[0] - a[0]}

    def _figures(self) -> None:
        try:
            from offboard.figures import write_figures

            write_figures(
                read_ticks(self.run_dir / "ticks.csv"),
                self.run_dir / "figures",
                f"{self.cfg.controller} ({self.cfg.output})",
            )
        except Exception as exc:  # figures are a bonus, never fatal
            self.print(f"offboard: figures skipped: {exc}")

    def _no_vehicle_message(self) -> str:
        c = self.cfg
        outcome = self.session.outcome
        if outcome is not None and outcome.reason is EndReason.NO_STATE_STREAM:
            return (
                f"the vehicle on udp port {c.link.port} sends heartbeats but no ODOMETRY "
                "(it did not honour SET_MESSAGE_INTERVAL for ODOMETRY)"
            )
        n = self.pump.rx_count
        got = "" if n == 0 else f" ({n} messages, none from an autopilot)"
        msg = (
            f"no autopilot heartbeat on udp {c.link.bind_address}:{c.link.port} within "
            f"{c.session.heartbeat_timeout_s:g} s{got}. Start a vehicle that sends to this port, "
            f"e.g. `sim_bridge --udp {c.link.port}` (or PX4 SITL: `make px4_sitl gz_x500`), "
            "or use `offboard --vehicle bundled` to let offboard start one."
        )
        sg = self.codec.statistics().get("signing")
        if sg is not None and sg["rejected"]:
            msg += (
                f" Signing is on and {sg['rejected']} frames were dropped (unsigned "
                f"{sg['unsigned_rejected']}, bad signature {sg['bad_signature']}, replayed "
                f"{sg['replayed']}): does the vehicle sign with the same key?"
            )
        return msg

    # ------------------------------------------------------------ results
    def summary(self, code: ExitCode, reason: str) -> dict:
        flight = self.recorder.flight.summary()
        sess = self.session
        timing_flight = self.recorder.timing_flight.statistics(self._flight_overruns)
        out = {
            "exit_code": int(code),
            "exit_name": code.name,
            "reason": reason,
            "controller": self.cfg.controller,
            "output": self.cfg.output,
            "lockstep": self.cfg.lockstep,
            "rate_hz": self.rate_hz,
            "autopilot": sess.autopilot,
            "hover_thrust_norm": sess.hover_thrust_norm,
            "timesync_rtt_ms": (sess.timesync.rtt_s or math.nan) * 1e3,
            **{
                k: flight[k]
                for k in (
                    "flight_ticks",
                    "flight_time_s",
                    "tracking_rmse_m",
                    "tracking_max_error_m",
                )
            },  # fmt: skip
            "timing": self.recorder.timing.statistics(self.overruns),
            "timing_flight": timing_flight,
            "e2e_latency": self._e2e_summary(timing_flight),
            "session": dict(sess.stats),
            "compensation_failures": self.compensator.failures,
            "link": self._link_statistics(),
            "realtime_cpu": self._realtime_cpu(),
        }
        out.update({k: v for k, v in flight.items() if k.startswith("effort_")})
        return out

    def _realtime_cpu(self) -> dict | None:
        """Real time: offboard's CPU share over its loop, and the part of it spent
        polling before deadlines (``scheduler.spin_s``), as shares of one core."""
        wall, cpu = self._loop_wall_cpu
        if self.cfg.lockstep or wall <= 0.0:
            return None
        return {
            "scheduling": self.scheduling,
            "spin_s": self.cfg.scheduler.spin_s,
            "cpu_share_of_core": cpu / wall,
            "spin_share_of_core": self.spin_total_s / wall,
        }

    def _link_statistics(self) -> dict:
        p = self.pump.statistics()
        return {
            "codec": p["codec"],
            "transport": p["transport"],
            "scheduler": self.scheduler.statistics() if self.scheduler else None,
            "phase_lock": self.phase_lock.statistics() if self.phase_lock else None,
            "received_messages": p["received_messages"],
            "invalid_states": p["invalid_states"],
        }

    def _e2e_summary(self, flight: dict) -> dict:
        """offboard's end-to-end latency estimate over the flight next to the
        vehicle's own measurement of the same setpoints (docs/offboard.md), and the
        TIMESYNC round trips that bound the estimate's uncertainty."""
        rtts = self.session.timesync.rtts
        out = {
            "estimate_p50_ms": flight["e2e_latency_p50_ms"],
            "estimate_p99_ms": flight["e2e_latency_p99_ms"],
            "timesync_rtt_min_ms": min(rtts) * 1e3 if rtts else math.nan,
            "timesync_rtt_p50_ms": percentile(rtts, 50) * 1e3,
            "timesync_rtt_p99_ms": percentile(rtts, 99) * 1e3,
            # the measurement that has the estimate's origin: in real time the
            # vehicle clock (the state's time), in lockstep the wall clock
            "measured_clock": "wall" if self.cfg.lockstep else "vehicle",
            "measured_p50_ms": math.nan,
            "measured_p99_ms": math.nan,
            "vehicle": None,
            "vehicle_unavailable": None,
        }
        path = self.run_dir / "vehicle" / "setpoints.csv" if self.run_dir else None
        if self.cfg.vehicle != "bundled":
            out["vehicle_unavailable"] = (
                "external vehicle: MAVLink carries no measurement of when a setpoint took effect"
            )
        elif path is None or not path.exists():
            out["vehicle_unavailable"] = "the bundled vehicle wrote no setpoints.csv"
        else:
            ms = self.cfg.output in ("rates", "attitude")  # time_boot_ms stamps
            try:
                v = vehicle_measured_latency(
                    path, self.recorder.flight_stamps_us, 1000 if ms else 1
                )
            except (OSError, ValueError, KeyError) as exc:
                out["vehicle_unavailable"] = f"{path}: {exc}"
            else:
                out["vehicle"] = v
                clock = out["measured_clock"]
                out["measured_p50_ms"] = v[f"{clock}_p50_ms"]
                out["measured_p99_ms"] = v[f"{clock}_p99_ms"]
        return out


def format_summary(s: dict) -> str:
    t = s["timing_flight"] if s["flight_ticks"] > 1 else s["timing"]
    lines = [
        f"offboard: {s['exit_name']} ({s['exit_code']}): {s['reason']}",
        f"  {s['controller']} -> {s['output']} at {s['rate_hz']:g} Hz"
        f"{' lockstep' if s['lockstep'] else ''}, autopilot {s['autopilot']}, "
        f"flight {s['flight_time_s']:.2f} s ({s['flight_ticks']} ticks)",
    ]
    if s["flight_ticks"]:
        lines.append(
            f"  tracking: RMSE {s['tracking_rmse_m']:.4f} m, max {s['tracking_max_error_m']:.4f} m"
        )
        lines.append(
            "  effort: U1 rms {:.2f} N, |U2|/|U3|/|U4| max {:.3f}/{:.3f}/{:.3f} N m".format(
                s["effort_U1_rms"],
                s["effort_U2_max_abs"],
                s["effort_U3_max_abs"],
                s["effort_U4_max_abs"],
            )
        )
    lines.append(
        "  timing ({}): rate {:.2f} Hz (target {:.0f}), "
        "lateness p50/p99/max {:.3f}/{:.3f}/{:.3f} ms, "
        "overruns {}, state age p50/p99 {:.3f}/{:.3f} ms, e2e p50/p99 {:.3f}/{:.3f} ms, "
        "compute p50/p99 {:.0f}/{:.0f} us, stale {}, held {}".format(
            "flight" if s["flight_ticks"] > 1 else "all ticks",
            t["achieved_rate_hz"],
            t["target_rate_hz"],
            t["lateness_p50_ms"],
            t["lateness_p99_ms"],
            t["lateness_max_ms"],
            t["overruns"],
            t["state_age_p50_ms"],
            t["state_age_p99_ms"],
            t["e2e_latency_p50_ms"],
            t["e2e_latency_p99_ms"],
            t["compute_p50_us"],
            t["compute_p99_us"],
            t["stale_ticks"],
            t.get("held_ticks", 0),
        )
    )
    e = s.get("e2e_latency")
    if e is not None and s["flight_ticks"]:
        lines.append(_e2e_line(e))
    rt = s.get("realtime_cpu")
    if rt:
        lines.append(
            "  cpu: {:.1f} % of a core, of which {:.1f} % polling the last {:.0f} us before "
            "each deadline".format(
                100 * rt["cpu_share_of_core"], 100 * rt["spin_share_of_core"], rt["spin_s"] * 1e6
            )
        )
    return "\n".join(lines)


def _e2e_line(e: dict) -> str:
    """The summary line of summary.json ``e2e_latency``: the estimate next to the
    vehicle's measurement (or why there is none) and the TIMESYNC round trips."""
    if e["vehicle"] is None:
        measured = f"vehicle-measured unavailable ({e['vehicle_unavailable']})"
    else:
        v = e["vehicle"]
        lockstep = e["measured_clock"] == "wall"  # the other clock, shown after
        other, name = ("vehicle", "simulated time") if lockstep else ("wall", "wall clock")
        measured = (
            f"vehicle-measured {e['measured_p50_ms']:.3f}/{e['measured_p99_ms']:.3f} ms "
            f"({e['measured_clock']} clock; {name} {v[other + '_p50_ms']:.3f}/"
            f"{v[other + '_p99_ms']:.3f} ms; {v['setpoints']} setpoints, "
            f"{v['unmatched']} unmatched)"
        )
    return (
        f"  e2e latency (flight) p50/p99: estimate {e['estimate_p50_ms']:.3f}/"
        f"{e['estimate_p99_ms']:.3f} ms, {measured}; TIMESYNC rtt min/p50 "
        f"{e['timesync_rtt_min_ms']:.3f}/{e['timesync_rtt_p50_ms']:.3f} ms"
    )


def run(
    cfg: OffboardConfig,
    printer=print,
    signing_key: bytes | None = None,
    launch: Launch | None = None,
) -> RunResult:
    """Build everything on the real clock and UDP, and fly. ``launch``: the configs,
    port, run folder and bundled vehicle already settled by :meth:`Launch.begin`
    (offboard.cli does it before importing this module, so that the vehicle starts
    while offboard does)."""
    launch = launch or Launch.begin(cfg)
    try:
        app = OffboardApp(cfg, WallClock(), launch.transport, launch.run_dir, time.time,
                          printer, signing_key, launch.resolved, launch.vehicle)  # fmt: skip
    except BaseException:
        launch.abandon()
        raise
    try:
        app.install_signal_handlers()
        result = app.run()
    except BaseException:  # e.g. the run folder could not be written: no vehicle left behind
        if launch.vehicle is not None:
            launch.vehicle.stop()
        raise
    finally:
        launch.transport.close()
    return result


__all__ = ["OffboardApp", "RunResult", "control_period_s", "format_summary", "new_run_dir", "run"]
