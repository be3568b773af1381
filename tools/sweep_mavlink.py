"""Replay one sweep run over MAVLink, in lockstep (``tools.sweep SPEC --replay N --mavlink``).

Writes the run's resolved configs to OUT/replay/run-NNNNNN/ (the true
vehicle, the controller's nominal vehicle, the scenario with its scaled and
shifted disturbances, the controller, a sim_bridge config and an offboard
config), starts ``sim_bridge`` on a free loopback port with the *true*
vehicle, airborne at the start, in lockstep at the run's control rate, and
flies the run with ``offboard --vehicle external --lockstep`` built on the
*nominal* vehicle, motors level. Then it prints offboard's summary beside the
in-process run's metrics.

What the MAVLink loop carries of a run: the true and nominal vehicles (mass,
inertia, K_m), the disturbances, the duration, the controller and its rate,
and the sensor noise levels (sim_bridge's own noise, on the published state:
the same standard deviations, other draws). What it does not: the in-process
latency and jitter (in lockstep the vehicle waits for each answer; the
loop's own delays are what the lockstep path measures) and the initial-state
error (sim_bridge starts at the scenario's start). They are listed when the
run has them.

``persona="ardupilot"`` (``--persona ardupilot``) replays the run against
sim_bridge's ArduCopter persona, started airborne in GUIDED, with the state
built from LOCAL_POSITION_NED + ATTITUDE_QUATERNION. ArduCopter's GUIDED takes
attitude or body-rate targets only (SET_ATTITUDE_TARGET), so the replay flies
the *rates* level: the controller's thrust and body rates, the vehicle's rate
loop turning them into moments. That is a different loop from the in-process
run's motor level, so the two RMSEs are compared as such (listed as not carried).
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import yaml

from offboard.controllers import controller_class_for
from quadcore.config import load_yaml, resolve_path, to_dict
from tools.closed_loop import RunSetup
from tools.sweep import replay
from tools.sweep_spec import Sweep, build_run

SIM_DEFAULT = "configs/sim_bridge/default.yaml"
OFFBOARD_DEFAULT = "configs/offboard/default.yaml"


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dump(path: Path, data: object) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def not_carried(setup, row: dict) -> list[str]:
    """The knobs of the run that the MAVLink replay does not reproduce."""
    out = []
    imp = setup.impairments
    if imp.latency_steps or imp.jitter_steps:
        out.append(f"latency {imp.latency_steps} / jitter {imp.jitter_steps} physics steps")
    if setup.x0 is not None:
        out.append("the initial-state error")
    if any(imp.noise_std):
        out.append("the noise draws (same standard deviations, sim_bridge's generator)")
    return out


PERSONA_OUTPUT = {"px4": "motors", "ardupilot": "rates"}


def write_configs(sweep: Sweep, run: int, folder: Path, persona: str = "px4") -> dict[str, Path]:
    """The configs of sweep run ``run`` (:func:`write_setup_configs`)."""
    setup, _row = build_run(sweep, run)
    return write_setup_configs(setup, folder, persona)


def write_setup_configs(setup: RunSetup, folder: Path, persona: str = "px4") -> dict[str, Path]:
    """The resolved configs of an in-process run, for sim_bridge and offboard."""
    folder.mkdir(parents=True, exist_ok=True)
    nominal = setup.nominal_vehicle or setup.vehicle
    files = {
        "vehicle": _dump(folder / "vehicle_true.yaml", to_dict(setup.vehicle)),
        "nominal": _dump(folder / "vehicle_nominal.yaml", to_dict(nominal)),
        "scenario": _dump(folder / "scenario.yaml", to_dict(setup.scenario)),
        "controller": _dump(folder / "controller.yaml", to_dict(setup.controller_params)),
    }
    sim = load_yaml(resolve_path(SIM_DEFAULT))
    sim["vehicle_config"] = str(files["vehicle"])
    sim["scenario_config"] = str(files["scenario"])
    sim.setdefault("fc", {})["start_mode"] = "offboard"  # ArduCopter persona: GUIDED
    sim["persona"] = persona
    std = setup.impairments.noise_std
    sim["noise"] = {  # the default's other keys (the backends' sensor noise) kept
        **sim.get("noise", {}),
        "enabled": any(std),
        "seed": setup.impairments.seed % 2**31,
        "position_std_m": std[0],
        "velocity_std_m_s": std[1],
        "attitude_std_rad": std[2],
        "rate_std_rad_s": std[3],
    }
    files["sim_bridge"] = _dump(folder / "sim_bridge.yaml", sim)
    off = load_yaml(resolve_path(OFFBOARD_DEFAULT))
    off["vehicle_config"] = str(files["nominal"])
    off["scenario_config"] = str(files["scenario"])
    off["controller"] = controller_class_for(setup.controller_params).name
    off["controller_config"] = str(files["controller"])
    files["offboard"] = _dump(folder / "offboard.yaml", off)
    return files


def fly_setup_mavlink(
    setup: RunSetup, folder: Path, persona: str = "px4", timeout_s: float = 600.0
) -> dict:
    """Fly an in-process run's configuration over MAVLink in lockstep: sim_bridge
    (the true vehicle, airborne at the start, ``persona``) and ``offboard --vehicle
    external --lockstep`` (the nominal vehicle; the motors level for PX4, rates for
    ArduCopter) on a free loopback port.
    -> exit code, offboard's summary.json (None if it wrote none), stdout/stderr."""
    files = write_setup_configs(setup, folder, persona)
    rate = setup.control_rate_hz or setup.scenario.control_rate_hz
    port = _free_udp_port()
    sim_cmd = [
        sys.executable, "-m", "sim_bridge.cli", "--config", str(files["sim_bridge"]),
        "--udp", str(port), "--bind-port", "0", "--gcs-port", "0",
        "--scenario", str(files["scenario"]), "--vehicle", str(files["vehicle"]),
        "--start", "hover", "--lockstep", "--lockstep-rate-hz", repr(float(rate)),
        "--log", str(folder / "vehicle"),
    ]  # fmt: skip
    off_cmd = [
        sys.executable, "-m", "offboard.cli", "--config", str(files["offboard"]),
        "--vehicle", "external", "--udp", str(port), "--lockstep",
        "--output", PERSONA_OUTPUT[persona],
        "--rate-hz", repr(float(rate)), "--end", "hold", "--no-figures",
        "--log-dir", str(folder / "runs"),
    ]  # fmt: skip
    (folder / "commands.txt").write_text(" ".join(sim_cmd) + "\n" + " ".join(off_cmd) + "\n")
    with open(folder / "sim_bridge.out", "w") as log:
        sim = subprocess.Popen(sim_cmd, stdout=log, stderr=subprocess.STDOUT)
        try:
            res = subprocess.run(off_cmd, capture_output=True, text=True, timeout=timeout_s)
        finally:
            sim.terminate()
            try:
                sim.wait(timeout=10)
            except subprocess.TimeoutExpired:
                sim.kill()
    summaries = sorted((folder / "runs").glob("*/summary.json"))
    summary = json.loads(summaries[-1].read_text()) if summaries else None
    return {"exit_code": res.returncode, "summary": summary, "stdout": res.stdout,
            "stderr": res.stderr, "commands": [sim_cmd, off_cmd]}  # fmt: skip


def replay_mavlink(sweep: Sweep, run: int, out: Path, persona: str = "px4") -> int:
    setup, row = build_run(sweep, run)
    folder = out / "replay" / f"run-{run:06d}" / ("" if persona == "px4" else persona)
    missing = not_carried(setup, row)
    if persona != "px4":
        missing.append(f"the motor level ({persona} flies the {PERSONA_OUTPUT[persona]} level)")
    if missing:
        print("sweep: the MAVLink replay does not carry " + "; ".join(missing), file=sys.stderr)
    res = fly_setup_mavlink(setup, folder, persona)
    print(res["stdout"], end="")
    print(res["stderr"], end="", file=sys.stderr)
    ref = replay(sweep, run)
    print(
        json.dumps(
            {
                "in_process_rmse_3d_m": ref["rmse_3d_m"],
                "in_process_diverged_at_s": ref["diverged_at_s"],
                "offboard_exit_code": res["exit_code"],
                "configs": str(folder),
            },
            indent=2,
        )
    )
    return res["exit_code"]
