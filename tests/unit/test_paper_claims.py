"""The paper's claims on its scenario at 250 Hz (section V), in process."""

from __future__ import annotations

import pytest

from offboard.controllers import load_controller_params
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tools.closed_loop import run_closed_loop
from tools.paper_study import disturbance_steps, main, metrics

VEHICLE = load_config("configs/vehicle/paper_plus.yaml", VehicleParams)
SCENARIO = load_scenario("configs/scenario/paper_helix.yaml")


@pytest.fixture(scope="module")
def results():
    out = {}
    for kind in ("ibs", "ibs_cf"):
        params = load_controller_params(f"configs/controller/{kind}.yaml")
        out[kind] = metrics(run_closed_loop(VEHICLE, params, SCENARIO), SCENARIO)
    return out


def static_deflection_bound_m() -> float:
    """The bound on the 3D error after start-up.

    A constant acceleration disturbance d on the position loop without
    integral action leaves the static error d / (A3 A4 + 1) (from the error
    dynamics z3' = z4 - A3 z3, z4' = -z3 - A4 z4 - d). With the integral (eq
    25) the error returns to zero, and its transient peak must stay below that
    static deflection of the proportional loop; the helix itself adds only
    millimetres. So: max error after start-up < d_max / (A3 A4 + 1).
    """
    g = load_controller_params("configs/controller/ibs.yaml").gains
    d = max(max(abs(a) for a in dist.accel_m_s2) for dist in SCENARIO.disturbances)
    return d / (g.A3_1_s[0] * g.A4_1_s[0] + 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ibs", "ibs_cf"])
def test_both_track_within_the_static_deflection_bound(results, kind):
    m = results[kind]
    assert m["stable"]
    assert m["max_err_after_startup_m"] < static_deflection_bound_m()  # 1/7 = 0.143 m


@pytest.mark.slow
def test_ibs_cf_moment_spikes_are_at_most_a_quarter_of_ibs(results):
    a, b = results["ibs"], results["ibs_cf"]
    steps = disturbance_steps(SCENARIO)
    assert steps == [4.0, 10.0]
    checked = 0
    for ts in steps:
        for axis in ("U2", "U3"):
            key = f"peak_cmd_{axis}_after_{ts:g}s_Nm"
            if a[key] > 0.1:  # the axis the step excites (x -> pitch, y -> roll)
                assert b[key] <= 0.25 * a[key], key
                checked += 1
    assert checked == 2  # U3 after the x step, U2 after the y step


@pytest.mark.slow
def test_ibs_cf_tracks_slightly_better(results):
    # the paper's "slight improvement": not worse, and by less than a factor 2
    r = results["ibs_cf"]["rmse_3d_m"] / results["ibs"]["rmse_3d_m"]
    assert 0.5 < r <= 1.0


@pytest.mark.slow
def test_paper_study_command_writes_its_outputs(tmp_path):
    """The tool end to end on a shortened scenario (2 s, steps kept in range)."""
    short = tmp_path / "short.yaml"
    text = open("configs/scenario/paper_helix.yaml").read()
    text = text.replace("duration_s: 20.0", "duration_s: 1.2")
    text = text.replace("start_s: 4.0", "start_s: 0.5").replace("start_s: 10.0", "start_s: 0.8")
    short.write_text(text)
    study = tmp_path / "tiny.yaml"  # one study scenario on the short flight, in the same run
    study.write_text(
        f"title: tiny\nflight: {short}\ncontrollers: [ibs, ibs_cf]\nrates_hz: [250]\n"
        "cases:\n  - {name: nominal}\n  - {name: 5 ms, latency_ms: 5.0}\n"
    )
    out = tmp_path / "out"
    argv = ["--out", str(out), "--scenario", str(short), "--study", str(study), "--no-mavlink"]
    assert main(argv) == 0
    import json

    rows = json.loads((out / "study" / "tiny.json").read_text())["rows"]
    assert [(r["controller"], r["latency_steps"]) for r in rows] == [
        ("ibs", 0), ("ibs", 5), ("ibs_cf", 0), ("ibs_cf", 5)
    ]  # fmt: skip
    assert all(r["stable"] and r["rmse_3d_m"] is not None for r in rows)
    assert (out / "study" / "tiny.md").exists()
    assert json.loads((out / "run.json").read_text())["studies"] == [str(study)]

    m = json.loads((out / "metrics.json").read_text())
    assert m["ibs"]["stable"] and "peak_cmd_U3_after_0.5s_Nm" in m["ibs"]
    assert (out / "metrics.md").read_text().startswith("## Paper scenario")
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 12 and pngs[0] == "fig01_trajectory.png"


def test_paper_study_bad_config_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration_s: 1\n")
    assert main(["--out", str(tmp_path / "o"), "--scenario", str(bad)]) == 2
    assert "missing key" in capsys.readouterr().err
