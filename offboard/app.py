"""The composition root of ``offboard``: builds clock, transport, codec,
session, scheduler, controller and logs from the config and runs the loop.

Two loops share one per-tick routine (:meth:`OffboardApp._tick`):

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
from collections import deque
from dataclasses import dataclass
from pathlib import Path

from offboard.config import (
    OffboardConfig,
    controller_config_path,
    resolve_path,
)
from offboard.controllers import (
    ControlOutput,
    VehicleState,
    load_controller_params,
    make_controller,
)
from offboard.link.autopilot import ArduPilotStateAssembler
from offboard.link.codec import MavCodec
from offboard.link.session import ExitCode, Phase, Session
from offboard.link.setpoints import Normalisation, SetpointEncoder
from offboard.link.telemetry import StateSample, decode_odometry, decode_rotor_speeds
from offboard.link.transport import Transport, UdpTransport
from offboard.reference import RefSample
from offboard.runlog import RunLog, diag_columns, diag_values, read_ticks
from offboard.timing.clock import Clock, WallClock, set_timer_slack
from offboard.timing.latency import (
    LatencyCompensator,
    TimingStats,
    e2e_estimate_s,
    e2e_lockstep_estimate_s,
    percentile,
    vehicle_measured_latency,
)
from offboard.timing.scheduler import TickScheduler
from offboard.vehicle_process import LOCKSTEP_SPIN_S, CpuPair, VehicleProcess, vehicle_command
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import ConfigError, load_config, to_dict
from quadcore.scenario import ScenarioSpec, load_scenario

ALIGN_EVERY_S = 1.0  # real time: re-phase the tick grid to the state arrivals this often


@dataclass
class RunResult:
    exit_code: ExitCode
    reason: str
    run_dir: Path | None
    summary: dict


def control_period_s(rate_hz: float, scenario: ScenarioSpec) -> float:
    """The period as tools/closed_loop.py computes it (n_sub physics steps), so
    the lockstep loop and the in-process loop use the very same float."""
    ratio = scenario.physics_rate_hz / rate_hz
    n_sub = round(ratio)
    if n_sub >= 1 and abs(ratio - n_sub) < 1e-9:
        return n_sub * (1.0 / scenario.physics_rate_hz)
    return 1.0 / rate_hz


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
    ) -> None:
        self.cfg = cfg
        self.clock = clock
        self.transport = transport
        self.unix_time = unix_time
        self.print = printer
        self.scenario_path = resolve_path(cfg.scenario_config)
        self.scenario = load_scenario(str(self.scenario_path))
        self.vehicle: VehicleParams = load_config(resolve_path(cfg.vehicle_config), VehicleParams)
        self.controller_params = load_controller_params(str(controller_config_path(cfg)))
        if self.controller_params.kind != cfg.controller:
            raise ConfigError(
                f"{controller_config_path(cfg)}: kind '{self.controller_params.kind}' "
                f"does not match --controller {cfg.controller}"
            )
        self.rate_hz = cfg.scheduler.rate_hz or self.scenario.control_rate_hz
        self.period_s = control_period_s(self.rate_hz, self.scenario)
        self.ctrl = make_controller(self.vehicle, self.controller_params)
        self.ctrl.prepare(self.period_s)
        self.mixer = Mixer(self.vehicle)
        self.codec = MavCodec(
            cfg.link.sysid,
            cfg.link.compid,
            signing_key,
            unix_time(),
            cfg.link.signing_unsigned_ids,
        )
        target = (cfg.link.target_sysid, cfg.link.target_compid)
        session_spec = cfg.session
        if cfg.vehicle == "bundled":  # the child needs time to start (imports)
            session_spec = dataclasses.replace(
                session_spec,
                heartbeat_timeout_s=max(
                    session_spec.heartbeat_timeout_s, cfg.bundled.startup_timeout_s
                ),
            )
        self.session = Session(
            session_spec,
            self.codec.mav,
            self.scenario.reference,
            self.scenario.duration_s,
            self.period_s,
            self.rate_hz,
            target,
            lockstep=cfg.lockstep,
            # the nominal m g / thrust_max is the vehicle's only if it is built from the
            # same vehicle file, or the level does not use the hover thrust
            hover_thrust_fallback=cfg.vehicle == "bundled"
            or cfg.output in ("motors", "thrust_torque"),
        )
        self.session.output_level = cfg.output
        self.encoder = SetpointEncoder(
            self.codec.mav, cfg.output, Normalisation.from_vehicle(self.vehicle), target
        )
        self.encoder.lockstep = cfg.lockstep
        self.compensator = LatencyCompensator(self.vehicle)
        # the bundled vehicle applies a rates / attitude setpoint at its next physics
        # step (its physics rate is the scenario's); None: on arrival, or unknown
        self._apply_step_s = (
            1.0 / self.scenario.physics_rate_hz
            if cfg.vehicle == "bundled" and cfg.output in ("rates", "attitude")
            else None
        )
        self.stats = TimingStats(self.period_s)  # every streamed tick
        self.stats_flight = TimingStats(self.period_s)  # the FLY phase only
        self.run_dir = run_dir
        self.log: RunLog | None = None
        self.vehicle_proc: VehicleProcess | None = None
        # link state
        self.latest: StateSample | None = None
        self.latest_rx_s: float | None = None
        self.rotor_time_usec = -1
        self.rotor_sum_rad_s = 0.0
        self.rotor_seen = False
        self.rotor_stamped = True  # False: ESC_TELEMETRY_1_TO_4 (no time field)
        self.ap_state = ArduPilotStateAssembler()  # ArduCopter: LPN + ATTITUDE_QUATERNION
        self.arrivals: list[tuple[float, int]] = []  # (local rx time, vehicle time_usec)
        self.last_out: ControlOutput | None = None
        self.last_answered_usec: int | None = None
        self.last_fresh_tick_s: float | None = None
        self.k_lockstep = 0
        self.lockstep_spin_s = 0.0  # > 0 once offboard and the vehicle have CPUs of their own
        self.cpu_pair: CpuPair | None = None
        self._signal: int | None = None
        self._reported_events = 0
        self._last_flush_s = -math.inf
        self.rows: dict[str, list] = {"err": [], "U": [], "t": [], "stamp_us": []}
        self.rx_count = 0
        self.invalid_states = 0  # ODOMETRY dropped by decode_odometry (frame, NaN, bounds)
        self._flight_overruns = 0
        self.overruns = 0
        self._poll_phase = 0.5
        self.scheduler: TickScheduler | None = None
        # (time the command starts to act, U) of the recent commands, control timeline
        self._in_flight: deque[tuple[float, tuple[float, ...]]] = deque(maxlen=256)
        self._fly_wall: list[float | None] = [None, None]
        self._fly_cpu = [0.0, 0.0]  # process CPU time at the first / last flight tick
        self._t_start = 0.0
        self._stall_pending = cfg.faults.stall_at_s is not None and cfg.faults.stall_s > 0.0

    # ------------------------------------------------------------ lifecycle
    def open_logs(self) -> None:
        if self.run_dir is None:
            return
        # one step of a throw-away controller names the diag columns
        probe = make_controller(self.vehicle, self.controller_params)
        s = VehicleState((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
        ref = RefSample((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0)
        out = probe.step(s, ref, self.period_s)
        self.log = RunLog(self.run_dir, diag_columns(out.diag), self.cfg.log.tlog)
        self.log.write_config(
            {
                "offboard": to_dict(self.cfg),
                "resolved": {
                    "rate_hz": self.rate_hz,
                    "period_s": self.period_s,
                    "scenario_path": str(self.scenario_path),
                    "controller_config_path": str(controller_config_path(self.cfg)),
                },
                "scenario": to_dict(self.scenario),
                "controller": to_dict(self.controller_params),
                "nominal_vehicle": to_dict(self.vehicle),
            }
        )

    def start_vehicle(self) -> None:
        if self.cfg.vehicle != "bundled":
            return
        assert self.run_dir is not None
        pair = CpuPair.claim() if self.cfg.bundled.separate_cpus else None
        cmd = vehicle_command(
            self.cfg, self.scenario_path, self.rate_hz, self.run_dir, spin=pair is not None
        )
        self.vehicle_proc = VehicleProcess(
            cmd, self.run_dir / "vehicle.log", Path(__file__).resolve().parent.parent
        )
        self._event(f"started bundled vehicle: {' '.join(cmd)}")
        if pair is not None and pair.pin(self.vehicle_proc.proc.pid):
            self.cpu_pair = pair
            self._event(f"offboard on CPU {pair.ours}, the vehicle on CPU {pair.theirs}")
            self.lockstep_spin_s = LOCKSTEP_SPIN_S
        elif self.cfg.bundled.separate_cpus:
            if pair is not None:  # claimed but the kernel refused the affinity
                pair.release()
            self._event("no free pair of CPUs (or no affinity control): processes not pinned")

    def install_signal_handlers(self) -> None:
        def handler(signum: int, _frame: object) -> None:
            if self._signal is not None:  # second signal: leave now
                raise KeyboardInterrupt
            self._signal = signum

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)

    # ------------------------------------------------------------ helpers
    def _event(self, text: str) -> None:
        t = self.clock.now_s()
        self.print(f"offboard: {text}", flush=True)
        if self.log:
            self.log.event(t, text)

    def _report_session_events(self) -> None:
        ev = self.session.events.lines
        while self._reported_events < len(ev):
            _t, text = ev[self._reported_events]
            self._reported_events += 1
            self._event(text)

    def _send(self, msg) -> None:
        frame = self.codec.encode(msg)
        self.transport.send(frame)
        if self.log and self.log.tlog:
            self.log.tlog.write(self.unix_time(), frame)

    def _receive(self, limit: int | None = None) -> bool:
        """Drain the socket (at most ``limit`` datagrams); True if a new ODOMETRY arrived."""
        new_state = False
        now = self.clock.now_s()
        target = self.cfg.link.target_sysid
        for data, addr in self.transport.recv_all(limit):
            from_target = False
            for msg in self.codec.decode(data):
                self.rx_count += 1
                if self.log and self.log.tlog:
                    self.log.tlog.write(self.unix_time(), bytes(msg.get_msgbuf()))
                if msg.get_srcSystem() != target:
                    continue
                if not from_target:  # reply to the vehicle, not to whoever spoke last
                    from_target = True
                    self.transport.set_peer(addr)
                kind = msg.get_type()
                if kind == "ODOMETRY":
                    sample = decode_odometry(msg, self.rotor_sum_rad_s)
                    if sample is None:
                        self.invalid_states += 1
                        continue
                    new_state |= self._on_state(sample, now)
                    continue
                if kind in ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"):  # ArduCopter
                    asm = self.ap_state
                    bad = asm.invalid
                    pair = (asm.on_local_position(msg) if kind == "LOCAL_POSITION_NED"
                            else asm.on_attitude_quaternion(msg))  # fmt: skip
                    self.invalid_states += asm.invalid - bad
                    if pair is not None:
                        t_ms, st = pair
                        st = st._replace(rotor_speed_sum_rad_s=self.rotor_sum_rad_s)
                        new_state |= self._on_state(StateSample(t_ms * 1000, st), now)
                    continue
                rs = decode_rotor_speeds(
                    msg, actuator_output_is_rpm=self.cfg.link.actuator_output_is_rpm
                )
                if rs is not None:
                    t_us, w = rs
                    self.rotor_seen = True
                    self.rotor_stamped = kind != "ESC_TELEMETRY_1_TO_4"
                    self.rotor_time_usec = t_us
                    self.rotor_sum_rad_s = self.mixer.signed_speed_sum(w)
                    if self.latest is not None and self.latest.time_usec == t_us:
                        st = self.latest.state._replace(rotor_speed_sum_rad_s=self.rotor_sum_rad_s)
                        self.latest = StateSample(t_us, st)
                        self.session.latest = self.latest
                    continue
                self.session.on_message(msg, now)
        return new_state

    def _on_state(self, sample: StateSample, now: float) -> bool:
        """A decoded state (ODOMETRY, or ArduCopter's LPN + ATTITUDE_QUATERNION pair):
        True if it is new and now the latest."""
        if not self.session.accept_state_time(sample.time_usec, now):
            return False  # duplicate / reordered / from before a vehicle restart
        self.latest = sample
        self.latest_rx_s = now
        self.arrivals.append((now, sample.time_usec))
        if len(self.arrivals) > 400:
            del self.arrivals[:200]
        self.session.on_state(sample, now)
        return True

    def _poll_session(self) -> None:
        sess = self.session
        for m in sess.poll(self.clock.now_s()):
            self._send(m)
        self._report_session_events()
        enc = self.encoder
        enc.ardupilot = sess.autopilot == "ardupilot"
        h = sess.hover_thrust_norm  # the vehicle's MPC_THR_HOVER / MOT_THST_HOVER
        if h is not None and h != enc.norm.hover_thrust_norm:
            enc.norm = dataclasses.replace(enc.norm, hover_thrust_norm=h)

    # ------------------------------------------------------------ one tick
    def _tick(self, k: int, deadline_s: float, wake_s: float) -> None:
        sess = self.session
        sample = self.latest
        plan = sess.on_tick(k, wake_s)
        t_start = self.clock.now_s()
        lockstep = self.cfg.lockstep
        if sample is None:
            self.stats.no_state += 1
            return
        if lockstep:
            age = 0.0
        else:
            local = sess.timesync.vehicle_to_local_s(sample.time_usec * 1e-6)
            age = (wake_s - local) if local is not None else wake_s - self.latest_rx_s
        stale = (not lockstep) and age > self.cfg.scheduler.stale_state_s
        if not plan.send:  # ArduCopter flies by itself (its takeoff): no setpoint
            if not stale:
                self.last_fresh_tick_s = wake_s
            if lockstep:
                self._send(self.encoder.lockstep_tick(sample.time_usec))
            return
        controlled = plan.control and not stale
        out = self.last_out
        if controlled:
            if plan.reset_controller:
                self.ctrl.reset()
            state = sample.state
            t_tick = k * self.period_s
            uplink = self._uplink_latency_s()
            if self.cfg.compensation.enabled and self._in_flight:
                # predict from the sample time to when this tick's command lands,
                # replaying the commands still in flight (eq 1-3, nominal vehicle)
                state = self.compensator.predict_piecewise(
                    state, list(self._in_flight), t_tick - age, t_tick + uplink
                )
            out = self.ctrl.step(state, plan.reference, self.period_s)
            self.last_out = out
            if (
                self._stall_pending
                and plan.t_scenario_s is not None
                and plan.t_scenario_s >= self.cfg.faults.stall_at_s
            ):
                self._stall_once(plan.t_scenario_s)
            self._in_flight.append((t_tick + uplink, out.U))
            self.last_fresh_tick_s = wake_s
        elif stale:
            if (
                sess.phase in (Phase.TAKEOFF, Phase.SETTLE, Phase.FLY)
                and self.last_fresh_tick_s is not None
                and wake_s - self.last_fresh_tick_s > self.cfg.session.stale_abort_s
            ):
                sess.request_stop(
                    ExitCode.LINK_LOST,
                    f"no fresh state for {wake_s - self.last_fresh_tick_s:.2f} s "
                    "(state stream stopped)",
                    wake_s,
                )
        phi, theta = sample.state.euler_rad[0], sample.state.euler_rad[1]
        self.encoder.cos_tilt_now = math.cos(phi) * math.cos(theta)
        hover = sess.hover_thrust_norm  # the vehicle's MPC_THR_HOVER, once read
        if hover is not None and hover != self.encoder.norm.hover_thrust_norm:
            self.encoder.norm = Normalisation.from_vehicle(self.vehicle, hover)
        if out is None:
            msg = self.encoder.idle(sample.time_usec, plan.reference.yaw_rad)
        else:
            msg = self.encoder.encode(out, sample.time_usec)
        self._send(msg)
        t_sent = self.clock.now_s()
        compute = t_sent - t_start
        rtt = sess.timesync.rtt_s or 0.0
        if lockstep:
            e2e = e2e_lockstep_estimate_s(self.latest_rx_s, t_sent, rtt)
        else:
            e2e = e2e_estimate_s(age, wake_s, t_sent, rtt, self._apply_step_s)
        for st in (self.stats, self.stats_flight) if plan.phase is Phase.FLY else (self.stats,):
            st.tick_times_s.append(wake_s)
            st.lateness_s.append(wake_s - deadline_s)
            st.state_age_s.append(age)
            st.e2e_s.append(e2e)
            st.compute_s.append(compute)
            st.stale += stale
        if plan.phase is Phase.FLY and plan.t_scenario_s is not None and out is not None:
            if self._fly_wall[0] is None:
                self._fly_wall[0] = t_sent
                self._fly_cpu[0] = time.process_time()
            self._fly_wall[1] = t_sent
            self._fly_cpu[1] = time.process_time()
            s = sample.state
            self.rows["err"].append(math.dist(s.pos_enu, plan.reference.pos_enu))
            self.rows["U"].append(out.U)
            self.rows["t"].append(plan.t_scenario_s)
            self.rows["stamp_us"].append(sample.time_usec)
        if self.log:  # after the send: off the control path
            self._log_row(k, plan, sample, out, msg, wake_s - deadline_s, age, e2e, compute, stale)
            self.log.drain()

    def _stall_once(self, t_scenario_s: float) -> None:
        """Fault injection (faults.stall_at_s / stall_s): this tick takes stall_s."""
        self._stall_pending = False
        stall = self.cfg.faults.stall_s
        self._event(f"fault injection: stalling the tick at t = {t_scenario_s:.3f} s for {stall} s")
        self.clock.sleep_until(self.clock.now_s() + stall)

    def _uplink_latency_s(self) -> float:
        """Setpoint send -> applied at the vehicle: compensation.latency_s if set;
        else in lockstep the bundled vehicle's injected latency (simulated time,
        not measurable from here), in real time half the best TIMESYNC round trip."""
        comp = self.cfg.compensation
        if comp.latency_s is not None:
            return comp.latency_s
        if self.cfg.lockstep:
            return self.cfg.bundled.latency_s if self.cfg.vehicle == "bundled" else 0.0
        rtt = self.session.timesync.rtt_s
        return rtt / 2.0 if rtt is not None else 0.0

    def _log_row(self, k, plan, sample, out, msg, late, age, e2e, compute, stale) -> None:
        s = sample.state
        r = plan.reference
        nan = math.nan
        if out is None:
            U, x1d, rc, w, sat, fault, diag = (
                (nan,) * 4,
                (nan,) * 3,
                (nan,) * 3,
                (nan,) * 4,
                0,
                0,
                {},
            )
        else:
            U, x1d, rc, w = out.U, out.x1d_rad, out.rates_cmd_flu, out.rotor_speeds_rad_s
            sat, fault, diag = int(out.rotor_saturated), int(out.fault), out.diag
        kind = msg.get_type()
        if kind == "HIL_ACTUATOR_CONTROLS":
            sp = (*msg.controls[:4], nan)
        elif kind == "SET_ACTUATOR_CONTROL_TARGET":
            sp = (*msg.controls[:4], msg.controls[3])
        elif msg.type_mask & 0x80:
            sp = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, nan, msg.thrust)
        else:
            sp = (*msg.q, msg.thrust)
        self.log.row(
            (
                k,
                plan.phase.value,
                k * self.period_s,
                nan if plan.t_scenario_s is None else plan.t_scenario_s,
                sample.time_usec,
                late * 1e3,
                age * 1e3,
                e2e * 1e3,
                compute * 1e6,
                int(stale),
                int(plan.control and not stale),
                *s.pos_enu,
                *s.vel_enu,
                *s.euler_rad,
                *s.omega_flu,
                s.rotor_speed_sum_rad_s,
                *r.pos_enu,
                *r.vel_enu,
                r.yaw_rad,
                *U,
                *x1d,
                *rc,
                *w,
                sat,
                fault,
                *sp,
                *diag_values(diag, self.log.diag_cols),
            )
        )

    def _maybe_flush(self) -> None:
        now = self.clock.now_s()
        if self.log and now - self._last_flush_s > 0.5:
            self.log.flush()
            self._last_flush_s = now

    def _check_signals_and_child(self) -> None:
        now = self.clock.now_s()
        if self._signal is not None:
            code = ExitCode.INTERRUPTED if self._signal == signal.SIGINT else ExitCode.TERMINATED
            name = "SIGINT (Ctrl-C)" if self._signal == signal.SIGINT else "SIGTERM"
            self.session.request_stop(code, f"{name}: going to the safe state", now)
            self._signal = -1 if self._signal is not None else None
        if self.vehicle_proc is not None and self.session.heartbeat is None:
            rc = self.vehicle_proc.exited()
            if rc is not None:
                self.session.exit_code = ExitCode.VEHICLE_START_FAILED
                self.session.exit_reason = (
                    f"the bundled vehicle exited with code {rc} before its first heartbeat:\n"
                    + self.vehicle_proc.log_tail()
                )
                self.session.phase = Phase.DONE

    # ------------------------------------------------------------ loops
    def run_realtime(self) -> None:
        sess = self.session
        clock = self.clock
        sched = TickScheduler(self.period_s, clock.now_s())
        self.scheduler = sched
        aligned_at = -math.inf
        # No cyclic garbage is made per tick (tuples, floats, messages): a gen-2
        # collection would only add millisecond pauses to the loop.
        gc.collect()
        gc.freeze()
        gc.disable()
        try:
            self._realtime_loop(sess, clock, sched, aligned_at)
        finally:
            gc.enable()
            gc.unfreeze()

    def _realtime_loop(self, sess, clock, sched, aligned_at) -> None:
        while not sess.done:
            before = sched.overruns
            k, deadline = sched.next_tick(clock.now_s())
            if sess.phase is Phase.FLY:
                self._flight_overruns += sched.overruns - before
            self.overruns = sched.overruns
            # wait for the deadline, decoding what arrives meanwhile; poll the
            # session once mid-wait at a varying phase (golden-ratio sequence):
            # its TIMESYNC requests then sample every phase of the vehicle's
            # input polling, and the best of them is the link's transit time.
            mid_poll = deadline - self._poll_phase * self.period_s
            self._poll_phase = (self._poll_phase + 0.6180339887) % 1.0
            while True:
                now = clock.now_s()
                left = deadline - now
                if left <= 0.0:
                    break
                if mid_poll is not None and now >= mid_poll:
                    self._poll_session()
                    mid_poll = None
                    continue
                wait = left if mid_poll is None else min(left, mid_poll - now)
                if self.transport.wait_readable(wait):
                    self._receive()
            wake = clock.now_s()
            self._receive()
            self._check_signals_and_child()
            self._poll_session()
            if sess.done:
                break
            if sess.streaming:
                if self.cfg.scheduler.align_to_state and wake - aligned_at > ALIGN_EVERY_S:
                    ref = self._arrival_phase_ref()
                    if ref is not None:
                        sched.align(ref, self.cfg.scheduler.align_margin_s, wake)
                        aligned_at = wake
                self._tick(k, deadline, wake)
                self._report_session_events()
            self._maybe_flush()

    def _arrival_phase_ref(self) -> float | None:
        """A local instant in phase with the recent state arrivals (median phase)."""
        arr = self.arrivals[-50:]
        if len(arr) < 5:
            return None
        T = self.period_s
        base = arr[-1][0]
        # phase of each arrival relative to the newest, wrapped to [-T/2, T/2)
        d = sorted(((a - base + T / 2.0) % T) - T / 2.0 for a, _ in arr)
        return base + d[len(d) // 2]

    def run_lockstep(self) -> None:
        sess = self.session
        self.overruns = 0
        while not sess.done:
            if self.transport.wait_readable(0.05, self.lockstep_spin_s):
                self._receive(1)  # one datagram: no empty read after it
            self._check_signals_and_child()
            self._poll_session()
            if sess.done:
                break
            s = self.latest
            if (
                sess.streaming
                and s is not None
                and s.time_usec != self.last_answered_usec
                and (
                    not self.rotor_seen
                    or not self.rotor_stamped
                    or self.rotor_time_usec == s.time_usec
                )
            ):
                now = self.clock.now_s()
                self._tick(self.k_lockstep, now, now)
                self.last_answered_usec = s.time_usec
                self.k_lockstep += 1
                self._report_session_events()
            self._maybe_flush()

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
            try:
                if self.cfg.lockstep:
                    self.run_lockstep()
                else:
                    self.run_realtime()
            except KeyboardInterrupt:
                # second signal: one last safe-mode request, then leave
                self.session.exit_code = self.session.exit_code or ExitCode.INTERRUPTED
                self.session.exit_reason = self.session.exit_reason or "interrupted twice"
                self._send_safe_mode_once()
            except Exception:  # a bug: still leave the vehicle safe and the logs complete
                self.session.exit_code = ExitCode.INTERNAL_ERROR
                self.session.exit_reason = "internal error:\n" + traceback.format_exc()
                self._event(self.session.exit_reason)
                self._send_safe_mode_once()
            code = self.session.exit_code if self.session.exit_code is not None else ExitCode.OK
            reason = self.session.exit_reason
            if code is ExitCode.NO_VEHICLE:
                reason = self._no_vehicle_message()
        finally:
            if self.vehicle_proc is not None:
                rc = self.vehicle_proc.stop()
                self._event(f"bundled vehicle stopped (exit code {rc})")
            if self.cpu_pair is not None:
                self.cpu_pair.release()
            try:
                summary = self.summary(code, reason)
            except Exception:  # never lose the logs over a statistic
                summary = {"exit_code": int(code), "exit_name": code.name, "reason": reason,
                           "summary_error": traceback.format_exc()}  # fmt: skip
            summary["wall_s"] = self.clock.now_s() - self._t_start
            summary["flight_wall_s"] = self._flight_wall_s()
            summary["flight_cpu_offboard_s"] = self._fly_cpu[1] - self._fly_cpu[0]
            ru_self = resource.getrusage(resource.RUSAGE_SELF)
            ru_child = resource.getrusage(resource.RUSAGE_CHILDREN)
            summary["cpu_offboard_s"] = ru_self.ru_utime + ru_self.ru_stime
            summary["cpu_vehicle_s"] = ru_child.ru_utime + ru_child.ru_stime
            if self.log:
                self.log.write_summary(summary)
                self.log.close()
                if self.cfg.log.figures and self.run_dir is not None:
                    try:
                        from offboard.figures import write_figures

                        write_figures(
                            read_ticks(self.run_dir / "ticks.csv"),
                            self.run_dir / "figures",
                            f"{self.cfg.controller} ({self.cfg.output})",
                        )
                    except Exception as exc:  # figures are a bonus, never fatal
                        self.print(f"offboard: figures skipped: {exc}")
        return RunResult(code, reason, self.run_dir, summary)

    def _flight_wall_s(self) -> float:
        """Wall time between the first and the last FLY tick."""
        fly = self._fly_wall
        return fly[1] - fly[0] if fly[0] is not None else 0.0

    def _send_safe_mode_once(self) -> None:
        """Last resort (second signal, internal error): ask for the safe mode once."""
        self._send(self.session.safe_mode_command())

    def _no_vehicle_message(self) -> str:
        c = self.cfg
        got = "" if self.rx_count == 0 else f" ({self.rx_count} messages, none from an autopilot)"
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
        if self.session.exit_reason == "heartbeat but no ODOMETRY state stream":
            msg = (
                f"the vehicle on udp port {c.link.port} sends heartbeats but no ODOMETRY "
                "(it did not honour SET_MESSAGE_INTERVAL for ODOMETRY)"
            )
        return msg

    # ------------------------------------------------------------ results
    def summary(self, code: ExitCode, reason: str) -> dict:
        err = self.rows["err"]
        U = self.rows["U"]
        timing = self.stats.statistics(self.overruns)
        timing_flight = self.stats_flight.statistics(self._flight_overruns)
        out = {
            "exit_code": int(code),
            "exit_name": code.name,
            "reason": reason,
            "controller": self.cfg.controller,
            "output": self.cfg.output,
            "lockstep": self.cfg.lockstep,
            "rate_hz": self.rate_hz,
            "autopilot": self.session.autopilot,
            "hover_thrust_norm": self.session.hover_thrust_norm,
            "timesync_rtt_ms": (self.session.timesync.rtt_s or math.nan) * 1e3,
            "flight_ticks": len(err),
            "flight_time_s": self.rows["t"][-1] if self.rows["t"] else 0.0,
            "tracking_rmse_m": (
                _safe(lambda: math.sqrt(sum(e * e for e in err) / len(err))) if err else math.nan
            ),
            "tracking_max_error_m": max(err) if err else math.nan,
            "timing": timing,
            "timing_flight": timing_flight,
            "e2e_latency": self._e2e_summary(timing_flight),
            "session": dict(self.session.stats),
            "compensation_failures": self.compensator.failures,
            "link": {
                "codec": self.codec.statistics(),
                "transport": self.transport.statistics(),
                "scheduler": self.scheduler.statistics() if self.scheduler else None,
                "received_messages": self.rx_count,
                "invalid_states": self.invalid_states,
            },
        }
        if U:
            dt = self.period_s
            for i, name in enumerate(("U1", "U2", "U3", "U4")):
                out[f"effort_{name}_rms"] = _safe(
                    lambda i=i: math.sqrt(sum(u[i] ** 2 for u in U) / len(U))
                )
                out[f"effort_{name}_max_abs"] = max(abs(u[i]) for u in U)
            out["effort_moments_integral_N2_m2_s"] = _safe(
                lambda: sum((u[1] ** 2 + u[2] ** 2 + u[3] ** 2) * dt for u in U)
            )
        return out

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
                v = vehicle_measured_latency(path, self.rows["stamp_us"], 1000 if ms else 1)
            except (OSError, ValueError, KeyError) as exc:
                out["vehicle_unavailable"] = f"{path}: {exc}"
            else:
                out["vehicle"] = v
                clock = out["measured_clock"]
                out["measured_p50_ms"] = v[f"{clock}_p50_ms"]
                out["measured_p99_ms"] = v[f"{clock}_p99_ms"]
        return out


def _safe(f) -> float:
    """A statistic of a diverged run may overflow: it is then infinite."""
    try:
        return f()
    except OverflowError:
        return math.inf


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
        "compute p50/p99 {:.0f}/{:.0f} us, stale {}".format(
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
        )
    )
    e = s.get("e2e_latency")
    if e is not None and s["flight_ticks"]:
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
        lines.append(
            f"  e2e latency (flight) p50/p99: estimate {e['estimate_p50_ms']:.3f}/"
            f"{e['estimate_p99_ms']:.3f} ms, {measured}; TIMESYNC rtt min/p50 "
            f"{e['timesync_rtt_min_ms']:.3f}/{e['timesync_rtt_p50_ms']:.3f} ms"
        )
    return "\n".join(lines)


def new_run_dir(cfg: OffboardConfig, unix_time: float) -> Path:
    base = Path(cfg.log.directory)  # relative to the working directory
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(unix_time))
    name = f"{stamp}-{cfg.controller}-{cfg.output}{'-lockstep' if cfg.lockstep else ''}"
    d = base / name
    i = 1
    while d.exists():
        i += 1
        d = base / f"{name}-{i}"
    return d


def run(cfg: OffboardConfig, printer=print, signing_key: bytes | None = None) -> RunResult:
    """Build everything on the real clock and UDP, and fly."""
    set_timer_slack(cfg.scheduler.timer_slack_ns)
    transport = UdpTransport(cfg.link.bind_address, cfg.link.port)
    try:
        run_dir = new_run_dir(cfg, time.time())
        app = OffboardApp(cfg, WallClock(), transport, run_dir, time.time, printer, signing_key)
        app.install_signal_handlers()
        result = app.run()
    finally:
        transport.close()
    return result


__all__ = ["OffboardApp", "RunResult", "control_period_s", "format_summary", "run"]
