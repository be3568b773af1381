"""The paper's study (section V) and the study past it, in process (tools/closed_loop.py).

    python -m tools.paper_study --out runs/paper                  # everything
    python -m tools.paper_study --out runs/paper --study noise,latency --no-mavlink
    python -m tools.paper_study --out runs/paper --doc docs/paper_claims.md \
        --stability runs/stability                                # + the claims page

Writes to --out:

- the paper pair (IBS and IBS-CF on the paper scenario at its 250 Hz, the
  vehicle's K_m): fig01_trajectory.png ... fig12_U3.png (paper Figs 1-12,
  when matplotlib is installed), metrics.json and metrics.md (each
  controller and the IBS-CF / IBS ratio);
- for each study scenario of configs/scenario/study/ (tools/study_scenarios.py;
  ``--study`` picks some, ``none`` skips them): ``study/<name>.json`` (one row per
  run: what it is and its metrics, tools/study_metrics.py) and
  ``study/<name>.md`` (the rows grouped over seeds and starts); a scenario's
  ``mavlink`` case is also flown over MAVLink in lockstep
  (``study/<name>_mavlink.json``; ``--no-mavlink`` skips it);
- with ``--doc PAGE``: the claims page (tools/paper_claims.py) written from
  these results and the stability map's (``--stability``, the output folder of
  ``python -m tools.stability``).

The runs of all scenarios fly together on ``--workers`` processes
(tools/study_runs.py: runs that can share a batch of the batched simulator do).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from offboard.controllers import load_controller_params
from quadcore.airframe import VehicleParams
from quadcore.config import ConfigError, load_config
from quadcore.scenario import ScenarioSpec, load_scenario
from tools.closed_loop import RunLog, run_closed_loop
from tools.study_metrics import (  # re-exported: tools/sweep.py imports them from here
    STARTUP_S,
    WINDOW_S,
    disturbance_steps,
    metrics,
    peak_cmd_moment,
)
from tools.study_runs import cpu_seconds

__all__ = ["STARTUP_S", "WINDOW_S", "disturbance_steps", "main", "metrics", "peak_cmd_moment"]

KINDS = ("ibs", "ibs_cf")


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


# ----------------------------------------------------------------- study scenarios
def group_rows(rows: list[dict]) -> list[dict]:
    """The rows of one scenario grouped over seeds and starts: per (controller, rate,
    K_m, case) the run count, how many were stable and settled, and medians (over the
    stable runs) or maxima of the figures."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        key = (r["controller"], r["rate_hz"], r["esc_gain_1_s"], r["case"])
        groups.setdefault(key, []).append(r)
    out = []
    for (c, rate, km, case), rs in groups.items():
        ok = [r for r in rs if r["stable"]]

        def med(key, rs=ok):
            vals = [r[key] for r in rs if r.get(key) is not None]
            return statistics.median(vals) if vals else None

        peaks = [p for r in ok if (p := peak_cmd_moment(r)) is not None]
        out.append(
            {
                "controller": c, "rate_hz": rate, "esc_gain_1_s": km, "case": case,
                "runs": len(rs), "stable": len(ok), "settled": sum(r["settled"] for r in rs),
                "rmse_3d_m": med("rmse_3d_m"),
                "max_err_after_startup_m": max(
                    (r["max_err_after_startup_m"] for r in ok
                     if r["max_err_after_startup_m"] is not None), default=None),
                "peak_cmd_moment_Nm": statistics.median(peaks) if peaks else None,
                "effort_cmd_after_startup": med("effort_cmd_U2U3_after_startup_N2m2s"),
                "effort_applied_after_startup": med("effort_applied_U2U3_after_startup_N2m2s"),
                "saturated_time_share": med("saturated_time_share", rs),
                "max_tilt_deg": max(r["max_tilt_deg"] for r in rs),
            }
        )  # fmt: skip
    return out


def _g(v, fmt="{:.4g}") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return fmt.format(v)


def study_markdown(title: str, rows: list[dict]) -> str:
    lines = [
        f"## {title}",
        "",
        "| controller | rate [Hz] | K_m [1/s] | case | stable / settled / runs | RMSE 3D [m] "
        "| max err after start-up [m] | peak cmd U2,U3 [N m] | effort cmd / applied after "
        "start-up [N^2 m^2 s] | saturated share | max tilt [deg] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g in group_rows(rows):
        km = "ideal" if g["esc_gain_1_s"] is None else f"{g['esc_gain_1_s']:g}"
        lines.append(
            f"| {g['controller']} | {g['rate_hz']:g} | {km} | {g['case']} "
            f"| {g['stable']} / {g['settled']} / {g['runs']} | {_g(g['rmse_3d_m'])} "
            f"| {_g(g['max_err_after_startup_m'])} | {_g(g['peak_cmd_moment_Nm'])} "
            f"| {_g(g['effort_cmd_after_startup'])} / {_g(g['effort_applied_after_startup'])} "
            f"| {_g(g['saturated_time_share'], '{:.3f}')} | {_g(g['max_tilt_deg'], '{:.1f}')} |"
        )
    return "\n".join(lines) + "\n"


def run_studies(names: list[str], out: Path, workers: int, mavlink: bool) -> dict[str, dict]:
    """Fly every run of the named study scenarios together; write their JSON and
    Markdown; fly their MAVLink cases. -> {name: {"rows": ..., "mavlink": ...}}."""
    from tools.study_runs import fly_many
    from tools.study_scenarios import load_study, run_metrics, study_files, study_runs

    files = {p.stem: p for p in study_files()}
    files.update({Path(n).stem: Path(n) for n in names if n.endswith(".yaml")})  # a file, by path
    names = [Path(n).stem if n.endswith(".yaml") else n for n in names]
    unknown = [n for n in names if n not in files]
    if unknown:
        raise ConfigError(f"no study scenario {unknown[0]!r}; known: {', '.join(files)}")
    studies = [load_study(files[n]) for n in names]
    runs = [(st, setup, row) for st in studies for setup, row in study_runs(st)]
    t0 = time.time()
    print(f"paper_study: {len(runs)} runs of {len(studies)} study scenarios on {workers} "
          f"process(es)", file=sys.stderr)  # fmt: skip
    mets = fly_many([s for _st, s, _r in runs], workers, reduce=run_metrics)
    print(f"paper_study: flown in {time.time() - t0:.0f} s", file=sys.stderr)
    folder = out / "study"
    folder.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict] = {}
    for st in studies:
        rows = [{**row, **m} for (s_, _setup, row), m in zip(runs, mets, strict=True) if s_ is st]
        results[st.name] = {"title": st.spec.title, "path": st.path, "rows": rows}
        (folder / f"{st.name}.json").write_text(json.dumps(results[st.name], indent=1))
        (folder / f"{st.name}.md").write_text(study_markdown(st.spec.title, rows))
    if mavlink:
        for st in studies:
            if st.spec.mavlink is not None:
                results[st.name]["mavlink"] = fly_mavlink_case(st, folder)
    return results


def fly_mavlink_case(st, folder: Path) -> list[dict]:
    """The scenario's ``mavlink`` case over MAVLink (lockstep), each of its controllers,
    beside the same configuration in process."""
    from tools.study_scenarios import run_metrics, study_runs
    from tools.sweep_mavlink import fly_setup_mavlink

    spec = st.spec.mavlink
    rate = spec.rate_hz or st.rates_hz[0]
    out = []
    for setup, row in study_runs(st):
        if (row["case"], row["rate_hz"], row["seed"]) != (spec.case, rate, st.spec.seeds[0]):
            continue
        if row["controller"] not in spec.controllers:
            continue
        t0 = time.time()
        sub = folder / f"{st.name}_mavlink" / row["controller"]
        res = fly_setup_mavlink(setup, sub)
        s = res["summary"] or {}
        out.append({
            **row, "exit_code": res["exit_code"], "wall_s": time.time() - t0,
            "tracking_rmse_m": s.get("tracking_rmse_m"), "summary": s,
            "stderr_tail": res["stderr"][-2000:], "in_process": run_metrics(setup.run(), setup),
        })  # fmt: skip
        print(f"paper_study: {st.name} over MAVLink, {row['controller']}: exit "
              f"{res['exit_code']}, RMSE {s.get('tracking_rmse_m')}", file=sys.stderr)  # fmt: skip
    (folder / f"{st.name}_mavlink.json").write_text(json.dumps(out, indent=1, default=str))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", default="runs/paper", help="output folder (created)")
    ap.add_argument("--vehicle", default="configs/vehicle/paper_plus.yaml")
    ap.add_argument("--scenario", default="configs/scenario/paper_helix.yaml",
                    help="the paper pair's scenario")  # fmt: skip
    ap.add_argument("--controller-dir", default="configs/controller",
                    help="folder holding the paper pair's ibs.yaml and ibs_cf.yaml")  # fmt: skip
    ap.add_argument(
        "--study",
        default="all",
        help="study scenarios (names in configs/scenario/study or paths to .yaml files),"
        " 'all' or 'none'",
    )
    ap.add_argument("--workers", type=int, default=2, help="processes for the study's runs")
    ap.add_argument("--no-mavlink", action="store_true", help="skip the MAVLink cases")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument(
        "--doc", metavar="PAGE", help="also write the claims page (tools/paper_claims.py)"
    )
    ap.add_argument("--stability", default="runs/stability",
                    help="the stability map's output folder, for --doc")  # fmt: skip
    args = ap.parse_args(argv)
    wall0, cpu0 = time.time(), cpu_seconds()
    load0 = os.getloadavg()[0]
    try:
        vehicle = load_config(args.vehicle, VehicleParams)
        scenario = load_scenario(args.scenario)
        controller_dir = Path(args.controller_dir)
        logs, mets = run_pair(vehicle, scenario, controller_dir)
        if args.study == "none":
            names = []
        elif args.study == "all":
            from tools.study_scenarios import study_files

            names = [p.stem for p in study_files()]
        else:
            names = [n for n in args.study.split(",") if n]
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
    if names:
        try:
            run_studies(names, out, args.workers, not args.no_mavlink)
        except ConfigError as exc:
            print(f"paper_study: {exc}", file=sys.stderr)
            return 2
    run_info = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "wall_s": time.time() - wall0,
        "cpu_s": cpu_seconds() - cpu0,
        "load": f"{load0:.1f} -> {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs",
        "studies": names,
        "workers": args.workers,
        "mavlink": not args.no_mavlink,
    }
    (out / "run.json").write_text(json.dumps(run_info, indent=2))
    if args.doc:
        from tools.paper_claims import write_page

        try:
            write_page(Path(args.doc), out, Path(args.stability))
        except (OSError, KeyError, ValueError) as exc:
            print(f"paper_study: cannot write {args.doc}: {exc}", file=sys.stderr)
            return 1
        print(f"claims page written: {args.doc}")
    print(f"results in {out}/ ({run_info['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
