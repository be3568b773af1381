"""The study scenarios (tools/study_scenarios.py, configs/scenario/study/): what each
expands to, what its runs are, and bad files named by file and key. No flights."""

from __future__ import annotations

import math

import pytest

from quadcore.config import ConfigError
from quadcore.rotations import euler_from_quat
from tools.study_scenarios import (
    CONTROLLERS,
    RANDOM_START_SPAN,
    load_study,
    load_study_controller,
    study_files,
    study_runs,
)


@pytest.mark.parametrize("path", study_files(), ids=lambda p: p.stem)
def test_every_shipped_study_loads_and_expands_to_its_grid(path):
    st = load_study(path)
    runs = study_runs(st)
    sp = st.spec
    per_case = [len(sp.seeds) if any(c.noise.as_tuple()) else 1 for c in sp.cases]
    want = len(sp.controllers) * len(st.rates_hz) * len(st.esc_gains) * sum(per_case)
    assert len(runs) == want * max(1, sp.random_starts)
    for setup, row in runs:
        assert setup.vehicle.esc_gain_1_s == row["esc_gain_1_s"]  # the true vehicle's ESC
        assert setup.control_rate_hz == row["rate_hz"]
        assert setup.nominal_vehicle == st.vehicle  # the controllers' model is the nominal one


def test_a_case_changes_the_true_vehicle_and_the_loop_not_the_nominal_one():
    st = load_study("configs/scenario/study/mismatch.yaml")
    by_case = {row["case"]: setup for setup, row in study_runs(st) if row["controller"] == "ibs"}
    m0 = st.vehicle.mass_kg
    assert math.isclose(by_case["mass +20 %"].vehicle.mass_kg, 1.2 * m0)
    assert math.isclose(by_case["inertia -20 %"].vehicle.inertia_kg_m2.x,
                        0.8 * st.vehicle.inertia_kg_m2.x)  # fmt: skip
    lat = load_study("configs/scenario/study/latency.yaml")
    rows = {r["case"]: (s, r) for s, r in study_runs(lat) if r["controller"] == "ibs"}
    s, r = rows["20 ms compensated"]
    assert r["latency_steps"] == 20 and s.latency_compensation  # 1 kHz physics: 1 ms a step
    assert rows["20 ms"][1]["latency_steps"] == 20 and not rows["20 ms"][0].latency_compensation


def test_random_starts_are_seeded_and_within_their_span():
    st = load_study("configs/scenario/study/random_starts.yaml")
    runs = [(s, r) for s, r in study_runs(st) if r["controller"] == "ibs"]
    again = [(s, r) for s, r in study_runs(st) if r["controller"] == "ibs"]
    assert [s.x0 for s, _ in runs] == [s.x0 for s, _ in again]
    assert len({s.x0 for s, _ in runs}) == len(runs)  # one start per seed
    sp = RANDOM_START_SPAN
    for s, _ in runs:
        x0 = s.x0
        assert all(abs(v) <= sp["velocity_m_s"] for v in x0[3:6])
        assert all(abs(a) <= sp["attitude_rad"] + 1e-12 for a in euler_from_quat(x0[6:10]))
        assert all(abs(w) <= sp["rate_rad_s"] for w in x0[10:13])


def test_an_ablation_is_its_base_config_with_one_key_changed():
    base, clip = load_study_controller("ibs_cf"), load_study_controller("ibs_cf_clip")
    assert clip.mixer_saturation == "clip" and base.mixer_saturation == "prioritised"
    assert clip.gains == base.gains
    assert load_study_controller("ibs_a2_8").gains.A2_1_s == (8.0, 8.0, 8.0)
    assert set(CONTROLLERS) >= {"ibs", "ibs_cf", "ibs_filtered", "ibs_cf_robust"}


@pytest.mark.parametrize(
    "text, key",
    [
        ("controllers: [ibs, se4]", "se4"),
        ("controllers: [ibs]\nrates_hz: [300]", "rates_hz"),
        ("controllers: [ibs]\ncasez: []", "casez"),
        ("controllers: [ibs]\nflight: configs/scenario/nope.yaml", "flight"),
    ],
)
def test_a_bad_study_file_is_an_error_naming_the_file_and_the_key(tmp_path, text, key):
    p = tmp_path / "bad.yaml"
    if "flight:" not in text:
        text += "\nflight: configs/scenario/paper_helix.yaml"
    p.write_text("title: bad\n" + text + "\n")
    with pytest.raises(ConfigError) as exc:
        load_study(p)
    assert "bad.yaml" in str(exc.value) and key in str(exc.value)
