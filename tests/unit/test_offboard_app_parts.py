"""offboard's pieces on the in-memory transport and the fake clock: the link pump,
the tick runner, the recorder and the app's public ends (offboard/app.py composes
them; the real processes over UDP are tests/integration/test_offboard_*.py).

The vehicle is tools/fuzz_offboard.py's scripted PX4 (armed in OFFBOARD at the
reference start, its state the reference), speaking through real pymavlink codecs.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import sys

import pytest

from offboard.config import load_offboard_config, replace_nested
from offboard.controllers import make_controller
from offboard.link.codec import MavCodec
from offboard.link.phases import EndReason, ExitCode, Phase
from offboard.link.pump import LinkPump
from offboard.link.session import Session
from offboard.link.transport import MemoryTransport
from offboard.recorder import FlightStats, tick_row
from offboard.runlog import BASE_COLUMNS
from offboard.timing.clock import FakeClock
from offboard.vehicle_process import VehicleProcess
from quadcore.airframe import Mixer, VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tests.helpers import REPO
from tools.fuzz_offboard import PerfectVehicle, _new_app

CFG = replace_nested(load_offboard_config(), "vehicle", "external")
CFG = dataclasses.replace(CFG, log=dataclasses.replace(CFG.log, tlog=False, figures=False))
VEHICLE = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)


def step(app, veh_end, vehicle: PerfectVehicle, clock: FakeClock, k: int, telemetry=True):  # noqa: ANN001
    """One real-time tick of the scripted flight: the vehicle's datagrams, then the
    app's receive, poll and tick (as its loop does), then the period passes."""
    t = clock.now_s()
    batch = vehicle.telemetry(t, k) if telemetry and (app.session.streaming or k % 25 == 0) else []
    for data, _addr in veh_end.recv_all():
        batch += vehicle.handle(data, t)
    for data in batch:
        veh_end.send(data)
    app.pump.receive()
    app.pump.poll_session()
    rec = app.tick(k, t, t) if app.session.streaming else None
    clock.advance(app.period_s)
    return rec


def fly(n_ticks: int = 0, cfg=CFG):
    clock = FakeClock(0.0)
    app, _app_end, veh_end, vehicle = _new_app(cfg, clock, signing=False)
    k = 0
    while app.session.phase is not Phase.FLY:
        step(app, veh_end, vehicle, clock, k)
        k += 1
        assert k < 5000, app.session.phase
    for _ in range(n_ticks):
        step(app, veh_end, vehicle, clock, k)
        k += 1
    return app, veh_end, vehicle, clock, k


class AddressedMemory(MemoryTransport):
    """The in-memory transport with sender addresses (as UDP has), recording set_peer."""

    def __init__(self) -> None:
        super().__init__()
        self.peers: list[object] = []
        self.queued: list[tuple[bytes, object]] = []

    def recv_all(self, limit=None):  # noqa: ANN001, ANN201
        out, self.queued = self.queued, []
        return out

    def set_peer(self, addr: object) -> None:
        self.peers.append(addr)


def test_the_pump_completes_states_with_their_rotor_speeds_and_answers_the_target_only():
    scenario = load_scenario(str(REPO / "configs/scenario/paper_helix.yaml"))
    ours, vehicle, stranger = MavCodec(245, 191), MavCodec(1, 1), MavCodec(66, 1)
    s = Session(CFG.session, ours.mav, scenario.reference, 1.0, 0.004, 250.0)
    tr = AddressedMemory()
    clock = FakeClock(3.0)
    pump = LinkPump(tr, ours, s, clock, Mixer(VEHICLE), CFG.link, lambda: 1e9)
    nan21 = [math.nan] * 21
    rpm = [6000.0, 6100.0, 6200.0, 6300.0]

    def odometry(t_us: int) -> bytes:
        q = [1.0, 0.0, 0.0, 0.0]
        m = vehicle.mav.odometry_encode(
            t_us, 1, 12, 1.0, 2.0, -3.0, q, *(0.0,) * 6, nan21, nan21, 0, 1, 100
        )
        return vehicle.encode(m)

    def rotors(t_us: int) -> bytes:
        m = vehicle.mav.actuator_output_status_encode(t_us, 15, rpm + [0.0] * 28)
        return vehicle.encode(m)

    hb = stranger.encode(stranger.mav.heartbeat_encode(6, 8, 0, 0, 0))
    tr.queued = [(hb, "stranger"), (rotors(4000) + odometry(4000), "vehicle")]
    assert pump.receive() and tr.peers == ["vehicle"]  # never the stranger
    w = [r * 2.0 * math.pi / 60.0 for r in rpm]
    want = Mixer(VEHICLE).signed_speed_sum(w)
    assert s.latest.time_usec == 4000 and s.latest.state.pos_enu == (2.0, 1.0, 3.0)  # NED->ENU
    assert s.latest.state.rotor_speed_sum_rad_s == pytest.approx(want, rel=1e-6)
    # the state first, its rotor speeds after: the same state, completed
    rpm.reverse()
    tr.queued = [(odometry(8000), "vehicle"), (rotors(8000), "vehicle")]
    assert pump.receive() and s.latest.time_usec == 8000
    w2 = [r * 2.0 * math.pi / 60.0 for r in rpm]
    assert s.latest.state.rotor_speed_sum_rad_s == pytest.approx(
        Mixer(VEHICLE).signed_speed_sum(w2), rel=1e-6
    )
    tr.queued = [(odometry(8000), "vehicle")]  # a duplicate: not a new state
    assert not pump.receive() and s.stats["states_old"] == 1 and pump.latest_rx_s == 3.0
    assert pump.rx_count == 6 and len(pump.arrivals) == 2


def test_the_tick_runner_holds_a_stale_state_and_stops_the_flight_when_it_stays_stale():
    app, veh_end, vehicle, clock, k = fly(50)
    cfg = CFG
    rec = step(app, veh_end, vehicle, clock, k)
    assert rec.controlled and not rec.stale and rec.plan.phase is Phase.FLY
    sent = rec.setpoint.controls[:4]
    k += 1
    # the downlink goes quiet: after stale_state_s the controller no longer runs and
    # the previous setpoint is re-sent; after stale_abort_s the session is asked to stop
    stale = []
    t_quiet = clock.now_s()
    while clock.now_s() - t_quiet < cfg.session.stale_abort_s + 0.1:
        r = step(app, veh_end, vehicle, clock, k, telemetry=False)
        k += 1
        if r is not None and r.stale:
            stale.append(r)
            assert not r.controlled and list(r.setpoint.controls[:4]) == list(sent)
        elif r is not None:
            sent = r.setpoint.controls[:4]  # still fresh enough: the controller ran
    assert stale and stale[0].wake_s - t_quiet > cfg.scheduler.stale_state_s - app.period_s
    assert stale[0].state_age_s > cfg.scheduler.stale_state_s
    lines = [text for _t, text in app.session.events.lines]
    assert any(text.startswith("stop requested: no fresh state for") for text in lines)
    assert app.session.outcome.reason is EndReason.STATE_STREAM_STOPPED
    assert app.session.exit_code is ExitCode.LINK_LOST


def test_the_recorder_row_holds_the_record_in_the_documented_columns():
    app, veh_end, vehicle, clock, k = fly(10)
    rec = step(app, veh_end, vehicle, clock, k)
    cols = app.ctrl.diag_columns()
    row = dict(zip(BASE_COLUMNS + cols, tick_row(rec, app.period_s, cols), strict=True))
    assert row["phase"] == "fly" and row["k"] == k and row["controlled"] == 1
    assert row["vehicle_time_us"] == rec.sample.time_usec
    assert row["t_scenario_s"] == rec.plan.t_scenario_s and row["t_ctrl_s"] == k * app.period_s
    assert (row["U1_N"], row["U4_N_m"]) == (rec.out.U[0], rec.out.U[3])
    assert [row[f"sp{i}"] for i in range(4)] == list(rec.setpoint.controls[:4])
    assert math.isnan(row["sp_thrust"])  # HIL_ACTUATOR_CONTROLS carries no thrust
    assert row["diag_xi2_2"] == rec.out.diag["xi2"][2]
    s = app.summary(ExitCode.OK, "")
    assert s["flight_ticks"] == app.recorder.flight.ticks == 11


@pytest.mark.parametrize("kind", ["ibs", "ibs_cf", "se3", "px4_cascade"])
def test_each_controller_declares_the_diag_columns_its_step_fills(kind):
    from offboard.controllers import load_controller_params
    from offboard.reference import RefSample

    ctrl = make_controller(VEHICLE, load_controller_params(f"configs/controller/{kind}.yaml"))
    state = app_state()
    out = ctrl.step(state, RefSample((0.1, 0.0, 1.2), (0.0,) * 3, (0.0,) * 3, 0.2, 0.0), 0.004)
    filled = [f"diag_{n}_{i}" for n, v in out.diag.items() for i in range(len(v))]
    assert ctrl.diag_columns() == filled  # names and order, without a throw-away step


def app_state():
    from offboard.controllers import VehicleState

    return VehicleState((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.1), (0.0, 0.0, 0.0), 0.0)


def test_flight_statistics_are_those_of_the_whole_flight():
    f = FlightStats(0.004)
    errs = [0.1, 0.3, 0.2]
    Us = [(10.0, 0.1, -0.2, 0.05), (11.0, -0.3, 0.0, 0.0), (9.0, 0.0, 0.4, -0.1)]
    for i, (e, U) in enumerate(zip(errs, Us, strict=True)):
        f.add(i * 0.004, e, U)
    s = f.summary()
    assert s["tracking_rmse_m"] == pytest.approx(math.sqrt(sum(e * e for e in errs) / 3))
    assert s["tracking_max_error_m"] == 0.3 and s["flight_time_s"] == 0.008
    assert s["effort_U3_max_abs"] == 0.4
    assert s["effort_moments_integral_N2_m2_s"] == pytest.approx(
        sum((u[1] ** 2 + u[2] ** 2 + u[3] ** 2) * 0.004 for u in Us)
    )
    f.add(0.012, 0.1, (1e200, 0.0, 0.0, 0.0))  # a diverged run: infinite, not an error
    assert f.summary()["effort_U1_rms"] == math.inf
    assert FlightStats(0.004).summary()["flight_ticks"] == 0


def test_a_bundled_vehicle_that_exits_before_its_heartbeat_ends_the_session(tmp_path):
    clock = FakeClock(0.0)
    app, *_ = _new_app(CFG, clock, signing=False)
    proc = VehicleProcess([sys.executable, "-c", "raise SystemExit(3)"], tmp_path / "v.log", REPO)
    proc.proc.wait(timeout=30)
    app.vehicle_proc = proc
    app._check_signals_and_child()  # noqa: SLF001 - the loop's step
    s = app.session
    assert s.done and s.outcome.reason is EndReason.VEHICLE_START_FAILED
    assert s.exit_code is ExitCode.VEHICLE_START_FAILED and "exited with code 3" in s.exit_reason
    assert [(tr.old, tr.new) for tr in s.transitions] == [(Phase.WAIT_HEARTBEAT, Phase.DONE)]


def test_a_signal_before_the_vehicle_answers_ends_with_its_exit_code():
    clock = FakeClock(0.0)
    app, *_ = _new_app(CFG, clock, signing=False)
    app._signal = signal.SIGTERM  # noqa: SLF001 - what the handler records
    app._check_signals_and_child()  # noqa: SLF001
    app.pump.poll_session()
    assert app.session.done and app.session.exit_code is ExitCode.TERMINATED
    assert app.session.outcome.reason is EndReason.SIGTERM


@pytest.mark.parametrize("how", ["nan", "raise"])
def test_a_controller_fault_sends_hover_and_stops_to_the_safe_state(tmp_path, how):
    """The tick runner checks each output on the level flown (controllers/protocol.py):
    a NaN or an exception ends the flight (exit 11) with the level hover output sent."""
    p = tmp_path / "fault.yaml"
    p.write_text(f"after_steps: 5\nhow: {how}\n")
    cfg = replace_nested(CFG, "controller", "tests.plugin_fixtures:FaultAfter")
    cfg = replace_nested(cfg, "controller_config", str(p))
    app, veh_end, vehicle, clock, k = fly(0, cfg)
    recs = []
    for _ in range(12):
        recs.append(step(app, veh_end, vehicle, clock, k))
        k += 1
    recs = [r for r in recs if r is not None]
    n_good = next(i for i, r in enumerate(recs) if r.out.fault)
    good, faulted = recs[:n_good], recs[n_good:]
    assert len(good) >= 4 and all(r.controlled and not r.out.fault for r in good)
    hover = VEHICLE.mass_kg * VEHICLE.gravity_m_s2
    assert faulted and all(r.out.fault and r.out.U == (hover, 0.0, 0.0, 0.0) for r in faulted)
    assert all(math.isfinite(sum(r.setpoint.controls[:4])) for r in faulted)
    sess = app.session
    assert sess.outcome.reason is EndReason.CONTROLLER_FAULT
    assert sess.exit_code is ExitCode.CONTROLLER_FAULT and sess.phase is not Phase.FLY
    detail = "non-finite motors output" if how == "nan" else "RuntimeError: deliberate"
    text = sess.outcome.detail
    t_fault = faulted[0].plan.t_scenario_s
    assert detail in text and f"controller fault at t = {t_fault:.3f} s" in text


def test_the_vehicle_measured_latency_is_read_for_the_flight_stamps_only(tmp_path):
    """offboard.recorder.vehicle_measured_latency over a setpoints.csv as the bundled
    vehicle writes it: only rows in OFFBOARD whose stamp is a flight tick's count; a
    setpoint never in effect (nan) is unmatched; a row cut short is an error."""
    from offboard.recorder import vehicle_measured_latency
    from quadcore.stats import percentile

    header = "stamp_s,kind,rx_vehicle_s,effect_vehicle_s,in_offboard,e2e_wall_ms,e2e_vehicle_ms,x\n"
    rows = [
        "0.004,motors,0.004,0.004,0,9.0,0.0,0.1",  # not in OFFBOARD
        "0.008,motors,0.008,0.008,1,1.0,0.5,0.1",
        "0.012,motors,0.012,0.012,1,3.0,1.5,0.1",
        "0.016,motors,0.016,0.016,1,nan,nan,0.1",  # never in effect
        "0.020,motors,0.020,0.020,1,7.0,2.0,0.1",  # not a flight stamp
    ]
    path = tmp_path / "setpoints.csv"
    path.write_text(header + "\n".join(rows) + "\n")
    v = vehicle_measured_latency(path, [4000, 8000, 12000, 16000])
    assert (v["setpoints"], v["unmatched"]) == (2, 1)
    assert (v["wall_p50_ms"], v["wall_p99_ms"]) == (percentile([1.0, 3.0], 50), 3.0)
    assert (v["vehicle_p50_ms"], v["vehicle_p99_ms"]) == (percentile([0.5, 1.5], 50), 1.5)
    path.write_text(header + rows[1] + "\n0.012,motors,0.012\n")
    with pytest.raises(ValueError, match="3 fields"):
        vehicle_measured_latency(path, [8000, 12000])


def test_the_phase_wall_times_cover_the_run_in_the_order_of_the_phases():
    """summary.json ``phase_wall_s``: every phase the session went through, in order,
    each with the time between its transitions, adding up to the run's wall time."""
    app, _veh_end, _vehicle, clock, _k = fly(50)
    clock.advance(0.25)
    wall = app._phase_wall_s()
    went = [Phase.WAIT_HEARTBEAT.value] + [tr.new.value for tr in app.session.transitions]
    assert list(wall) == ["start", *dict.fromkeys(went)]
    t_fly = next(tr.t_s for tr in app.session.transitions if tr.new is Phase.FLY)
    assert wall["fly"] == pytest.approx(clock.now_s() - t_fly) and wall["fly"] > 50 * app.period_s
    assert sum(wall.values()) == pytest.approx(clock.now_s() - app._t_start)
    assert all(v >= 0.0 for v in wall.values())
