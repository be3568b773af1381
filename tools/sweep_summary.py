"""The summary of a sweep's results: OUT/summary.md and OUT/figures/*.png.

- the failure probability of each controller with its Wilson score interval
  (95 %), overall and per grid point;
- the distributions of the study's metrics (tools/paper_study.py) over the
  runs that did not fail;
- heatmaps of the failure fraction over pairs of parameters (the spec's
  ``summary.heatmaps``, else the first two it varies; a drawn parameter is
  cut into quintiles);
- the worst runs, each with the commands that replay it alone, in process and
  over MAVLink in lockstep.
"""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from tools.sweep import read_results, replay_command
from tools.sweep_spec import PARAMETERS, Sweep

Z95 = 1.959963984540054  # two-sided 95 % normal quantile
DIST_METRICS = (
    ("rmse_3d_m", "RMSE 3D [m]"),
    ("max_err_after_startup_m", "max error after start-up [m]"),
    ("effort_cmd_U2U3_N2m2s", "commanded effort U2^2+U3^2 [N^2 m^2 s]"),
    ("effort_applied_U2U3_N2m2s", "applied effort [N^2 m^2 s]"),
    ("saturated_time_share", "share of ticks saturated"),
    ("max_tilt_deg", "max tilt [deg]"),
)


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def _fmt(v) -> str:
    if v is None:
        return "none"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def _arr(cols: dict, key: str) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in cols[key]], dtype=float)


def _groups(values: list, name: str) -> tuple[list, list[str]]:
    """Cell labels of a parameter: its distinct values if few, else quintile bins."""
    distinct = sorted({v for v in values if v is not None}) + ([None] if None in values else [])
    if len(distinct) <= 8:
        labels = [_fmt(v) for v in distinct]
        return [labels[distinct.index(v)] for v in values], labels
    x = np.array(values, dtype=float)
    edges = np.quantile(x, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0])
    labels = [f"{edges[i]:.2g}-{edges[i + 1]:.2g}" for i in range(5)]
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, 4)
    return [labels[i] for i in idx], labels


def write_summary(sweep: Sweep, out: Path) -> Path:
    """Write OUT/summary.md (and figures when matplotlib is there); -> its path."""
    cols = read_results(out)
    n = len(cols["run"])
    figs = out / "figures"
    lines = [
        f"# Sweep `{sweep.spec.name}`",
        "",
        f"Spec `{sweep.spec_path}` (sha256 {sweep.spec_sha256[:12]}), {n} of "
        f"{sweep.n_runs} runs in the dataset, written "
        f"{datetime.now(UTC).isoformat(timespec='seconds')} by tools/sweep_summary.py. "
        f"Scenario {sweep.scenario.duration_s:g} s at {sweep.scenario.physics_rate_hz:g} Hz "
        f"physics; {sweep.n_grid} grid point(s) x {sweep.spec.samples} sample(s) x "
        f"{len(sweep.controllers)} controller(s).",
        "",
        "A run fails if it diverges (position error > 20 m, or tilt > 80 deg)"
        + (
            f" or its max error after start-up exceeds {lim:g} m"
            if (lim := sweep.spec.failure.max_err_after_startup_m)
            else ""
        )
        + ". Intervals: Wilson score, 95 %.",
        "",
        "Varied: "
        + (
            ", ".join(_describe(sweep, name) for name in sweep.grid_names + sweep.dist_names)
            or "nothing"
        )
        + ".",
        "",
        "## Failure probability",
        "",
        "| controller | runs | failed | P(fail) | 95 % interval |",
        "|---|---|---|---|---|",
    ]
    ctrl = np.array(cols["controller"])
    failed = np.array(cols["failed"], dtype=bool)
    names = [c for c, _ in sweep.controllers]
    for c in names:
        m = ctrl == c
        k, nn = int(failed[m].sum()), int(m.sum())
        lo, hi = wilson(k, nn)
        p = k / nn if nn else math.nan
        lines.append(f"| {c} | {nn} | {k} | {p:.4f} | [{lo:.4f}, {hi:.4f}] |")
    if sweep.grid_names:
        lines += ["", "### Per grid point", ""]
        head = " | ".join(sweep.grid_names)
        lines.append(f"| {head} | " + " | ".join(f"{c} P(fail) [95 %]" for c in names) + " |")
        lines.append("|" + "---|" * (len(sweep.grid_names) + len(names)))
        gp = np.array(cols["grid_point"])
        for g, point in enumerate(sweep.grid_points):
            cells = []
            for c in names:
                m = (gp == g) & (ctrl == c)
                k, nn = int(failed[m].sum()), int(m.sum())
                lo, hi = wilson(k, nn)
                cells.append(f"{k}/{nn} [{lo:.3f}, {hi:.3f}]")
            vals = " | ".join(_fmt(point[nm]) for nm in sweep.grid_names)
            lines.append(f"| {vals} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "## Metric distributions (runs that did not fail)",
        "",
        "| metric | controller | n | p5 | median | p95 | max |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, label in DIST_METRICS:
        if key not in cols:
            continue
        x = _arr(cols, key)
        for c in names:
            v = x[(ctrl == c) & ~failed & np.isfinite(x)]
            if v.size == 0:
                lines.append(f"| {label} | {c} | 0 | | | | |")
                continue
            q = np.percentile(v, [5, 50, 95])
            lines.append(
                f"| {label} | {c} | {v.size} | {q[0]:.4g} | {q[1]:.4g} | {q[2]:.4g} | "
                f"{v.max():.4g} |"
            )
    pictures = _figures(sweep, cols, figs, names)
    if pictures:
        lines += ["", "## Figures", ""] + [f"![{p.stem}](figures/{p.name})" for p in pictures]
    lines += _worst(sweep, cols, out)
    path = out / "summary.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _describe(sweep: Sweep, name: str) -> str:
    ps = getattr(sweep.spec.parameters, name)
    if ps.grid is not None:
        return f"{name} grid {[v for v in ps.grid]}"
    if ps.uniform is not None:
        return f"{name} uniform [{ps.uniform[0]:g}, {ps.uniform[1]:g}]"
    if ps.normal is not None:
        return f"{name} normal (mean {ps.normal[0]:g}, std {ps.normal[1]:g})"
    return f"{name} log-uniform [{ps.log_uniform[0]:g}, {ps.log_uniform[1]:g}]"


def heatmap_pairs(sweep: Sweep) -> list[tuple[str, str]]:
    if sweep.spec.summary.heatmaps:
        return [tuple(p) for p in sweep.spec.summary.heatmaps]
    varied = sweep.grid_names + sweep.dist_names
    return [(varied[0], varied[1])] if len(varied) >= 2 else []


def failure_table(cols: dict, a: str, b: str, controller: str):
    """(labels of a, labels of b, failed counts, run counts) for one controller."""
    ga, la = _groups(cols[a], a)
    gb, lb = _groups(cols[b], b)
    k = np.zeros((len(la), len(lb)))
    n = np.zeros((len(la), len(lb)))
    for ca, cb, c, f in zip(ga, gb, cols["controller"], cols["failed"], strict=True):
        if c != controller:
            continue
        i, j = la.index(ca), lb.index(cb)
        n[i, j] += 1
        k[i, j] += bool(f)
    return la, lb, k, n


def _figures(sweep: Sweep, cols: dict, figs: Path, names: list[str]) -> list[Path]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    figs.mkdir(parents=True, exist_ok=True)
    paths = []
    ctrl = np.array(cols["controller"])
    failed = np.array(cols["failed"], dtype=bool)
    keys = [(k, lab) for k, lab in DIST_METRICS if k in cols]
    fig, axes = plt.subplots(2, 3, figsize=(11, 6))
    for ax, (key, label) in zip(axes.ravel(), keys, strict=False):
        x = _arr(cols, key)
        ok = ~failed & np.isfinite(x)
        if not ok.any():
            ax.set_visible(False)
            continue
        v = x[ok]
        spread = v.min() > 0.0 and v.max() > 100.0 * v.min()  # over decades: log bins
        bins = np.geomspace(v.min(), v.max(), 31) if spread else np.histogram_bin_edges(v, bins=30)
        for c in names:
            ax.hist(x[ok & (ctrl == c)], bins=bins, histtype="step", label=c)
        if spread:
            ax.set_xscale("log")
        ax.set_title(label, fontsize=9)
        ax.tick_params(labelsize=8)
    axes.ravel()[0].legend(fontsize=8)
    fig.suptitle(f"{sweep.spec.name}: metrics of the runs that did not fail", fontsize=10)
    fig.tight_layout()
    paths.append(figs / "metrics.png")
    fig.savefig(paths[-1], dpi=80)
    plt.close(fig)
    for a, b in heatmap_pairs(sweep):
        fig, axes = plt.subplots(
            1, len(names), figsize=(3.6 * len(names) + 1.2, 3.4), squeeze=False, sharey=True
        )
        for col, (ax, c) in enumerate(zip(axes[0], names, strict=True)):
            la, lb, k, n = failure_table(cols, a, b, c)
            with np.errstate(invalid="ignore", divide="ignore"):
                frac = k / n
            im = ax.imshow(frac, vmin=0.0, vmax=1.0, cmap="viridis", origin="lower", aspect="auto")
            for i in range(len(la)):
                for j in range(len(lb)):
                    if n[i, j]:
                        ax.text(j, i, f"{int(k[i, j])}/{int(n[i, j])}", ha="center",
                                va="center", fontsize=7, color="w")  # fmt: skip
            ax.set_xticks(range(len(lb)), lb, fontsize=7, rotation=30, ha="right")
            ax.set_yticks(range(len(la)), la, fontsize=7)
            ax.set_xlabel(b, fontsize=8)
            if col == 0:
                ax.set_ylabel(a, fontsize=8)
            ax.set_title(f"{c}: failed / runs", fontsize=9)
        fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8, label="failure fraction")
        paths.append(figs / f"heatmap_{a}_{b}.png")
        fig.savefig(paths[-1], dpi=80, bbox_inches="tight")
        plt.close(fig)
    return paths


def _worst(sweep: Sweep, cols: dict, out: Path) -> list[str]:
    """The worst runs: failed first, then the largest error after start-up."""
    n_worst = sweep.spec.summary.worst
    if not n_worst:
        return []
    err = _arr(cols, "max_err_after_startup_m")
    err = np.where(np.isfinite(err), err, np.inf)
    order = sorted(range(len(cols["run"])), key=lambda i: (not cols["failed"][i], -err[i]))
    varied = sweep.grid_names + sweep.dist_names
    lines = [
        "",
        f"## The {min(n_worst, len(order))} worst runs",
        "",
        "| run | controller | "
        + " | ".join(varied)
        + " | diverged at [s] | max err after start-up [m] | RMSE 3D [m] |",
        "|" + "---|" * (len(varied) + 5),
    ]
    cmds = []
    for i in order[:n_worst]:
        r = cols["run"][i]
        vals = " | ".join(_fmt(cols[v][i]) for v in varied)
        lines.append(
            f"| {r} | {cols['controller'][i]} | {vals} | {_fmt(cols['diverged_at_s'][i])} | "
            f"{_fmt(cols['max_err_after_startup_m'][i])} | {_fmt(cols['rmse_3d_m'][i])} |"
        )
        cmds += [
            f"run {r}:",
            f"    {replay_command(sweep, r, out)}",
            f"    {replay_command(sweep, r, out, mavlink=True)}",
        ]
    lines += [
        "",
        "Replay each alone (in process; over MAVLink in lockstep):",
        "",
        "```",
        *cmds,
        "```",
    ]
    return lines


__all__ = ["PARAMETERS", "failure_table", "heatmap_pairs", "wilson", "write_summary"]
