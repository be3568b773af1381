"""Reproduce the paper's study (section V): IBS vs IBS-CF on the helix with step
disturbances, in process (tools/closed_loop.py).

    python -m tools.paper_study --out runs/paper            # figures + metrics
    python -m tools.paper_study --out runs/paper --sweep    # + rate x ESC sweep

Writes to --out: fig01_trajectory.png ... fig12_U3.png (paper Figs 1-12, when
matplotlib is installed), metrics.json and metrics.md (each controller and the
IBS-CF / IBS ratio), and with --sweep sweep.json and sweep.md (controller rate
{50, 100, 250, 500} Hz x ESC gain K_m {10, 25, 50, none}).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from offboard.controllers import load_controller_params
from quadcore.airframe import VehicleParams
from quadcore.config import ConfigError, load_config
from quadcore.scenario import ScenarioSpec, load_scenario
from tools.closed_loop import RunLog, run_closed_loop

STARTUP_S = 2.0  # "after start-up": the initial 1 m/s velocity error is gone by then
WINDOW_S = 0.5  # peak moments are taken within this window after each step
KINDS = ("ibs", "ibs_cf")
SWEEP_RATES_HZ = (50.0, 100.0, 250.0, 500.0)
SWEEP_KM = (10.0, 25.0, 50.0, None)


def disturbance_steps(scenario: ScenarioSpec) -> list[float]:
    return sorted(d.start_s for d in scenario.disturbances if d.kind == "step")


def metrics(log: RunLog, scenario: ScenarioSpec) -> dict[str, float | bool | None]:
    """The study's figures of merit for one run (units in the key names)."""
    e = log.pos_enu - log.ref_pos_enu
    e3 = np.linalg.norm(e, axis=1)
    t = log.t
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    after = t >= STARTUP_S
    m: dict[str, float | bool | None] = {
        "stable": not log.diverged,
        "diverged_at_s": log.diverged_at_s,
        "rmse_x_m": float(np.sqrt(np.mean(e[:, 0] ** 2))),
        "rmse_y_m": float(np.sqrt(np.mean(e[:, 1] ** 2))),
        "rmse_z_m": float(np.sqrt(np.mean(e[:, 2] ** 2))),
        "rmse_3d_m": float(np.sqrt(np.mean(e3**2))),
        "max_err_after_startup_m": float(e3[after].max()) if after.any() else math.nan,
    }
    for ts in disturbance_steps(scenario):
        w = (t >= ts) & (t < ts + WINDOW_S)
        if not w.any():
            continue
        tag = f"{ts:g}s"
        m[f"peak_cmd_U2_after_{tag}_Nm"] = float(np.abs(log.U_cmd[w, 1]).max())
        m[f"peak_cmd_U3_after_{tag}_Nm"] = float(np.abs(log.U_cmd[w, 2]).max())
        m[f"peak_applied_U2_after_{tag}_Nm"] = float(np.abs(log.U_applied[w, 1]).max())
        m[f"peak_applied_U3_after_{tag}_Nm"] = float(np.abs(log.U_applied[w, 2]).max())
    effort = log.U_cmd[:, 1] ** 2 + log.U_cmd[:, 2] ** 2
    m["effort_U2U3_N2m2s"] = float(effort.sum() * dt)
    m["effort_U2U3_after_startup_N2m2s"] = float(effort[after].sum() * dt)
    applied = log.U_applied[:, 1] ** 2 + log.U_applied[:, 2] ** 2  # what the rotors produced
    m["effort_applied_U2U3_N2m2s"] = float(applied.sum() * dt)
    m["peak_U1_N"] = float(log.U_cmd[:, 0].max())
    tilt = np.arccos(np.clip(np.cos(log.euler_rad[:, 0]) * np.cos(log.euler_rad[:, 1]), -1, 1))
    m["max_tilt_deg"] = float(np.degrees(tilt.max()))
    m["rotor_saturated_fraction"] = float(log.rotor_saturated.mean())
    return m


def ratios(a: dict, b: dict) -> dict[str, float]:
    """b / a for every numeric metric (IBS-CF / IBS)."""
    out = {}
    for k, va in a.items():
        vb = b.get(k)
        if isinstance(va, float) and isinstance(vb, float) and va != 0.0:
            out[k] = vb / va
    return out


def run_pair(vehicle: VehicleParams, scenario: ScenarioSpec, controller_dir: Path, rate=None):
    logs, mets = {}, {}
    for kind in KINDS:
        params = load_controller_params(str(controller_dir / f"{kind}.yaml"))
        logs[kind] = run_closed_loop(vehicle, params, scenario, control_rate_hz=rate)
        mets[kind] = metrics(logs[kind], scenario)
    return logs, mets


def metrics_markdown(mets: dict, rat: dict, title: str) -> str:
    lines = [f"## {title}", "", "| metric | IBS | IBS-CF | IBS-CF / IBS |", "|---|---|---|---|"]
    for k in mets["ibs"]:
        a, b = mets["ibs"][k], mets["ibs_cf"][k]
        r = rat.get(k)
        lines.append(f"| {k} | {_fmt(a)} | {_fmt(b)} | {_fmt(r) if r is not None else ''} |")
    return "\n".join(lines) + "\n"


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def sweep(vehicle: VehicleParams, scenario: ScenarioSpec, controller_dir: Path) -> list[dict]:
    rows = []
    for km in SWEEP_KM:
        veh = dataclasses.replace(vehicle, esc_gain_1_s=km)
        for rate in SWEEP_RATES_HZ:
            _logs, mets = run_pair(veh, scenario, controller_dir, rate)
            rows.append(
                {
                    "control_rate_hz": rate,
                    "esc_gain_1_s": km,
                    **{k: mets[k] for k in KINDS},
                    "ratio": ratios(mets["ibs"], mets["ibs_cf"]),
                }
            )
            print(
                f"  K_m={km} rate={rate:g} Hz: stable ibs={mets['ibs']['stable']} "
                f"ibs_cf={mets['ibs_cf']['stable']}",
                file=sys.stderr,
            )
    return rows


def sweep_markdown(rows: list[dict], steps: list[float]) -> str:
    """One table: stability, RMSE, peak moments after the steps and their ratios."""

    def peak(m):
        keys = [k for k in m if k.startswith("peak_cmd_U")]
        return max((m[k] for k in keys), default=math.nan)

    head = (
        "| K_m [1/s] | rate [Hz] | stable IBS / CF | RMSE 3D IBS [m] | RMSE 3D CF [m] "
        "| peak cmd U2,U3 IBS [N m] | peak CF [N m] | peak ratio CF/IBS "
        "| effort ratio CF/IBS (after start-up) |"
    )
    lines = [head, "|" + "---|" * 9]
    for r in rows:
        a, b = r["ibs"], r["ibs_cf"]
        pa, pb = peak(a), peak(b)
        eff = r["ratio"].get("effort_U2U3_after_startup_N2m2s", math.nan)
        km = "none" if r["esc_gain_1_s"] is None else f"{r['esc_gain_1_s']:g}"
        lines.append(
            f"| {km} | {r['control_rate_hz']:g} | {a['stable']} / {b['stable']} "
            f"| {a['rmse_3d_m']:.4f} | {b['rmse_3d_m']:.4f} | {pa:.3f} | {pb:.3f} "
            f"| {pb / pa if a['stable'] and b['stable'] else math.nan:.3f} | {eff:.3f} |"
        )
    return "\n".join(lines) + "\n"


def robustness(vehicle: VehicleParams, controller_dir: Path, n_starts: int) -> list[dict]:
    """Hover recovery from n seeded random large-error starts, for every
    controller config in controller_dir (1 m, 0.5 m/s, 0.3 rad, 1 rad/s offsets)."""
    import random

    from quadcore.rotations import quat_from_euler
    from sim_bridge.dynamics.plant import OMEGA, QUAT, VEL, QuadrotorPlant

    hover = load_scenario("configs/scenario/hover.yaml")
    paper = load_scenario("configs/scenario/paper_helix.yaml")
    plant = QuadrotorPlant(vehicle)
    starts = []
    for seed in range(1, n_starts + 1):
        rng = random.Random(seed)
        u = rng.uniform
        x0 = plant.hover_state((u(-1, 1), u(-1, 1), 2.0 + u(-1, 1)))
        x0[VEL] = [u(-0.5, 0.5) for _ in range(3)]
        x0[QUAT] = quat_from_euler(u(-0.3, 0.3), u(-0.3, 0.3), u(-0.3, 0.3))
        x0[OMEGA] = [u(-1, 1) for _ in range(3)]
        starts.append(x0)
    rows = []
    for path in sorted(controller_dir.glob("*.yaml")):
        params = load_controller_params(str(path))
        lost = sum(run_closed_loop(vehicle, params, hover, x0=x0).diverged for x0 in starts)
        m = metrics(run_closed_loop(vehicle, params, paper), paper)
        peak = max(v for k, v in m.items() if k.startswith("peak_cmd_U"))
        rows.append(
            {
                "controller": path.name,
                "starts": n_starts,
                "diverged": lost,
                "paper_rmse_3d_m": m["rmse_3d_m"],
                "paper_peak_cmd_moment_Nm": peak,
            }
        )
    return rows


def plot_figures(logs: dict[str, RunLog], out: Path) -> list[Path]:
    """Figures like the paper's Figs 1-12 (both controllers on each)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    style = {
        "ibs": dict(color="tab:red", label="IBS"),
        "ibs_cf": dict(color="tab:blue", label="IBS-CF", linestyle="--"),
    }
    paths = []
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ref = logs["ibs"].ref_pos_enu
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], color="k", label="desired")
    for k, log in logs.items():
        ax.plot(log.pos_enu[:, 0], log.pos_enu[:, 1], log.pos_enu[:, 2], lw=0.8, **style[k])
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Fig. 1: desired trajectory (helix, eq 55)")
    ax.legend()
    paths.append(out / "fig01_trajectory.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    series = []
    for i, ax in enumerate("xyz"):  # Figs 2-4 and 5-7
        series.append(
            (
                f"fig{2 + i:02d}_err_{ax}",
                f"Fig. {2 + i}: position error in {ax}",
                f"e_{ax} [m]",
                lambda g, i=i: g.ref_pos_enu[:, i] - g.pos_enu[:, i],
            )
        )
    for i, ax in enumerate("xyz"):
        series.append(
            (
                f"fig{5 + i:02d}_verr_{ax}",
                f"Fig. {5 + i}: velocity error in {ax}",
                "[m/s]",
                lambda g, i=i: g.ref_vel_enu[:, i] - g.vel_enu[:, i],
            )
        )
    series += [
        ("fig08_roll", "Fig. 8: roll angle phi", "phi [deg]",
         lambda g: np.degrees(g.euler_rad[:, 0])),
        ("fig09_pitch", "Fig. 9: pitch angle theta", "theta [deg]",
         lambda g: np.degrees(g.euler_rad[:, 1])),
        ("fig10_U1", "Fig. 10: collective thrust U1 (commanded)", "U1 [N]",
         lambda g: g.U_cmd[:, 0]),
        ("fig11_U2", "Fig. 11: rolling moment U2 (commanded)", "U2 [N m]",
         lambda g: g.U_cmd[:, 1]),
        ("fig12_U3", "Fig. 12: pitching moment U3 (commanded)", "U3 [N m]",
         lambda g: g.U_cmd[:, 2]),
    ]  # fmt: skip
    for name, title, ylabel, fn in series:
        fig, ax = plt.subplots(figsize=(7, 3.2))
        for k, log in logs.items():
            ax.plot(log.t, fn(log), lw=0.9, **style[k])
        ax.set_title(title)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        paths.append(out / f"{name}.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", required=True, help="output folder (created)")
    ap.add_argument("--vehicle", default="configs/vehicle/paper_plus.yaml")
    ap.add_argument("--scenario", default="configs/scenario/paper_helix.yaml")
    ap.add_argument(
        "--controller-dir",
        default="configs/controller",
        help="folder holding ibs.yaml and ibs_cf.yaml",
    )
    ap.add_argument("--sweep", action="store_true", help="also sweep controller rate x ESC gain")
    ap.add_argument(
        "--robustness",
        type=int,
        metavar="N",
        default=0,
        help="also count divergences from N random large-error starts, per controller config",
    )
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args(argv)
    try:
        vehicle = load_config(args.vehicle, VehicleParams)
        scenario = load_scenario(args.scenario)
        controller_dir = Path(args.controller_dir)
        logs, mets = run_pair(vehicle, scenario, controller_dir)
    except ConfigError as exc:
        print(f"paper_study: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rat = ratios(mets["ibs"], mets["ibs_cf"])
    result = {
        "vehicle": args.vehicle,
        "scenario": args.scenario,
        "startup_s": STARTUP_S,
        "window_s": WINDOW_S,
        "ibs": mets["ibs"],
        "ibs_cf": mets["ibs_cf"],
        "ratio_cf_over_ibs": rat,
    }
    (out / "metrics.json").write_text(json.dumps(result, indent=2))
    title = (
        f"Paper scenario at {scenario.control_rate_hz:g} Hz control, K_m = {vehicle.esc_gain_1_s}"
    )
    (out / "metrics.md").write_text(metrics_markdown(mets, rat, title))
    print(metrics_markdown(mets, rat, title))
    if not args.no_figures:
        figs = plot_figures(logs, out)
        print(f"{len(figs)} figures written" if figs else "matplotlib not installed: no figures")
    if args.sweep:
        rows = sweep(vehicle, scenario, controller_dir)
        (out / "sweep.json").write_text(json.dumps(rows, indent=2))
        md = sweep_markdown(rows, disturbance_steps(scenario))
        (out / "sweep.md").write_text(md)
        print(md)
    if args.robustness:
        rows = robustness(vehicle, controller_dir, args.robustness)
        (out / "robustness.json").write_text(json.dumps(rows, indent=2))
        md = [
            "| controller | diverged / starts | paper RMSE 3D [m] | paper peak cmd U2,U3 [N m] |",
            "|---|---|---|---|",
        ]
        md += [
            f"| {r['controller']} | {r['diverged']} / {r['starts']} | {r['paper_rmse_3d_m']:.4f} "
            f"| {r['paper_peak_cmd_moment_Nm']:.3f} |"
            for r in rows
        ]
        (out / "robustness.md").write_text("\n".join(md) + "\n")
        print("\n".join(md))
    print(f"results in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
