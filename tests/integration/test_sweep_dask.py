"""tools.sweep on real dask.distributed clusters: a LocalCluster, a separate
``dask scheduler`` / ``dask worker`` pair on loopback (one worker killed in the
middle), and an interrupted and killed sweep that resumes without redoing or
losing a chunk."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip(
    "dask.distributed", reason="the 'sweep' extra is not installed: pip install -e '.[sweep]'"
)
pytest.importorskip(
    "pyarrow", reason="the 'sweep' extra is not installed: pip install -e '.[sweep]'"
)

from tests.helpers import REPO  # noqa: E402
from tools.sweep import chunk_path, main, read_results  # noqa: E402
from tools.sweep_spec import build_run, load_sweep  # noqa: E402
from tools.sweep_summary import wilson  # noqa: E402

pytestmark = pytest.mark.slow


def _spec(tmp_path: Path, samples: int, chunk: int, duration: float) -> Path:
    p = tmp_path / "spec.yaml"
    p.write_text(
        "name: t\nscenario: configs/scenario/paper_helix.yaml\n"
        "vehicle: configs/vehicle/paper_plus.yaml\n"
        "controllers: [configs/controller/ibs.yaml, configs/controller/ibs_cf.yaml]\n"
        f"seed: 3\nsamples: {samples}\nduration_s: {duration}\nchunk_runs: {chunk}\n"
        "parameters:\n  esc_gain_1_s: {grid: [8.0, 50.0]}\n"
        "  latency_ms: {uniform: [0.0, 4.0]}\n  mass_error_rel: {normal: [0.0, 0.1]}\n"
    )
    return p


def _check_dataset(spec: Path, out: Path) -> dict:
    sw = load_sweep(spec)
    cols = read_results(out)
    assert cols["run"] == list(range(sw.n_runs))  # every run once, none twice
    return cols


def test_local_cluster_sweep_and_its_summary(tmp_path):
    spec, out = _spec(tmp_path, 4, 8, 1.0), tmp_path / "out"
    assert main([str(spec), "--out", str(out), "--workers", "2"]) == 0
    cols = _check_dataset(spec, out)
    sw = load_sweep(spec)
    assert set(cols["path"]) == {"batched"}  # a chunk: one controller, 8 runs, one batch
    for r in (0, 7, sw.n_runs - 1):  # the batched rows are what the scalar path gives
        setup, _ = build_run(sw, r)
        i = cols["run"].index(r)
        from tools.sweep import run_metrics

        m = run_metrics(setup.run(), setup.scenario)
        assert cols["rmse_3d_m"][i] == pytest.approx(m["rmse_3d_m"], abs=1e-12)
        assert cols["stable"][i] == m["stable"]
    md = (out / "summary.md").read_text()
    for c in ("ibs", "ibs_cf"):
        k = sum(f for f, cc in zip(cols["failed"], cols["controller"], strict=True) if cc == c)
        n = cols["controller"].count(c)
        lo, hi = wilson(k, n)
        assert f"| {c} | {n} | {k} | {k / n:.4f} | [{lo:.4f}, {hi:.4f}] |" in md
    assert "--replay" in md and (out / "figures" / "metrics.png").stat().st_size > 1000


def _sweep_cmd(spec: Path, out: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "tools.sweep",
        str(spec),
        "--out",
        str(out),
        "--no-summary",
        *extra,
    ]


def _wait_for_chunks(
    out: Path, n: int, proc: subprocess.Popen, timeout: float = 240.0
) -> list[Path]:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        files = sorted((out / "results").glob("chunk-*.parquet"))
        if len(files) >= n:
            return files
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    raise AssertionError(f"no {n} chunks in {timeout} s")


def test_interrupted_and_killed_sweeps_resume_without_redoing_a_chunk(tmp_path):
    spec, out = _spec(tmp_path, 12, 4, 1.5), tmp_path / "out"
    sw = load_sweep(spec)
    assert sw.n_chunks == 12
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    # 1. Ctrl-C (SIGINT to the process group, as a terminal sends it) after 2 chunks
    p = subprocess.Popen(_sweep_cmd(spec, out, "--workers", "1"), cwd=REPO, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)  # fmt: skip
    _wait_for_chunks(out, 2, p)
    os.killpg(p.pid, signal.SIGINT)
    _o, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "the same command resumes" in err
    first = {f: (f.stat().st_mtime_ns, f.stat().st_ino) for f in (out / "results").glob("chunk-*")}
    assert 2 <= len(first) < sw.n_chunks
    # 2. a crash: SIGKILL of the whole group (cluster included) after more chunks
    p = subprocess.Popen(_sweep_cmd(spec, out, "--workers", "1"), cwd=REPO, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)  # fmt: skip
    _wait_for_chunks(out, len(first) + 2, p)
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate(timeout=60)
    second = {f: (f.stat().st_mtime_ns, f.stat().st_ino) for f in (out / "results").glob("chunk-*")}
    assert len(second) < sw.n_chunks
    assert all(second[f] == first[f] for f in first)  # finished chunks were not redone
    # 3. the same command completes the rest
    r = subprocess.run(_sweep_cmd(spec, out, "--workers", "1"), cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert f"{len(second)} chunks already done, {sw.n_chunks - len(second)} to run" in r.stdout
    final = {f: (f.stat().st_mtime_ns, f.stat().st_ino) for f in (out / "results").glob("chunk-*")}
    assert all(final[f] == second[f] for f in second)
    cols = _check_dataset(spec, out)
    # nothing depends on where a chunk ran or when: one run again, from scratch
    setup, _ = build_run(sw, 29)
    from tools.sweep import run_metrics

    m = run_metrics(setup.run(), setup.scenario)
    assert cols["rmse_3d_m"][29] == pytest.approx(m["rmse_3d_m"], abs=1e-12)
    assert cols["stable"][29] == m["stable"]


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_scheduler_path_survives_a_killed_worker(tmp_path):
    dask = Path(sys.executable).with_name("dask")
    if not dask.exists():
        pytest.skip("no 'dask' command next to the interpreter (the 'sweep' extra)")
    spec, out = _spec(tmp_path, 8, 2, 1.5), tmp_path / "out"
    sw = load_sweep(spec)
    port = _free_tcp_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    procs = [
        subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                          "--no-dashboard"], cwd=REPO, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ]  # fmt: skip
    try:
        for _ in range(2):  # no nanny: the worker is this process, a kill is its death
            procs.append(
                subprocess.Popen([str(dask), "worker", addr, "--nthreads", "1", "--no-nanny",
                                  "--host", "127.0.0.1", "--no-dashboard"], cwd=REPO, env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            )  # fmt: skip
        cmd = _sweep_cmd(spec, out, "--scheduler", addr)
        sweep = subprocess.Popen(
            cmd, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        _wait_for_chunks(out, 2, sweep)
        procs[1].kill()  # one worker dies with a chunk in hand
        o, e = sweep.communicate(timeout=600)
        assert sweep.returncode == 0, e
        assert addr in o
    finally:
        for p in procs:
            p.kill()
            p.wait(timeout=30)
    cols = _check_dataset(spec, out)
    assert sorted(set(cols["chunk"])) == list(range(sw.n_chunks))
    assert chunk_path(out, sw.n_chunks - 1).exists()
