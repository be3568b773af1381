"""Logs: a .tlog of all MAVLink traffic and a truth CSV of the simulated vehicle.

.tlog: each record is an 8-byte big-endian timestamp [us since the Unix
epoch, as mavutil writes] followed by one raw MAVLink frame, both directions
(pymavlink's ``mavutil.mavlink_connection('x.tlog')`` and mavlogdump read it).
The timestamp is passed in by the shell (wall clock in real time; a fixed
epoch + simulated time in lockstep, so lockstep logs are repeatable).

truth.csv columns (SI, world ENU / body FLU as the plant integrates):
t_s, mode, armed, landed, px_enu_m, py_enu_m, pz_enu_m, vx_enu_m_s, vy_enu_m_s,
vz_enu_m_s, qw_enu_flu, qx_enu_flu, qy_enu_flu, qz_enu_flu, p_flu_rad_s,
q_flu_rad_s, r_flu_rad_s, w1_rad_s..w4_rad_s (actual rotor speeds, airframe
order), w1_cmd_rad_s..w4_cmd_rad_s (commanded), dist_ax_enu_m_s2,
dist_ay_enu_m_s2, dist_az_enu_m_s2, dist_tx_flu_N_m, dist_ty_flu_N_m,
dist_tz_flu_N_m. Floats are written with repr (exact round trip).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import IO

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


class TlogWriter:
    def __init__(self, path: Path) -> None:
        self.f: IO[bytes] = open(path, "wb")  # noqa: SIM115 - closed in close()

    def write(self, t_unix_s: float, frame: bytes) -> None:
        self.f.write(struct.pack(">Q", int(t_unix_s * 1e6)) + frame)

    def flush(self) -> None:
        self.f.flush()

    def close(self) -> None:
        self.f.close()


class TruthWriter:
    def __init__(self, path: Path) -> None:
        self.f: IO[str] = open(path, "w")  # noqa: SIM115 - closed in close()
        self.f.write(",".join(TRUTH_COLUMNS) + "\n")

    def write(
        self, t_s: float, mode: str, armed: bool, landed: bool, x: list[float],
        w_cmd: tuple[float, ...], dist: tuple[float, ...],
    ) -> None:  # fmt: skip
        vals = [repr(v) for v in (*x, *w_cmd, *dist)]
        self.f.write(f"{t_s!r},{mode},{int(armed)},{int(landed)},{','.join(vals)}\n")

    def flush(self) -> None:
        self.f.flush()

    def close(self) -> None:
        self.f.close()


class Logs:
    """Both logs in one directory: ``sim_bridge.tlog`` and ``truth.csv``."""

    def __init__(self, directory: str | Path) -> None:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        self.tlog = TlogWriter(d / "sim_bridge.tlog")
        self.truth = TruthWriter(d / "truth.csv")

    def flush(self) -> None:
        self.tlog.flush()
        self.truth.flush()

    def close(self) -> None:
        self.flush()
        self.tlog.close()
        self.truth.close()
