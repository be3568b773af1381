"""Sweep performance: the batched loop beside the scalar one, Dask's overhead,
and the 1,000-run Monte Carlo spec end to end.

    python -m tools.bench_sweep              # quick: 2 s runs, about a minute
    python -m tools.bench_sweep --full       # 20 s runs, more batch sizes
    python -m tools.bench_sweep --mc         # + configs/sweep/paper_monte_carlo.yaml, timed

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
import subprocess
import sys
import time
from pathlib import Path

from offboard.controllers import load_controller_params
from quadcore.airframe import VehicleParams
from quadcore.config import load_config
from quadcore.scenario import load_scenario
from tools.batched_loop import run_batched
from tools.closed_loop import RunSetup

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
    text = text.replace("chunk_runs: 125 ", f"chunk_runs: {chunk} ")
    text += f"duration_s: {duration_s}\n"
    p = tmp / "bench_mc_small.yaml"
    p.write_text(text)
    return p


def dask_overhead(duration_s: float, samples: int, chunk: int) -> dict:
    """The same chunks: called directly here, then as tasks on a 1-worker LocalCluster
    (start-up timed apart). Overhead = dask / direct - 1."""
    import tempfile

    from dask.distributed import Client, LocalCluster, wait

    from tools.sweep import chunk_rows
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
    try:
        client.submit(chunk_rows, sweep, 0, True, pure=False).result()  # warm the worker
        direct, dask_s = [], []
        for _ in range(2):
            w, _c = _timed(lambda: [chunk_rows(sweep, c) for c in chunks])
            direct.append(w)
            t1 = time.perf_counter()
            futs = [client.submit(chunk_rows, sweep, c, True, pure=False) for c in chunks]
            wait(futs)
            [f.result() for f in futs]
            dask_s.append(time.perf_counter() - t1)
    finally:
        client.close()
        cluster.close()
    d, k = min(direct), min(dask_s)
    return {
        "runs": sweep.n_runs,
        "chunks": len(chunks),
        "duration_s": duration_s,
        "direct_s": d,
        "dask_1_worker_s": k,
        "overhead": k / d - 1.0,
        "cluster_startup_s": startup,
    }


def monte_carlo(out: Path) -> dict:
    """configs/sweep/paper_monte_carlo.yaml from scratch with the default LocalCluster."""
    load0 = os.getloadavg()
    cmd = [sys.executable, "-m", "tools.sweep", MC_SPEC, "--out", str(out), "--restart"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    return {
        "spec": MC_SPEC,
        "wall_s": wall,
        "exit_code": r.returncode,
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
    sizes = [128, 256] if quick else [32, 128, 256, 512]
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
    best = max((v["veh_s_per_wall_s"] for k, v in t.items() if k.startswith("batched")))
    lines.append(
        f"    target >= {TARGET_VEH_S_PER_S:g} veh-s/s per core: "
        f"{'met' if best >= TARGET_VEH_S_PER_S else 'MISSED'} (best {best:.0f})"
    )
    d = res["dask"]
    if "skipped" in d:
        lines.append(f"  dask overhead: skipped ({d['skipped']})")
    else:
        lines.append(
            f"  dask overhead ({d['runs']} runs, {d['chunks']} chunks, 1 worker): direct "
            f"{d['direct_s']:.2f} s, dask {d['dask_1_worker_s']:.2f} s -> "
            f"{100 * d['overhead']:+.1f} % (target <= {100 * TARGET_DASK_OVERHEAD:g} %: "
            f"{'met' if d['overhead'] <= TARGET_DASK_OVERHEAD else 'MISSED'}); "
            f"cluster start-up {d['cluster_startup_s']:.1f} s"
        )
    if "monte_carlo" in res:
        m = res["monte_carlo"]
        lines.append(
            f"  {m['spec']}: {m['wall_s']:.1f} s wall (exit {m['exit_code']}), load "
            f"{m['loadavg_before'][0]:.1f} -> {m['loadavg_after'][0]:.1f}; target <= "
            f"{TARGET_MC_S:g} s: {'met' if m['wall_s'] <= TARGET_MC_S else 'MISSED'}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--full", action="store_true")
    ap.add_argument("--mc", action="store_true", help="also time the 1,000-run Monte Carlo spec")
    ap.add_argument("--out", default="runs/bench")
    args = ap.parse_args(argv)
    out = Path(args.out)
    res = bench_sweep(quick=not args.full, mc=args.mc, out=out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_sweep.json").write_text(json.dumps(res, indent=2))
    print(render(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
