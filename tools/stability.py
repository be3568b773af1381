"""The stability map: where each controller holds, from the linearised closed loop.

    python -m tools.stability                        # runs/stability/: JSON, Markdown, figures
    python -m tools.stability --controllers ibs,ibs_cf --rates 100,250 --out runs/s

For each controller of the study (tools/study_scenarios.py CONTROLLERS) and
each control rate, it linearises the closed loop over one control period
(tools/linearise.py: numerical Jacobians of the exact discrete-time map,
plant RK4 + ZOH command + one controller step, the controller's internal
states part of the state, a pure delay as commands in flight) about

- hover (the hover reference, an exact equilibrium), and
- points of the helix (the paper scenario flown with the vehicle's K_m, no
  latency, at t = HELIX_TIMES_S: climbing before the first step, climbing
  with the x step, the level circle with both; frozen-time linearisations),

and gives

- the critical ESC gain K_m: the spectral radius rho of the period map is
  scanned over K_SCAN and the ideal ESC, and the largest crossing of rho = 1
  refined by Brent's method (to 0.01 1/s): stable for every scanned K_m above it;
- the latency margin at the vehicle's K_m: the largest pure delay L [physics
  steps of 1 ms] with rho < 1 for every delay up to L, in ms and in whole
  control ticks (floor(L / n_sub));
- the dominant modes (the slowest of the nominal loop, the least damped
  oscillation, and the mode that crosses the unit circle at each boundary):
  frequency [Hz], damping ratio, growth rate [1/s], the states that carry it.

Each hover boundary is confirmed by nonlinear runs (tools/closed_loop.py,
hover scenario, CONFIRM_S s from a small offset) on both sides: K_m 10 %
below and above the critical one, and the latency margin L and L + 1 ms. A
run starts CONFIRM_OFFSET along the mode that crosses the unit circle there
(the plant part of its eigenvector); its growth rate is the slope of log
|deviation| after CONFIRM_FIT_FROM_S, given beside the linear prediction
ln|z| / T of that mode.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from quadcore.airframe import VehicleParams
from quadcore.config import ConfigError, load_config
from quadcore.rotations import quat_from_euler
from quadcore.scenario import load_scenario
from tools.closed_loop import LoopImpairments, RunLog, RunSetup, initial_state
from tools.linearise import (
    N_PLANT,
    PeriodMap,
    PlantSteps,
    assemble,
    controller_jacobian,
    delay_split,
    fly_to,
    modes,
    spectral_radius,
    state_labels,
)

RATES_HZ = (50.0, 100.0, 125.0, 200.0, 250.0, 500.0)  # the rates that divide 1 kHz physics
MAPPED = ("ibs", "ibs_filtered", "ibs_cf", "ibs_cf_robust", "ibs_cf_fast_filters")  # by default
K_SCAN = (2.0, 5.0, 8.0, 11.0, 14.0, 17.0, 20.0, 25.0, 30.0, 40.0, 60.0, 100.0, 200.0)
HELIX_TIMES_S = (3.0, 8.0, 16.0)
LATENCY_MAX_MS = 80  # the delay scan stops here (a margin beyond is reported as "> 80")
CONFIRM_S = 8.0  # the nonlinear confirmations' duration
CONFIRM_FIT_FROM_S = 1.0  # ... whose growth is fitted after this
CONFIRM_OFFSET = 1e-4  # the start's offset along the mode (small: the runs stay linear)
CONFIRM_DK = 0.10  # K_m 10 % below and above the critical one
HOVER = "configs/scenario/hover.yaml"
PAPER = "configs/scenario/paper_helix.yaml"
VEHICLE = "configs/vehicle/paper_plus.yaml"


# ------------------------------------------------------------------ one boundary
def _growth(A: np.ndarray, dt: float) -> float:
    return math.log(spectral_radius(A)) / dt


def km_boundary(pm: PeriodMap, op, cj) -> dict:
    """The critical K_m at one operating point (no latency)."""
    dt = pm.dt_ctrl

    def A_of(km):
        return assemble(cj, PlantSteps(pm, op, pm.plant_for(km)).period(0), 0, 0)

    rho = {km: spectral_radius(A_of(km)) for km in K_SCAN}
    rho_ideal = spectral_radius(A_of(None))
    unstable = [km for km in K_SCAN if rho[km] >= 1.0]
    out = {
        "rho_ideal": rho_ideal,
        "stable_ideal": rho_ideal < 1.0,
        "rho_scan": {f"{km:g}": rho[km] for km in K_SCAN},
    }
    if not unstable:
        out.update(km_crit_1_s=None, note=f"stable at every scanned K_m (>= {K_SCAN[0]:g})")
        return out
    hi_unstable = max(unstable)
    above = [km for km in K_SCAN if km > hi_unstable]
    if not above:
        out.update(km_crit_1_s=math.inf, note=f"unstable at K_m = {K_SCAN[-1]:g}")
        return out
    lo, hi = hi_unstable, above[0]
    kc = brentq(lambda km: spectral_radius(A_of(km)) - 1.0, lo, hi, xtol=1e-3)
    lab = state_labels(op, 0)
    crit = modes(A_of(kc), dt, lab, 1)[0]
    out.update(
        km_crit_1_s=kc,
        note="",
        window=[lo, hi],
        # a stable window below the boundary (rho < 1 somewhere below it) is noted
        stable_below=[km for km in K_SCAN if km < hi_unstable and rho[km] < 1.0],
        mode_at_crit=dataclasses.asdict(crit),
    )
    return out


def latency_boundary(pm: PeriodMap, op, cj, km: float | None) -> dict:
    """The latency margin at one operating point, K_m = km."""
    steps = PlantSteps(pm, op, pm.plant_for(km))
    pjs = {}
    rho0 = None
    steps_per_ms = round(1e-3 / pm.dt_phys)
    first_bad = None
    for L in range(0, LATENCY_MAX_MS * steps_per_ms + 1):
        q, r, _n = delay_split(L, pm.n_sub)
        if r not in pjs:
            pjs[r] = steps.period(r)
        rho = spectral_radius(assemble(cj, pjs[r], q, r))
        if L == 0:
            rho0 = rho
        if rho >= 1.0:
            first_bad = L
            break
    out = {"rho_no_latency": rho0}
    if first_bad is None:
        out.update(latency_margin_steps=None, latency_margin_ms=None, latency_margin_ticks=None,
                   note=f"stable up to {LATENCY_MAX_MS} ms")  # fmt: skip
        return out
    margin = first_bad - 1
    q, r, n_fl = delay_split(first_bad, pm.n_sub)
    crit = modes(assemble(cj, pjs[r], q, r), pm.dt_ctrl, state_labels(op, n_fl), 1)[0]
    out.update(
        latency_margin_steps=margin,
        latency_margin_ms=margin * pm.dt_phys * 1e3 if margin >= 0 else None,
        latency_margin_ticks=margin // pm.n_sub if margin >= 0 else None,
        note="unstable without latency" if margin < 0 else "",
        mode_at_first_unstable=dataclasses.asdict(crit),
    )
    return out


def tracked_mode(
    pm: PeriodMap, op, cj, km: float | None, latency_steps: int, z_ref: complex
) -> tuple[float, list[float]]:
    """The mode of the map nearest to the eigenvalue z_ref (the one that crosses the
    unit circle at the boundary): its growth rate [1/s], and the plant part of its
    eigenvector (real, unit norm in SI), to start a nonlinear run along."""  # fmt: skip
    q, r, _n = delay_split(latency_steps, pm.n_sub)
    A = assemble(cj, PlantSteps(pm, op, pm.plant_for(km)).period(r), q, r)
    vals, vecs = np.linalg.eig(A)
    i = int(np.argmin(np.abs(vals - z_ref)))
    v = vecs[:N_PLANT, i]
    v = v * np.exp(-1j * np.angle(v[np.argmax(np.abs(v))]))  # the largest entry real
    w = np.real(v)
    return math.log(abs(vals[i])) / pm.dt_ctrl, list(w / np.linalg.norm(w))


def crossing(pm: PeriodMap, op, cj, km: float | None, latency_steps: int) -> complex:
    """The eigenvalue of largest modulus (the critical one at a boundary)."""
    q, r, _n = delay_split(latency_steps, pm.n_sub)
    vals = np.linalg.eigvals(assemble(cj, PlantSteps(pm, op, pm.plant_for(km)).period(r), q, r))
    return complex(vals[int(np.argmax(np.abs(vals)))])


def nominal_modes(pm: PeriodMap, op, cj) -> dict:
    """The slowest modes and the least damped oscillation of the nominal loop."""
    A = assemble(cj, PlantSteps(pm, op, pm.plant).period(0), 0, 0)
    ms = modes(A, pm.dt_ctrl, state_labels(op, 0))
    osc = [m for m in ms if m.freq_hz > 0.05]
    least = min(osc, key=lambda m: m.damping) if osc else None
    return {
        "slowest": [dataclasses.asdict(m) for m in ms[:3]],
        "least_damped_oscillation": dataclasses.asdict(least) if least else None,
    }


# ---------------------------------------------------------------- the design map
DESIGN_BASE = "ibs_cf"  # the design map varies this controller's attitude gains
DESIGN_RATE_HZ = 250.0
DESIGN_A1 = (3.0, 4.0, 6.0, 8.0)  # roll/pitch attitude gain [1/s]
DESIGN_A2 = (20.0, 30.0, 40.0, 60.0)  # roll/pitch body-rate gain [1/s]


def design_point(params, vehicle: VehicleParams, a1: float, a2: float) -> dict:
    """K_m crit and latency margin (hover, DESIGN_RATE_HZ) with A1, A2 of roll and
    pitch replaced (the rest of the controller as given)."""
    g = params.gains
    gains = dataclasses.replace(g, A1_1_s=(a1, a1, g.A1_1_s[2]), A2_1_s=(a2, a2, g.A2_1_s[2]))
    p = dataclasses.replace(params, gains=gains)
    pm = PeriodMap(vehicle, p, load_scenario(HOVER), control_rate_hz=DESIGN_RATE_HZ)
    op = fly_to(pm, [2])[0]
    cj = controller_jacobian(pm, op)
    return {
        "A1_1_s": a1,
        "A2_1_s": a2,
        "km_crit_1_s": km_boundary(pm, op, cj)["km_crit_1_s"],
        "latency_margin_ms": latency_boundary(pm, op, cj, vehicle.esc_gain_1_s)[
            "latency_margin_ms"
        ],
    }


def _design_job(args):
    return design_point(*args)


# ------------------------------------------------------------ one controller/rate
def map_one(name: str, params, vehicle: VehicleParams, rate: float) -> dict:
    """Everything the map gives for one controller at one rate (hover and helix)."""
    t0 = time.process_time()
    hover_sc, paper_sc = load_scenario(HOVER), load_scenario(PAPER)
    pm = PeriodMap(vehicle, params, hover_sc, control_rate_hz=rate)
    op = fly_to(pm, [2])[0]
    op = dataclasses.replace(op, label="hover")
    cj = controller_jacobian(pm, op)
    km_nom = vehicle.esc_gain_1_s
    hover = {
        "km": km_boundary(pm, op, cj),
        "latency": latency_boundary(pm, op, cj, km_nom),
        "modes": nominal_modes(pm, op, cj),
    }
    kc = hover["km"]["km_crit_1_s"]
    lm = hover["latency"]["latency_margin_steps"]
    # the nonlinear confirmations: on each side of each boundary, the mode that
    # crosses there, its predicted growth, and a start along it
    predicted = {}
    sides = []
    if kc is not None and math.isfinite(kc):
        z_c = crossing(pm, op, cj, kc, 0)
        sides += [("km_below", kc * (1 - CONFIRM_DK), 0, z_c),
                  ("km_above", kc * (1 + CONFIRM_DK), 0, z_c)]  # fmt: skip
    if lm is not None and lm >= 0:
        z_c = crossing(pm, op, cj, km_nom, lm + 1)
        sides += [("latency_at_margin", km_nom, lm, z_c),
                  ("latency_past_margin", km_nom, lm + 1, z_c)]  # fmt: skip
    for side, km, L, z_c in sides:
        growth, offset = tracked_mode(pm, op, cj, km, L, z_c)
        predicted[side] = {"esc_gain_1_s": km, "latency_steps": L,
                           "predicted_growth_1_s": growth, "offset": offset}  # fmt: skip
    hover["confirm"] = predicted
    # the helix: operating points of the paper scenario flown at the vehicle's K_m
    pmh = PeriodMap(vehicle, params, paper_sc, control_rate_hz=rate)
    ticks = [round(t / pmh.dt_ctrl) for t in HELIX_TIMES_S]
    helix = []
    for hop in fly_to(pmh, ticks):
        hcj = controller_jacobian(pmh, hop)
        helix.append({"t_s": hop.t_s, "km": km_boundary(pmh, hop, hcj),
                      "latency": latency_boundary(pmh, hop, hcj, km_nom)})  # fmt: skip
    return {
        "controller": name,
        "rate_hz": rate,
        "n_sub": pm.n_sub,
        "n_states": len(op.cs) + 16,
        "hover": hover,
        "helix": helix,
        "cpu_s": time.process_time() - t0,
    }


# --------------------------------------------------------- nonlinear confirmation
def confirm_setup(vehicle, params, rate, km, latency_steps, offset) -> RunSetup:
    """The hover scenario for CONFIRM_S s, started CONFIRM_OFFSET along ``offset``
    (the plant part of a mode: position, velocity, Euler angles, rates, rotors)."""
    from sim_bridge.dynamics.plant import QuadrotorPlant

    sc = dataclasses.replace(load_scenario(HOVER), duration_s=CONFIRM_S)
    x0 = initial_state(QuadrotorPlant(vehicle), sc)
    d = [CONFIRM_OFFSET * v for v in offset]
    x0[0:6] = [a + b for a, b in zip(x0[0:6], d[0:6], strict=True)]
    x0[6:10] = quat_from_euler(d[6], d[7], d[8])
    x0[10:17] = [a + b for a, b in zip(x0[10:17], d[9:16], strict=True)]
    return RunSetup(
        dataclasses.replace(vehicle, esc_gain_1_s=km), params, sc, control_rate_hz=rate,
        x0=tuple(x0), impairments=LoopImpairments(latency_steps=latency_steps),
    )  # fmt: skip


def measured_growth(log: RunLog) -> float:
    """Slope of log |deviation from the hover point| over the run after its first
    CONFIRM_FIT_FROM_S (position, velocity, Euler angles, body rates)."""
    ref = log.ref_pos_enu
    dev = np.concatenate([log.pos_enu - ref, log.vel_enu, log.euler_rad, log.omega_flu], axis=1)
    mag = np.linalg.norm(dev, axis=1)
    keep = log.t >= CONFIRM_FIT_FROM_S
    t, y = log.t[keep], np.log(np.maximum(mag[keep], 1e-300))
    if len(t) < 3:
        return math.nan
    return float(np.polyfit(t, y, 1)[0])


def run_confirmations(rows: list[dict], controllers: dict, vehicle, workers: int) -> None:
    """Fly every hover confirmation (in place: ``measured_growth_1_s``, ``diverged``)."""
    from tools.study_runs import fly_many

    jobs = []
    for row in rows:
        for c in row["hover"]["confirm"].values():
            setup = confirm_setup(vehicle, controllers[row["controller"]], row["rate_hz"],
                                  c["esc_gain_1_s"], c["latency_steps"], c["offset"])  # fmt: skip
            jobs.append((c, setup))
    logs = fly_many([s for _c, s in jobs], workers, reduce=_confirm_reduce)
    for (c, _s), (growth, diverged) in zip(jobs, logs, strict=True):
        c["measured_growth_1_s"] = growth
        c["diverged"] = diverged


def _confirm_reduce(log: RunLog, _setup) -> tuple[float, bool]:
    return measured_growth(log), log.diverged


# ---------------------------------------------------------------------- output
def _f(v, fmt="{:.1f}") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return fmt.format(v)


def confirmation_agreement(rows: list[dict], resolution: float = 0.02) -> dict:
    """How close the nonlinear runs came to the map: the largest |measured -
    predicted| growth, and the cases whose sign differs where |predicted| is
    above ``resolution`` (below it a run of CONFIRM_S s does not resolve the sign)."""
    diffs, wrong, unresolved = [], [], 0
    for r in rows:
        for side, c in r["hover"]["confirm"].items():
            g = c.get("measured_growth_1_s")
            if g is None:
                continue
            p = c["predicted_growth_1_s"]
            diffs.append(abs(g - p))
            if abs(p) < resolution:
                unresolved += 1
            elif (g > 0) != (p > 0):
                wrong.append(f"{r['controller']} {r['rate_hz']:g} Hz {side}")
    return {
        "runs": len(diffs),
        "max_abs_diff_1_s": max(diffs, default=None),
        "sign_wrong": wrong,
        "unresolved": unresolved,
        "resolution_1_s": resolution,
    }


def markdown(rows: list[dict], meta: dict) -> str:
    head = (
        "| controller | rate [Hz] | K_m crit hover [1/s] | K_m crit helix (3, 8, 16 s) "
        "| critical mode [Hz] | latency margin hover [ms] (ticks) | helix [ms] "
        "| latency mode [Hz] | slowest mode [1/s] | least damped osc. [Hz, zeta] |"
    )
    lines = [
        f"Written by `python -m tools.stability` on {meta['date']} ({meta['wall_s']:.0f} s wall, "
        f"{meta['cpu_s']:.0f} CPU s, load average {meta['load']}); vehicle `{VEHICLE}` "
        f"(K_m = {meta['km_nominal']:g} 1/s nominal).",
        "",
        head,
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        h = r["hover"]
        km, lat = h["km"], h["latency"]
        km_h = ", ".join(_f(x["km"]["km_crit_1_s"]) for x in r["helix"])
        lat_h = ", ".join(_f(x["latency"]["latency_margin_ms"], "{:.0f}") for x in r["helix"])
        cm = km.get("mode_at_crit") or {}
        lmode = lat.get("mode_at_first_unstable") or {}
        slow = h["modes"]["slowest"][0]
        osc = h["modes"]["least_damped_oscillation"] or {}
        lines.append(
            f"| {r['controller']} | {r['rate_hz']:g} | {_f(km['km_crit_1_s'], '{:.2f}')} "
            f"| {km_h} | {_f(cm.get('freq_hz'))} "
            f"| {_f(lat['latency_margin_ms'], '{:.0f}')} "
            f"({_f(lat['latency_margin_ticks'], '{:d}')}) | {lat_h} "
            f"| {_f(lmode.get('freq_hz'))} | {slow['growth_1_s']:.2f} "
            f"| {_f(osc.get('freq_hz'))}, {_f(osc.get('damping'), '{:.2f}')} |"
        )
    lines += [
        "",
        "Nonlinear confirmations (hover, started along the crossing mode, growth of the "
        "deviation [1/s]):",
        "",
        "| controller | rate [Hz] | condition | predicted | measured | diverged |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        for side, c in r["hover"]["confirm"].items():
            if side.startswith("km"):
                cond = f"K_m = {c['esc_gain_1_s']:.2f}"
            else:
                cond = f"latency {c['latency_steps']} ms"
            lines.append(
                f"| {r['controller']} | {r['rate_hz']:g} | {cond} "
                f"| {c['predicted_growth_1_s']:+.3f} "
                f"| {_f(c.get('measured_growth_1_s'), '{:+.3f}')} | {c.get('diverged')} |"
            )
    ag = confirmation_agreement(rows)
    if ag["runs"]:
        lines += [
            "",
            f"{ag['runs']} runs; largest |measured - predicted| {ag['max_abs_diff_1_s']:.3f} 1/s; "
            f"sign wrong where |predicted| >= {ag['resolution_1_s']} 1/s: "
            f"{', '.join(ag['sign_wrong']) or 'none'}; {ag['unresolved']} run(s) closer to the "
            "boundary than that.",
        ]
    return "\n".join(lines) + "\n"


def design_markdown(design: list[dict]) -> str:
    if not design:
        return ""
    a1s = sorted({d["A1_1_s"] for d in design})
    a2s = sorted({d["A2_1_s"] for d in design})
    at = {(d["A1_1_s"], d["A2_1_s"]): d for d in design}
    lines = [
        "",
        f"Design map ({DESIGN_BASE} at {DESIGN_RATE_HZ:g} Hz, hover; roll/pitch A1, A2 varied): "
        "K_m crit [1/s] / latency margin [ms] at the vehicle's K_m:",
        "",
        "| A1 \\ A2 | " + " | ".join(f"{a:g}" for a in a2s) + " |",
        "|---|" + "---|" * len(a2s),
    ]
    for a1 in a1s:
        cells = [
            f"{_f(at[(a1, a2)]['km_crit_1_s'], '{:.1f}')} / "
            f"{_f(at[(a1, a2)]['latency_margin_ms'], '{:.0f}')}"
            for a2 in a2s
        ]
        lines.append(f"| {a1:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], out: Path) -> list[Path]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    names = list(dict.fromkeys(r["controller"] for r in rows))
    paths = []
    for what, key, ylabel, fname in (
        ("km", "km_crit_1_s", "critical K_m [1/s] (stable above)", "stability_km.png"),
        ("latency", "latency_margin_ms", "latency margin [ms] (stable below)",
         "stability_latency.png"),
    ):  # fmt: skip
        fig, ax = plt.subplots(figsize=(6.4, 4.0))
        for i, n in enumerate(names):
            rs = [r for r in rows if r["controller"] == n]
            x = [r["rate_hz"] for r in rs]
            y = [r["hover"][what][key] for r in rs]
            y = [np.nan if v is None or (isinstance(v, float) and math.isinf(v)) else v for v in y]
            (line,) = ax.plot(x, y, "o-", label=f"{n} (hover)")
            hx = [[h[what][key] for h in r["helix"]] for r in rs]
            lo = [min((v for v in h if v is not None), default=np.nan) for h in hx]
            hi = [max((v for v in h if v is not None), default=np.nan) for h in hx]
            ax.vlines(np.array(x) * (1 + 0.02 * (i - 1.5)), lo, hi, color=line.get_color(),
                      alpha=0.6, lw=3, label=f"{n} (helix points)")  # fmt: skip
        ax.set_xscale("log")
        ax.set_xticks(RATES_HZ)
        ax.set_xticks([], minor=True)  # no log-scale minor labels over the rates
        ax.set_xticklabels([f"{r:g}" for r in RATES_HZ])
        ax.set_xlabel("controller rate [Hz]")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        paths.append(out / fname)
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


# ------------------------------------------------------------------------ main
def _map_job(args):
    return map_one(*args)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", default="runs/stability", help="output folder (created)")
    ap.add_argument(
        "--controllers",
        default=",".join(MAPPED),
        help="names of the study's controller list (tools/study_scenarios.py)",
    )
    ap.add_argument("--rates", default=",".join(f"{r:g}" for r in RATES_HZ))
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--no-confirm", action="store_true", help="skip the nonlinear runs")
    ap.add_argument("--no-design", action="store_true", help="skip the A1 x A2 design map")
    args = ap.parse_args(argv)
    from tools.study_runs import cpu_seconds
    from tools.study_scenarios import load_study_controller

    wall0, cpu0 = time.time(), cpu_seconds()
    load0 = _load()
    try:
        vehicle = load_config(VEHICLE, VehicleParams)
        names = [n for n in args.controllers.split(",") if n]
        controllers = {n: load_study_controller(n) for n in names}
        rates = [float(r) for r in args.rates.split(",") if r]
    except (ConfigError, KeyError, ValueError) as exc:
        print(f"stability: {exc}", file=sys.stderr)
        return 2
    jobs = [(n, controllers[n], vehicle, r) for n in names for r in rates]
    base = load_study_controller(DESIGN_BASE)
    djobs = [(base, vehicle, a1, a2) for a1 in DESIGN_A1 for a2 in DESIGN_A2]
    with ProcessPoolExecutor(max_workers=args.workers) as ex:
        # the slow rates first (more physics steps per period): better load balance
        order = sorted(range(len(jobs)), key=lambda i: jobs[i][3])
        mapped = list(ex.map(_map_job, [jobs[i] for i in order]))
        design = [] if args.no_design else list(ex.map(_design_job, djobs))
    rows = [None] * len(jobs)
    for i, r in zip(order, mapped, strict=True):
        rows[i] = r
    for r in rows:
        print(f"  {r['controller']:14s} {r['rate_hz']:5g} Hz: K_m crit "
              f"{_f(r['hover']['km']['km_crit_1_s'], '{:.2f}')}, latency margin "
              f"{_f(r['hover']['latency']['latency_margin_ms'], '{:.0f}')} ms "
              f"({r['cpu_s']:.1f} CPU s)", file=sys.stderr)  # fmt: skip
    if not args.no_confirm:
        run_confirmations(rows, controllers, vehicle, args.workers)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "wall_s": time.time() - wall0,
        "cpu_s": cpu_seconds() - cpu0,  # this process and its pools' workers
        "load": f"{load0} -> {_load()} on {_ncpu()} CPUs",
        "km_nominal": vehicle.esc_gain_1_s,
        "rates_hz": rates,
        "helix_times_s": HELIX_TIMES_S,
        "k_scan": K_SCAN,
        "latency_max_ms": LATENCY_MAX_MS,
        "confirm_s": CONFIRM_S,
    }
    meta["design"] = {"base": DESIGN_BASE, "rate_hz": DESIGN_RATE_HZ}
    (out / "stability.json").write_text(
        json.dumps({"meta": meta, "rows": rows, "design": design}, indent=1)
    )
    md = markdown(rows, meta) + design_markdown(design)
    (out / "stability.md").write_text(md)
    figs = plot(rows, out)
    print(md)
    print(f"{len(figs)} figures; results in {out}/ ({meta['wall_s']:.0f} s)")
    return 0


def _load() -> str:
    import os

    return f"{os.getloadavg()[0]:.1f}"


def _ncpu() -> int:
    import os

    return os.cpu_count() or 1


if __name__ == "__main__":
    sys.exit(main())
