"""offboard's end-to-end latency estimate against the bundled vehicle's own
measurement of the same setpoints (state sample -> setpoint in effect, matched by the
state time each setpoint echoes: sim_bridge/setpoint_latency.py), in real time and in
lockstep; and what the measurement is in simulated time.

How far they may differ ("the TIMESYNC uncertainty", docs/offboard.md): in real
time the TIMESYNC offset error and the rtt_min / 2 uplink term cancel to the uplink
transit of the best TIMESYNC sample against the setpoint's own; each one-way transit
lies in [0, its round trip], so the medians differ by at most the median TIMESYNC
round trip of the run, the p99s by its p99 round trip. In lockstep the same holds for
the downlink + uplink pair the estimate takes as rtt_min. In real time the vehicle
clock also falls behind the wall clock by the physics loop's lateness whenever the
vehicle runs late (it then samples and applies at nominal step times later than the
wall clock says), which the estimate (from the state's nominal time mapped to the
wall clock) does not know: the vehicle's own lateness p50 / p99 (its stats) is added.
Where the vehicle applies a setpoint at its next physics step (rates) both are whole
steps after the state, and an uncertainty u becomes at most ceil(u / dt) steps.

These are wall-clock measurements: on a heavily loaded machine (load > ~4 on the 2
cores here) the lockstep exchange waits for CPUs in ways no TIMESYNC sample taken
outside it sees, and they can fail; rerun on a quieter machine (they passed at load
1-2 and 2-4 for real time)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tests.integration.offboard_run import run_offboard, short_scenario
from tests.integration.scale_check import read_columns

HOVER_OFFBOARD = ("--start", "hover", "--start-mode", "offboard", "--end", "hold", "--no-figures")


WAKE_TAIL_MS = 8.0  # a few of this VM's worst wake-ups (sleeping receivers, lockstep)


def _agree(s: dict, run_dir: Path, step_ms: float | None = None) -> dict:
    """``step_ms``: the vehicle applies the setpoints at its next physics step."""
    e = s["e2e_latency"]
    vstats = json.loads((run_dir / "vehicle" / "stats.json").read_text())
    v = e["vehicle"]
    assert v is not None, e
    # the flight setpoints measured: all but the answer to the state at time 0
    # (unmatched) and, in real time, those replaced by the next one before the physics
    # step they were waiting for (superseded: ticks bunching after a stall; 6 % in a
    # run at load 2-4 on this 2-core machine)
    assert v["unmatched"] <= 1 and v["setpoints"] >= 0.8 * s["flight_ticks"], (v, s)
    d50 = e["estimate_p50_ms"] - e["measured_p50_ms"]
    d99 = e["estimate_p99_ms"] - e["measured_p99_ms"]
    print(
        f"\ne2e p50/p99: estimate {e['estimate_p50_ms']:.3f}/{e['estimate_p99_ms']:.3f} ms, "
        f"vehicle ({e['measured_clock']} clock) {e['measured_p50_ms']:.3f}/"
        f"{e['measured_p99_ms']:.3f} ms, wall {v['wall_p50_ms']:.3f}/{v['wall_p99_ms']:.3f} ms; "
        f"TIMESYNC rtt min/p50/p99 {e['timesync_rtt_min_ms']:.3f}/"
        f"{e['timesync_rtt_p50_ms']:.3f}/{e['timesync_rtt_p99_ms']:.3f} ms; vehicle lateness "
        f"p50/p99 {vstats['lateness_p50_ms'] or 0.0:.3f}/{vstats['lateness_p99_ms'] or 0.0:.3f} ms"
    )
    tol50, tol99 = e["timesync_rtt_p50_ms"], e["timesync_rtt_p99_ms"]
    if not s["lockstep"]:
        tol50 += vstats["lateness_p50_ms"]
        tol99 += vstats["lateness_p99_ms"]
    if step_ms:
        tol50, tol99 = (step_ms * math.ceil(t / step_ms) for t in (tol50, tol99))
    assert abs(d50) <= tol50 + 1e-9, e
    if s["lockstep"]:
        # Lockstep on 2 CPUs: both sides sleep while the other computes (no polling:
        # offboard/vehicle_process.lockstep_spin_pays), so about 1 % of the setpoints
        # carry a receiver's wake-up tail (this VM: a bare sleep's p99 lateness 1.8-2.3 ms),
        # which no estimate and no ~9-sample TIMESYNC p99 can see. The tail claim is then
        # one-sided: the estimate is never above the measurement (it is biased low, as
        # its half of the best round trip makes it), and the measurement's tail stays
        # within a few wake-ups (a setpoint matched to another period's state is off by
        # whole periods at p50, caught above).
        assert d99 <= tol99 + 1e-9, e
        assert -d99 <= tol99 + WAKE_TAIL_MS, e
    else:
        assert abs(d99) <= tol99 + 1e-9, e
    return e


@pytest.mark.slow
@pytest.mark.parametrize("output", ["motors", "rates"])
def test_real_time_estimate_agrees_with_the_vehicle_measurement(tmp_path, output):
    sc = short_scenario(tmp_path, 4.0)
    r = run_offboard(
        "--output", output, "--scenario", str(sc), *HOVER_OFFBOARD, log_dir=tmp_path / "runs",
        timeout=90,
    )  # fmt: skip
    assert r.rc == 0, r
    e = _agree(r.summary, r.run_dir, 1.0 if output == "rates" else None)  # 1 kHz physics
    assert e["measured_clock"] == "vehicle"
    sps = read_columns(r.run_dir / "vehicle" / "setpoints.csv")
    fly = [
        (veh, rx, eff)
        for veh, rx, eff, off in zip(
            sps["e2e_vehicle_ms"], sps["rx_vehicle_s"], sps["effect_vehicle_s"],
            sps["in_offboard"], strict=True,
        )
        if off == 1.0 and not math.isnan(veh)
    ]  # fmt: skip
    if output == "motors":  # a direct level: in effect on arrival, never after it
        assert all(eff <= rx + 1e-9 for _veh, rx, eff in fly)
    else:  # from the next 1 kHz physics step: whole physics periods after the state
        assert all(abs(veh - round(veh)) < 1e-6 and veh >= 1.0 - 1e-6 for veh, _rx, _e in fly)


@pytest.mark.slow
def test_lockstep_estimate_agrees_and_simulated_latency_is_the_injected_one(tmp_path):
    lock = ("--lockstep", *HOVER_OFFBOARD)
    sc = short_scenario(tmp_path, 2.0)
    r = run_offboard("--scenario", str(sc), *lock, log_dir=tmp_path / "a")
    assert r.rc == 0, r
    e = _agree(r.summary, r.run_dir)
    assert e["measured_clock"] == "wall"
    # simulated time stands still during the exchange: each setpoint acts at its state's time
    assert e["vehicle"]["vehicle_p50_ms"] == 0.0 and e["vehicle"]["vehicle_p99_ms"] == 0.0
    # 2.5 ms injected each way: the answer acts 2.5 ms after its state's time, at the
    # next 1 kHz physics step, i.e. exactly 3 ms
    r = run_offboard("--scenario", str(sc), *lock, "--latency-ms", "2.5", log_dir=tmp_path / "b")
    assert r.rc == 0, r
    sps = read_columns(r.run_dir / "vehicle" / "setpoints.csv")
    veh = [v for v, off in zip(sps["e2e_vehicle_ms"], sps["in_offboard"], strict=True) if off]
    assert len(veh) >= r.summary["flight_ticks"] - 2
    assert all(v == pytest.approx(3.0, abs=1e-9) for v in veh if not math.isnan(v))
