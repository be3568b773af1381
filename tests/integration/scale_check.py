"""Read the vehicle's truth.csv / setpoints.csv and compare the force and moments
it applied with what the controller asked (the cross-process scale tests)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

U_ASKED = ("U1_N", "U2_N_m", "U3_N_m", "U4_N_m")  # offboard's ticks.csv (body FLU)
U_CMD = ("U1_cmd_N", "U2_cmd_N_m", "U3_cmd_N_m", "U4_cmd_N_m")  # truth.csv, commanded
U_ACT = ("U1_N", "U2_N_m", "U3_N_m", "U4_N_m")  # truth.csv, actual rotor speeds
SCALE_TOL = 0.01  # the bound: applied within 1 % of asked


def read_columns(path: Path) -> dict[str, list]:
    """A CSV as columns; numbers as floats, other cells as strings."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out: dict[str, list] = {}
    for name in rows[0] if rows else []:
        vals = [r[name] for r in rows]
        try:
            out[name] = [float(v) for v in vals]
        except ValueError:
            out[name] = vals
    return out


def us(t_s: float) -> int:
    return round(t_s * 1e6)


def truth_by_time(truth: dict[str, list]) -> dict[int, int]:
    """truth.csv row index by its step time [us]."""
    return {us(t): i for i, t in enumerate(truth["t_s"])}


def relative_errors(applied: np.ndarray, asked: np.ndarray) -> np.ndarray:
    """|applied - asked| per sample and axis, relative to max(|asked|, the axis' rms
    over the samples): 1 % of a moment that crosses zero is no bound, 1 % of its
    typical size is."""
    floor = np.sqrt(np.mean(asked**2, axis=0))
    return np.abs(applied - asked) / np.maximum(np.abs(asked), floor)


def matched_flight(run_dir: Path, level: str) -> dict:
    """For every controlled flight tick of an offboard run, the U it asked and the U
    the vehicle commanded to its ESCs (and produced from its actual rotor speeds) over
    the physics step in which the tick's setpoint took effect (vehicle/setpoints.csv
    matched by the state time the setpoint echoes, then the truth.csv row of that
    step); ticks whose command saturates on either side are left out."""
    ticks = read_columns(run_dir / "ticks.csv")
    truth = read_columns(run_dir / "vehicle" / "truth.csv")
    sps = read_columns(run_dir / "vehicle" / "setpoints.csv")
    ms = level in ("rates", "attitude")  # time_boot_ms stamps
    effect = {
        us(s): e
        for s, e, off in zip(
            sps["stamp_s"], sps["effect_vehicle_s"], sps["in_offboard"], strict=True
        )
        if off == 1.0 and not math.isnan(e)
    }
    row_at = truth_by_time(truth)
    asked, cmd, act_next, stamps = [], [], [], []
    n_fly = saturated = 0
    for i, phase in enumerate(ticks["phase"]):
        if phase != "fly" or ticks["controlled"][i] != 1.0:
            continue
        n_fly += 1
        stamp = int(ticks["vehicle_time_us"][i])
        key = stamp - stamp % 1000 if ms else stamp
        j = row_at[us(effect[key])]  # the step the setpoint took effect in
        # at motors offboard's own mixer shapes what is sent; elsewhere the vehicle's
        if level == "motors" and ticks["rotor_saturated"][i] == 1.0 or truth["mixer_saturated"][j]:
            saturated += 1
            continue
        if j + 1 >= len(truth["t_s"]):
            continue
        asked.append([ticks[c][i] for c in U_ASKED])
        cmd.append([truth[c][j] for c in U_CMD])
        act_next.append([truth[c][j + 1] for c in U_ACT])  # actual speeds one row later
        stamps.append(stamp)
    return {
        "n_fly": n_fly,
        "saturated": saturated,
        "asked": np.array(asked),
        "cmd": np.array(cmd),
        "act_next": np.array(act_next),
        "stamps": stamps,
        "effect_minus_stamp_s": [effect[s - s % 1000 if ms else s] - s * 1e-6 for s in stamps],
    }


def check_scale(run_dir: Path, level: str, actual: bool = False) -> dict:
    """A lockstep flight from hover (no impairment): the wrench the vehicle commanded
    (``actual``: and its rotors produced) is the asked one within SCALE_TOL."""
    m = matched_flight(run_dir, level)
    # lockstep without impairment: every setpoint acts from the state's own time
    assert max(abs(d) for d in m["effect_minus_stamp_s"]) < 1e-9
    # the helix start from hover asks for more roll than the rotors have for a few
    # ticks (motors, thrust_torque: ~0.4 s of the 2 s): the rest is compared
    assert len(m["asked"]) >= 0.75 * m["n_fly"], (m["saturated"], m["n_fly"])
    axes = 4 if level in ("motors", "thrust_torque") else 1
    err = relative_errors(m["cmd"][:, :axes], m["asked"][:, :axes])
    assert err.max() < SCALE_TOL, (level, err.max(axis=0))
    if actual:  # ideal ESC: the rotor speeds one step later are the command
        err_act = relative_errors(m["act_next"][:, :axes], m["asked"][:, :axes])
        assert err_act.max() < SCALE_TOL, (level, err_act.max(axis=0))
    return m
