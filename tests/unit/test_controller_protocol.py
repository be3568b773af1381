"""The controller protocol and discovery (docs/controllers.md): built-ins, entry points,
pkg.module:Class; every way of failing is exit 2 naming what and why."""

from __future__ import annotations

import math

import pytest

from offboard.cli import main
from offboard.config import controller_config_path, load_offboard_config, replace_nested
from offboard.controllers import BUILTINS, ControllerError, ControlOutput, find_controller
from offboard.controllers.protocol import output_problem, protocol_problem
from offboard.controllers.registry import ENTRY_POINT_GROUP, available_controllers
from quadcore.config import shipped_config
from tests.helpers import free_udp_port

FIX = "tests.plugin_fixtures"


def run_cli(capsys, tmp_path, *args: str) -> tuple[int, str, str]:
    rc = main(["--udp", str(free_udp_port()), "--lockstep", "--no-figures",
               "--log-dir", str(tmp_path), *args])  # fmt: skip
    out, err = capsys.readouterr()
    return rc, out, err


def test_every_builtin_keeps_the_protocol_and_produces_every_level():
    assert set(BUILTINS) == {"ibs", "ibs_cf", "se3", "px4_cascade"}
    for name, cls in BUILTINS.items():
        assert protocol_problem(cls) is None, name
        assert cls.name == name
        assert set(cls.output_levels) == {"motors", "thrust_torque", "rates", "attitude"}


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        ("nope", ["unknown controller 'nope'", "ibs_cf", "px4_cascade", ENTRY_POINT_GROUP]),
        ("no_such_module_xyz:Cls", ["importing module 'no_such_module_xyz'", "ModuleNotFound"]),
        ("tests.plugin_fixture_import_error:X", ["RuntimeError", "cannot be imported"]),
        (f"{FIX}:Missing", ["has no 'Missing'"]),
        (f"{FIX}:NoStep", ["breaks the controller protocol", "no method step"]),
        (f"{FIX}:BadLevels", ["breaks the controller protocol", "warp_drive"]),
        (f"{FIX}:FaultParams", ["breaks the controller protocol", "no method reset"]),
        ("math:pi", ["breaks the controller protocol", "not a class"]),
    ],
)
def test_a_controller_that_cannot_be_used_is_exit_2_naming_which_and_why(
    capsys, tmp_path, spec, words
):
    with pytest.raises(ControllerError) as exc:
        find_controller(spec)
    for w in words:
        assert w in str(exc.value)
    rc, _out, err = run_cli(capsys, tmp_path, "--controller", spec)
    assert rc == 2
    assert "offboard: bad configuration" in err and all(w in err for w in words)
    assert not list(tmp_path.iterdir())  # nothing started, no run folder


def test_an_output_level_the_controller_lacks_is_exit_2(capsys, tmp_path):
    rc, _out, err = run_cli(capsys, tmp_path, "--controller", f"{FIX}:RatesOnly")
    assert rc == 2
    assert "does not produce the output level 'motors'" in err and "rates" in err


def test_a_plugins_yaml_is_strict_naming_file_and_key(capsys, tmp_path):
    bad = tmp_path / "fault.yaml"
    bad.write_text("after_steps: 3\nhwo: raise\n")
    rc, _out, err = run_cli(
        capsys, tmp_path / "runs", "--controller", f"{FIX}:FaultAfter", "--controller-config",
        str(bad),
    )  # fmt: skip
    assert rc == 2 and str(bad) in err and "unknown key 'hwo'" in err


def test_list_controllers_shows_the_builtins_with_their_levels(capsys):
    assert main(["--list-controllers"]) == 0
    out = capsys.readouterr().out
    for name in BUILTINS:
        line = next(ln for ln in out.splitlines() if ln.startswith(name + " "))
        assert "motors, thrust_torque, rates, attitude" in line and "built-in" in line


def _fake_distribution(root, name: str, entry: str) -> None:
    """A real installed-distribution layout (dist-info with entry_points.txt) on sys.path."""
    di = root / f"{name}-0.1.dist-info"
    di.mkdir()
    (di / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (di / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\n{entry}\n")


def test_entry_points_are_found_listed_and_a_broken_one_is_listed_with_its_problem(
    tmp_path, monkeypatch
):
    _fake_distribution(tmp_path, "good_plugin", f"fault_after = {FIX}:FaultAfter")
    _fake_distribution(tmp_path, "bad_plugin", f"no_step = {FIX}:NoStep")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert find_controller("fault_after").name == "fault_after"
    with pytest.raises(ControllerError, match="'no_step'.*no method step"):
        find_controller("no_step")
    found = {f.name: f for f in available_controllers()}
    assert found["fault_after"].cls is not None and "good_plugin 0.1" in found["fault_after"].source
    assert found["no_step"].cls is None and "no method step" in found["no_step"].problem


def test_output_problem_checks_the_level_flown_only():
    n = math.nan
    good_rates_only = ControlOutput((20.0, n, n, n), (n, n, n), (0.1, 0.0, 0.0), (n,) * 4,
                                    False, False, {})  # fmt: skip
    assert output_problem(good_rates_only, "rates") is None
    assert "non-finite motors" in output_problem(good_rates_only, "motors")
    assert "non-finite thrust_torque" in output_problem(good_rates_only, "thrust_torque")
    assert "non-finite attitude" in output_problem(good_rates_only, "attitude")
    assert "not a ControlOutput" in output_problem((1.0, 2.0), "motors")


def test_each_airframe_gets_its_shipped_gains_and_a_given_file_wins(tmp_path):
    cfg = load_offboard_config()
    for veh, ctrl, expected in (
        ("crazyflie", "ibs", "controller_airframe/crazyflie_ibs.yaml"),
        ("x500", "ibs_cf", "controller_airframe/x500_ibs_cf.yaml"),
        ("x500", "se3", "controller/se3.yaml"),  # normalised gains: one file
        ("paper_plus", "ibs", "controller/ibs.yaml"),
    ):
        c = replace_nested(cfg, "vehicle_config", f"configs/vehicle/{veh}.yaml")
        c = replace_nested(c, "controller", ctrl)
        assert controller_config_path(c) == shipped_config(expected)
    mine = tmp_path / "mine.yaml"
    c = replace_nested(replace_nested(cfg, "controller_config", str(mine)), "controller", "ibs")
    assert controller_config_path(c) == mine


def test_the_sweep_flies_controllers_without_a_batched_law_on_the_scalar_path():
    from offboard.controllers import load_controller_params
    from quadcore.airframe import VehicleParams
    from quadcore.config import load_config
    from quadcore.scenario import load_scenario
    from tools.batched_loop import batch_plan
    from tools.closed_loop import RunSetup

    veh = load_config("configs/vehicle/px4_quad_x.yaml", VehicleParams)
    sc = load_scenario("configs/scenario/paper_helix.yaml")
    setups = [
        RunSetup(veh, load_controller_params(f"configs/controller/{k}.yaml"), sc)
        for k in ["ibs"] * 8 + ["se3"] * 8 + ["px4_cascade"] * 8
    ]
    plan = dict((path, idx) for path, idx in batch_plan(setups))
    assert plan == {"batched": list(range(8)), "scalar": list(range(8, 24))}
