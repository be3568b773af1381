"""Logs: a .tlog of all MAVLink traffic, a truth CSV of the simulated vehicle, a CSV
of every setpoint's fate and end-to-end latency, and the final statistics.

.tlog (quadcore.io.tlog): both directions, readable by pymavlink's
``mavutil.mavlink_connection('x.tlog')`` and mavlogdump. The timestamp is
passed in by the shell (wall clock in real time; a fixed epoch + simulated
time in lockstep, so lockstep logs are repeatable).

truth.csv: one row per physics step [t_s, t_s + dt) that is logged (every
1 / log.truth_rate_hz of simulated time), written once the step is integrated.
Columns (SI, world ENU / body FLU as the plant integrates):
t_s, mode, armed, landed (at t_s), px_enu_m, py_enu_m, pz_enu_m, vx_enu_m_s,
vy_enu_m_s, vz_enu_m_s, qw_enu_flu, qx_enu_flu, qy_enu_flu, qz_enu_flu, p_flu_rad_s,
q_flu_rad_s, r_flu_rad_s (the state at t_s), w1_rad_s..w4_rad_s (actual rotor speeds
at t_s, airframe order), w1_cmd_rad_s..w4_cmd_rad_s (commanded to the ESCs over the
step from t_s; in real time a direct-level setpoint arriving within the step takes
effect at its arrival, see setpoints.csv), dist_ax_enu_m_s2, dist_ay_enu_m_s2,
dist_az_enu_m_s2, dist_tx_flu_N_m, dist_ty_flu_N_m, dist_tz_flu_N_m (the disturbance
over the step), U1_N, U2_N_m, U3_N_m, U4_N_m (collective thrust along +z body and
roll, pitch, yaw moments about body FLU x, y, z that the actual rotor speeds at t_s
produce, eq 4 through the airframe's mixer), U1_cmd_N, U2_cmd_N_m, U3_cmd_N_m,
U4_cmd_N_m (the same for the commanded rotor speeds: what the vehicle asks its
ESCs for; with an ideal ESC exactly what acts over the step), mixer_saturated
(0/1: the vehicle's mixer could not give the U its loops or a thrust_torque
setpoint asked over the step and gave some of it up, quadcore.airframe.Mixer; 0 at
the motors level, which bypasses it). The U columns have the names and frame of
offboard's ticks.csv. Floats are written with repr (exact round trip).

setpoints.csv: one row per accepted setpoint once its fate is known
(sim_bridge/setpoint_latency.py defines the terms): stamp_s (the state time it
echoes), kind (motors, thrust_torque, rates, attitude, position), rx_vehicle_s
(vehicle time it was handled), effect_vehicle_s (vehicle time it took effect;
nan: superseded before it did), in_offboard (0/1: took effect armed in OFFBOARD),
e2e_wall_ms, e2e_vehicle_ms (state sample -> in effect, on the wall clock and on
the vehicle clock / simulated time; nan: unmatched or superseded),
apply_delay_ms (handled -> in effect, wall clock).

stats.json: the vehicle's statistics (Runner.statistics) when it stops.

The CSV and tlog writers queue their records and format them in ``drain()``,
which the runner calls off the control path (lockstep: while the client computes
its answer; real time: after each step); ``flush()`` and ``close()`` drain first.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import IO

from quadcore.airframe import Mixer
from quadcore.io.tlog import TlogWriter
from sim_bridge.setpoint_latency import SetpointRecord
from sim_bridge.ulog_topics import VehicleULog

TRUTH_COLUMNS = (
    ["t_s", "mode", "armed", "landed"]
    + ["px_enu_m", "py_enu_m", "pz_enu_m", "vx_enu_m_s", "vy_enu_m_s", "vz_enu_m_s"]
    + ["qw_enu_flu", "qx_enu_flu", "qy_enu_flu", "qz_enu_flu"]
    + ["p_flu_rad_s", "q_flu_rad_s", "r_flu_rad_s"]
    + [f"w{i}_rad_s" for i in range(1, 5)]
    + [f"w{i}_cmd_rad_s" for i in range(1, 5)]
    + ["dist_ax_enu_m_s2", "dist_ay_enu_m_s2", "dist_az_enu_m_s2"]
    + ["dist_tx_flu_N_m", "dist_ty_flu_N_m", "dist_tz_flu_N_m"]
    + ["U1_N", "U2_N_m", "U3_N_m", "U4_N_m"]
    + ["U1_cmd_N", "U2_cmd_N_m", "U3_cmd_N_m", "U4_cmd_N_m", "mixer_saturated"]
)
SETPOINT_COLUMNS = SetpointRecord._fields
# one truth row: t_s, mode, armed, landed, then the floats (repr: %r), mixer_saturated;
# one %-format of the whole row costs a third less than joining 35 repr() calls
_TRUTH_ROW = "%r,%s,%d,%d," + ",".join(["%r"] * (len(TRUTH_COLUMNS) - 5)) + ",%d\n"


class _CsvWriter:
    """A CSV file whose rows are queued and formatted in ``drain()``."""

    def __init__(self, path: Path, columns: tuple[str, ...] | list[str]) -> None:
        self.f: IO[str] = open(path, "w")  # noqa: SIM115 - closed in close()
        self.f.write(",".join(columns) + "\n")
        self._queued: list[tuple] = []

    def drain(self) -> None:
        raise NotImplementedError

    def flush(self) -> None:
        self.drain()
        self.f.flush()

    def close(self) -> None:
        if not self.f.closed:
            self.flush()
            self.f.close()


class TruthWriter(_CsvWriter):
    def __init__(self, path: Path, mixer: Mixer) -> None:
        super().__init__(path, TRUTH_COLUMNS)
        self.mixer = mixer  # eq 4: rotor speeds -> U1..U4 (formatted off the control path)

    def write(
        self, t_s: float, mode: str, armed: bool, landed: bool, x: list[float],
        w_cmd: tuple[float, ...], dist: tuple[float, ...], saturated: bool,
    ) -> None:  # fmt: skip
        """Queue one row (``x`` is copied: the caller may reuse its list)."""
        self._queued.append((t_s, mode, armed, landed, (*x, *w_cmd, *dist), saturated))

    def drain(self) -> None:
        q = self._queued
        if q:
            fwd, row = self.mixer.forward, _TRUTH_ROW
            self.f.write(
                "".join(
                    [
                        row % (t_s, mode, armed, landed, *vals, *fwd(vals[13:17]),
                               *fwd(vals[17:21]), sat)
                        for t_s, mode, armed, landed, vals, sat in q
                    ]
                )
            )  # fmt: skip
            q.clear()


class SetpointWriter(_CsvWriter):
    def __init__(self, path: Path) -> None:
        super().__init__(path, SETPOINT_COLUMNS)

    def write(self, r: SetpointRecord) -> None:
        self._queued.append(r)

    def drain(self) -> None:
        q = self._queued
        if q:
            self.f.write(
                "".join(
                    [
                        f"{r.stamp_s!r},{r.kind},{r.rx_vehicle_s!r},{r.effect_vehicle_s!r},"
                        f"{int(r.in_offboard)},{r.e2e_wall_ms!r},{r.e2e_vehicle_ms!r},"
                        f"{r.apply_delay_ms!r}\n"
                        for r in q
                    ]
                )
            )
            q.clear()


class Logs:
    """The logs in one directory: ``sim_bridge.tlog``, ``truth.csv``,
    ``setpoints.csv``, the ULog ``sim_bridge.ulg`` (sim_bridge/ulog_topics.py) and,
    at the end, ``stats.json``."""

    def __init__(self, directory: str | Path, mixer: Mixer) -> None:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        self.directory = d
        self.tlog = TlogWriter(d / "sim_bridge.tlog")
        self.truth = TruthWriter(d / "truth.csv", mixer)
        self.setpoints = SetpointWriter(d / "setpoints.csv")
        self.ulog = VehicleULog(d / "sim_bridge.ulg")

    def drain(self) -> None:
        """Format and write what is queued (no OS flush): call when idle."""
        self.tlog.drain()
        self.truth.drain()
        self.setpoints.drain()
        self.ulog.drain()

    def flush(self) -> None:
        self.tlog.flush()
        self.truth.flush()
        self.setpoints.flush()
        self.ulog.flush()

    def write_stats(self, stats: dict) -> None:
        (self.directory / "stats.json").write_text(json.dumps(stats, default=str, indent=1))

    def close(self) -> None:
        self.flush()
        self.tlog.close()
        self.truth.close()
        self.setpoints.close()
        self.ulog.close()
