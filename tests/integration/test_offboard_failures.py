"""Failures: each a clear message, a defined exit code and complete logs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from tests.helpers import REPO, free_udp_port
from tests.integration.offboard_faults_common import Flight
from tests.integration.offboard_run import (
    Result,
    offboard_cmd,
    run_offboard,
    short_scenario,
    wait_for_phase,
)

pytestmark = pytest.mark.slow  # real processes over UDP: seconds per test

os.environ["MAVLINK20"] = "1"


def assert_complete_logs(r: Result, exit_code: int) -> None:
    for f in ("ticks.csv", "events.log", "config.yaml", "summary.json", "offboard.tlog"):
        assert (r.run_dir / f).exists(), f
    assert r.summary["exit_code"] == exit_code


def test_no_vehicle_is_exit_3_naming_the_port(tmp_path):
    port = free_udp_port()
    r = run_offboard(
        "--vehicle", "external", "--heartbeat-timeout-s", "1.5", port=port,
        log_dir=tmp_path / "runs",
    )  # fmt: skip
    assert r.rc == 3, r
    # it gave up after the timeout, on its own clock (the event stamps: the process's
    # start-up, seconds on a loaded machine, is not part of the wait)
    stamps = [float(line.split()[0]) for line in r.events.splitlines() if line.strip()]
    assert 1.5 <= stamps[-1] - stamps[0] < 5.0, r.events
    assert f"127.0.0.1:{port}" in r.stderr and f"sim_bridge --udp {port}" in r.stderr
    assert_complete_logs(r, 3)


# Bad configuration and command lines, each rejected before anything starts
# (no run folder, no bundled vehicle) with exit 2 and a message naming the file
# (or <command line>), the key and the reason. Edits of default.yaml:
# (name, text edit (old, new) or extra text appended, vehicle YAML edit, expected words)
DEFAULT = (REPO / "configs/offboard/default.yaml").read_text()
VEHICLE = (REPO / "configs/vehicle/px4_quad_x.yaml").read_text()
CONFIG_CASES = {
    "malformed_yaml": (("link:\n", "link: [unclosed\n"), None, ["malformed YAML"]),
    "wrong_type_number": (("rate_hz: null", "rate_hz: fast"), None,
                          ["scheduler.rate_hz", "must be a number"]),
    "wrong_type_bool": (("lockstep: false", "lockstep: 3"), None,
                        ["'lockstep'", "must be true or false"]),
    "unknown_key": (("  settle_time_s:", "  bogus_key: 1\n  settle_time_s:"), None,
                    ["unknown key 'session.bogus_key'"]),
    "rate_zero": (("rate_hz: null", "rate_hz: 0"), None, ["scheduler.rate_hz", ">= 1.0"]),
    "negative_latency": (("  latency_s: 0.0", "  latency_s: -0.01"), None,
                         ["bundled.latency_s", ">= 0.0"]),
    "negative_stale_bound": (("stale_state_s: 0.02", "stale_state_s: -0.02"), None,
                             ["scheduler.stale_state_s", "> 0.0"]),
    "bad_port": (("port: 14540", "port: 70000"), None, ["link.port", "<= 65535"]),
    "stale_above_link_timeout": (("stale_state_s: 0.02", "stale_state_s: 2.0"), None,
                                 ["scheduler.stale_state_s", "session.link_timeout_s"]),
    "same_ids_as_vehicle": ([("  sysid: 245", "  sysid: 1"), ("  compid: 191", "  compid: 1")],
                            None, ["link.sysid", "target"]),
    "stale_abort_below_stale_bound": (("stale_abort_s: 0.5", "stale_abort_s: 0.01"), None,
                                      ["session.stale_abort_s", "scheduler.stale_state_s"]),
    "not_a_mapping": (None, None, ["expected a mapping"]),
    "rotor_limits_inverted": (None, ("rotor_speed_min_rad_s: 0.0", "rotor_speed_min_rad_s: 950.0"),
                              ["rotor_speed_min_rad_s must be below rotor_speed_max_rad_s"]),
    "negative_mass": (None, ("mass_kg: 2.25", "mass_kg: -2.25"), ["mass_kg"]),
}  # fmt: skip
CLI_CASES = {
    "rate_not_a_number": (["--rate-hz", "fast"], ["--rate-hz", "not a number"]),
    "rate_zero": (["--rate-hz", "0"], ["--rate-hz", "must be in [1, 2000]"]),
    "port_zero": (["--udp", "0"], ["--udp", "must be in [1, 65535]"]),
    "port_too_big": (["--udp", "70000"], ["--udp", "must be in [1, 65535]"]),
    "negative_latency": (["--latency-ms", "-5"], ["<command line>", "bundled.latency_s"]),
    "loss_above_one": (["--loss", "2"], ["<command line>", "bundled.loss_prob", "<= 1.0"]),
    "negative_comp_latency": (["--compensation-latency-ms", "-1"], ["compensation.latency_s"]),
    "zero_heartbeat_timeout": (["--heartbeat-timeout-s", "0"], ["session.heartbeat_timeout_s"]),
    "bad_choice": (["--output", "warp"], ["invalid choice: 'warp'"]),
    "unknown_controller": (["--controller", "pid"], ["unknown controller 'pid'",
                                                     "ibs, ibs_cf, se3, px4_cascade"]),
    "unknown_option": (["--bogus"], ["unrecognized arguments: --bogus"]),
    "missing_config": (["--config", "/nonexistent/offboard.yaml"],
                       ["/nonexistent/offboard.yaml", "cannot read"]),
}  # fmt: skip


# Every case through offboard's entry point (offboard.cli.main: the function
# `python -m offboard` exits with) in ONE interpreter, each with its own stderr and
# exit code: an interpreter per case cost ~1 s of CPU each for the imports (about
# 50 s of wall clock for the 25 cases on a loaded 2-core machine), and what is
# checked (code, message, no run folder) is the same. The process path itself
# (sys.exit of that code, no run folder) is checked by the key-file tests of
# test_offboard_signing.py and by test_no_vehicle_is_exit_3_naming_the_port.
_DRIVER = """
import contextlib, io, json, sys
from offboard.cli import main
out = {}
for key, argv in json.loads(sys.stdin.read()).items():
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as e:  # argparse
            rc = e.code
    out[key] = (rc, err.getvalue())
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def rejected(tmp_path_factory):
    """Run every bad case through offboard's entry point (each only parses and
    exits): name -> (returncode, stderr, log_dir)."""
    tmp = tmp_path_factory.mktemp("bad_config")
    argvs = {}
    for name, (edit, vedit, _words) in CONFIG_CASES.items():
        text = DEFAULT
        if name == "not_a_mapping":
            text = "- 1\n- 2\n"
        elif edit is not None:
            for old, new in edit if isinstance(edit, list) else [edit]:
                assert old in text, old
                text = text.replace(old, new, 1)
        if vedit is not None:
            vfile = tmp / f"{name}_vehicle.yaml"
            vfile.write_text(VEHICLE.replace(vedit[0], vedit[1]))
            text = text.replace("configs/vehicle/px4_quad_x.yaml", str(vfile))
        cfg = tmp / f"{name}.yaml"
        cfg.write_text(text)
        # (external, short heartbeat wait: a case that wrongly passes fails fast, rc 3)
        argvs[f"config:{name}"] = ["--config", str(cfg), "--vehicle", "external",
                                   "--heartbeat-timeout-s", "0.5"]  # fmt: skip
    for name, (argv, _words) in CLI_CASES.items():
        argvs[f"cli:{name}"] = argv
    log_dirs = {key: tmp / key.replace(":", "_") for key in argvs}
    # offboard_cmd's arguments after "-m offboard": the port and the log folder
    cases = {key: offboard_cmd(*argv, log_dir=log_dirs[key])[3:] for key, argv in argvs.items()}
    p = subprocess.run(
        [sys.executable, "-c", _DRIVER], cwd=REPO, input=json.dumps(cases),
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.splitlines()[-1])  # the last line: a wrongly passing case prints
    return {key: (rc, err, log_dirs[key]) for key, (rc, err) in res.items()}


@pytest.mark.parametrize("name", list(CONFIG_CASES))
def test_bad_config_file_is_exit_2_naming_file_key_and_reason(rejected, name):
    rc, err, log_dir = rejected[f"config:{name}"]
    assert rc == 2, err
    for w in CONFIG_CASES[name][2]:
        assert w in err, (w, err)
    file_named = f"{name}_vehicle.yaml" if CONFIG_CASES[name][1] else f"{name}.yaml"
    assert file_named in err, err
    assert not log_dir.exists()  # nothing started: no run folder, no vehicle


@pytest.mark.parametrize("name", list(CLI_CASES))
def test_bad_cli_value_is_exit_2(rejected, name):
    rc, err, log_dir = rejected[f"cli:{name}"]
    assert rc == 2, err
    for w in CLI_CASES[name][1]:
        assert w in err, (w, err)
    assert not log_dir.exists()


def _external_flight(tmp_path, action):
    """offboard --vehicle external against a real-time sim_bridge airborne in
    OFFBOARD; ``action(vehicle)`` is done once the flight runs."""
    f = Flight(tmp_path, short_scenario(tmp_path, 20.0))
    try:
        wait_for_phase(f.log_dir, "fly", timeout=20)
        time.sleep(0.5)
        action(f.vehicle)
        return f.wait(20)
    finally:
        f.close()


# the vehicle killed mid-flight (exit 6, its message, complete logs):
# test_offboard_logs.py::test_logs_complete_up_to_the_stop[error]


def test_vehicle_failsafe_mode_change_is_exit_5(tmp_path):
    def force_hold(sim) -> None:
        # A GCS (or the vehicle's own failsafe) switches to Hold: offboard must notice.
        gcs = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{sim.bind_port}", source_system=255, source_component=190
        )
        gcs.mav.command_long_send(1, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0)  # AUTO.LOITER (Hold)
        gcs.close()

    r = _external_flight(tmp_path, force_hold)
    assert r.rc == 5, r
    assert "left OFFBOARD on its own (now AUTO.HOLD" in r.stderr
    assert_complete_logs(r, 5)
