"""Paper-style figures of a run (needs matplotlib; skipped without it)."""

from __future__ import annotations

from pathlib import Path


def write_figures(ticks: dict[str, list], out_dir: Path, title: str) -> list[Path]:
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
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot(col("ref_x_m"), col("ref_y_m"), col("ref_z_m"), "k--", label="reference")
    ax.plot(col("x_m"), col("y_m"), col("z_m"), "b", label="vehicle")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend()
    ax.set_title(title)
    paths.append(out_dir / "trajectory_3d.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    for a, c in zip(axs, "xyz", strict=True):
        a.plot(t, col(f"ref_{c}_m"), "k--", label="reference")
        a.plot(t, col(f"{c}_m"), "b", label="vehicle")
        a.set_ylabel(f"{c} [m]")
    axs[0].legend()
    axs[0].set_title(title)
    axs[-1].set_xlabel("t [s]")
    paths.append(out_dir / "position.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    for a, (c, lab) in zip(
        axs,
        (
            ("U1_N", "U1 [N]"),
            ("U2_N_m", "U2 [N m]"),
            ("U3_N_m", "U3 [N m]"),
            ("U4_N_m", "U4 [N m]"),
        ),
        strict=True,
    ):
        a.plot(t, col(c))
        a.set_ylabel(lab)
    axs[0].set_title(f"{title}: control inputs")
    axs[-1].set_xlabel("t [s]")
    paths.append(out_dir / "controls.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 3))
    err = [
        ((a - b) ** 2 + (c - d) ** 2 + (e - f) ** 2) ** 0.5
        for a, b, c, d, e, f in zip(
            col("x_m"),
            col("ref_x_m"),
            col("y_m"),
            col("ref_y_m"),
            col("z_m"),
            col("ref_z_m"),
            strict=True,
        )
    ]
    ax.plot(t, err)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|e| [m]")
    ax.set_title(f"{title}: tracking error")
    paths.append(out_dir / "tracking_error.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
