"""How config paths resolve (quadcore.config.resolve_path) and what the wheel ships.

A path the user gives is theirs, relative to their working directory; a
``configs/...`` path that does not exist there names the shipped config, which
in a source checkout is the checkout's configs/ and in an installed wheel the
package data ``quadcore.configs``. (.ci/run installs the built wheel in a fresh
venv and flies from a temporary folder: the installed half of the rule.)
"""

from __future__ import annotations

import tomllib

import pytest

from offboard.config import controller_config_path, load_offboard_config
from quadcore.config import ConfigError, load_yaml, resolve_path, shipped_configs_dir
from sim_bridge.cli import build_parser
from sim_bridge.cli import load as load_sim_bridge
from tests.helpers import REPO

SHIPPED_VEHICLE = "configs/vehicle/px4_quad_x.yaml"


def test_checkout_reads_its_own_configs():
    assert shipped_configs_dir() == REPO / "configs"


def test_a_shipped_name_resolves_to_the_shipped_file_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # nothing called configs/ here
    p = resolve_path(SHIPPED_VEHICLE)
    assert p == shipped_configs_dir() / "vehicle/px4_quad_x.yaml" and p.is_file()


def test_a_user_file_relative_to_the_cwd_wins_over_the_shipped_one(tmp_path, monkeypatch):
    mine = tmp_path / SHIPPED_VEHICLE
    mine.parent.mkdir(parents=True)
    mine.write_text("mass_kg: 1.0\n")
    monkeypatch.chdir(tmp_path)
    assert resolve_path(SHIPPED_VEHICLE) == mine  # the user's edited copy, as a path says
    assert resolve_path(mine) == mine  # absolute: as given


def test_a_user_path_outside_configs_stays_the_users_and_fails_naming_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = resolve_path("my_scenario.yaml")
    assert p == tmp_path / "my_scenario.yaml"  # absolute, though it does not exist
    with pytest.raises(ConfigError, match="my_scenario.yaml: cannot read"):
        load_yaml(p)
    # a configs/ name that is not shipped either names the file it tried
    with pytest.raises(ConfigError, match=r"vehicle/nope\.yaml: cannot read"):
        load_yaml(resolve_path("configs/vehicle/nope.yaml"))


def test_every_default_resolves_to_a_shipped_file_from_a_foreign_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shipped = shipped_configs_dir()
    cfg = load_offboard_config()
    for p in (
        resolve_path(cfg.vehicle_config),
        resolve_path(cfg.scenario_config),
        controller_config_path(cfg),
    ):
        assert p.is_file() and p.is_relative_to(shipped), p
    sim = load_sim_bridge(build_parser().parse_args([]))
    for p in (resolve_path(sim.vehicle_config), resolve_path(sim.scenario_config)):
        assert p.is_file() and p.is_relative_to(shipped), p


def test_the_wheel_lists_every_package_and_ships_every_config():
    """pyproject.toml names the packages by hand (configs/ is mapped to
    quadcore.configs): a package missing from the list would be missing from the
    wheel, and a YAML file outside the package-data glob would not ship."""
    tool = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {
        ".".join(init.parent.relative_to(REPO).parts)
        for top in ("offboard", "quadcore", "sim_bridge")
        for init in (REPO / top).rglob("__init__.py")
    }
    configs = REPO / "configs"
    data = {
        "quadcore.configs." + ".".join(d.relative_to(configs).parts)
        for d in configs.rglob("*")
        if d.is_dir() and list(d.glob("*.yaml"))
    }
    assert set(tool["packages"]) == found | {"quadcore.configs"} | data
    assert tool["package-dir"] == {"quadcore.configs": "configs"}
    (glob,) = tool["package-data"]["quadcore.configs"]
    assert set(configs.glob(glob)) == set(configs.rglob("*.yaml")) != set()
