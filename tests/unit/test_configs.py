"""Every config file loads strictly; malformed ones fail naming file and key."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from quadcore.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parents[2]
SCHEMAS = {
    "vehicle": "quadcore.airframe:VehicleParams",
    "controller": None,  # the schema of the controller its 'kind' names
    "controller_airframe": None,  # the same, per airframe
    "scenario": "quadcore.scenario:ScenarioSpec",
    "sim_bridge": "sim_bridge.config:SimBridgeConfig",
    "offboard": "offboard.config:OffboardConfig",
    "sweep": "tools.sweep_spec:SweepSpec",
}
FILES = sorted((ROOT / "configs").glob("*/*.yaml"))


def schema_for(path: Path):
    folder = path.parent.name
    if folder in ("controller", "controller_airframe"):
        from offboard.controllers import find_controller
        from quadcore.config import load_yaml

        return find_controller(load_yaml(path)["kind"]).Params
    mod, name = SCHEMAS[folder].split(":")
    return getattr(importlib.import_module(mod), name)


def test_every_config_folder_has_a_schema():
    folders = {p.parent.name for p in FILES}
    assert folders <= set(SCHEMAS), f"config folders without a schema: {folders - set(SCHEMAS)}"
    assert {"vehicle", "controller", "scenario"} <= folders


@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_config_file_loads(path):
    cfg = load_config(path, schema_for(path))
    assert cfg is not None


def write(tmp_path, text):
    p = tmp_path / "cfg.yaml"
    p.write_text(text)
    return p


VEHICLE = (ROOT / "configs/vehicle/paper_plus.yaml").read_text()


@pytest.mark.parametrize(
    "edit, key, reason",
    [
        (lambda t: t + "\nmass_kgs: 2.0\n", "mass_kgs", "unknown key"),
        (lambda t: t.replace("mass_kg: 2.25", ""), "mass_kg", "missing key"),
        (lambda t: t.replace("mass_kg: 2.25", "mass_kg: heavy"), "mass_kg", "must be a number"),
        (lambda t: t.replace("mass_kg: 2.25", "mass_kg: true"), "mass_kg", "must be a number"),
        (lambda t: t.replace("mass_kg: 2.25", "mass_kg: -1.0"), "mass_kg", "must be > 0"),
        (lambda t: t.replace("mass_kg: 2.25", "mass_kg: .nan"), "mass_kg", "finite"),
        (lambda t: t.replace("layout: plus", "layout: hexa"), "layout", "must be one of"),
        (lambda t: t.replace("x: 0.0413", "x: 0.0"), "inertia_kg_m2.x", "must be > 0"),
        (
            lambda t: t.replace("{x: 0.0413, y: 0.0422, z: 0.0759}", "{x: 0.0413, y: 0.0422}"),
            "inertia_kg_m2.z",
            "missing key",
        ),
    ],
)
def test_bad_vehicle_config_names_file_and_key(tmp_path, edit, key, reason):
    from quadcore.airframe import VehicleParams

    p = write(tmp_path, edit(VEHICLE))
    with pytest.raises(ConfigError) as exc:
        load_config(p, VehicleParams)
    msg = str(exc.value)
    assert str(p) in msg and key in msg and reason in msg


def test_impossible_values_are_rejected(tmp_path):
    from offboard.controllers.common import ControllerParams
    from quadcore.airframe import VehicleParams
    from quadcore.scenario import ScenarioSpec

    p = write(
        tmp_path, VEHICLE.replace("rotor_speed_max_rad_s: 900.0", "rotor_speed_max_rad_s: 300.0")
    )
    with pytest.raises(ConfigError, match="cannot lift"):
        load_config(p, VehicleParams)
    ctrl = (ROOT / "configs/controller/ibs.yaml").read_text()
    p = write(tmp_path, ctrl.replace("thrust_min_N: 2.2", "thrust_min_N: 99.0"))
    with pytest.raises(ConfigError, match="limits: thrust_min_N must be below thrust_max_N"):
        load_config(p, ControllerParams)
    sc = (ROOT / "configs/scenario/paper_helix.yaml").read_text()
    p = write(tmp_path, sc.replace("control_rate_hz: 250.0", "control_rate_hz: 0"))
    with pytest.raises(ConfigError, match="control_rate_hz' must be >= 1"):
        load_config(p, ScenarioSpec)
    p = write(tmp_path, sc.replace("kind: helix", "kind: hover"))
    with pytest.raises(ConfigError, match="'hover' section is missing"):
        load_config(p, ScenarioSpec)


def test_malformed_yaml_and_missing_file(tmp_path):
    from quadcore.airframe import VehicleParams

    p = write(tmp_path, "mass_kg: [1, 2\n")
    with pytest.raises(ConfigError, match="malformed YAML"):
        load_config(p, VehicleParams)
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.yaml", VehicleParams)
    p = write(tmp_path, "- just\n- a list\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_config(p, VehicleParams)


def test_the_fast_yaml_parser_reads_every_shipped_file_as_the_python_one():
    """quadcore.config parses with libyaml where PyYAML has it (start-up time); every
    shipped file (configs/, examples/) must come out the same as with the pure-Python
    safe loader, value and type (True is not 1, 1.0 is not 1)."""
    import yaml

    from quadcore.config import SAFE_LOADER, load_yaml

    def typed(v):  # noqa: ANN001, ANN202
        if isinstance(v, dict):
            return {k: typed(x) for k, x in v.items()}
        if isinstance(v, list):
            return [typed(x) for x in v]
        return (type(v).__name__, v)

    paths = sorted(ROOT.glob("configs/**/*.yaml")) + sorted(ROOT.glob("examples/**/*.yaml"))
    assert len(paths) > 20
    for path in paths:
        reference = yaml.load(path.read_text(), Loader=yaml.SafeLoader)
        assert typed(load_yaml(path)) == typed(reference), path
    if yaml.__with_libyaml__:
        assert SAFE_LOADER is yaml.CSafeLoader
