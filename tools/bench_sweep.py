"""Sweep performance: the batched loop beside the scalar one, Dask's overhead,
and the 1,000-run Monte Carlo spec end to end.

    python -m tools.bench_sweep              # quick: 2 s runs, about a minute
    python -m tools.bench_sweep --full       # 20 s runs, more batch sizes
    python -m tools.bench_sweep --mc         # + configs/sweep/paper_monte_carlo.yaml, timed
    python -m tools.bench_sweep --mc --doc docs/sweeps.md   # and write the doc's figures

:func:`bench_sweep` returns the figures (tools/bench.py can show them as a
section); ``main`` prints them and writes runs/bench/bench_sweep.json.
Throughput is simulated vehicle-seconds per wall-second of one process on
one core (1 kHz physics, 250 Hz control, IBS-CF on the paper scenario), and
the same per CPU-second: on a loaded machine the wall figure drops with the
load, the CPU figure much less. Every ratio is of two things measured in the
same run, alternating. The load average is recorded with the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time
from pathlib import Path

# one core means one core: OpenBLAS threads (scipy's expm in each scalar run's
# controller set-up) would otherwise spin on the other CPU after every call
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from offboard.controllers import load_controller_params  # noqa: E402
from quadcore.airframe import VehicleParams  # noqa: E402
from quadcore.config import load_config  # noqa: E402
from quadcore.scenario import load_scenario  # noqa: E402
from tools.batched_loop import run_batched  # noqa: E402
from tools.bench_procs import run_bounded  # noqa: E402
from tools.closed_loop import RunSetup  # noqa: E402

VEHICLE_FILE = "configs/vehicle/paper_plus.yaml"
SCENARIO_FILE = "configs/scenario/paper_helix.yaml"
MC_SPEC = "configs/sweep/paper_monte_carlo.yaml"
TARGET_VEH_S_PER_S = 300.0
TARGET_DASK_OVERHEAD = 0.15
TARGET_MC_S = 180.0


def _timed(fn) -> tuple[float, float]:
    """(wall s, CPU s of this process) of fn()."""
    c0, w0 = time.process_time(), time.perf_counter()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def _setups(duration_s: float, B: int) -> list[RunSetup]:
    vehicle = load_config(VEHICLE_FILE, VehicleParams)
    sc = dataclasses.replace(load_scenario(SCENARIO_FILE), duration_s=duration_s)
    params = load_controller_params("configs/controller/ibs_cf.yaml")
    # per-run parameters differ (mass), as in a sweep
    return [
        RunSetup(
            dataclasses.replace(vehicle, mass_kg=vehicle.mass_kg * (1.0 + 0.001 * (i % 50))),
            params,
            sc,
            nominal_vehicle=vehicle,
        )
        for i in range(B)
    ]


def throughput(duration_s: float, batch_sizes: list[int], repeats: int) -> dict:
    """Scalar and batched vehicle-seconds per second, alternating repeat by repeat."""
    scalar = _setups(duration_s, 1)[0]
    batches = {B: _setups(duration_s, B) for B in batch_sizes}
    run_batched(batches[batch_sizes[0]][:2])  # warm caches (expm, mixers)
    samples: dict[str, list[tuple[float, float]]] = {"scalar": []}
    samples |= {f"batched_B{B}": [] for B in batch_sizes}
    for _ in range(repeats):
        w, c = _timed(scalar.run)
        samples["scalar"].append((duration_s / w, duration_s / c))
        for B in batch_sizes:
            w, c = _timed(lambda B=B: run_batched(batches[B]))
            samples[f"batched_B{B}"].append((B * duration_s / w, B * duration_s / c))
    out = {}
    for k, v in samples.items():
        wall = [a for a, _ in v]
        cpu = [b for _, b in v]
        out[k] = {
            "veh_s_per_wall_s": statistics.median(wall),
            "veh_s_per_wall_s_min": min(wall),
            "veh_s_per_wall_s_max": max(wall),
            "veh_s_per_cpu_s": statistics.median(cpu),
            "n": len(v),
        }
    s = out["scalar"]["veh_s_per_wall_s"]
    for B in batch_sizes:
        b = out[f"batched_B{B}"]
        b["ratio_to_scalar_wall"] = b["veh_s_per_wall_s"] / s
        b["ratio_to_scalar_cpu"] = b["veh_s_per_cpu_s"] / out["scalar"]["veh_s_per_cpu_s"]
    return out


def _small_spec(tmp: Path, duration_s: float, samples: int, chunk: int) -> Path:
    """The Monte Carlo spec, shortened (same parameters)."""
    text = Path(MC_SPEC).read_text()
    text = text.replace("samples: 500", f"samples: {samples}")
    text = text.replace("chunk_runs: 500 ", f"chunk_runs: {chunk} ")
    text += f"duration_s: {duration_s}\n"
    p = tmp / "bench_mc_small.yaml"
    p.write_text(text)
    return p


def _timed_chunk(sweep, chunk: int) -> tuple[int, float, float]:
    """chunk_rows(sweep, chunk) -> (rows, wall s, CPU s), measured where it runs."""
    from tools.sweep import chunk_rows

    c0, w0 = time.process_time(), time.perf_counter()
    rows = chunk_rows(sweep, chunk)
    return len(rows), time.perf_counter() - w0, time.process_time() - c0


def dask_overhead(duration_s: float, samples: int, chunk: int, repeats: int = 3) -> dict:
    """The same chunks, called directly here and as tasks on a 1-worker LocalCluster,
    alternating. Two overheads: end to end (dask wall / direct wall - 1: on a loaded
    machine mostly the load's noise) and Dask's own (dask wall / the wall the tasks
    took inside the worker - 1: scheduling, transfer, pickling). Cluster start-up is
    timed apart."""
    import tempfile

    from dask.distributed import Client, LocalCluster

    from tools.sweep_spec import load_sweep

    with tempfile.TemporaryDirectory() as tmp:
        sweep = load_sweep(_small_spec(Path(tmp), duration_s, samples, chunk))
    chunks = list(range(sweep.n_chunks))
    t0 = time.perf_counter()
    cluster = LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = Client(cluster)
    startup = time.perf_counter() - t0
    direct, direct_cpu, dask_wall, in_task, in_task_cpu = [], [], [], [], []
    try:
        client.submit(_timed_chunk, sweep, 0, pure=False).result()  # warm the worker
        for _ in range(repeats):
            res = [_timed_chunk(sweep, c) for c in chunks]
            direct.append(sum(r[1] for r in res))
            direct_cpu.append(sum(r[2] for r in res))
            t1 = time.perf_counter()
            futs = [client.submit(_timed_chunk, sweep, c, pure=False) for c in chunks]
            res = [f.result() for f in futs]
            dask_wall.append(time.perf_counter() - t1)
            in_task.append(sum(r[1] for r in res))
            in_task_cpu.append(sum(r[2] for r in res))
    finally:
        client.close()
        cluster.close()
    med = statistics.median
    return {
        "runs": sweep.n_runs,
        "chunks": len(chunks),
        "duration_s": duration_s,
        "repeats": repeats,
        "direct_s": med(direct),
        "direct_cpu_s": med(direct_cpu),
        "dask_1_worker_s": med(dask_wall),
        "in_task_s": med(in_task),
        "in_task_cpu_s": med(in_task_cpu),
        "overhead_end_to_end": med(dask_wall) / med(direct) - 1.0,
        "overhead_end_to_end_runs": [d / w - 1.0 for d, w in zip(dask_wall, direct, strict=True)],
        "overhead": med([d / t - 1.0 for d, t in zip(dask_wall, in_task, strict=True)]),
        "cluster_startup_s": startup,
    }


def monte_carlo(out: Path) -> dict:
    """configs/sweep/paper_monte_carlo.yaml from scratch with the default LocalCluster."""
    load0 = os.getloadavg()
    cmd = [sys.executable, "-m", "tools.sweep", MC_SPEC, "--out", str(out), "--restart"]
    t0 = time.perf_counter()
    # its Dask workers end with it (Ctrl-C: the sweep stops cleanly); threads may
    # run in this process (Dask's client), hence no preexec_fn
    r = run_bounded(cmd, timeout_s=3600, grace_s=30, die_with_parent=False)
    wall = time.perf_counter() - t0
    return {
        "spec": MC_SPEC,
        "wall_s": wall if r.returncode == 0 else None,  # a failed sweep meets no target
        "command_wall_s": wall,
        "exit_code": r.returncode,
        "processes_left_behind": len(r.left_behind),
        "loadavg_before": load0,
        "loadavg_after": os.getloadavg(),
        "out": str(out),
        "last_lines": r.stdout.strip().splitlines()[-3:] + r.stderr.strip().splitlines()[-2:],
    }


def bench_sweep(quick: bool = True, mc: bool = False, out: Path = Path("runs/bench")) -> dict:
    """Every figure of this section (see the module docstring)."""
    res: dict = {
        "quick": quick,
        "loadavg_before": os.getloadavg(),
        "cpus": os.cpu_count(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
    }
    dur = 2.0 if quick else 20.0
    sizes = [128, 256, 512, 1024] if quick else [32, 128, 256, 512, 1024]
    res["throughput"] = throughput(dur, sizes, 3 if quick else 3)
    res["throughput"]["duration_s"] = dur
    try:
        res["dask"] = dask_overhead(
            2.0 if quick else 5.0, 64 if quick else 200, 32 if quick else 100
        )
    except ImportError as exc:
        res["dask"] = {"skipped": f"{exc.name} missing: pip install -e '.[sweep]'"}
    if mc:
        res["monte_carlo"] = monte_carlo(out / "monte_carlo")
    res["loadavg_after"] = os.getloadavg()
    return res


def render(res: dict) -> str:
    t = res["throughput"]
    lines = [
        f"sweep bench ({'quick' if res['quick'] else 'full'}) {res['date']}, "
        f"load average {res['loadavg_before'][0]:.1f} -> {res['loadavg_after'][0]:.1f} "
        f"on {res['cpus']} CPUs",
        f"  throughput, {t['duration_s']:g} s paper runs, 1 kHz physics, 250 Hz IBS-CF, one core:",
        "    path          veh-s/wall-s (min..max)   veh-s/CPU-s   x scalar (wall, CPU)",
    ]
    for k, v in t.items():
        if not isinstance(v, dict):
            continue
        ratio = (
            f"{v['ratio_to_scalar_wall']:.1f}, {v['ratio_to_scalar_cpu']:.1f}"
            if "ratio_to_scalar_wall" in v
            else "1"
        )
        lines.append(
            f"    {k:<13} {v['veh_s_per_wall_s']:8.1f} ({v['veh_s_per_wall_s_min']:.1f}.."
            f"{v['veh_s_per_wall_s_max']:.1f})   {v['veh_s_per_cpu_s']:9.1f}     {ratio}"
        )
    batched = {k: v for k, v in t.items() if k.startswith("batched")}
    best = max(v["veh_s_per_wall_s"] for v in batched.values())
    # per CPU-second: what one core gives when the others' load does not take it away
    cpu = {k: v["veh_s_per_cpu_s"] for k, v in batched.items()}
    lines.append(
        f"    target >= {TARGET_VEH_S_PER_S:g} veh-s/s per core: wall "
        f"{'met' if best >= TARGET_VEH_S_PER_S else 'MISSED'} (best {best:.0f}); per CPU-s "
        + ", ".join(
            f"{k.removeprefix('batched_')} {'met' if c >= TARGET_VEH_S_PER_S else 'MISSED'}"
            for k, c in cpu.items()
        )
    )
    d = res["dask"]
    if "skipped" in d:
        lines.append(f"  dask overhead: skipped ({d['skipped']})")
    else:
        lines += [
            f"  dask, {d['runs']} runs of {d['duration_s']:g} s in {d['chunks']} chunks, 1 worker "
            f"(median of {d['repeats']}): direct {d['direct_s']:.2f} s ({d['direct_cpu_s']:.2f} "
            f"CPU s), dask {d['dask_1_worker_s']:.2f} s, in the tasks {d['in_task_s']:.2f} s "
            f"({d['in_task_cpu_s']:.2f} CPU s)",
            f"    Dask's own overhead {100 * d['overhead']:+.1f} % (target <= "
            f"{100 * TARGET_DASK_OVERHEAD:g} %: "
            f"{'met' if d['overhead'] <= TARGET_DASK_OVERHEAD else 'MISSED'}); end to end "
            f"{100 * d['overhead_end_to_end']:+.1f} % (runs: "
            + ", ".join(f"{100 * v:+.0f} %" for v in d["overhead_end_to_end_runs"])
            + f"); cluster start-up {d['cluster_startup_s']:.1f} s",
        ]
    if "monte_carlo" in res:
        m = res["monte_carlo"]
        lines.append(
            f"  {m['spec']}: {m['command_wall_s']:.1f} s wall (exit {m['exit_code']}), load "
            f"{m['loadavg_before'][0]:.1f} -> {m['loadavg_after'][0]:.1f}; target <= "
            f"{TARGET_MC_S:g} s: "
            f"{'met' if m['wall_s'] is not None and m['wall_s'] <= TARGET_MC_S else 'MISSED'}"
        )
    return "\n".join(lines)


DOC_BEGIN, DOC_END = "<!-- bench_sweep:begin -->", "<!-- bench_sweep:end -->"
DOC_FIGURE = "docs/figures/sweep_monte_carlo.png"


def _failure_table(summary_md: Path) -> list[str]:
    """The failure-probability table of a sweep's summary.md, as written there."""
    lines = summary_md.read_text().splitlines()
    i = lines.index("## Failure probability")
    out = []
    for line in lines[i + 2 :]:
        if not line.startswith("|"):
            break
        out.append(line)
    return out


def write_doc(doc: Path, res: dict, text: str) -> None:
    """Replace the block between the markers of ``doc`` with these figures (and, after
    --mc, the Monte Carlo's failure table and its heatmap copied to DOC_FIGURE)."""
    import shutil

    body = [
        DOC_BEGIN,
        f"Written by `python -m tools.bench_sweep{'' if res['quick'] else ' --full'}"
        f"{' --mc' if 'monte_carlo' in res else ''} --doc {doc}` on {res['date']} "
        f"(load average {res['loadavg_before'][0]:.1f} -> {res['loadavg_after'][0]:.1f} "
        f"on {res['cpus']} CPUs):",
        "",
        "```",
        text,
        "```",
    ]
    if "monte_carlo" in res:
        out = Path(res["monte_carlo"]["out"])
        body += ["", f"The Monte Carlo's failure probabilities ({out}/summary.md):", ""]
        body += _failure_table(out / "summary.md")
        from tools.sweep_spec import load_sweep
        from tools.sweep_summary import heatmap_pairs

        pairs = heatmap_pairs(load_sweep(MC_SPEC))
        fig = out / "figures" / f"heatmap_{pairs[0][0]}_{pairs[0][1]}.png" if pairs else None
        if fig is not None and fig.exists():
            Path(DOC_FIGURE).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(fig, DOC_FIGURE)
            body += ["", f"![{fig.stem}](figures/{Path(DOC_FIGURE).name})"]
    body.append(DOC_END)
    old = doc.read_text()
    a, b = old.index(DOC_BEGIN), old.index(DOC_END) + len(DOC_END)
    doc.write_text(old[:a] + "\n".join(body) + old[b:])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--full", action="store_true")
    ap.add_argument("--mc", action="store_true", help="also time the 1,000-run Monte Carlo spec")
    ap.add_argument("--out", default="runs/bench")
    ap.add_argument("--doc", metavar="MD", help="write the figures into MD's marked block")
    args = ap.parse_args(argv)
    out = Path(args.out)
    res = bench_sweep(quick=not args.full, mc=args.mc, out=out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_sweep.json").write_text(json.dumps(res, indent=2))
    text = render(res)
    print(text)
    if args.doc:
        write_doc(Path(args.doc), res, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
