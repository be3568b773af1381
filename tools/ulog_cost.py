"""What the ULog costs the real-time physics loop, per physics step.

Runs sim_bridge's real-time loop body in process, without sockets and without
sleeping (telemetry of the state at t_k, encoding, the truth row, one physics step,
the logs' drain), for ``--steps`` physics steps at 1 kHz with the default streams
and ``--log``, and times the two calls the ULog adds: ``VehicleULog.sample`` (at the
truth rows, 250 Hz: every 4th step) and its ``drain`` (packing and writing, after
each step). Repeats alternate with a run without the ULog calls, whose loop time
is the reference. Prints (and with ``--doc`` writes into docs/sim_bridge.md
between the ``ulog-cost`` markers) the median and p25..p75 over the repeats.

``python -m tools.ulog_cost [--steps 4000] [--repeats 7] [--doc docs/sim_bridge.md]``
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

from sim_bridge.cli import build_parser, load
from sim_bridge.runner import Runner

BEGIN, END = "<!-- ulog-cost: begin (tools/ulog_cost.py) -->", "<!-- ulog-cost: end -->"


def _run(steps: int, with_ulog: bool, log_dir: Path) -> dict:
    cfg = load(build_parser().parse_args(["--start", "hover", "--bind-port", "0",
                                          "--gcs-port", "0", "--log", str(log_dir)]))  # fmt: skip
    r = Runner(cfg)
    v, server, logs = r.vehicle, r.server, r.logs
    ulog = logs.ulog
    sample, drain = ulog.sample, ulog.drain
    t_sample = t_drain = 0.0
    pc = time.perf_counter
    if not with_ulog:  # the same loop without the two ULog calls

        def nothing(*_a: object) -> None:
            return None

        logs.ulog = SimpleNamespace(sample=nothing, drain=nothing, flush=nothing, close=nothing)
    t0 = pc()
    for _ in range(steps):
        t = v.t_s
        server.telemetry(t, r.transport.peers)
        r._flush_outbox(0.0, t)
        if v.k % r.truth_div == 0:
            c = v.commander
            logs.truth.write(t, c.mode_label, c.armed, v.landed, v.x, tuple(v.w_cmd),
                             tuple(v.dist), v.onboard.saturated)  # fmt: skip
            if with_ulog:
                a = pc()
                sample(v, server)
                t_sample += pc() - a
        v.step()
        logs.tlog.drain()
        logs.truth.drain()
        if with_ulog:
            a = pc()
            drain()
            t_drain += pc() - a
    loop = pc() - t0
    r.close()
    if not with_ulog:
        ulog.close()
    return {"loop_us": loop / steps * 1e6, "sample_us": t_sample / steps * 1e6,
            "drain_us": t_drain / steps * 1e6}  # fmt: skip


def measure(steps: int, repeats: int) -> dict:
    runs: dict[bool, list[dict]] = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            for with_ulog in (i % 2 == 0, i % 2 != 0):  # alternating order
                runs[with_ulog].append(_run(steps, with_ulog, Path(tmp) / f"{i}{with_ulog}"))

    def q(vals: list[float]) -> dict:
        vals = sorted(vals)
        qs = statistics.quantiles(vals, n=4) if len(vals) > 1 else [vals[0]] * 3
        return {"p50": statistics.median(vals), "p25": qs[0], "p75": qs[2]}

    on, off = runs[True], runs[False]
    return {
        "steps": steps,
        "repeats": repeats,
        "ulog_per_step_us": q([r["sample_us"] + r["drain_us"] for r in on]),
        "sample_per_step_us": q([r["sample_us"] for r in on]),
        "drain_per_step_us": q([r["drain_us"] for r in on]),
        "loop_per_step_us_with": q([r["loop_us"] for r in on]),
        "loop_per_step_us_without": q([r["loop_us"] for r in off]),
        "machine": f"{platform.platform()}, Python {platform.python_version()}",
        "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }


def markdown(res: dict) -> str:
    def f(d: dict) -> str:
        return f"{d['p50']:.1f} us ({d['p25']:.1f}..{d['p75']:.1f})"

    return (
        f"{BEGIN}\n"
        f"Measured {res['date_utc']} on {res['machine']} ({res['repeats']} repeats of "
        f"{res['steps']} physics steps, median (p25..p75)): the ULog adds "
        f"**{f(res['ulog_per_step_us'])} per physics step** (sample {f(res['sample_per_step_us'])}"
        f", drain {f(res['drain_per_step_us'])}), "
        f"{100 * res['ulog_per_step_us']['p50'] / res['loop_per_step_us_without']['p50']:.0f} % "
        f"of the loop body without it; the loop body costs "
        f"{f(res['loop_per_step_us_with'])} with it and {f(res['loop_per_step_us_without'])} "
        f"without (the difference moves with the machine's load; the direct timing does not "
        f"include it).\n{END}"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--doc", metavar="FILE", help="write the figure into this Markdown file")
    args = ap.parse_args(argv)
    res = measure(args.steps, args.repeats)
    print(json.dumps(res, indent=2))
    md = markdown(res)
    print(md)
    if args.doc:
        p = Path(args.doc)
        text = p.read_text()
        if BEGIN not in text or END not in text:
            print(f"ulog_cost: {p} has no {BEGIN} ... {END} block", file=sys.stderr)
            return 2
        head, rest = text.split(BEGIN, 1)
        p.write_text(head + md + rest.split(END, 1)[1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
