"""The simulator backends refuse bad settings before anything starts: exit 2, the
file, key and reason on stderr, no banner, no log directory."""

from __future__ import annotations

import socket
import subprocess
import sys

import pytest
import yaml

from tests.helpers import REPO, free_tcp_port

DEFAULT = REPO / "configs/sim_bridge/default.yaml"


def _variant(tmp_path, name: str, key: str, value) -> str:  # noqa: ANN001
    data = yaml.safe_load(DEFAULT.read_text())
    *heads, last = key.split(".")
    d = data
    for h in heads:
        d = d[h]
    d[last] = value
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(data))
    return str(p)


@pytest.mark.slow  # six processes with their imports: ~5-10 s on 2 shared cores
def test_backend_settings_are_checked_before_start(tmp_path):
    busy = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    px4 = ["--backend", "px4-sitl", "--px4-port", str(free_tcp_port())]
    cases = {  # name: (args, strings stderr must contain)
        "unknown backend": (
            ["--backend", "gazebo"],
            ["backend", "must be one of mavlink, px4-sitl"],
        ),
        "sensor rate": (
            [*px4, "--config", _variant(tmp_path, "r", "px4_sitl.sensor_rate_hz", 300.0)],
            ["px4_sitl.sensor_rate_hz", "must divide key 'physics_rate_hz' (1000 Hz)"],
        ),
        "port in use": (
            ["--backend", "px4-sitl", "--px4-port", str(busy.getsockname()[1])],
            ["Address already in use"],
        ),
        "pwm inverted": (
            [
                "--backend",
                "ardupilot-json",
                "--config",
                _variant(tmp_path, "p", "ardupilot_json.pwm_min_us", 2500.0),
            ],
            ["p.yaml", "ardupilot_json", "pwm_min_us must be below pwm_max_us"],
        ),  # fmt: skip
        "bias not a vector": (
            [*px4, "--config", _variant(tmp_path, "b", "noise.gyro_bias_frd_rad_s", [0.0, 0.1])],
            ["noise.gyro_bias_frd_rad_s", "must have 3 entries"],
        ),
        "wmm out of its years": (
            [*px4, "--config", _variant(tmp_path, "w", "px4_sitl.wmm_decimal_year", 2031.0)],
            ["px4_sitl.wmm_decimal_year", "must be <= 2030"],
        ),
    }
    procs = {}
    try:
        for name, (args, _want) in cases.items():
            logdir = tmp_path / f"log_{len(procs)}"
            cmd = [sys.executable, "-m", "sim_bridge.cli", "--log", str(logdir), *args]
            procs[name] = (subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True), logdir)  # fmt: skip
        for name, (p, logdir) in procs.items():
            try:
                out, err = p.communicate(timeout=30)
            except subprocess.TimeoutExpired:
                for q, _ in procs.values():
                    q.kill()
                raise AssertionError(f"{name}: the backend started") from None
            assert p.returncode == 2, (name, p.returncode, err)
            assert out == "" and not logdir.exists() and "Traceback" not in err, (name, err)
            for want in cases[name][1]:
                assert want in err, (name, want, err)
    finally:
        busy.close()
