"""Monte Carlo and grid sweeps of the in-process loop, on Dask (docs/sweeps.md).

    python -m tools.sweep configs/sweep/smoke.yaml               # LocalCluster, all cores
    python -m tools.sweep SPEC --workers 2 --out runs/sweeps/x
    python -m tools.sweep SPEC --scheduler tcp://HOST:8786       # an existing cluster
    python -m tools.sweep SPEC --replay 123                      # run 123 alone, in process
    python -m tools.sweep SPEC --replay 123 --mavlink            # ... over MAVLink, lockstep
    python -m tools.sweep SPEC --replay 123 --mavlink --persona ardupilot  # ... ArduCopter GUIDED
    python -m tools.sweep SPEC --summary-only                    # summary of what is there

The runs are cut into chunks of ``chunk_runs`` consecutive run indices; each
chunk is one Dask task (a worker that dies loses only its chunk, which the
scheduler runs again elsewhere) and is flown by the batched simulator
(tools/batched_loop.py; ``--scalar``: one run at a time on tools/closed_loop.py).
Each finished chunk is written at once, atomically, as
``OUT/results/chunk-NNNNN.parquet`` (one row per run); a re-run of the same
command skips the chunks already there, so an interrupted sweep (Ctrl-C, a
crash, a kill) resumes without losing or repeating a run. ``OUT/sweep.json``
ties the folder to the spec (a different spec is refused, exit 2).

Exit codes: 0 done; 1 a chunk failed after its retries; 2 bad spec, arguments
or output folder; 130 interrupted (finished chunks are kept).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import time
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path

from quadcore.config import ConfigError
from tools.batched_loop import batch_plan, run_many
from tools.bench_procs import interrupt_on_signals
from tools.paper_study import disturbance_steps, metrics
from tools.sweep_spec import PARAMETERS, Sweep, build_run, load_sweep

EXTRA_HINT = "pip install -e '.[sweep]'"
INT_COLUMNS = {"run", "chunk", "grid_point", "sample", "latency_steps", "jitter_steps", "loop_seed"}
BOOL_COLUMNS = {"stable", "settled", "failed"}
STR_COLUMNS = {"controller", "controller_kind", "path"}


# ------------------------------------------------------------------ one chunk (pure)
def run_metrics(log, scenario) -> dict[str, object]:
    """tools/paper_study.py metrics(), with the peak-after-step keys named by the
    step's ordinal (step1, step2) rather than its time, which a sweep may shift."""
    m = metrics(log, scenario)
    for i, ts in enumerate(disturbance_steps(scenario)):
        tag = f"after_{ts:g}s_"
        for k in [k for k in m if tag in k]:
            m[k.replace(tag, f"after_step{i + 1}_")] = m.pop(k)
    return m


def is_failure(m: dict[str, object], sweep: Sweep) -> bool:
    """Diverged, or (if the spec sets it) too large an error after start-up."""
    if not m["stable"]:
        return True
    lim = sweep.spec.failure.max_err_after_startup_m
    err = m["max_err_after_startup_m"]  # NaN (a run shorter than the start-up): not judged
    return lim is not None and isinstance(err, float) and err > lim


def chunk_rows(sweep: Sweep, chunk: int, batched: bool = True) -> list[dict[str, object]]:
    """Fly the runs of one chunk; one row per run (parameters, metrics, failed)."""
    built = [build_run(sweep, r) for r in sweep.chunk_range(chunk)]
    setups = [s for s, _ in built]
    logs = run_many(setups, batch=batched)
    paths = {i: path for path, idx in batch_plan(setups, batched) for i in idx}
    rows = []
    for i, ((setup, row), log) in enumerate(zip(built, logs, strict=True)):
        m = run_metrics(log, setup.scenario)
        rows.append(
            {
                **row,
                **m,
                "failed": is_failure(m, sweep),
                "chunk": chunk,
                "path": paths[i],  # batched, or scalar (asked for, or a group too small)
            }
        )
    return rows


# ------------------------------------------------------------------- the results
def results_dir(out: Path) -> Path:
    return out / "results"


def chunk_path(out: Path, chunk: int) -> Path:
    return results_dir(out) / f"chunk-{chunk:05d}.parquet"


def write_chunk(out: Path, chunk: int, rows: list[dict[str, object]]) -> Path:
    """The chunk's rows as one Parquet file, written to a hidden temporary name and
    renamed (atomic): a chunk file is whole or absent."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    keys = list(rows[0])
    cols = {}
    for k in keys:
        vals = [r.get(k) for r in rows]
        if k in INT_COLUMNS:
            typ = pa.int64()
        elif k in BOOL_COLUMNS:
            typ = pa.bool_()
        elif k in STR_COLUMNS:
            typ = pa.string()
        else:
            typ = pa.float64()
            vals = [None if v is None else float(v) for v in vals]
        cols[k] = pa.array(vals, type=typ)
    path = chunk_path(out, chunk)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(pa.table(cols), tmp)
    os.replace(tmp, path)
    return path


def finished_chunks(out: Path, sweep: Sweep) -> set[int]:
    """Chunks whose file holds exactly their runs (an unreadable file is removed)."""
    import pyarrow.parquet as pq

    done = set()
    d = results_dir(out)
    if not d.is_dir():
        return done
    for tmp in d.glob(".chunk-*.tmp"):  # a write cut short
        tmp.unlink(missing_ok=True)
    for c in range(sweep.n_chunks):
        p = chunk_path(out, c)
        if not p.exists():
            continue
        try:
            runs = pq.read_table(p, columns=["run"]).column("run").to_pylist()
        except Exception:  # noqa: BLE001 - a damaged file is redone
            p.unlink()
            continue
        if runs == list(sweep.chunk_range(c)):
            done.add(c)
        else:
            p.unlink()
    return done


def read_results(out: Path) -> dict[str, list]:
    """Every row of the dataset, as columns (sorted by run index)."""
    import pyarrow.parquet as pq

    table = pq.read_table(results_dir(out))
    table = table.sort_by("run")
    return table.to_pydict()


def prepare_out(out: Path, sweep: Sweep, restart: bool) -> None:
    """Create the output folder or check that it belongs to this spec."""
    manifest = out / "sweep.json"
    if restart and results_dir(out).exists():
        for p in results_dir(out).glob("*chunk-*"):
            p.unlink()
        manifest.unlink(missing_ok=True)
    if manifest.exists():
        old = json.loads(manifest.read_text())
        if old.get("spec_sha256") != sweep.spec_sha256 or old.get("n_runs") != sweep.n_runs:
            raise ConfigError(
                f"{out}: holds results of another spec or config version "
                f"({old.get('spec_path')}); use another --out, or --restart to discard them"
            )
        return
    results_dir(out).mkdir(parents=True, exist_ok=True)
    manifest.write_text(
        json.dumps(
            {
                "name": sweep.spec.name,
                "spec_path": sweep.spec_path,
                "spec_sha256": sweep.spec_sha256,
                "n_runs": sweep.n_runs,
                "chunk_runs": sweep.spec.chunk_runs,
                "n_chunks": sweep.n_chunks,
                "created": datetime.now(UTC).isoformat(timespec="seconds"),
            },
            indent=2,
        )
    )


# ------------------------------------------------------------------------ progress
class Progress:
    """One line: runs done of total, rate, ETA (rewritten in place on a terminal)."""

    def __init__(self, total: int, done: int, stream=sys.stderr) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.t0 = time.monotonic()
        self.stream = stream
        self.tty = stream.isatty()
        self.last = ""

    def line(self) -> str:
        dt = time.monotonic() - self.t0
        new = self.done - self.start_done
        rate = new / dt if dt > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        pct = 100.0 * self.done / self.total if self.total else 100.0
        return (
            f"sweep: {self.done}/{self.total} runs ({pct:.0f} %), {rate:.1f} runs/s, "
            f"ETA {eta}, {dt:.0f} s elapsed"
        )

    def update(self, n: int) -> None:
        self.done += n
        self.last = self.line()
        if self.tty:
            print("\r" + self.last, end="", file=self.stream, flush=True)
        else:
            print(self.last, file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty:
            print(file=self.stream, flush=True)


# --------------------------------------------------------------------- execution
def make_client(workers: int | None, scheduler: str | None):
    """A dask Client on an existing scheduler, or on a LocalCluster of ``workers``
    single-threaded worker processes (default: one per CPU). -> (client, cluster)."""
    import logging

    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler, timeout="20s"), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def execute(
    sweep: Sweep,
    out: Path,
    chunks: list[int],
    *,
    batched: bool = True,
    workers: int | None = None,
    scheduler: str | None = None,
    in_process: bool = False,
    progress: Progress | None = None,
) -> list[tuple[int, str]]:
    """Run ``chunks``, writing each as it finishes; -> the chunks that failed."""
    failed: list[tuple[int, str]] = []
    if not chunks:
        return failed

    def done(chunk: int, rows: list[dict]) -> None:
        write_chunk(out, chunk, rows)
        if progress:
            progress.update(len(rows))

    if in_process:
        for c in chunks:
            done(c, chunk_rows(sweep, c, batched))
        return failed
    from dask.distributed import as_completed

    client, cluster = make_client(workers, scheduler)
    futures = {}
    try:
        for c in chunks:
            f = client.submit(
                chunk_rows,
                sweep,
                c,
                batched,
                key=f"sweep-{sweep.spec_sha256[:12]}-chunk-{c:05d}",
                retries=2,
                pure=False,
            )
            futures[f] = c
        for f in as_completed(futures):
            c = futures[f]
            try:
                rows = f.result()
            except Exception as exc:  # noqa: BLE001 - reported, the others go on
                failed.append((c, f"{type(exc).__name__}: {exc}"))
                continue
            done(c, rows)
            f.release()
    finally:
        for f in futures:
            f.cancel()
        client.close()
        if cluster is not None:
            cluster.close()
    return failed


def heatmap_defaults(sweep: Sweep) -> tuple[tuple[str, ...], ...]:
    """The heatmaps the summary draws without --heatmap (tools/sweep_summary.py)."""
    from tools.sweep_summary import heatmap_pairs

    return tuple(tuple(p) for p in heatmap_pairs(sweep))


def _chunks_todo(sweep: Sweep, done: Iterable[int]) -> list[int]:
    d = set(done)
    return [c for c in range(sweep.n_chunks) if c not in d]


# ------------------------------------------------------------------------- replay
def replay(sweep: Sweep, run: int) -> dict[str, object]:
    """Run ``run`` alone on the scalar path; -> its row (parameters and metrics)."""
    setup, row = build_run(sweep, run)
    log = setup.run()
    m = run_metrics(log, setup.scenario)
    return {**row, **m, "failed": is_failure(m, sweep), "path": "scalar"}


def replay_command(sweep: Sweep, run: int, out: Path, mavlink: bool = False) -> str:
    cmd = f"python -m tools.sweep {sweep.spec_path} --out {out} --replay {run}"
    return cmd + (" --mavlink" if mavlink else "")


# --------------------------------------------------------------------------- main
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m tools.sweep",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("spec", help="sweep spec YAML (configs/sweep/)")
    ap.add_argument("--out", help="output folder (default runs/sweeps/<name>)")
    ap.add_argument("--workers", type=int, help="LocalCluster worker processes (default: CPUs)")
    ap.add_argument("--scheduler", metavar="ADDR", help="existing scheduler, tcp://HOST:PORT")
    ap.add_argument("--scalar", action="store_true", help="the scalar loop, one run at a time")
    ap.add_argument("--in-process", action="store_true", help="no Dask: chunks one by one here")
    ap.add_argument("--restart", action="store_true", help="discard the results in --out first")
    ap.add_argument("--no-summary", action="store_true", help="do not write the summary")
    ap.add_argument("--summary-only", action="store_true", help="only write the summary")
    ap.add_argument(
        "--heatmap",
        action="append",
        metavar="A,B",
        help="also draw a failure heatmap over parameters A and B (repeatable)",
    )
    ap.add_argument("--replay", type=int, metavar="RUN", help="run RUN alone and print it")
    ap.add_argument("--mavlink", action="store_true", help="with --replay: over MAVLink")
    ap.add_argument(
        "--persona",
        choices=("px4", "ardupilot"),
        default="px4",
        help="with --mavlink: sim_bridge's autopilot persona (ardupilot: GUIDED, rates level)",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.workers is not None and args.workers < 1:
        print("sweep: --workers must be >= 1", file=sys.stderr)
        return 2
    if args.workers and args.scheduler:
        print("sweep: give --workers or --scheduler, not both", file=sys.stderr)
        return 2
    try:
        sweep = load_sweep(args.spec)
    except ConfigError as exc:
        print(f"sweep: bad spec: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs/sweeps") / sweep.spec.name
    sweep = _with_heatmaps(sweep, args.heatmap or [])
    if sweep is None:
        return 2
    if args.replay is not None:
        return _main_replay(sweep, args, out)
    try:
        import pyarrow  # noqa: F401

        if not args.in_process:
            import dask.distributed  # noqa: F401
    except ImportError as exc:
        print(f"sweep: {exc.name} is missing: {EXTRA_HINT}", file=sys.stderr)
        return 2
    try:
        prepare_out(out, sweep, args.restart)
    except ConfigError as exc:
        print(f"sweep: {exc}", file=sys.stderr)
        return 2
    if not args.summary_only:
        rc = _main_run(sweep, args, out)
        if rc:
            return rc
    if not args.no_summary:
        from tools.sweep_summary import write_summary

        md = write_summary(sweep, out)
        print(f"sweep: summary {md}", flush=True)
    return 0


def _with_heatmaps(sweep: Sweep, pairs: list[str]) -> Sweep | None:
    """``sweep`` with the --heatmap A,B pairs added to its summary (None: a bad pair)."""
    for pair in pairs:
        names = tuple(pair.split(","))
        if len(names) != 2 or any(n not in PARAMETERS for n in names):
            print(f"sweep: --heatmap {pair}: give two of {', '.join(PARAMETERS)}", file=sys.stderr)
            return None
        summ = sweep.spec.summary
        summ = dataclasses.replace(summ, heatmaps=(*heatmap_defaults(sweep), names))
        sweep = dataclasses.replace(sweep, spec=dataclasses.replace(sweep.spec, summary=summ))
    return sweep


def _main_run(sweep: Sweep, args: argparse.Namespace, out: Path) -> int:
    done = finished_chunks(out, sweep)
    todo = _chunks_todo(sweep, done)
    n_done = sum(len(sweep.chunk_range(c)) for c in done)
    where = (
        "in process" if args.in_process
        else args.scheduler or f"LocalCluster, {args.workers or os.cpu_count()} workers"
    )  # fmt: skip
    print(
        f"sweep {sweep.spec.name}: {sweep.n_runs} runs in {sweep.n_chunks} chunks; "
        f"{len(done)} chunks already done, {len(todo)} to run ({where}, "
        f"{'scalar' if args.scalar else 'batched'}); results in {results_dir(out)}",
        flush=True,
    )
    progress = Progress(sweep.n_runs, n_done)

    old = interrupt_on_signals()  # Ctrl-C even if started with SIGINT ignored; SIGTERM too
    t0 = time.monotonic()
    try:
        failed = execute(
            sweep, out, todo, batched=not args.scalar, workers=args.workers,
            scheduler=args.scheduler, in_process=args.in_process, progress=progress,
        )  # fmt: skip
    except KeyboardInterrupt:
        progress.close()
        kept = len(finished_chunks(out, sweep))
        print(
            f"sweep: interrupted; {kept}/{sweep.n_chunks} chunks are written, "
            "the same command resumes",
            file=sys.stderr,
            flush=True,
        )
        return 130
    except OSError as exc:  # e.g. no scheduler at --scheduler
        progress.close()
        print(f"sweep: {exc}", file=sys.stderr)
        return 2
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    progress.close()
    wall = time.monotonic() - t0
    print(f"sweep: {len(todo)} chunks in {wall:.1f} s", flush=True)
    if failed:
        for c, why in failed:
            print(f"sweep: chunk {c} failed after its retries: {why}", file=sys.stderr)
        return 1
    return 0


def _main_replay(sweep: Sweep, args: argparse.Namespace, out: Path) -> int:
    try:
        sweep.decompose(args.replay)
    except IndexError as exc:
        print(f"sweep: --replay: {exc}", file=sys.stderr)
        return 2
    if args.mavlink:
        from tools.sweep_mavlink import replay_mavlink

        return replay_mavlink(sweep, args.replay, out, persona=args.persona)
    row = replay(sweep, args.replay)
    stored = None
    if results_dir(out).is_dir():
        try:
            cols = read_results(out)
            if args.replay in cols["run"]:
                i = cols["run"].index(args.replay)
                stored = {k: v[i] for k, v in cols.items()}
        except Exception:  # noqa: BLE001 - no dataset yet: nothing to compare
            stored = None
    for k, v in row.items():
        extra = ""
        if stored is not None and k in stored and isinstance(v, float):
            s = stored[k]
            same = (s is None and math.isnan(v)) or s == v
            extra = "" if same else f"   (sweep: {s})"
        print(f"{k}: {v}{extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
