"""Paper-style figures of a run (needs matplotlib; skipped without it)."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

Col = Callable[[str], list[float]]
U_COLUMNS = (("U1_N", "U1 [N]"), ("U2_N_m", "U2 [N m]"), ("U3_N_m", "U3 [N m]"),
             ("U4_N_m", "U4 [N m]"))  # fmt: skip


def write_figures(ticks: dict[str, list], out_dir: Path, title: str) -> list[Path]:
    """trajectory_3d, position, controls and tracking_error (PNG) of the flight's
    ticks; [] without matplotlib or without a flight."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    idx = [i for i, ph in enumerate(ticks["phase"]) if ph == "fly"]
    if len(idx) < 2:
        return []
    t = [ticks["t_scenario_s"][i] for i in idx]

    def col(name: str) -> list[float]:
        return [ticks[name][i] for i in idx]

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for draw, name in ((_trajectory_3d, "trajectory_3d"), (_position, "position"),
                       (_controls, "controls"), (_tracking_error, "tracking_error")):  # fmt: skip
        fig = draw(plt, t, col, title)
        paths.append(out_dir / f"{name}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def _trajectory_3d(plt, _t: list[float], col: Col, title: str):  # noqa: ANN001, ANN202
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(col("ref_x_m"), col("ref_y_m"), col("ref_z_m"), "k--", label="reference")
    ax.plot(col("x_m"), col("y_m"), col("z_m"), "b", label="vehicle")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend()
    ax.set_title(title)
    return fig


def _position(plt, t: list[float], col: Col, title: str):  # noqa: ANN001, ANN202
    fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for a, c in zip(axs, "xyz", strict=True):
        a.plot(t, col(f"ref_{c}_m"), "k--", label="reference")
        a.plot(t, col(f"{c}_m"), "b", label="vehicle")
        a.set_ylabel(f"{c} [m]")
    axs[0].legend()
    axs[0].set_title(title)
    axs[-1].set_xlabel("t [s]")
    return fig


def _controls(plt, t: list[float], col: Col, title: str):  # noqa: ANN001, ANN202
    fig, axs = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    for a, (c, lab) in zip(axs, U_COLUMNS, strict=True):
        a.plot(t, col(c))
        a.set_ylabel(lab)
    axs[0].set_title(f"{title}: control inputs")
    axs[-1].set_xlabel("t [s]")
    return fig


def _tracking_error(plt, t: list[float], col: Col, title: str):  # noqa: ANN001, ANN202
    fig, ax = plt.subplots(figsize=(7, 3))
    pos = zip(col("x_m"), col("y_m"), col("z_m"), strict=True)
    ref = zip(col("ref_x_m"), col("ref_y_m"), col("ref_z_m"), strict=True)
    ax.plot(t, [math.dist(p, r) for p, r in zip(pos, ref, strict=True)])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|e| [m]")
    ax.set_title(f"{title}: tracking error")
    fig.tight_layout()
    return fig
