"""The run folder: per-tick CSV, .tlog, resolved config, events, summary.

Everything is written incrementally and flushed at least every 0.5 s of wall
time and on close, so a run that ends by a signal or an error still leaves
complete logs up to its last tick.

ticks.csv columns (one row per control tick; units in the names; world ENU,
body FLU like the controllers):

- k, phase, t_ctrl_s (tick index x period), t_scenario_s (FLY only, else
  empty), vehicle_time_us (ODOMETRY time_usec of the state answered)
- timing: lateness_ms (wake-up minus deadline), state_age_ms (local receive
  clock minus the state's sample time mapped through TIMESYNC; 0 in lockstep),
  e2e_ms (estimated state-sample -> setpoint-applied latency), compute_us
  (controller + encode + send), stale (1: the state was older than the bound,
  the previous setpoint was resent), controlled (1: controller ran this tick)
- phase lock: phase_error_us, slew_us (the grid's shift after this tick; nan
  without the lock), hold_us (how long the tick waited past its wake-up for a
  late state; 0: none)
- numbers are written with 9 significant digits; "nan" means "not applicable"
- state: x_m, y_m, z_m, vx_m_s, vy_m_s, vz_m_s, phi_rad, theta_rad, psi_rad,
  p_rad_s, q_rad_s, r_rad_s, Omega_T_rad_s
- reference: ref_x_m .. ref_z_m, ref_vx_m_s .. ref_vz_m_s, ref_yaw_rad
- commands: U1_N, U2_N_m, U3_N_m, U4_N_m, phi_d_rad, theta_d_rad, psi_d_rad,
  rate_cmd_p/q/r_rad_s, w1..w4_rad_s (inverse mixer), rotor_saturated, fault,
  sp0..sp3 (the first four numbers of the message sent: motors u1..u4;
  thrust_torque roll, pitch, yaw, thrust; rates p, q, r FRD + thrust in sp3;
  attitude q_w, q_x, q_y, q_z with the thrust in sp_thrust), sp_thrust
- controller internals: diag_<name>_<i> for every diag entry of the
  controller (z1..z4, xi1, xi2, v1, ... see offboard/controllers)
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import yaml

from quadcore.io.tlog import TlogWriter

SAFE_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)

BASE_COLUMNS = (
    "k phase t_ctrl_s t_scenario_s vehicle_time_us lateness_ms state_age_ms e2e_ms compute_us "
    "stale controlled x_m y_m z_m vx_m_s vy_m_s vz_m_s phi_rad theta_rad psi_rad p_rad_s q_rad_s "
    "r_rad_s Omega_T_rad_s ref_x_m ref_y_m ref_z_m ref_vx_m_s ref_vy_m_s ref_vz_m_s ref_yaw_rad "
    "U1_N U2_N_m U3_N_m U4_N_m phi_d_rad theta_d_rad psi_d_rad rate_cmd_p_rad_s rate_cmd_q_rad_s "
    "rate_cmd_r_rad_s w1_rad_s w2_rad_s w3_rad_s w4_rad_s rotor_saturated fault sp0 sp1 sp2 sp3 "
    "sp_thrust phase_error_us slew_us hold_us"
).split()


def diag_values(diag: dict, cols: list[str]) -> list:
    """The diag entries flattened in the order of ``cols`` (the controller's
    ``diag_columns()``; nan where a step lacks one, e.g. the fallback)."""
    out = []
    for v in diag.values():
        if isinstance(v, (tuple, list)):
            out.extend(v)
        elif isinstance(v, (int, float)):
            out.append(v)
    if len(out) != len(cols):  # a step with other diag keys (e.g. the fallback): by name
        flat = {}
        for name, v in diag.items():
            if isinstance(v, (tuple, list)):
                for i, x in enumerate(v):
                    flat[f"diag_{name}_{i}"] = x
            elif isinstance(v, (int, float)):
                flat[f"diag_{name}"] = v
        return [flat.get(c, math.nan) for c in cols]
    return out


class RunLog:
    def __init__(self, run_dir: Path, diag_cols: list[str], tlog: bool) -> None:
        self.dir = run_dir
        run_dir.mkdir(parents=True, exist_ok=True)
        self.columns = BASE_COLUMNS + diag_cols
        self.diag_cols = diag_cols
        self._csv_file = (run_dir / "ticks.csv").open("w", newline="")
        self._csv_file.write(",".join(self.columns) + "\n")
        # k, phase, t_ctrl, t_scenario, vehicle_time_us, then numbers (nan = empty)
        self._fmt = "%d,%s,%.6f,%.6f,%d," + ",".join(["%.9g"] * (len(self.columns) - 5)) + "\n"
        self.tlog = TlogWriter(run_dir / "offboard.tlog") if tlog else None
        self._events = (run_dir / "events.log").open("w")
        self.rows = 0

    def write_config(self, resolved: dict) -> None:
        with (self.dir / "config.yaml").open("w") as f:  # libyaml's emitter: a fourth of the time
            yaml.dump(resolved, f, Dumper=SAFE_DUMPER, sort_keys=False)

    def row(self, values: tuple) -> None:
        self._csv_file.write(self._fmt % values)
        self.rows += 1

    def event(self, t_s: float, text: str) -> None:
        self._events.write(f"{t_s:12.6f} {text}\n")

    def drain(self) -> None:
        """Write the queued .tlog records (quadcore.io.tlog): call when idle."""
        if self.tlog:
            self.tlog.drain()

    def flush(self) -> None:
        self._csv_file.flush()
        self._events.flush()
        if self.tlog:
            self.tlog.flush()

    def write_summary(self, summary: dict) -> None:
        def clean(v):
            if isinstance(v, float) and not math.isfinite(v):
                return None
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v

        (self.dir / "summary.json").write_text(json.dumps(clean(summary), indent=2) + "\n")

    def close(self) -> None:
        self.flush()
        self._csv_file.close()
        self._events.close()
        if self.tlog:
            self.tlog.close()


def read_ticks(path: Path) -> dict[str, list]:
    """ticks.csv -> columns (floats where possible)."""
    with path.open() as f:
        r = csv.reader(f)
        header = next(r)
        cols: dict[str, list] = {h: [] for h in header}
        for row in r:
            for h, v in zip(header, row, strict=True):
                try:
                    cols[h].append(float(v))
                except ValueError:
                    cols[h].append(v)  # phase
    return cols
