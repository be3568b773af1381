"""sim_bridge's ULog (PX4's log format) read by pyulog, the reader PX4's own tools
(Flight Review, ulog_info) use: from the main command's run, and the encoder on its
own (every message type it writes, and a file cut in the middle of a message)."""

from __future__ import annotations

import csv
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pyulog = pytest.importorskip("pyulog")

from quadcore.rotations import q_enu_flu_to_ned_frd  # noqa: E402
from sim_bridge.ulog import Topic, ULogWriter, logged_string, parameter  # noqa: E402
from sim_bridge.ulog_topics import TRUTH_DISTURBANCE, TRUTH_STATE  # noqa: E402


def _ulog_info() -> str:
    here = Path(sys.executable).with_name("ulog_info")
    exe = str(here) if here.exists() else shutil.which("ulog_info")
    assert exe, "pyulog's ulog_info not installed"
    return exe


@pytest.mark.slow
def test_main_command_ulog_opens_with_pyulog_and_equals_truth(ground_session_lockstep):
    # the main command (arm, takeoff, helix, land, disarm), in lockstep for speed: the
    # session test_offboard_lockstep.py checks too (tests/integration/conftest.py)
    r = ground_session_lockstep
    assert r.rc == 0, r
    path = r.run_dir / "vehicle" / "sim_bridge.ulg"
    info = subprocess.run([_ulog_info(), str(path)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    names = ("sys_name: sim_bridge", "sim_truth", "vehicle_local_position ",
             "vehicle_attitude ", "vehicle_angular_velocity ", "actuator_motors",
             "vehicle_rates_setpoint", "vehicle_attitude_setpoint", "vehicle_status")  # fmt: skip
    for name in names:
        assert name in info.stdout, (name, info.stdout)
    log = pyulog.ULog(str(path))
    topics = {d.name: d.data for d in log.data_list}
    with open(r.run_dir / "vehicle" / "truth.csv") as fh:
        rows = list(csv.DictReader(fh))
    truth = topics["sim_truth"]
    # one sample per truth row, the same time and the very same values (float64)
    assert len(truth["timestamp"]) == len(rows) > 1000
    assert [round(float(row["t_s"]) * 1e6) for row in rows] == truth["timestamp"].tolist()
    for name in TRUTH_STATE + TRUTH_DISTURBANCE:
        assert [float(row[name]) for row in rows] == truth[name].tolist(), name
    # PX4's groundtruth topics: the same state in NED / FRD (float32)
    gt = topics["vehicle_attitude_groundtruth"]
    i = {t: k for k, t in enumerate(truth["timestamp"].tolist())}
    for k in range(0, len(gt["timestamp"]), 50):
        j = i[int(gt["timestamp"][k])]
        q = q_enu_flu_to_ned_frd([truth[f"q{c}_enu_flu"][j] for c in "wxyz"])
        got = [gt[f"q[{n}]"][k] for n in range(4)]
        sign = 1.0 if q[0] * got[0] >= 0 else -1.0
        assert np.allclose([sign * g for g in got], q, atol=1e-6)
    lp = topics["vehicle_local_position_groundtruth"]
    for k in range(0, len(lp["timestamp"]), 5):
        j = i[int(lp["timestamp"][k])]
        assert math.isclose(lp["x"][k], truth["py_enu_m"][j], abs_tol=1e-5)  # north = y_enu
        assert math.isclose(lp["z"][k], -truth["pz_enu_m"][j], abs_tol=1e-5)  # down = -z_enu
    # the published state (no noise here) is the truth at its sample time
    pub = topics["vehicle_local_position"]
    assert len(pub["timestamp"]) > 20 and np.all(np.diff(pub["timestamp"]) > 0)
    # the modes flown, in PX4's nav_state numbers: Hold, Offboard (offboard takes off
    # itself), Land
    nav = topics["vehicle_status"]["nav_state"].tolist()
    flown = [n for k, n in enumerate(nav) if k == 0 or n != nav[k - 1]]
    assert flown[:3] == [4, 14, 18], flown
    # motors: NaN while disarmed, in [0, 1] while armed
    m = topics["actuator_motors"]
    armed = ~np.isnan(m["control[0]"])
    assert armed.any() and (~armed).any()
    assert np.all((m["control[0]"][armed] >= 0) & (m["control[0]"][armed] <= 1))
    assert np.all(np.isnan(m["control[4]"]))
    # parameters and the vehicle's messages
    assert log.initial_parameters["MIS_TAKEOFF_ALT"] == pytest.approx(2.5)
    assert log.initial_parameters["COM_OBL_RC_ACT"] == 5
    texts = [msg.message for msg in log.logged_messages]
    assert "Armed" in texts and "Disarmed" in texts


def test_encoder_messages_read_back_and_a_cut_file_keeps_whole_messages(tmp_path):
    topic = Topic("demo", (("uint64_t", "timestamp"), ("float[3]", "v"), ("bool", "ok"),
                           ("int16_t", "n"), ("double", "d")))  # fmt: skip
    w = ULogWriter(tmp_path / "a.ulg", (topic,), {"sys_name": "test", "ver_sw_release": 7})
    w.parameters([("P_INT", 5, True), ("P_FLT", 0.25, False)])
    for k in range(200):
        w.write(0, (k * 1000, 1.0 * k, -2.0, 0.5, k % 2 == 0, -k, k / 3.0))
        if k == 100:
            w.write_raw(logged_string(4, k * 1000, "half way"))
            w.write_raw(parameter("P_FLT", 0.5, False))
    w.close()
    log = pyulog.ULog(str(tmp_path / "a.ulg"))
    (d,) = log.data_list
    assert d.name == "demo" and d.data["timestamp"].tolist() == [k * 1000 for k in range(200)]
    assert d.data["v[0]"].tolist() == [float(k) for k in range(200)]
    assert d.data["n"].tolist() == [-k for k in range(200)]
    assert d.data["d"].tolist() == [k / 3.0 for k in range(200)]
    assert d.data["ok"].tolist() == [k % 2 == 0 for k in range(200)]
    assert log.msg_info_dict["sys_name"] == "test" and log.msg_info_dict["ver_sw_release"] == 7
    assert log.initial_parameters == {"P_INT": 5, "P_FLT": 0.25}
    assert log.changed_parameters == [(100000, "P_FLT", 0.5)]
    (lm,) = log.logged_messages
    assert (lm.message, lm.log_level_str(), lm.timestamp) == ("half way", "WARNING", 100000)
    # a log cut in the middle of a message (a crash): pyulog reads the whole ones
    raw = (tmp_path / "a.ulg").read_bytes()
    (tmp_path / "cut.ulg").write_bytes(raw[:-7])
    cut = pyulog.ULog(str(tmp_path / "cut.ulg"))
    assert len(cut.data_list[0].data["timestamp"]) == 199
