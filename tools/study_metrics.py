"""The study's figures of merit for one in-process run (:func:`metrics`).

Used by tools/paper_study.py (which re-exports them), tools/sweep.py and
tools/study_scenarios.py; the keys carry their units and say whether a
moment is the commanded one (the controller's U) or the applied one (what
the rotors produced).
"""

from __future__ import annotations

import numpy as np

from quadcore.scenario import ScenarioSpec
from tools.closed_loop import RunLog

STARTUP_S = 2.0  # "after start-up": the initial 1 m/s velocity error is gone by then
WINDOW_S = 0.5  # peak moments are taken within this window after each step


def disturbance_steps(scenario: ScenarioSpec) -> list[float]:
    return sorted(d.start_s for d in scenario.disturbances if d.kind == "step")


SETTLE_WINDOW_S = 5.0  # "settled": judged on the last 5 s of the run
SETTLED_ERR_M = 0.2  # ... whose largest 3D error must stay below this


def metrics(log: RunLog, scenario: ScenarioSpec) -> dict[str, float | bool | None]:
    """The study's figures of merit for one run (units in the key names).

    - ``stable``: the loop did not stop the run as diverged (position error
      <= 20 m, tilt <= 80 deg: roll and pitch, finite state; tools/closed_loop.py);
      ``diverged_at_s`` when it did. ``settled``: stable, and the largest 3D error
      over the last SETTLE_WINDOW_S is below SETTLED_ERR_M (a limit cycle or a
      slow drift is stable but not settled); ``final_max_err_m`` is that error.
    - tracking: ``rmse_{x,y,z,3d}_m`` (whole run), ``rmse_3d_after_startup_m``,
      ``max_err_after_startup_m`` (t >= STARTUP_S).
    - effort, commanded (the controller's U) and applied (the U of the rotor
      speeds the plant has at each tick, after the mixer's saturation and the
      ESC lag): ``effort_{cmd,applied}_U2U3[_after_startup]_N2m2s`` (integral of
      U2^2 + U3^2), ``peak_{cmd,applied}_U{2,3}_after_<t>s_Nm`` (largest |U| within
      WINDOW_S after each step disturbance), ``peak_cmd_U1_N``.
    - ``saturated_time_share[_after_startup]``: the share of ticks at which the
      inverse mixer could not give the commanded U; ``max_tilt[_after_startup]_deg``.
    - attitude tracking (roll and pitch, x1d - x1): ``max_att_err_after_startup_deg``
      and ``final_att_err_deg`` (the largest over the last SETTLE_WINDOW_S: what a
      constant torque leaves without the attitude integral).

    A diverged run reports no tracking or effort figures (None): they would be
    taken over a truncated, meaningless flight. Its tilt and saturation are kept.
    """
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run's last rows overflow
        return _metrics(log, scenario)


def _metrics(log: RunLog, scenario: ScenarioSpec) -> dict[str, float | bool | None]:
    e = log.pos_enu - log.ref_pos_enu
    e3 = np.linalg.norm(e, axis=1)
    t = log.t
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    after = t >= STARTUP_S
    tilt = np.degrees(
        np.arccos(np.clip(np.cos(log.euler_rad[:, 0]) * np.cos(log.euler_rad[:, 1]), -1, 1))
    )
    stable = not log.diverged
    final = t >= scenario.duration_s - SETTLE_WINDOW_S
    final_err = float(e3[final].max()) if stable and final.any() else None
    m: dict[str, float | bool | None] = {
        "stable": stable,
        "diverged_at_s": log.diverged_at_s,
        "settled": final_err is not None and final_err < SETTLED_ERR_M,
        "final_max_err_m": final_err,
        "max_tilt_deg": float(tilt.max()),
        "max_tilt_after_startup_deg": float(tilt[after].max()) if after.any() else None,
        "saturated_time_share": float(log.rotor_saturated.mean()),
        "saturated_time_share_after_startup": (
            float(log.rotor_saturated[after].mean()) if after.any() else None
        ),
    }

    def perf(value):  # a tracking or effort figure: none for a diverged run
        return float(value) if stable else None

    m["rmse_x_m"] = perf(np.sqrt(np.mean(e[:, 0] ** 2)))
    m["rmse_y_m"] = perf(np.sqrt(np.mean(e[:, 1] ** 2)))
    m["rmse_z_m"] = perf(np.sqrt(np.mean(e[:, 2] ** 2)))
    m["rmse_3d_m"] = perf(np.sqrt(np.mean(e3**2)))
    m["rmse_3d_after_startup_m"] = perf(np.sqrt(np.mean(e3[after] ** 2))) if after.any() else None
    m["max_err_after_startup_m"] = perf(e3[after].max()) if after.any() else None
    for ts in disturbance_steps(scenario):
        w = (t >= ts) & (t < ts + WINDOW_S)
        if not w.any():
            continue
        tag = f"{ts:g}s"
        m[f"peak_cmd_U2_after_{tag}_Nm"] = perf(np.abs(log.U_cmd[w, 1]).max())
        m[f"peak_cmd_U3_after_{tag}_Nm"] = perf(np.abs(log.U_cmd[w, 2]).max())
        m[f"peak_applied_U2_after_{tag}_Nm"] = perf(np.abs(log.U_applied[w, 1]).max())
        m[f"peak_applied_U3_after_{tag}_Nm"] = perf(np.abs(log.U_applied[w, 2]).max())
    cmd = log.U_cmd[:, 1] ** 2 + log.U_cmd[:, 2] ** 2
    applied = log.U_applied[:, 1] ** 2 + log.U_applied[:, 2] ** 2  # what the rotors produced
    m["effort_cmd_U2U3_N2m2s"] = perf(cmd.sum() * dt)
    m["effort_cmd_U2U3_after_startup_N2m2s"] = perf(cmd[after].sum() * dt)
    m["effort_applied_U2U3_N2m2s"] = perf(applied.sum() * dt)
    m["effort_applied_U2U3_after_startup_N2m2s"] = perf(applied[after].sum() * dt)
    m["peak_cmd_U1_N"] = perf(log.U_cmd[:, 0].max())
    att = np.degrees(np.abs(log.x1d_rad[:, :2] - log.euler_rad[:, :2]).max(axis=1))
    m["max_att_err_after_startup_deg"] = perf(att[after].max()) if after.any() else None
    m["final_att_err_deg"] = perf(att[final].max()) if final.any() else None
    return m


def peak_cmd_moment(m: dict) -> float | None:
    """The largest commanded |U2| or |U3| after any step (None: none, or diverged)."""
    vals = [v for k, v in m.items() if k.startswith(("peak_cmd_U2", "peak_cmd_U3"))]
    if not vals or any(v is None for v in vals):
        return None
    return max(vals)
