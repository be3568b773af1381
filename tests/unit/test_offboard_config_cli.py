"""offboard config schema, CLI parsing and the in-process view's exactness."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from offboard.cli import build_parser, load
from offboard.config import load_offboard_config, replace_nested
from offboard.controllers import load_controller_params
from quadcore.airframe import VehicleParams
from quadcore.config import ConfigError, load_config
from quadcore.scenario import load_scenario
from tests.helpers import REPO
from tools.closed_loop import run_closed_loop
from tools.closed_loop_mavlink_view import run_closed_loop_mavlink


def test_default_config_loads_and_cli_overrides_apply():
    args = build_parser().parse_args(
        ["--controller", "ibs", "--output", "rates", "--rate-hz", "500", "--udp", "15000",
         "--latency-ms", "20", "--lockstep", "--end", "hold"]
    )  # fmt: skip
    cfg = load(args)
    assert (cfg.controller, cfg.output, cfg.scheduler.rate_hz) == ("ibs", "rates", 500.0)
    assert cfg.link.port == 15000 and cfg.lockstep and cfg.session.end_action == "hold"
    assert cfg.bundled.latency_s == pytest.approx(0.02)


def test_bad_values_name_the_key(tmp_path):
    cfg = load_offboard_config()
    with pytest.raises(ConfigError, match="scheduler.stale_state_s"):
        replace_nested(cfg, "scheduler.stale_state_s", -1.0)
    bad = tmp_path / "bad.yaml"
    bad.write_text((REPO / "configs/offboard/default.yaml").read_text() + "\nbogus_key: 1\n")
    with pytest.raises(ConfigError, match="unknown key 'bogus_key'"):
        load_offboard_config(bad)


@pytest.mark.parametrize(
    "argv", [["--rate-hz", "fast"], ["--rate-hz", "0"], ["--output", "servo"], ["--udp", "70000"]]
)
def test_bad_cli_values_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(argv)
    assert e.value.code == 2
    assert "offboard: error:" in capsys.readouterr().err


def _short(scenario, duration_s):
    return dataclasses.replace(scenario, duration_s=duration_s)


@pytest.mark.slow
def test_mavlink_view_differs_from_the_in_process_loop_by_float32_rounding_only():
    v = load_config(REPO / "configs/vehicle/px4_quad_x.yaml", VehicleParams)
    sc = _short(load_scenario(str(REPO / "configs/scenario/paper_helix.yaml")), 5.0)
    cp = load_controller_params(str(REPO / "configs/controller/ibs.yaml"))
    a = run_closed_loop(v, cp, sc)
    c = run_closed_loop_mavlink(v, cp, sc)
    d = np.abs(c.pos_enu - a.pos_enu).max()
    # float32 rounding (~1e-7 relative) fed back for 5 s through IBS, whose
    # backward differences amplify it: small, but not zero
    assert 0.0 < d < 1e-4
