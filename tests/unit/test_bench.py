"""The benchmark's baselines are the same computation, its page follows the
rules (worst run judges a target; no number of its own), and the command runs."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from offboard.controllers import VehicleState, load_controller_params, make_controller
from offboard.reference import make_trajectory
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from sim_bridge.dynamics.plant import QuadrotorPlant
from tools.bench import combine, main
from tools.bench_baselines import NumpyIBSCF, NumpyPlant
from tools.bench_doc import TARGETS, performance_doc
from tools.bench_plain import PlainIBSCF, PlainPlant
from tools.bench_report import aggregate, format_value, unsourced_numbers

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)


def _plant_run(twin_step):
    plant = QuadrotorPlant(VEHICLE)
    x = plant.hover_state((0.0, 0.0, 2.0))
    x[6:10] = [0.99, 0.05, -0.08, 0.1]
    x[10:13] = [0.3, -0.2, 0.1]
    w, dist = [600.0, 480.0, 550.0, 510.0], [0.2, -0.1, 0.3, 0.01, 0.0, -0.02]
    xt = list(x)
    for _ in range(50):
        x = plant.step(x, w, 1e-3, dist)
        xt = twin_step(xt, w, dist)
    return x, list(xt)


def test_numpy_plant_is_the_same_model():
    naive = NumpyPlant(VEHICLE)
    x, xn = _plant_run(lambda x, w, d: naive.step(np.array(x), np.array(w), 1e-3, np.array(d)))
    assert x == pytest.approx(xn, rel=1e-10, abs=1e-12)


def test_plain_plant_is_the_same_model():
    plain = PlainPlant(VEHICLE)
    x, xp = _plant_run(lambda x, w, d: plain.step(x, w, 1e-3, d))
    assert x == pytest.approx(xp, rel=1e-10, abs=1e-12)


def _controller_pairs(twin):
    params = load_controller_params("configs/controller/ibs_cf.yaml")
    ours, other = make_controller(VEHICLE, params), twin(VEHICLE, params, 1 / 250)
    traj = make_trajectory(load_scenario("configs/scenario/paper_helix.yaml").reference)
    rng = np.random.default_rng(0)
    for k in range(100):
        ref = traj.sample(k / 250)
        x = VehicleState(
            tuple((np.array(ref.pos_enu) + 0.05 * rng.normal(size=3)).tolist()),
            tuple(rng.normal(size=3).tolist()),
            tuple((0.05 * rng.normal(size=3)).tolist()),
            tuple((0.2 * rng.normal(size=3)).tolist()),
            0.0,
        )
        a = ours.step(x, ref, 1 / 250)
        U, x1d, _w = other.step(x.pos_enu, x.vel_enu, x.euler_rad, x.omega_flu, 0.0, ref, 1 / 250)
        yield a, list(U), list(x1d)


def test_numpy_controller_is_the_same_law():
    for a, U, x1d in _controller_pairs(NumpyIBSCF):
        assert a.U == pytest.approx(U, rel=1e-9, abs=1e-12)
        assert a.x1d_rad == pytest.approx(x1d, abs=1e-12)


def test_plain_controller_is_the_same_law():
    for a, U, x1d in _controller_pairs(PlainIBSCF):
        assert a.U == pytest.approx(U, rel=1e-9, abs=1e-12)
        assert a.x1d_rad == pytest.approx(x1d, abs=1e-12)


# ------------------------------------------------------------ the page's rules
def _run(i: int, ibs_cf_us: float, e2e_meas_ms: float | None) -> dict:
    """A run's figures in the shape the sections give (values chosen per run)."""
    summ = lambda m: {"median": m, "p25": 0.9 * m, "p75": 1.1 * m, "n": 5}  # noqa: E731
    rt = lambda k: {  # noqa: E731
        "achieved_rate_hz": 249.99 + 0.001 * i,
        "rate_error_pct": -0.004 * i,
        "tick_lateness_ms": {"p50": 0.02, "p99": 0.2 + 0.01 * i, "max": 1.5},
        "controller_plus_io_us": {"p50": 80.0 + i, "p99": 120.0},
        "state_age_p50_ms": 0.25 * k,
        "e2e_estimate_ms": {"p50": 0.44, "p99": 0.7},
        "e2e_vehicle_measured_ms": {"p50": e2e_meas_ms, "p99": None, "clock": "vehicle"},
        "vehicle_cpu_share_flying_pct": 16.0 + i,
        "vehicle_physics_lateness_ms": {"p50": 0.03, "p99": 0.05, "max": 2.0},
    }
    return {
        "run": i,
        "exit_code": 0,
        "started_utc": f"2026-01-0{i} 10:00:00",
        "loadavg_start": [0.1 * i, 0.2, 0.3],
        "loadavg_end": [0.4, 0.5, 0.6 * i],
        "wall_s": 100.0 + i,
        "sections": {
            "controller": {
                "per_call_us": {
                    "ibs_step": summ(19.0),
                    "ibs_cf_step": summ(ibs_cf_us),
                    "plain_ibs_cf_step": summ(70.0),
                    "numpy_ibs_cf_step": summ(190.0 + i),
                },
                "ratios": {"plain_ibs_cf / ibs_cf": 70 / ibs_cf_us, "numpy_ibs_cf / ibs_cf": 8.0},
            },
            "plant": {
                "per_call_us": {
                    "plant_rk4_step": summ(14.4),
                    "plain_plant_rk4_step": summ(61.0),
                    "numpy_plant_rk4_step": summ(690.0),
                },
                "ratios": {"plain_plant / plant": 4.2, "numpy_plant / plant": 48.0},
            },
            "offboard": {"realtime_250hz": rt(1), "realtime_500hz": rt(2)},
            "growth": {"duration_spread_pct": 9.7, "wall_s_by_duration": {"2.5s": 0.075}},
        },
        "comparisons": {"offboard lockstep RTF / in-process RTF": 0.25},
    }


def _results(runs: list[dict]) -> dict:
    args = argparse.Namespace(
        full=False, runs=len(runs), only="", once="", out="runs/bench", doc=None
    )
    return combine(runs, args, ["controller", "plant", "offboard", "growth"], 0.0)


def test_aggregate_is_median_and_range_of_runs():
    a = aggregate([{"x": 3.0, "s": "a"}, {"x": 1.0, "s": "a"}, {"x": 2.0, "s": "b"}, None])
    assert a["x"] == {
        "median_of_runs": 2.0,
        "min_of_runs": 1.0,
        "max_of_runs": 3.0,
        "runs": [3.0, 1.0, 2.0, None],
    }
    assert a["s"] == {"runs": ["a", "a", "b", None]}


def test_a_figure_measured_in_no_run_reads_n_a():
    a = aggregate([{"locked": None, "x": None}, {"locked": None, "x": None}])
    assert format_value(a["locked"]) == format_value(a["x"]) == "n/a"
    assert format_value(aggregate([{"s": "yes"}, {"s": None}])["s"]) == "yes"


def test_a_target_missed_in_one_run_is_shown_missed_with_the_worst_value():
    res = _results([_run(1, 20.0, 0.2), _run(2, 31.5, 0.2), _run(3, 22.0, 0.2)])
    t = {(x["what"], x["issue"]): x for x in res["targets"]}
    step = t["IBS-CF controller step (whole cascade)", "2"]
    assert step["median_of_runs"] == 22.0  # the median meets <= 25 us ...
    assert not step["met"] and step["worst"] == 31.5 and step["runs_missed"] == 1
    share = "vehicle flying the paper scenario (250 Hz, real time): CPU share"
    assert t[share, "3"]["met"] and t[share, "3"]["limit"] == 40  # 17..19 % in the runs
    assert not t[share, "16"]["met"] and t[share, "16"]["worst"] == 19.0  # limit 15 %
    row = next(ln for ln in performance_doc(res)[0].splitlines() if "IBS-CF controller" in ln)
    assert "**not met**: missed in 1 of 3 measured runs" in row and "| 31.5 |" in row
    plant = t["plant step (rigid body RK4 + 4 rotors)", "2"]
    assert plant["met"] and plant["verdict"] == "met"


def test_a_target_not_measured_in_every_run_is_not_met():
    res = _results([_run(1, 20.0, 0.2), _run(2, 20.0, None), _run(3, 20.0, 0.2)])
    t = next(x for x in res["targets"] if x["what"] == "e2e p50 measured at the vehicle, 250 Hz")
    assert t["runs_measured"] == 2 and t["worst"] == 0.2 and not t["met"]
    assert t["verdict"] == "not met" and t["runs_missed"] == 0  # 0.2 ms meets <= 0.25 ms
    row = next(ln for ln in performance_doc(res)[0].splitlines() if t["what"] in ln)
    assert "**not met**: measured in 2 of 3 runs" in row
    never = next(
        x for x in res["targets"] if x["what"] == "e2e p99 measured at the vehicle, 250 Hz"
    )
    assert never["verdict"] == "not measured" and not never["met"]
    # a case that failed in a run: the row says why, in that run's own words
    runs = [_run(1, 20.0, 0.2), _run(2, 20.0, 0.2)]
    runs[1]["sections"]["offboard"]["realtime_500hz"] = {"error": "RuntimeError: exit 6"}
    text, marked, page = performance_doc(_results(runs))
    row = next(ln for ln in text.splitlines() if "tick lateness p99, 500 Hz" in ln)
    assert row.endswith("; measured in 1 of 2 runs (run 2: RuntimeError: exit 6) |")
    assert unsourced_numbers(marked, page) == []


def test_every_target_is_listed_and_a_section_run_once_is_judged_on_its_run():
    runs = [_run(1, 20.0, 0.2), _run(2, 20.0, 0.2), _run(3, 20.0, 0.2)]
    runs[0]["sections"]["monte_carlo"] = {"wall_s": 170.0}  # --once monte_carlo
    for r in runs:
        r["sections_selected"] = list(r["sections"])
    res = _results(runs)
    assert [(t["what"], t["issue"]) for t in res["targets"]] == [(t.what, t.issue) for t in TARGETS]
    t = {x["what"]: x for x in res["targets"]}
    mc = t["the 1,000-run Monte Carlo spec, wall time"]
    assert mc["met"] and mc["runs_total"] == 1 and mc["runs_of_invocation"] == 3
    lines = performance_doc(res)[0].splitlines()
    row = next(ln for ln in lines if mc["what"] in ln)
    assert "| met (section `monte_carlo` ran in 1 of the 3 runs: `--once`) |" in row
    sweep = t["Dask's own overhead over the batched loop"]  # no run ran section sweep
    assert sweep["verdict"] == "not run" and not sweep["met"]
    row = next(ln for ln in lines if sweep["what"] in ln)
    assert "| not run | not run | **not run**: section `sweep` was not selected" in row
    runs[0]["sections"]["monte_carlo"]["wall_s"] = 290.0  # a miss in its one run is a miss
    mc = next(x for x in _results(runs)["targets"] if x["what"] == mc["what"])
    assert mc["verdict"] == "not met" and mc["worst"] == 290.0


def test_the_page_has_no_number_that_is_not_in_the_json():
    res = json.loads(json.dumps(_results([_run(1, 20.0, 0.2), _run(2, 24.25, 0.3)])))
    text, marked, page = performance_doc(res)
    assert unsourced_numbers(marked, page) == []
    assert "24.2" in text and "0.44" in text  # measured figures are on the page
    # the checker catches a number typed into the prose, and a piece that is not the JSON's
    assert unsourced_numbers(marked + "\nwaking takes about 20 us", page) == ["20"]
    page.pieces[0] = (page.pieces[0][0], page.pieces[0][1], "9.99")
    assert unsourced_numbers(marked, page)


@pytest.mark.slow
def test_bench_runs_twice_in_fresh_processes_and_writes_its_page(tmp_path):
    doc = tmp_path / "new_folder" / "performance.md"
    assert main(["--runs", "2", "--only", "codec", "--out", str(tmp_path), "--doc", str(doc)]) == 0
    data = json.loads((tmp_path / "bench.json").read_text())
    assert [r["run"] for r in data["runs"]] == [1, 2]
    per_run = [r["sections"]["codec"]["ODOMETRY"]["decode_us"]["median"] for r in data["runs"]]
    agg = data["aggregate"]["sections"]["codec"]["ODOMETRY"]["decode_us"]["median"]
    assert agg["runs"] == per_run and agg["min_of_runs"] <= agg["median_of_runs"]
    assert agg["median_of_runs"] <= agg["max_of_runs"]
    assert all(len(r["loadavg_start"]) == 3 and len(r["loadavg_end"]) == 3 for r in data["runs"])
    text, marked, page = performance_doc(data)
    assert doc.read_text() == text and unsourced_numbers(marked, page) == []


def test_bench_bad_arguments_are_an_error(tmp_path, capsys):
    assert main(["--only", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown section" in capsys.readouterr().err
    assert main(["--runs", "0", "--out", str(tmp_path)]) == 2
