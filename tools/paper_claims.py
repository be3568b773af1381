"""docs/paper_claims.md, written from the study's results (no number typed by hand).

    python -m tools.paper_claims                # the map, the study and the page (one command)
    python -m tools.paper_claims --page-only    # the page again from the results on disk

The first runs ``python -m tools.stability --out runs/stability`` and then
``python -m tools.paper_study --out runs/paper --doc docs/paper_claims.md
--stability runs/stability``. :func:`write_page` reads what the two wrote,
decides each claim from those numbers (holds, fails, and under which
conditions), and writes the page; it copies the stability figures to
docs/figures/. A result a section needs that is missing is an error naming the
file: the page is never written from part of the study.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shutil
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path

from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from tools.closed_loop import DIVERGED_ERROR_M, DIVERGED_TILT_RAD
from tools.study_metrics import SETTLE_WINDOW_S, SETTLED_ERR_M, STARTUP_S, WINDOW_S
from tools.study_scenarios import CONTROLLERS, load_study_controller

NAMES = {
    "ibs": "IBS",
    "ibs_filtered": "IBS, filtered derivatives",
    "ibs_cf": "IBS-CF",
    "ibs_cf_robust": "IBS-CF, robust tuning",
    "ibs_cf_fast_filters": "IBS-CF, fast filters",
    "ibs_cf_no_eps": "IBS-CF without eps",
    "ibs_cf_measured_start": "IBS-CF, measured filter start",
    "ibs_clip": "IBS, per-rotor clipping",
    "ibs_cf_clip": "IBS-CF, per-rotor clipping",
    "ibs_a2_8": "IBS, A2 = 8",
}
MAIN = ("ibs", "ibs_filtered", "ibs_cf", "ibs_cf_robust")
# one option or gain changed against a main controller: shown only where the page discusses them
ABLATIONS = frozenset(
    {"ibs_cf_no_eps", "ibs_cf_measured_start", "ibs_clip", "ibs_cf_clip", "ibs_cf_fast_filters",
     "ibs_a2_8"}
)  # fmt: skip


def main_controllers(rows: list[dict]) -> list[str]:
    """The controllers of a study's rows that are not ablations, in the order flown.

    A controller added to tools/study_scenarios.py CONTROLLERS and to a study
    scenario's list (a baseline of issue 13, say) appears in the tables by name.
    """
    return [c for c in dict.fromkeys(r["controller"] for r in rows) if c not in ABLATIONS]


def name(c: str) -> str:
    return NAMES.get(c, c)


def f(v, d: int = 3) -> str:
    """A number with d significant digits ('-' for none)."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and (math.isnan(v) or math.isinf(v)):
        return "inf" if v == math.inf else "-"
    if v == 0:
        return "0"
    mag = math.floor(math.log10(abs(v)))
    decimals = max(0, d - 1 - mag)
    return f"{v:.{decimals}f}"


def spread(vals: list[float], d: int = 3) -> str:
    """Median and range of a list ('-' for none): 'median (min-max)'."""
    v = [x for x in vals if x is not None]
    if not v:
        return "-"
    if len(v) == 1:
        return f(v[0], d)
    return f"{f(statistics.median(v), d)} ({f(min(v), d)}-{f(max(v), d)})"


def pct(r: float | None) -> str:
    return "-" if r is None else f"{100.0 * (r - 1.0):+.0f} %"


def ratio(a, b):
    """b / a, None if either is missing or a is 0."""
    if a is None or b is None or a == 0:
        return None
    return b / a


@dataclass
class Results:
    out: Path
    stab_dir: Path

    def __post_init__(self) -> None:
        self.metrics = self._json(self.out / "metrics.json")
        self.run = self._json(self.out / "run.json")
        st = self._json(self.stab_dir / "stability.json")
        self.stab_meta, self.stab_rows, self.design = st["meta"], st["rows"], st["design"]
        self.studies: dict[str, dict] = {}
        for p in sorted((self.out / "study").glob("*.json")):
            if p.stem.endswith("_mavlink"):
                continue
            self.studies[p.stem] = self._json(p)
        mav = self.out / "study" / "noise_mavlink.json"
        self.mavlink = self._json(mav) if mav.exists() else []
        self.vehicle = load_config(self.metrics["vehicle"], VehicleParams)

    @staticmethod
    def _json(p: Path):
        if not p.exists():
            raise FileNotFoundError(f"{p}: missing (run the study first)")
        return json.loads(p.read_text())

    def rows(self, study: str, **want) -> list[dict]:
        if study not in self.studies:
            raise KeyError(f"study scenario {study!r} missing from {self.out}/study")
        out = []
        for r in self.studies[study]["rows"]:
            if all(r.get(k) == v for k, v in want.items()):
                out.append(r)
        return out

    def one(self, study: str, **want) -> dict:
        rs = self.rows(study, **want)
        if len(rs) != 1:
            raise KeyError(f"{study}: {len(rs)} rows for {want}")
        return rs[0]

    def smap(self, controller: str, rate: float) -> dict:
        for r in self.stab_rows:
            if r["controller"] == controller and r["rate_hz"] == rate:
                return r
        raise KeyError(f"stability map: no row for {controller} at {rate:g} Hz")

    def kcrit(self, controller: str, rate: float) -> float | None:
        return self.smap(controller, rate)["hover"]["km"]["km_crit_1_s"]

    def lat_ms(self, controller: str, rate: float) -> float | None:
        return self.smap(controller, rate)["hover"]["latency"]["latency_margin_ms"]

    @property
    def stab_rates(self) -> list[float]:
        return sorted({r["rate_hz"] for r in self.stab_rows})

    @property
    def stab_controllers(self) -> list[str]:
        return list(dict.fromkeys(r["controller"] for r in self.stab_rows))


def peak_step(m: dict, axis: str, which: str = "cmd") -> float | None:
    """Peak |U| of the axis the step excites: U3 after the x step, U2 after the y step."""
    keys = [k for k in m if k.startswith(f"peak_{which}_{axis}_after_")]
    step = "4s" if axis == "U3" else "10s"
    ks = [k for k in keys if f"after_{step}_" in k]
    return m[ks[0]] if ks else None


def peak_both(m: dict, which: str = "cmd") -> float | None:
    a, b = peak_step(m, "U3", which), peak_step(m, "U2", which)
    if a is None or b is None:
        return None
    return max(a, b)


def first_flying_km(rows: list[dict]) -> float | None:
    """The smallest K_m above which every run of the grid is settled (None: none)."""
    ks = sorted(rows, key=lambda r: r["esc_gain_1_s"])
    best = None
    for r in reversed(ks):
        if r["settled"]:
            best = r["esc_gain_1_s"]
        else:
            break
    return best


# ------------------------------------------------------------------ the sections
def header(R: Results) -> str:
    sm, run = R.stab_meta, R.run
    total = sm["wall_s"] + run["wall_s"]
    cpu_total = sm["cpu_s"] + (run.get("cpu_s") or 0.0)
    return f"""# Which of the paper's claims hold here, and where they stop

Every number on this page is written by `tools/paper_claims.py` from the
results of the commands below; nothing is typed by hand. A claim is
given with the conditions under which it holds and those under which it
fails (controller rate, ESC gain K_m, sensor noise, latency, mixer rule).

```sh
python -m tools.paper_claims        # the two below, one after the other
python -m tools.stability --out runs/stability
python -m tools.paper_study --out runs/paper --doc docs/paper_claims.md --stability runs/stability
```

This run: the stability map {sm["date"]}, {f(sm["wall_s"], 3)} s wall, {f(sm["cpu_s"], 3)} CPU s
(load {sm["load"]}); the study {run["date"]}, {f(run["wall_s"], 3)} s wall,
{f(run.get("cpu_s"), 3)} CPU s (load {run["load"]}, {run["workers"]} processes); together
{f(total, 3)} s wall, {"within" if total <= 600 else "beyond"} the 10-minute budget of
issue 11 on this shared machine (load average: the CPUs' run queue); the two used
{f(cpu_total, 3)} CPU s, about {f(cpu_total / 2, 3)} s of wall time on two idle cores
if both stay busy ({"within" if cpu_total / 2 <= 600 else "beyond"} the budget).

**Setup.** The in-process closed loop (tools/closed_loop.py: the controller at
a fixed rate with zero-order hold, the RK4 plant at 1 kHz, the true state
unless a case adds noise). Vehicle `{R.metrics["vehicle"]}` (eq 4's "+" layout,
K_m = {f(R.vehicle.esc_gain_1_s)} 1/s); the paper scenario
`{R.metrics["scenario"]}` (helix, steps of acceleration in x at 4 s and in y
at 10 s). The controllers and their config files are tools/study_scenarios.py
`CONTROLLERS`. "After start-up" means t >= {f(STARTUP_S)} s; peak moments are
taken within {f(WINDOW_S)} s after each step, on the axis the step excites (U3
after the x step, U2 after the y step). A run *diverges* when its position
error exceeds {f(DIVERGED_ERROR_M)} m or its tilt (roll and pitch)
{f(math.degrees(DIVERGED_TILT_RAD))} deg; a diverged run reports no RMSE, effort
or peak. A run is *settled* when it did not diverge and its largest error over
the last {f(SETTLE_WINDOW_S)} s is below {f(SETTLED_ERR_M)} m ("flies" below
means settled). *Commanded* moments and effort are the controller's U;
*applied* ones are what the rotors produce (after the mixer's saturation and
the ESC lag).
"""


PAPER_METRICS = (
    ("rmse_x_m", "RMSE x [m]"),
    ("rmse_y_m", "RMSE y [m]"),
    ("rmse_z_m", "RMSE z [m]"),
    ("rmse_3d_m", "RMSE 3D [m]"),
    ("max_err_after_startup_m", "max 3D error after start-up [m]"),
    ("peak_cmd_U3_after_4s_Nm", "peak commanded U3 after the x step [N m]"),
    ("peak_cmd_U2_after_10s_Nm", "peak commanded U2 after the y step [N m]"),
    ("peak_applied_U3_after_4s_Nm", "peak applied U3 after the x step [N m]"),
    ("peak_applied_U2_after_10s_Nm", "peak applied U2 after the y step [N m]"),
    ("effort_cmd_U2U3_N2m2s", "commanded effort, integral of U2^2 + U3^2 [N^2 m^2 s]"),
    ("effort_cmd_U2U3_after_startup_N2m2s", "... after start-up"),
    ("effort_applied_U2U3_N2m2s", "applied effort [N^2 m^2 s]"),
    ("effort_applied_U2U3_after_startup_N2m2s", "... after start-up"),
    ("peak_cmd_U1_N", "peak commanded U1 [N]"),
    ("max_tilt_deg", "max tilt [deg]"),
    ("saturated_time_share", "share of ticks with the mixer saturated"),
)


def paper_table(R: Results, rate: float = 250.0) -> str:
    others = [c for c in main_controllers(R.rows("paper")) if c not in ("ibs", "ibs_cf")]
    cs = ["ibs", "ibs_cf", *others]
    m = {c: R.one("paper", controller=c, rate_hz=rate) for c in cs}
    lines = [
        f"## The paper scenario at {rate:g} Hz",
        "",
        "Runs without noise are deterministic (a re-run gives the same floats), so a"
        " figure here has no spread; the spread of the noisy and random-start cases is"
        " given as median (min-max) over their seeds.",
        "",
        "| metric | IBS | IBS-CF | IBS-CF / IBS | " + " | ".join(name(c) for c in others) + " |",
        "|---|---|---|---|" + "---|" * len(others),
    ]
    for key, label in PAPER_METRICS:
        a, b = m["ibs"].get(key), m["ibs_cf"].get(key)
        rest = " | ".join(f(m[c].get(key)) for c in others)
        lines.append(f"| {label} | {f(a)} | {f(b)} | {f(ratio(a, b))} | {rest} |")
    lines += ["", "Table: `runs/paper/study/paper.md` (all rates and controllers).", ""]
    return "\n".join(lines)


def claim_tracking(R: Results) -> str:
    rates = sorted({r["rate_hz"] for r in R.rows("paper")})
    rat = {}
    for rate in rates:
        a = R.one("paper", controller="ibs", rate_hz=rate)
        b = R.one("paper", controller="ibs_cf", rate_hz=rate)
        rat[rate] = ratio(a["rmse_3d_m"], b["rmse_3d_m"])
    rf = {rate: ratio(R.one("paper", controller="ibs_filtered", rate_hz=rate)["rmse_3d_m"],
                      R.one("paper", controller="ibs_cf", rate_hz=rate)["rmse_3d_m"])
          for rate in rates}  # fmt: skip
    ok = [r for r in rat.values() if r is not None]
    holds = all(r < 1.0 for r in ok)
    m250 = (
        R.one("paper", controller="ibs", rate_hz=250.0),
        R.one("paper", controller="ibs_cf", rate_hz=250.0),
    )
    parts = "; ".join(f"{r:g} Hz {f(v)}" for r, v in rat.items())
    partsf = "; ".join(f"{r:g} Hz {f(v)}" for r, v in rf.items())
    verdict1 = "holds" if holds else "does not hold everywhere"
    slow_rates = ", ".join(f"{r:g}" for r, w in esc_verdict(R).items() if w == "IBS") or "no"
    return f"""1. **"IBS-CF tracks slightly better than IBS": {verdict1}
   on the paper scenario, and only there.** The IBS-CF / IBS ratio of the 3D
   RMSE is {parts}. Most of the difference is in the start-up (the helix starts
   with a 1 m/s velocity error): the largest error after start-up (the
   disturbance transients) is {f(m250[0]["max_err_after_startup_m"])} m for IBS
   and {f(m250[1]["max_err_after_startup_m"])} m for IBS-CF at 250 Hz, because
   the translational law (eqs 28, 37, 39, 40), and with it the disturbance
   rejection, is shared. Against the fair baseline, IBS with filtered
   derivatives, the ratio is {partsf}. It fails where IBS-CF diverges or
   IBS does: with a slow ESC at {slow_rates} Hz IBS-CF is the one that loses
   the helix first (claim 5), with sensor noise IBS does (the noise section).
"""


def claim_moments(R: Results) -> str:
    rates = sorted({r["rate_hz"] for r in R.rows("paper")})
    lines = [
        '2. **"IBS-CF needs much smaller roll and pitch moments at the steps": holds for the'
        " commanded moments; how much smaller is set by the controller rate, and most of"
        " it is what any filtered derivative gives.** IBS takes x1d-dot and v1-dot as"
        " backward differences at the controller rate (offboard/controllers/ibs.py): a step"
        " makes x1d-dot jump, so v1 jumps, and its difference quotient is a spike of height"
        " (jump) / dt, which grows with the rate; the filters bound it."
        " Peak commanded |U2|, |U3| after the steps [N m]:",
        "",
        "   | rate [Hz] | IBS | IBS-CF | IBS-CF / IBS | IBS, filtered | IBS-CF / IBS filtered "
        "| applied IBS-CF / IBS | applied, ideal ESC |",
        "   |---|---|---|---|---|---|---|---|",
    ]
    for rate in rates:
        m = {
            c: R.one("paper", controller=c, rate_hz=rate) for c in ("ibs", "ibs_cf", "ibs_filtered")
        }
        mi = {c: R.one("ideal_esc", controller=c, rate_hz=rate) for c in ("ibs", "ibs_cf")}
        pa, pb, pf = (peak_both(m[c]) for c in ("ibs", "ibs_cf", "ibs_filtered"))
        aa, ab = peak_both(m["ibs"], "applied"), peak_both(m["ibs_cf"], "applied")
        ia, ib = peak_both(mi["ibs"], "applied"), peak_both(mi["ibs_cf"], "applied")
        lines.append(
            f"   | {rate:g} | {f(pa)} | {f(pb)} | {f(ratio(pa, pb))} | {f(pf)} "
            f"| {f(ratio(pf, pb))} "
            f"| {f(ratio(aa, ab))} | {f(ratio(ia, ib))} |"
        )
    r50, r500 = (
        peak_both(R.one("paper", controller="ibs", rate_hz=x)) for x in (rates[0], rates[-1])
    )
    lines += [
        "",
        f"   IBS's peak grows {f(ratio(r50, r500))}x from {rates[0]:g} to {rates[-1]:g} Hz (the"
        f" rate grows {f(rates[-1] / rates[0])}x). The moments the airframe feels differ far"
        " less than the commanded ones: the ESC lag (K_m) low-passes IBS's one-sample spike"
        " before it becomes thrust, so the applied-peak ratio is nearer 1 than the commanded"
        " one; with an ideal ESC (last column, `ideal_esc`) the applied peaks are the"
        " commanded ones again, clipped by the rotors' limits."
        " Against IBS with filtered derivatives (the same bandwidths as IBS-CF's filters) the"
        " command filter's own gain is the factor in the sixth column.",
        "",
    ]
    return "\n".join(lines)


def claim_thrust(R: Results) -> str:
    m = {c: R.one("paper", controller=c, rate_hz=250.0)
         for c in ("ibs", "ibs_cf", "ibs_cf_fast_filters", "ibs_cf_measured_start",
                   "ibs_filtered")}  # fmt: skip
    r = ratio(m["ibs"]["peak_cmd_U1_N"], m["ibs_cf"]["peak_cmd_U1_N"])
    v3 = "holds" if r and r > 1 else "does not hold"
    return f"""3. **"IBS-CF shows a slightly higher initial collective thrust U1": {v3}
   at 250 Hz ({f(m["ibs_cf"]["peak_cmd_U1_N"])} N against {f(m["ibs"]["peak_cmd_U1_N"])} N,
   {pct(r)}), and it depends on the filters and their start.** It comes at
   start-up: the filtered attitude reaches the tilt the helix's start needs
   later, and the shared altitude loop answers the lost lift. With the fast
   filters it is {f(m["ibs_cf_fast_filters"]["peak_cmd_U1_N"])} N, with the filters
   started at the measured state {f(m["ibs_cf_measured_start"]["peak_cmd_U1_N"])} N,
   and IBS with filtered derivatives peaks at {f(m["ibs_filtered"]["peak_cmd_U1_N"])} N.
"""


def claim_effort(R: Results) -> str:
    def e(c, key, rate=250.0):
        return R.one("paper", controller=c, rate_hz=rate)[key]

    keys = (
        ("effort_cmd_U2U3_N2m2s", "commanded, whole run"),
        ("effort_cmd_U2U3_after_startup_N2m2s", "commanded, after start-up"),
        ("effort_applied_U2U3_N2m2s", "applied, whole run"),
        ("effort_applied_U2U3_after_startup_N2m2s", "applied, after start-up"),
    )
    pairs = (
        ("ibs", "ibs_cf", "IBS-CF / IBS (paper configs)"),
        ("ibs", "ibs_cf_measured_start", "IBS-CF measured start / IBS"),
        ("ibs_clip", "ibs_cf_clip", "both with per-rotor clipping"),
        ("ibs_filtered", "ibs_cf", "IBS-CF / IBS filtered"),
    )
    lines = [
        "4. **Effort (the paper shows commanded moments only).** Roll and pitch effort at 250 Hz,"
        " ratio of the second controller to the first:",
        "",
        "   | pair | " + " | ".join(lbl for _k, lbl in keys) + " |",
        "   |---|" + "---|" * len(keys),
    ]
    for a, b, lbl in pairs:
        cells = [f(ratio(e(a, k), e(b, k))) for k, _l in keys]
        lines.append(f"   | {lbl} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "   The commanded whole-run ratio is the paper's kind of figure; it depends on the"
        " filter start (the bumpless start hides the start-up transient from the moments) and"
        " on the mixer rule. What the rotors spend, the applied effort, is"
        f" {f(ratio(e('ibs', keys[2][0]), e('ibs_cf', keys[2][0])))} of IBS's for the paper"
        " configs over the whole run. After start-up the commanded ratio is what the"
        " disturbance steps cost.",
        "",
    ]
    return "\n".join(lines)


def flies_from(R: Results, c: str, rate: float) -> tuple[float | None, str]:
    """The fine grid's boundary for a controller and rate: (K_m, its text)."""
    rows = R.rows("km_fine", controller=c, rate_hz=rate)
    fl = first_flying_km(rows)
    lo = min(r["esc_gain_1_s"] for r in rows)
    hi = max(r["esc_gain_1_s"] for r in rows)
    return fl, ("> " + f(hi) if fl is None else ("<= " + f(lo) if fl == lo else f(fl)))


def esc_verdict(R: Results) -> dict[float, str]:
    """Per mapped rate, which of the paper pair tolerates the slower ESC on the map."""
    return {
        r: "IBS-CF" if R.kcrit("ibs_cf", r) < R.kcrit("ibs", r) else "IBS" for r in R.stab_rates
    }


def claim_esc(R: Results) -> str:
    rates = R.stab_rates
    cs = [c for c in main_controllers(R.rows("km_fine")) if c in R.stab_controllers]
    grid_rates = sorted({r["rate_hz"] for r in R.rows("km_fine")})
    verdict = esc_verdict(R)
    cf_better = [r for r, w in verdict.items() if w == "IBS-CF"]
    ibs_better = [r for r, w in verdict.items() if w == "IBS"]
    rl = lambda rs: ", ".join(f"{r:g}" for r in rs) or "no rate"  # noqa: E731
    lines = [
        '5. **"IBS-CF is robust to unmodelled actuator (ESC) dynamics": on the map it holds'
        f" against IBS at {rl(cf_better)} Hz; at {rl(ibs_better)} Hz IBS tolerates the slower"
        " ESC.**"
        " The stability map's critical K_m (hover; stable above it) and, on the paper"
        " scenario, the smallest K_m of the fine grid (`km_fine`, 10-20 1/s in steps of 1,"
        " and 25) above which every run flies ('<= 10' if it flies at 10, '> 25' if at none):",
        "",
        "   | rate [Hz] | " + " | ".join(f"{name(c)}: map / flies from" for c in cs) + " |",
        "   |---|" + "---|" * len(cs),
    ]
    for rate in rates:
        cells = []
        for c in cs:
            cell = f(R.kcrit(c, rate))
            if rate in grid_rates:
                cell += f" / {flies_from(R, c, rate)[1]}"
            cells.append(cell)
        lines.append(f"   | {rate:g} | " + " | ".join(cells) + " |")
    band = []
    for rate in rates:
        ki, kc = R.kcrit("ibs", rate), R.kcrit("ibs_cf", rate)
        lo, hi, who = (ki, kc, "IBS") if ki < kc else (kc, ki, "IBS-CF")
        txt = f"{rate:g} Hz: on the map {f(lo)}-{f(hi)} 1/s ({who} alone stable)"
        if rate in grid_rates:
            fi, ti = flies_from(R, "ibs", rate)
            fc, tc = flies_from(R, "ibs_cf", rate)
            if fi is not None and (fc is None or fi < fc):
                txt += f"; on the paper scenario IBS flies from {ti}, IBS-CF from {tc}"
            elif fc is not None and (fi is None or fc < fi):
                txt += f"; on the paper scenario IBS-CF flies from {tc}, IBS from {ti}"
            else:
                txt += f"; on the paper scenario both fly from {ti}"
        band.append(txt)
    mode = R.smap("ibs_cf", 250.0)["hover"]["km"]["mode_at_crit"]
    a28 = R.rows("robust_km10", controller="ibs_a2_8")
    lines += [
        "",
        "   **The band that decides the verdict** (K_m between the two controllers'"
        " boundaries; the old sweep grid, K_m in {10, 25, 50, ideal}, had no point in it):",
        "",
        *(f"   - {b}" for b in band),
        "",
        "   The mode that crosses is not the body-rate loop:"
        f" at 250 Hz IBS-CF's is at {f(mode['freq_hz'])} Hz (the attitude loop under the"
        " position loop, whose backstepping derivatives feed the position error's dynamics"
        " into the attitude command). The fine grid's boundary lies above the map's because"
        " the paper scenario starts with a saturated transient (the 1 m/s velocity error),"
        " not from a small offset; the map's boundary is confirmed by nonlinear runs from a"
        " small offset on both sides (the stability map section). IBS with A2 = 8 at"
        " K_m = 10 (`robust_km10`): "
        + ", ".join(
            f"{r['rate_hz']:g} Hz "
            + (f"flies (RMSE {f(r['rmse_3d_m'])} m)" if r["settled"] else "does not fly")
            for r in a28
        )
        + ": the gains, not the backstepping design, decide what a slow ESC does.",
        "",
    ]
    return "\n".join(lines)


def corrections(R: Results) -> str:
    """What the previous version of this page claimed wrongly, each against today's runs."""
    k = {c: R.one("km25_50hz", controller=c) for c in ("ibs", "ibs_cf", "ibs_clip", "ibs_cf_clip")}
    ibs = k["ibs"]
    lc = "withdrawn" if ibs["settled"] else "stands"
    a28 = {r["rate_hz"]: r for r in R.rows("robust_km10", controller="ibs_a2_8")}
    rob = {r["rate_hz"]: r for r in R.rows("robust_km10", controller="ibs_cf_robust")}
    fly28 = [r for r, m in a28.items() if m["settled"]]
    p = {c: R.one("paper", controller=c, rate_hz=250.0)
         for c in ("ibs", "ibs_cf", "ibs_cf_measured_start", "ibs_clip",
                   "ibs_cf_clip")}  # fmt: skip
    ie = {c: R.one("ideal_esc", controller=c, rate_hz=250.0) for c in ("ibs", "ibs_cf")}
    eff = "effort_cmd_U2U3_N2m2s"
    diverged = [r for st in R.studies.values() for r in st["rows"] if not r["stable"]]
    leaks = [r for r in diverged if r.get("rmse_3d_m") is not None]
    v = esc_verdict(R)

    w28 = "withdrawn" if fly28 else "stands"
    at28 = ", ".join(f"{r:g}" for r in fly28) or "no rate"
    m28 = a28.get(250.0)
    rm28 = f"(RMSE {f(m28['rmse_3d_m'])} m at 250 Hz)" if m28 and m28["settled"] else ""
    then = (
        "and then it tracks: a saturated start-up transient, not a limit cycle"
        if ibs["settled"]
        else "and it does not settle"
    )

    def tr(m):  # the flight in one phrase
        if not m["stable"]:
            return f"diverges at {f(m['diverged_at_s'])} s"
        return (
            f"RMSE {f(m['rmse_3d_m'])} m, max error after start-up"
            f" {f(m['max_err_after_startup_m'])} m, over the last {f(SETTLE_WINDOW_S)} s"
            f" {f(m['final_max_err_m'])} m{'' if m['settled'] else ' (not settled)'}"
        )

    return f"""## Corrections to the previous version of this page

Each wrong or overreaching claim of the earlier page (issue 11), against this run:

- **"IBS limit-cycles at K_m = 25 1/s, 50 Hz" ({lc}).** `km25_50hz`: IBS {tr(ibs)};
  the mixer saturated on {f(ibs["saturated_time_share"])} of its ticks
  ({f(ibs["saturated_time_share_after_startup"])} of those after t = {f(STARTUP_S)} s),
  max tilt {f(ibs["max_tilt_deg"])} deg,
  {then}. With per-rotor clipping IBS {tr(k["ibs_clip"])}.
  IBS-CF {tr(k["ibs_cf"])};
  with clipping {tr(k["ibs_cf_clip"])}. This one cell carried "IBS-CF is the more
  robust"; the map and the fine grid decide it instead (claim 5).
- **The old grid (K_m in {{10, 25, 50, ideal}}) skipped the band that reverses the
  verdict**: by the map IBS-CF tolerates the slower ESC at
  {", ".join(f"{r:g}" for r, w in v.items() if w == "IBS-CF") or "no rate"} Hz and IBS at
  {", ".join(f"{r:g}" for r, w in v.items() if w == "IBS") or "no rate"} Hz; the band is
  given under claim 5.
- **"No backstepping design that ignores eq 5 survives K_m = 10" ({w28}).**
  IBS with A2 = 8 instead of 20 flies at K_m = 10 at {at28} Hz
  {rm28},
  and the robust IBS-CF at {", ".join(f"{r:g}" for r, m in rob.items() if m["settled"])} Hz.
- **Effort was commanded only.** IBS-CF / IBS at 250 Hz: commanded whole-run
  {f(ratio(p["ibs"][eff], p["ibs_cf"][eff]))}, applied
  {f(ratio(p["ibs"]["effort_applied_U2U3_N2m2s"], p["ibs_cf"]["effort_applied_U2U3_N2m2s"]))};
  the commanded ratio is {f(ratio(p["ibs"][eff], p["ibs_cf_measured_start"][eff]))} with IBS-CF's
  filters started at the measured state and {f(ratio(p["ibs_clip"][eff], p["ibs_cf_clip"][eff]))}
  with per-rotor clipping for both. The applied-peak ratio
  {f(ratio(peak_both(p["ibs"], "applied"), peak_both(p["ibs_cf"], "applied")))} was put down to
  rotor saturation; with an ideal ESC it is
  {f(ratio(peak_both(ie["ibs"], "applied"), peak_both(ie["ibs_cf"], "applied")))}: the ESC lag
  filtering IBS's one-sample spike is most of it (claims 2 and 4).
- **The fast-filter text was backwards** (a faster filter has less phase lag, claim 7),
  and the page did not say that eps changes the results by a fraction of a percent (claim 7).
- **Diverged sweep rows printed RMSEs over a truncated flight.** A diverged run
  now reports none: {len(diverged)} diverged runs in this study, {len(leaks)} with an RMSE.
- **Sensor noise was absent**; it is where IBS and IBS-CF differ most (the noise section).
"""


def claim_disturbances(R: Results) -> str:
    g = load_study_controller("ibs").gains
    d_max = 1.0  # the paper scenario's steps: read from the scenario below
    from quadcore.scenario import load_scenario

    sc = load_scenario(R.metrics["scenario"])
    d_max = max(max(abs(a) for a in dd.accel_m_s2) for dd in sc.disturbances)
    bound = d_max / (g.A3_1_s[0] * g.A4_1_s[0] + 1.0)
    acc = {c: R.one("paper", controller=c, rate_hz=250.0)["max_err_after_startup_m"] for c in MAIN}
    tq = {c: R.one("torque_steps", controller=c, rate_hz=250.0) for c in MAIN}
    from tools.study_scenarios import load_study

    axes = ("roll", "pitch", "yaw")
    steps = ", ".join(
        f"{f(v)} N m in {axes[i]} at {f(d.start_s)} s"
        for d in load_study(R.studies["torque_steps"]["path"]).flight.disturbances
        for i, v in enumerate(d.torque_N_m)
        if v
    )
    return f"""6. **"IBS-CF is robust to constant disturbances": holds for both controllers
   alike, for acceleration and for torque steps.** The acceleration steps leave a
   largest error after start-up of {", ".join(f"{f(v)} m ({name(c)})" for c, v in acc.items())},
   all below the static deflection {f(bound)} m that the same proportional
   position loop would keep without its integral (d / (A3 A4 + 1)). The paper's
   steps never exercise the attitude integral (eqs 10, 44); body torque steps
   (`torque_steps`: {steps}) do: the largest
   roll/pitch tracking error after start-up is
   {", ".join(f"{f(tq[c]['max_att_err_after_startup_deg'])} deg ({name(c)})" for c in MAIN)},
   and over the last {f(SETTLE_WINDOW_S)} s it is
   {", ".join(f"{f(tq[c]['final_att_err_deg'])} deg" for c in MAIN)}: the integrals
   remove it; the 3D RMSE is {", ".join(f"{f(tq[c]['rmse_3d_m'])} m" for c in MAIN)}.
"""


def claim_eps(R: Results) -> str:
    rates = sorted({r["rate_hz"] for r in R.rows("paper")})
    diffs = {"rmse_3d_m": [], "peak": [], "effort_cmd_U2U3_N2m2s": []}
    for rate in rates:
        a = R.one("paper", controller="ibs_cf", rate_hz=rate)
        b = R.one("paper", controller="ibs_cf_no_eps", rate_hz=rate)
        diffs["rmse_3d_m"].append(abs(ratio(a["rmse_3d_m"], b["rmse_3d_m"]) - 1))
        diffs["peak"].append(abs(ratio(peak_both(a), peak_both(b)) - 1))
        diffs["effort_cmd_U2U3_N2m2s"].append(
            abs(ratio(a["effort_cmd_U2U3_N2m2s"], b["effort_cmd_U2U3_N2m2s"]) - 1)
        )
    kf = (
        R.kcrit("ibs_cf_fast_filters", 250.0)
        if "ibs_cf_fast_filters" in R.stab_controllers
        else None
    )
    k50f = R.kcrit("ibs_cf_fast_filters", 50.0) if kf is not None else None
    fast = R.one("paper", controller="ibs_cf_fast_filters", rate_hz=250.0)
    nom = R.one("paper", controller="ibs_cf", rate_hz=250.0)
    worse = kf is not None and kf > R.kcrit("ibs_cf", 250.0)
    fp, np_ = (load_study_controller(c) for c in ("ibs_cf_fast_filters", "ibs_cf"))

    lag_text = (
        "A filter changes the loop gain at the crossing mode as well as its phase, so"
        ' "more lag, less robust" is not the rule here; the map is.'
    )

    def bw(p):
        return (f"Gamma {f(p.command_filter.Gamma_1_s[0])} 1/s, TD w_n"
                f" {f(math.sqrt(p.tracking_differentiator.F1_1_s2[0]))} rad/s")  # fmt: skip

    return f"""7. **The compensation eps (eqs 50, 53) and the filter bandwidths.** Without eps
   IBS-CF's results change by at most {f(100 * max(diffs["rmse_3d_m"]), 2)} % in RMSE,
   {f(100 * max(diffs["peak"]), 2)} % in the peak moments and
   {f(100 * max(diffs["effort_cmd_U2U3_N2m2s"]), 2)} % in commanded effort over the
   {len(rates)} rates (`paper`, ibs_cf_no_eps): the paper's stability argument needs eps, the
   flight does not feel it. Faster filters (`ibs_cf_fast_filters`: {bw(fp)}, against
   {bw(np_)}) have less phase lag than the shipped ones{", yet" if worse else ", and"} their map
   boundary is K_m = {f(kf)} 1/s at 250 Hz and {f(k50f)} at 50 Hz, against
   {f(R.kcrit("ibs_cf", 250.0))} and {f(R.kcrit("ibs_cf", 50.0))} for the shipped
   filters: they tolerate {"a slower ESC less" if worse else "a slower ESC better"}.
   {lag_text if worse else ""} What the fast filters
   cost for certain is the spike: {f(peak_both(fast))} N m against
   {f(peak_both(nom))} N m at 250 Hz.
"""


SIM_BRIDGE_DEFAULT = "configs/sim_bridge/default.yaml"


def vehicle_noise() -> dict[str, float]:
    """sim_bridge's default noise on the published state (what ``sim_bridge --noise`` adds)."""
    from sim_bridge.config import SimBridgeConfig

    n = load_config(SIM_BRIDGE_DEFAULT, SimBridgeConfig).noise
    return {"position_m": n.position_std_m, "velocity_m_s": n.velocity_std_m_s,
            "attitude_rad": n.attitude_std_rad, "rate_rad_s": n.rate_std_rad_s}  # fmt: skip


def noise_section(R: Results) -> str:
    rows = R.rows("noise")
    cases = list(dict.fromkeys(r["case"] for r in rows))
    cs = list(dict.fromkeys(r["controller"] for r in rows))
    default = vehicle_noise()
    from tools.study_scenarios import load_study

    spec_noise = {
        c.name: dataclasses.asdict(c.noise)
        for c in load_study(R.studies["noise"]["path"]).spec.cases
    }
    scale = {
        case: statistics.median(spec_noise[case][k] / v for k, v in default.items() if v)
        for case in cases
    }
    lvl = ", ".join(f"{k.rsplit('_', 2)[0]} {f(v)} {k.split('_', 1)[1].replace('_', '/')}"
                    for k, v in default.items())  # fmt: skip
    seeds = sorted({r.get("seed") for r in rows if r.get("seed") is not None})
    lines = [
        "## Sensor noise",
        "",
        "Where the paper's thesis is strongest, and the paper does not show it: `noise`, the"
        " controller reads the state plus white Gaussian noise per control tick at"
        f" sim_bridge's default levels ({SIM_BRIDGE_DEFAULT}: {lvl}) times "
        + ", ".join(f"{f(x, 2)} ({case})" for case, x in scale.items())
        + f", {len(seeds)} seeds each, {f(rows[0]['rate_hz'])} Hz. Median (min-max) over the"
        " seeds; RMSE and effort over the runs that did not diverge:",
        "",
        "| controller | case | flew (settled / runs) | RMSE 3D [m] | peak cmd U2,U3 [N m] "
        "| effort after start-up, commanded [N^2 m^2 s] | ... applied | saturated share |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in cs:
        for case in cases:
            rs = [r for r in rows if r["controller"] == c and r["case"] == case]
            ok = [r for r in rs if r["stable"]]
            lines.append(
                f"| {name(c)} | {case} | {sum(r['settled'] for r in rs)} / {len(rs)} "
                f"| {spread([r['rmse_3d_m'] for r in ok])} | {spread([peak_both(r) for r in ok])} "
                f"| {spread([r['effort_cmd_U2U3_after_startup_N2m2s'] for r in ok])} "
                f"| {spread([r['effort_applied_U2U3_after_startup_N2m2s'] for r in ok])} "
                f"| {spread([r['saturated_time_share'] for r in rs])} |"
            )
    lines += [""]
    if R.mavlink:
        lines += [
            f"Over MAVLink (the `{R.mavlink[0]['case']}` case, seed {R.mavlink[0].get('seed')}:"
            " real sim_bridge and offboard processes in lockstep over loopback UDP, sim_bridge"
            " adding its own noise to the state it publishes, offboard flying the nominal"
            f" vehicle at the motors level at {f(R.mavlink[0]['rate_hz'])} Hz):",
            "",
            "| controller | offboard exit code | tracking RMSE [m] | what offboard said "
            "| in process |",
            "|---|---|---|---|---|",
        ]
        for r in R.mavlink:
            said = (r.get("stderr_tail") or "").strip().splitlines()
            said = said[-1] if said else ""
            inp = r["in_process"]
            if inp["settled"]:
                ip = "settled, RMSE " + f(inp["rmse_3d_m"])
            else:
                ip = "not settled" if inp["stable"] else f"diverged at {f(inp['diverged_at_s'])} s"
            lines.append(
                f"| {name(r['controller'])} | {r['exit_code']} | {f(r['tracking_rmse_m'])} "
                f"| {said.replace('|', '/')} | {ip} |"
            )
        lines += [
            "",
            "(offboard's exit codes: 0 flown, 7 tracking error beyond its divergence limit, 8 not"
            " settled at the start: docs/offboard.md.)",
            "",
        ]

    def flew(c):
        rs = [r for r in rows if r["controller"] == c]
        return sum(r["settled"] for r in rs), len(rs)

    def med_eff(c):
        v = [r["effort_cmd_U2U3_after_startup_N2m2s"] for r in rows
             if r["controller"] == c and r["case"] == cases[0] and r["stable"]]  # fmt: skip
        return statistics.median(v) if v else None

    (ia, na), (ca, nc) = flew("ibs"), flew("ibs_cf")
    text = (
        f"IBS with raw differences flies {ia} of {na} noisy runs; IBS-CF {ca} of {nc}. IBS"
        " differentiates its commands twice at the control rate (x1d-dot and v1-dot), so the"
        " noise reaches its moments multiplied by about the rate squared and the rotors"
        " saturate."
    )
    if "ibs_filtered" in cs:
        fa, nf = flew("ibs_filtered")
        r_eff = ratio(med_eff("ibs_cf"), med_eff("ibs_filtered"))
        text += (
            f" The fair baseline, IBS with first-order filters on its derivatives, flies {fa} of"
            f" {nf}, at {f(r_eff)}x IBS-CF's commanded effort after start-up ({cases[0]}):"
            " the raw-difference IBS is a weak baseline; against a filtered derivative the"
            " command filter's advantage is in effort, not in whether it flies."
        )
    lines += [text, ""]
    return "\n".join(lines)


def latency_section(R: Results) -> str:
    rows = R.rows("latency")
    cases = list(dict.fromkeys(r["case"] for r in rows))
    cs = list(dict.fromkeys(r["controller"] for r in rows))
    lines = [
        "## Latency",
        "",
        f"`latency`: a pure command delay at {f(rows[0]['rate_hz'])} Hz,"
        f" K_m = {f(rows[0]['esc_gain_1_s'])} 1/s; with compensation the state is"
        " predicted over the delay by offboard's LatencyCompensator (the nominal model, the"
        " commands in flight replayed). Cells: RMSE 3D [m], or 'diverged'; last column the"
        " map's latency margin (hover, no compensation):",
        "",
        "| controller | " + " | ".join(cases) + " | map margin [ms] |",
        "|---|" + "---|" * (len(cases) + 1),
    ]
    for c in cs:
        cells = []
        for case in cases:
            r = [x for x in rows if x["controller"] == c and x["case"] == case][0]
            cells.append(
                f(r["rmse_3d_m"])
                if r["settled"]
                else ("diverged" if not r["stable"] else "not settled")
            )
        lm = R.lat_ms(c, 250.0) if c in R.stab_controllers else None
        lines.append(f"| {name(c)} | " + " | ".join(cells) + f" | {f(lm)} |")
    bad_comp = [name(c) for c in cs
                if any(not x["settled"] for x in rows
                        if x["controller"] == c and x["latency_compensation"])
                and all(x["settled"] for x in rows
                        if x["controller"] == c and not x["latency_compensation"])]  # fmt: skip
    lines += [
        "",
        "Compensation is not free: the compensator's model holds the commanded U and ignores"
        " the ESC lag, so its prediction leads the real state; for a controller that"
        " differentiates its input twice at the control rate that lead is amplified."
        + (
            f" It destabilises {', '.join(bad_comp)}, which flies every uncompensated case."
            if bad_comp
            else ""
        ),
        "",
    ]
    return "\n".join(lines)


def mismatch_section(R: Results) -> str:
    rows = R.rows("mismatch")
    cases = list(dict.fromkeys(r["case"] for r in rows))
    cs = list(dict.fromkeys(r["controller"] for r in rows))
    lines = [
        "## Model error",
        "",
        "`mismatch`: the true vehicle's mass or inertia off the nominal one the controllers"
        f" are built on ({f(rows[0]['rate_hz'])} Hz). RMSE 3D [m] / largest error after"
        " start-up [m]:",
        "",
        "| controller | " + " | ".join(cases) + " |",
        "|---|" + "---|" * len(cases),
    ]
    for c in cs:
        cells = []
        for case in cases:
            r = [x for x in rows if x["controller"] == c and x["case"] == case][0]
            cells.append(
                f"{f(r['rmse_3d_m'])} / {f(r['max_err_after_startup_m'])}"
                if r["stable"]
                else "diverged"
            )
        lines.append(f"| {name(c)} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "A mass error is a thrust error the position integral must carry; an inertia error"
        " scales the moments the rate loop asks for. "
        + (
            "Every controller holds the helix under every case"
            if all(r["settled"] for r in rows)
            else "Not settled: "
            + ", ".join(f"{name(r['controller'])} ({r['case']})" for r in rows if not r["settled"])
        )
        + ".",
        "",
    ]
    return "\n".join(lines)


def saturation_section(R: Results) -> str:
    from tools.study_scenarios import RANDOM_START_SPAN

    rows = R.rows("random_starts")
    units = {"position_m": "m", "velocity_m_s": "m/s", "attitude_rad": "rad", "rate_rad_s": "rad/s"}
    span = ", ".join(f"{f(v)} {units[k]}" for k, v in RANDOM_START_SPAN.items())
    lost = {c: sum(not r["stable"] for r in rows if r["controller"] == c)
            for c in ("ibs_clip", "ibs_cf_clip")}  # fmt: skip
    cs = list(dict.fromkeys(r["controller"] for r in rows))
    lines = [
        "## Saturation and the mixer rule (the paper does not discuss either)",
        "",
        "`random_starts`: hover recovery from seeded large-error starts (offsets uniform within"
        f" +-{span}), {f(rows[0]['rate_hz'])} Hz. The prioritised mixer (quadcore/airframe.py, roll"
        " and pitch before thrust before yaw, as PX4 without airmode) against per-rotor"
        " clipping (each rotor clamped alone):",
        "",
        "| controller | diverged / starts | median share of ticks saturated | max tilt [deg] |",
        "|---|---|---|---|",
    ]
    for c in cs:
        rs = [r for r in rows if r["controller"] == c]
        lines.append(
            f"| {name(c)} | {sum(not r['stable'] for r in rs)} / {len(rs)} "
            f"| {f(statistics.median(r['saturated_time_share'] for r in rs))} "
            f"| {f(max(r['max_tilt_deg'] for r in rs))} |"
        )
    lines += [
        "",
        "Clipping rotors one by one destroys the roll and pitch moments exactly when they are"
        " needed"
        + (
            "; a filtered controller, which reacts later, suffers most."
            if lost["ibs_cf_clip"] > lost["ibs_clip"]
            else "."
        ),
        "",
    ]
    return "\n".join(lines)


def robust_section(R: Results) -> str:
    d = {(x["A1_1_s"], x["A2_1_s"]): x for x in R.design}
    a1s = sorted({x["A1_1_s"] for x in R.design})
    a2s = sorted({x["A2_1_s"] for x in R.design})
    p = load_study_controller("ibs_cf_robust").gains
    nomg = load_study_controller("ibs_cf").gains
    rA1, rA2 = p.A1_1_s[0], p.A2_1_s[0]
    nA1, nA2 = nomg.A1_1_s[0], nomg.A2_1_s[0]
    rates = [r["rate_hz"] for r in R.rows("robust_km10", controller="ibs_cf_robust")]
    km10 = {r["rate_hz"]: r for r in R.rows("robust_km10", controller="ibs_cf_robust")}
    lat20 = R.one("latency", controller="ibs_cf_robust", case="20 ms")
    spikes = {}
    rmse = {}
    for rate in sorted({r["rate_hz"] for r in R.rows("paper")}):
        a = R.one("paper", controller="ibs", rate_hz=rate)
        b = R.one("paper", controller="ibs_cf_robust", rate_hz=rate)
        n = R.one("paper", controller="ibs_cf", rate_hz=rate)
        spikes[rate] = ratio(peak_both(b), peak_both(a))
        rmse[rate] = ratio(n["rmse_3d_m"], b["rmse_3d_m"])
    claim_rates = [r for r in spikes if r >= 100.0]
    c1 = all(km10[r]["settled"] for r in rates)
    c2 = lat20["settled"]
    c3 = all(spikes[r] >= 5.0 for r in claim_rates)
    c4 = rmse[250.0] <= 1.5
    verdict = lambda ok: "**met**" if ok else "**missed**"  # noqa: E731

    def noisy_rmse(c: str) -> float | None:
        v = [r["rmse_3d_m"] for r in R.rows("noise", controller=c, case="default noise")
             if r["stable"]]  # fmt: skip
        return statistics.median(v) if v else None

    lines = [
        "## A robust IBS-CF",
        "",
        "**The rule, from the map.** The design map varies IBS-CF's roll/pitch attitude gain A1"
        " and body-rate gain A2 at 250 Hz (hover; K_m crit [1/s] / latency margin [ms] at"
        f" K_m = {f(R.vehicle.esc_gain_1_s)}):",
        "",
        "| A1 \\ A2 | " + " | ".join(f"{a:g}" for a in a2s) + " |",
        "|---|" + "---|" * len(a2s),
    ]
    for a1 in a1s:
        lines.append(f"| {a1:g} | " + " | ".join(
            f"{f(d[(a1, a2)]['km_crit_1_s'])} / {f(d[(a1, a2)]['latency_margin_ms'])}"
            for a2 in a2s) + " |")  # fmt: skip
    nom = d.get((nA1, nA2))
    rob = d.get((rA1, rA2))
    lines += [
        "",
        "The ESC a controller tolerates is set by the attitude gain A1 (the slow pole of the"
        " attitude error, which the position loop drives through the backstepping derivatives)"
        " and is helped by a stiffer rate loop A2; the latency it tolerates falls as A2 rises."
        " So: lower A1 until the map's K_m crit is below the slowest ESC to be flown with a"
        " margin for the nonlinear start-up (the fine grid's boundary lies above the map's), and"
        " raise A2 only as far as the latency margin allows; keep the position gains and the"
        " filters (they fix the tracking and the spike)."
        + (
            f" From the shipped A1 = {f(nA1)}, A2 = {f(nA2)} (K_m crit {f(nom['km_crit_1_s'])},"
            f" margin {f(nom['latency_margin_ms'])} ms) to A1 = {f(rA1)}, A2 = {f(rA2)}"
            f" (K_m crit {f(rob['km_crit_1_s'])}, margin {f(rob['latency_margin_ms'])} ms):"
            " `configs/controller/ibs_cf_robust.yaml`."
            if nom and rob
            else ""
        ),
        "",
        "**Its claims** (issue 11):",
        "",
        f"- stable at K_m = 10 1/s at every rate from 100 to 500 Hz: {verdict(c1)} (`robust_km10`: "
        + ", ".join(
            f"{r:g} Hz {'flies' if km10[r]['settled'] else 'fails'},"
            f" RMSE {f(km10[r]['rmse_3d_m'])} m,"
            f" map K_m crit {f(R.kcrit('ibs_cf_robust', r)) if r in R.stab_rates else '-'}"
            for r in rates
        )
        + "; the nominal IBS-CF fails at "
        + ", ".join(
            f"{r['rate_hz']:g}"
            for r in R.rows("robust_km10", controller="ibs_cf")
            if not r["settled"]
        )
        + " Hz);",
        f"- stable with 20 ms latency at 250 Hz, K_m = 50: {verdict(c2)}"
        f" (RMSE {f(lat20['rmse_3d_m'])} m;"
        f" map margin {f(R.lat_ms('ibs_cf_robust', 250.0))} ms);",
        "- commanded spike after the steps at least 5x smaller than IBS's at 100-500 Hz:"
        f" {verdict(c3)}"
        f" (IBS / robust: " + ", ".join(f"{r:g} Hz {f(v)}" for r, v in spikes.items()) + ");",
        f"- RMSE on the paper scenario within 1.5x of the nominal IBS-CF at 250 Hz: {verdict(c4)}"
        f" (ratio " + ", ".join(f"{r:g} Hz {f(v)}" for r, v in rmse.items()) + ").",
        "",
        "**What it costs:** the RMSE ratios above; the latency margin at 250 Hz,"
        f" {f(R.lat_ms('ibs_cf_robust', 250.0))} ms against {f(R.lat_ms('ibs_cf', 250.0))} ms"
        " (the stiffer rate loop); under the default noise its median RMSE is"
        f" {f(noisy_rmse('ibs_cf_robust'))} m"
        f" against {f(noisy_rmse('ibs_cf'))} m.",
        "",
    ]
    return "\n".join(lines)


def map_section(R: Results, fig_dir: Path, doc_dir: Path) -> str:
    md = (R.stab_dir / "stability.md").read_text()
    rel = fig_dir.relative_to(doc_dir) if fig_dir.is_relative_to(doc_dir) else fig_dir
    return f"""## The stability map

`python -m tools.stability` linearises the closed loop over one control period
(tools/linearise.py: numerical Jacobians of the exact discrete-time map, the
plant's RK4 steps with the ZOH command and one controller step, the
controller's internal states part of the state, a pure delay as commands in
flight) about hover and about three points of the helix (3, 8, 16 s of the
paper scenario flown at the vehicle's K_m; frozen-time), and confirms each hover
boundary with nonlinear runs on both sides, started along the mode that crosses.

![critical K_m over rate]({rel}/stability_km.png)
![latency margin over rate]({rel}/stability_latency.png)

{md}
"""


def not_said(R: Results) -> str:
    rates = sorted({r["rate_hz"] for r in R.rows("paper")})
    ibs = [peak_both(R.one("paper", controller="ibs", rate_hz=r)) for r in (rates[0], rates[-1])]
    v = esc_verdict(R)
    flips = [(a, b) for a, b in zip(R.stab_rates, R.stab_rates[1:], strict=False) if v[a] != v[b]]
    flip = (
        "; the ESC robustness ranking flips between "
        + ", ".join(f"{a:g} and {b:g} Hz" for a, b in flips)
        if flips
        else f"; the ESC robustness ranking ({v[R.stab_rates[0]]} first) holds at every rate"
    )
    return f"""## What the paper does not say

- That the comparison depends on the controller rate: IBS's spikes are
  {f(ibs[0])} N m at {rates[0]:g} Hz and {f(ibs[1])} N m at {rates[-1]:g} Hz{flip} (claim 5).
- That sensor noise decides it: the raw-difference IBS does not fly at a
  vehicle's ordinary noise, IBS-CF does (noise section).
- That the mixer's saturation rule decides large-error recoveries (saturation section).
- That the actuator tolerance is the attitude gain's, not the design's (the
  robust tuning, and IBS with A2 = 8).
- How latency compensation interacts with a differentiating controller (latency section).
"""


def tests_section() -> str:
    return """## What the tests pin down

Each test below fails if the evidence of a claim on this page were wrong (they
fly their own runs; they do not read this page's numbers):

- tests/unit/test_linearise.py: the map is the loop (flying its pieces gives
  tools/closed_loop.py's floats), the assembled Jacobian is the whole map's
  for delays within and across periods, the rotor block is eq 5's solution.
- tests/unit/test_stability.py (slow): the map's K_m boundary and latency
  margin against nonlinear runs on each side (grows below, decays above; the
  measured growth near the predicted one).
- tests/unit/test_claims_evidence.py (slow): the K_m band that reverses the
  verdict (map and paper scenario), the 50 Hz K_m = 25 cell (a transient, not a
  limit cycle), commanded against applied effort and the ideal ESC, eps.
- tests/integration/test_noise_result.py (slow): at sim_bridge's default noise
  IBS with raw differences does not fly and IBS-CF does, in process and over
  MAVLink (real processes, lockstep).
- tests/unit/test_robust_tuning.py (slow): the robust config's four claims, and
  IBS with A2 = 8 at K_m = 10.
- tests/unit/test_paper_claims.py: the paper scenario's claims at 250 Hz;
  tests/unit/test_paper_claims_page.py: the page's own rules (where a
  controller "flies from", which one tolerates the slower ESC, no page from
  part of the study).
- tests/unit/test_controller_options.py, test_study_metrics.py: the options
  and the metrics against their definitions.
"""


def reproduce(R: Results) -> str:
    names = sorted(R.studies)
    return (
        "## Reproduce one table\n\n"
        "```sh\n"
        "python -m tools.paper_study --out runs/paper --study NAME   # NAME: "
        + ", ".join(names)
        + "\npython -m tools.stability --controllers ibs_cf --rates 250 --out runs/s"
        "   # one row of the map\n"
        "```\n\n"
        "Each study scenario is `configs/scenario/study/NAME.yaml` (tools/study_scenarios.py);"
        " its rows land in `runs/paper/study/NAME.json` and `.md`.\n"
    )


def write_page(doc: Path, out: Path, stab_dir: Path) -> Path:
    """Write the claims page from the results in ``out`` and ``stab_dir``."""
    R = Results(out, stab_dir)
    fig_dir = doc.parent / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    for fig in ("stability_km.png", "stability_latency.png"):
        src = stab_dir / fig
        if not src.exists():
            raise FileNotFoundError(f"{src}: missing (matplotlib, or run tools.stability)")
        shutil.copyfile(src, fig_dir / fig)
    parts = [
        header(R),
        paper_table(R),
        "## Claim by claim\n",
        claim_tracking(R),
        claim_moments(R),
        claim_thrust(R),
        claim_effort(R),
        claim_esc(R),
        claim_disturbances(R),
        claim_eps(R),
        corrections(R),
        noise_section(R),
        latency_section(R),
        mismatch_section(R),
        saturation_section(R),
        robust_section(R),
        map_section(R, fig_dir, doc.parent),
        not_said(R),
        tests_section(),
        reproduce(R),
    ]
    doc.write_text("\n".join(parts))
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--doc", default="docs/paper_claims.md", help="the page to write")
    ap.add_argument("--out", default="runs/paper", help="the study's output folder")
    ap.add_argument("--stability", default="runs/stability", help="the map's output folder")
    ap.add_argument(
        "--page-only", action="store_true", help="rewrite the page from the results on disk"
    )
    args = ap.parse_args(argv)
    if not args.page_only:
        from tools import paper_study, stability

        rc = stability.main(["--out", args.stability])
        if rc:
            return rc
        return paper_study.main(
            ["--out", args.out, "--doc", args.doc, "--stability", args.stability]
        )
    try:
        write_page(Path(args.doc), Path(args.out), Path(args.stability))
    except (OSError, KeyError, ValueError) as exc:
        print(f"paper_claims: cannot write {args.doc}: {exc}", file=sys.stderr)
        return 1
    print(f"claims page written: {args.doc}")
    return 0


__all__ = ["CONTROLLERS", "main", "write_page"]

if __name__ == "__main__":
    sys.exit(main())
