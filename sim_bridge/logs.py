"""Logs: a .tlog of all MAVLink traffic and a truth CSV of the simulated vehicle.

.tlog (quadcore.io.tlog): both directions, readable by pymavlink's
``mavutil.mavlink_connection('x.tlog')`` and mavlogdump. The timestamp is
passed in by the shell (wall clock in real time; a fixed epoch + simulated
time in lockstep, so lockstep logs are repeatable).

truth.csv columns (SI, world ENU / body FLU as the plant integrates):
t_s, mode, armed, landed, px_enu_m, py_enu_m, pz_enu_m, vx_enu_m_s, vy_enu_m_s,
vz_enu_m_s, qw_enu_flu, qx_enu_flu, qy_enu_flu, qz_enu_flu, p_flu_rad_s,
q_flu_rad_s, r_flu_rad_s, w1_rad_s..w4_rad_s (actual rotor speeds, airframe
order), w1_cmd_rad_s..w4_cmd_rad_s (commanded), dist_ax_enu_m_s2,
dist_ay_enu_m_s2, dist_az_enu_m_s2, dist_tx_flu_N_m, dist_ty_flu_N_m,
dist_tz_flu_N_m. Floats are written with repr (exact round trip).

Both writers queue their records and format them in ``drain()``, which the
runner calls off the control path (lockstep: while the client computes its
answer); ``flush()`` and ``close()`` drain first.
"""

from __future__ import annotations

from pathlib import Path
from typing import IO

from quadcore.io.tlog import TlogWriter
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
)


class TruthWriter:
    def __init__(self, path: Path) -> None:
        self.f: IO[str] = open(path, "w")  # noqa: SIM115 - closed in close()
        self.f.write(",".join(TRUTH_COLUMNS) + "\n")
        self._queued: list[tuple] = []

    def write(
        self, t_s: float, mode: str, armed: bool, landed: bool, x: list[float],
        w_cmd: tuple[float, ...], dist: tuple[float, ...],
    ) -> None:  # fmt: skip
        """Queue one row (``x`` is copied: the caller may reuse its list)."""
        self._queued.append((t_s, mode, armed, landed, (*x, *w_cmd, *dist)))

    def drain(self) -> None:
        q = self._queued
        if q:
            self.f.write(
                "".join(
                    [
                        f"{t_s!r},{mode},{int(armed)},{int(landed)},{','.join(map(repr, vals))}\n"
                        for t_s, mode, armed, landed, vals in q
                    ]
                )
            )
            q.clear()

    def flush(self) -> None:
        self.drain()
        self.f.flush()

    def close(self) -> None:
        if not self.f.closed:
            self.flush()
            self.f.close()


class Logs:
    """The logs in one directory: ``sim_bridge.tlog``, ``truth.csv`` and the ULog
    ``sim_bridge.ulg`` (sim_bridge/ulog_topics.py)."""

    def __init__(self, directory: str | Path) -> None:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        self.tlog = TlogWriter(d / "sim_bridge.tlog")
        self.truth = TruthWriter(d / "truth.csv")
        self.ulog = VehicleULog(d / "sim_bridge.ulg")

    def drain(self) -> None:
        """Format and write what is queued (no OS flush): call when idle."""
        self.tlog.drain()
        self.truth.drain()
        self.ulog.drain()

    def flush(self) -> None:
        self.tlog.flush()
        self.truth.flush()
        self.ulog.flush()

    def close(self) -> None:
        self.flush()
        self.tlog.close()
        self.truth.close()
        self.ulog.close()
