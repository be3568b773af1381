"""Sweep specs: strict loading, runs reproducible from (spec, run index), the
distributions, the Wilson interval, the metric names."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from quadcore.config import ConfigError
from tools.sweep import main, run_metrics
from tools.sweep_spec import build_run, load_sweep, run_values, sample_values
from tools.sweep_summary import wilson

SPECS = sorted(Path("configs/sweep").glob("*.yaml"))


@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_shipped_specs_load_and_build_their_first_and_last_run(path):
    sw = load_sweep(path)
    for r in (0, sw.n_runs - 1):
        setup, row = build_run(sw, r)
        assert row["run"] == r and row["controller"] in [c for c, _ in sw.controllers]


def _spec(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(
        "name: t\nscenario: configs/scenario/paper_helix.yaml\n"
        "vehicle: configs/vehicle/paper_plus.yaml\n"
        "controllers: [configs/controller/ibs.yaml, configs/controller/ibs_cf.yaml]\n"
        "seed: 5\n" + body
    )
    return p


@pytest.mark.parametrize(
    "body, key",
    [
        ("parameters: {latency: {grid: [1]}}\n", "parameters.latency"),
        ("parameters: {latency_ms: {grid: [1], uniform: [0, 1]}}\n", "exactly one"),
        ("parameters: {control_rate_hz: {uniform: [50, 100]}}\n", "control_rate_hz"),
        ("parameters: {control_rate_hz: {grid: [300]}}\n", "control_rate_hz"),
        ("parameters: {latency_ms: {grid: [-1]}}\n", "latency_ms"),
        ("parameters: {esc_gain_1_s: {log_uniform: [0, 5]}}\n", "log_uniform"),
        ("samples: 0\n", "samples"),
        ("summary: {heatmaps: [[latency_ms, nope]]}\n", "heatmaps"),
        ("controllers_x: 1\n", "controllers_x"),
    ],
)
def test_bad_specs_name_the_key(tmp_path, body, key, capsys):
    p = _spec(tmp_path, body)
    with pytest.raises(ConfigError, match=key):
        load_sweep(p)
    assert main([str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(p) in err and key.split(".")[-1] in err


GRID_MC = (
    "samples: 40\nchunk_runs: 7\nparameters:\n"
    "  esc_gain_1_s: {grid: [25.0, null]}\n  control_rate_hz: {grid: [100, 250]}\n"
    "  latency_ms: {uniform: [1.0, 5.0]}\n  mass_error_rel: {normal: [0.0, 0.1]}\n"
    "  jitter_ms: {log_uniform: [0.5, 4.0]}\n  init_pos_error_m: {uniform: [0.1, 0.5]}\n"
)


def test_run_index_layout_and_common_random_numbers(tmp_path):
    sw = load_sweep(_spec(tmp_path, GRID_MC))
    assert sw.n_grid == 4 and sw.n_runs == 2 * 4 * 40
    seen = set()
    for r in range(sw.n_runs):
        c, g, s = sw.decompose(r)
        seen.add((c, g, s))
    assert len(seen) == sw.n_runs  # a bijection
    # run = c * G * S + g * S + s; the same sample meets every grid point and controller
    a = run_values(sw, 0 * 160 + 1 * 40 + 7)
    b = run_values(sw, 1 * 160 + 2 * 40 + 7)
    for name in sw.dist_names:
        assert a[name] == b[name]
    # grid points in PARAMETERS order (control_rate_hz before esc_gain_1_s), the last fastest
    assert (a["control_rate_hz"], a["esc_gain_1_s"]) == (100.0, None)
    assert (b["control_rate_hz"], b["esc_gain_1_s"]) == (250.0, 25.0)
    assert run_values(sw, 0)["latency_ms"] != run_values(sw, 1)["latency_ms"]


def test_a_run_depends_on_the_spec_and_its_index_only(tmp_path):
    sw = load_sweep(_spec(tmp_path, GRID_MC))
    other = dataclasses.replace(sw, spec=dataclasses.replace(sw.spec, chunk_runs=100))
    for r in (3, 77, 301):
        s1, row1 = build_run(sw, r)
        s2, row2 = build_run(other, r)
        assert row1 == row2 and s1 == s2
        assert build_run(sw, r) == (s1, row1)  # and again, in another order
    reseeded = dataclasses.replace(sw, spec=dataclasses.replace(sw.spec, seed=6))
    assert build_run(reseeded, 3)[1]["latency_ms"] != build_run(sw, 3)[1]["latency_ms"]
    setup, row = build_run(sw, 3)
    off = np.array([row[f"init_pos_offset_{a}"] for a in "xyz"])
    assert math.isclose(np.linalg.norm(off), row["init_pos_error_m"], rel_tol=1e-12)
    assert setup.impairments.latency_steps == round(row["latency_ms"])  # 1 kHz physics


def test_distributions(tmp_path):
    sw = load_sweep(_spec(tmp_path, GRID_MC.replace("samples: 40", "samples: 1500")))
    draws = [sample_values(sw, s) for s in range(1500)]
    lat = np.array([d["latency_ms"] for d in draws])
    mass = np.array([d["mass_error_rel"] for d in draws])
    jit = np.array([d["jitter_ms"] for d in draws])
    # bounds, and moments within 4 standard errors
    assert lat.min() >= 1.0 and lat.max() <= 5.0 and abs(lat.mean() - 3.0) < 0.12
    assert abs(mass.mean()) < 0.011 and abs(mass.std() - 0.1) < 0.008
    assert jit.min() >= 0.5 and jit.max() <= 4.0
    logj = np.log(jit)  # log-uniform: uniform in log
    assert abs(logj.mean() - 0.5 * (math.log(0.5) + math.log(4.0))) < 0.06


def test_wilson_interval_known_values():
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    assert wilson(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    lo, hi = wilson(37, 1000)  # inside, and about p +- 1.96 sqrt(p (1 - p) / n) for large n
    assert lo < 0.037 < hi and hi - lo == pytest.approx(
        2 * 1.96 * math.sqrt(0.037 * 0.963 / 1000), rel=0.05
    )


def test_peak_metrics_are_named_by_step_ordinal_when_steps_move(tmp_path):
    sw = load_sweep(
        _spec(tmp_path, "duration_s: 5.0\nparameters:\n  disturbance_shift_s: {grid: [0.3]}\n")
    )
    setup, _ = build_run(sw, 0)
    assert [d.start_s for d in setup.scenario.disturbances] == [4.3, 10.3]
    m = run_metrics(setup.run(), setup.scenario)
    assert "peak_cmd_U2_after_step1_Nm" in m and not any("4.3s" in k for k in m)


def test_the_results_identity_ignores_the_summary_section(tmp_path):
    base = load_sweep(_spec(tmp_path, GRID_MC)).spec_sha256
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    other_summary = _spec(tmp_path / "a", GRID_MC + "summary: {worst: 3}\n")
    other_samples = _spec(tmp_path / "b", GRID_MC.replace("samples: 40", "samples: 41"))
    assert load_sweep(other_summary).spec_sha256 == base
    assert load_sweep(other_samples).spec_sha256 != base
