"""IBS, IBS-CF, SE(3), the PX4 cascade (or any controllers) on one scenario: a table.

    python -m tools.compare_controllers                       # in process, paper scenario
    python -m tools.compare_controllers --mavlink             # and over lockstep MAVLink
    python -m tools.compare_controllers --controllers ibs_cf,se3 --vehicle configs/vehicle/x500.yaml

In process, each controller flies tools/closed_loop.py through the controller protocol
and is scored with tools/study_metrics.metrics (the study's figures of merit). With
``--mavlink`` each also flies ``offboard --lockstep --start hover --start-mode offboard``
against the bundled vehicle, and its summary.json gives the MAVLink columns. Writes
compare.md and compare.json (with the date and the command) under --out.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from offboard.config import airframe_controller_config
from offboard.controllers import find_controller, load_params
from quadcore.airframe import VehicleParams
from quadcore.config import load_config, resolve_path
from quadcore.scenario import load_scenario
from tools.closed_loop import run_closed_loop
from tools.study_metrics import metrics

REPO = Path(__file__).resolve().parent.parent
DEFAULT_CONTROLLERS = ("ibs", "ibs_cf", "se3", "px4_cascade")


def controller_params(name: str, vehicle_path: str):
    """The params offboard would fly ``name`` with on this airframe."""
    return load_params(find_controller(name), airframe_controller_config(vehicle_path, name))


def in_process(name: str, vehicle_path: str, scenario_path: str) -> dict:
    vehicle = load_config(resolve_path(vehicle_path), VehicleParams)
    scenario = load_scenario(str(resolve_path(scenario_path)))
    log = run_closed_loop(vehicle, controller_params(name, vehicle_path), scenario)
    m = metrics(log, scenario)
    e3 = np.linalg.norm(log.pos_enu - log.ref_pos_enu, axis=1)
    m["max_err_m"] = float(e3.max())
    m["U1_rms_N"] = float(np.sqrt(np.mean(log.U_cmd[:, 0] ** 2)))
    m["peak_U2_Nm"] = float(np.abs(log.U_cmd[:, 1]).max())
    m["peak_U3_Nm"] = float(np.abs(log.U_cmd[:, 2]).max())
    return m


def over_mavlink(name: str, vehicle_path: str, scenario_path: str, port: int) -> dict:
    """One lockstep flight of ``offboard``; its summary.json."""
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-m", "offboard", "--controller", name, "--lockstep",
               "--udp", str(port), "--vehicle-config", vehicle_path, "--scenario",
               scenario_path, "--start", "hover", "--start-mode", "offboard", "--end", "hold",
               "--no-figures", "--log-dir", d]  # fmt: skip
        p = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=900)
        runs = list(Path(d).glob("*/summary.json"))
        if not runs:
            return {"exit_code": p.returncode, "error": p.stderr[-500:]}
        return json.loads(runs[0].read_text())


def free_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _f(v: float | None, fmt: str = ".4f") -> str:
    """A number for the table; n/a where the study metrics give none (a diverged run,
    a run shorter than the start-up window)."""
    return "n/a" if v is None else format(v, fmt)


def table(rows: dict[str, dict], mav: dict[str, dict] | None) -> str:
    head = ("| controller | RMSE 3D [m] | max error [m] | max error after 2 s [m] | U1 rms [N] "
            "| effort int(U2^2+U3^2) [N^2 m^2 s] | peak abs U2 / U3 [N m] |")  # fmt: skip
    sep = "|---|---|---|---|---|---|---|"
    if mav is not None:
        head += " MAVLink lockstep RMSE / max [m] | exit |"
        sep += "---|---|"
    lines = [head, sep]
    for name, m in rows.items():
        line = (
            f"| {name} | {_f(m['rmse_3d_m'])} | {_f(m['max_err_m'])} | "
            f"{_f(m['max_err_after_startup_m'])} | {_f(m['U1_rms_N'], '.2f')} | "
            f"{_f(m['effort_cmd_U2U3_N2m2s'], '.3f')} | {_f(m['peak_U2_Nm'], '.3f')} / "
            f"{_f(m['peak_U3_Nm'], '.3f')} |"
        )
        if mav is not None:
            s = mav[name]
            rm, mx = s.get("tracking_rmse_m", math.nan), s.get("tracking_max_error_m", math.nan)
            line += f" {rm:.4f} / {mx:.4f} | {s.get('exit_name', s.get('exit_code'))} |"
        lines.append(line)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.compare_controllers", description=__doc__)
    ap.add_argument("--controllers", default=",".join(DEFAULT_CONTROLLERS))
    ap.add_argument("--vehicle", default="configs/vehicle/px4_quad_x.yaml")
    ap.add_argument("--scenario", default="configs/scenario/paper_helix.yaml")
    ap.add_argument("--mavlink", action="store_true", help="also fly each over lockstep MAVLink")
    ap.add_argument("--out", default="runs/compare")
    args = ap.parse_args(argv)
    names = [n for n in args.controllers.split(",") if n]
    rows = {n: in_process(n, args.vehicle, args.scenario) for n in names}
    mav = None
    if args.mavlink:
        mav = {n: over_mavlink(n, args.vehicle, args.scenario, free_port()) for n in names}
    stamp = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    cmd = "python -m tools.compare_controllers " + " ".join(argv or sys.argv[1:])
    md = (f"Controllers on {args.scenario} with {args.vehicle}, in process (tools/closed_loop.py)"
          f"{' and over lockstep MAVLink' if mav else ''}; {stamp}, `{cmd.strip()}` "
          "(deterministic: one run each, no spread).\n\n" + table(rows, mav))  # fmt: skip
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare.md").write_text(md)
    data = {"date": stamp, "command": cmd.strip(), "in_process": rows, "mavlink": mav}
    (out / "compare.json").write_text(json.dumps(data, indent=2, default=str))
    print(md, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
