"""Bad configuration never starts the vehicle: malformed YAML, wrong types, unknown
keys and impossible values in sim_bridge's own config, the vehicle and scenario
configs it loads, and the command line are rejected before anything starts (no
banner, no log directory, no socket), with the file, the key and the reason on
stderr and exit code 2. The processes run in parallel (each is ~0.5 s of imports)."""

from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from tests.helpers import REPO

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

DEFAULT = REPO / "configs/sim_bridge/default.yaml"
VEHICLE = REPO / "configs/vehicle/px4_quad_x.yaml"
SCENARIO = REPO / "configs/scenario/hover.yaml"


def _variant(tmp_path, name: str, base, edit) -> str:  # noqa: ANN001
    data = yaml.safe_load(base.read_text())
    edit(data)
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


def _set(path: str, value):  # noqa: ANN001, ANN202
    def edit(d: dict) -> None:
        *heads, last = path.split(".")
        for h in heads:
            d = d[h]
        d[last] = value

    return edit


def test_bad_configs_and_options_are_rejected_before_start(tmp_path):
    bad_yaml = tmp_path / "malformed.yaml"
    bad_yaml.write_text("link: {bind_port: 14580\nfc: [unclosed\n")
    cases = {  # name: (args, strings stderr must contain)
        "malformed yaml": (["--config", str(bad_yaml)], [str(bad_yaml)]),
        "wrong type": (
            ["--config", _variant(tmp_path, "t", DEFAULT, _set("fc.land_speed_m_s", "fast"))],
            ["t.yaml", "fc.land_speed_m_s", "must be a number"],
        ),
        "unknown key": (
            ["--config", _variant(tmp_path, "u", DEFAULT, _set("fc.turbo", True))],
            ["unknown key 'fc.turbo'"],
        ),
        "rate 0": (
            ["--config", _variant(tmp_path, "r", DEFAULT, _set("telemetry.odometry_hz", -1))],
            ["telemetry.odometry_hz", "must be >= 0"],
        ),
        "physics rate 0": (
            ["--scenario", _variant(tmp_path, "s", SCENARIO, _set("physics_rate_hz", 0))],
            ["s.yaml", "physics_rate_hz", "must be >= 100"],
        ),
        "negative mass": (
            ["--vehicle", _variant(tmp_path, "m", VEHICLE, _set("mass_kg", -2.25))],
            ["m.yaml", "mass_kg", "must be > 0"],
        ),
        "thrust limits inverted": (
            ["--vehicle", _variant(tmp_path, "w", VEHICLE, _set("rotor_speed_min_rad_s", 950))],
            ["w.yaml", "rotor_speed_min_rad_s must be below rotor_speed_max_rad_s"],
        ),
        "port out of range": (["--udp", "70000"], ["link.api_port", "must be <= 65535"]),
        "latency negative": (["--latency-s", "-0.1"], ["latency_s", "must be >= 0"]),
        "bad outage": (["--uplink-outage", "1:0"], ["outages[0].duration_s", "must be > 0"]),
        "not a number": (["--loss-prob", "lots"], ["--loss-prob", "invalid float value"]),
        "missing file": (["--config", str(tmp_path / "nope.yaml")], ["nope.yaml"]),
    }
    procs = {}
    for name, (args, _want) in cases.items():
        logdir = tmp_path / f"log_{len(procs)}"
        cmd = [sys.executable, "-m", "sim_bridge.cli", "--bind-port", "0", "--gcs-port", "0",
               "--log", str(logdir), *args]  # fmt: skip
        procs[name] = (subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE,
                       stderr=subprocess.PIPE, text=True), logdir)  # fmt: skip
    for name, (p, logdir) in procs.items():
        try:
            out, err = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            for q, _ in procs.values():
                q.kill()
            raise AssertionError(f"{name}: the vehicle started") from None
        assert p.returncode == 2, (name, p.returncode, err)
        assert out == "", (name, out)  # no banner: nothing started
        assert not logdir.exists(), name
        assert "Traceback" not in err, (name, err)
        for want in cases[name][1]:
            assert want in err, (name, want, err)
