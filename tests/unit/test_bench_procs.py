"""No process the benchmark starts outlives its measurement (tools/bench_procs.py):
what a command leaves behind, a timeout, SIGTERM of the benchmark, and the
benchmark killed outright. Real processes; each test takes about a second."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tests.helpers import REPO
from tools.bench_procs import run_bounded

# a command that starts a grandchild (printing its pid), which ignores SIGINT as a
# stuck vehicle would, then sleeps itself or exits at once (argv[1])
SPAWNER = textwrap.dedent(
    """
    import signal, subprocess, sys, time
    g = subprocess.Popen([sys.executable, "-c",
        "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); time.sleep(60)"])
    print(g.pid, flush=True)
    time.sleep(float(sys.argv[1]))
    """
)


def alive(pid: int) -> bool:
    """A live process (a zombie is not: it holds nothing and is reaped by init)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def gone_soon(pid: int, within_s: float = 3.0) -> bool:
    end = time.monotonic() + within_s
    while alive(pid) and time.monotonic() < end:
        time.sleep(0.02)
    return not alive(pid)


pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def test_what_a_command_leaves_behind_is_killed_and_reported():
    done = run_bounded([sys.executable, "-c", SPAWNER, "0"], timeout_s=30)
    grandchild = int(done.stdout.split()[0])
    assert done.returncode == 0
    assert len(done.left_behind) == 1 and "time.sleep(60)" in done.left_behind[0]
    assert gone_soon(grandchild)


def test_a_timeout_ends_the_command_and_everything_it_started():
    # processes an earlier test of this session left running are not this test's
    before = set(descendants(os.getpid()))
    t0 = time.monotonic()
    with pytest.raises(subprocess.TimeoutExpired):
        run_bounded([sys.executable, "-c", SPAWNER, "60"], timeout_s=1.0, grace_s=0.3)
    assert time.monotonic() - t0 < 10  # SIGINT, then SIGKILL after the grace
    # the grandchild's pid was printed on a pipe the timeout discarded: find none left
    # of what this test started instead
    assert not [p for p in descendants(os.getpid()) if alive(p) and p not in before]


def descendants(root: int) -> list[int]:
    """Processes whose parent chain leads to ``root`` (from /proc, now)."""
    parent = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parent[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                pass
    out = []
    for pid in parent:
        p = pid
        while p in parent and p > 1:
            p = parent[p]
            if p == root:
                out.append(pid)
                break
    return out


# the benchmark's own shape: a process that measures a command with run_bounded
BENCH_LIKE = textwrap.dedent(
    """
    import sys
    from tools.bench_procs import interrupt_on_signals, run_bounded
    interrupt_on_signals()
    try:
        run_bounded([sys.executable, "-c", sys.argv[1], "60"], capture=False, grace_s=0.5)
    except KeyboardInterrupt:
        sys.exit(130)
    """
)


def _start_bench_like() -> tuple[subprocess.Popen, int]:
    p = subprocess.Popen(
        [sys.executable, "-c", BENCH_LIKE, SPAWNER], cwd=REPO, stdout=subprocess.PIPE, text=True
    )
    grandchild = int(p.stdout.readline())  # the measured command's child is up
    return p, grandchild


def test_the_benchmark_stopped_by_sigterm_ends_what_it_measures():
    # (Ctrl-C of the real benchmark: tests/integration/test_bench_interrupt.py)
    bench, grandchild = _start_bench_like()
    child = [pid for pid in descendants(bench.pid) if pid != grandchild]
    bench.send_signal(signal.SIGTERM)
    assert bench.wait(timeout=10) == 130
    assert gone_soon(grandchild) and not [pid for pid in child if alive(pid)]


def test_ctrl_c_ends_the_benchmark_started_with_sigint_ignored():
    """A background job of a non-interactive shell (``cmd &``) starts with SIGINT
    ignored, and Python then installs no handler: interrupt_on_signals installs one,
    so a Ctrl-C to the group still ends the benchmark and what it measures."""
    bench = subprocess.Popen(
        [sys.executable, "-c", BENCH_LIKE, SPAWNER], cwd=REPO, stdout=subprocess.PIPE,
        text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )  # fmt: skip
    grandchild = int(bench.stdout.readline())
    bench.send_signal(signal.SIGINT)
    assert bench.wait(timeout=10) == 130
    assert gone_soon(grandchild)


def test_the_benchmark_killed_outright_takes_its_command_with_it():
    bench, grandchild = _start_bench_like()
    child = [pid for pid in descendants(bench.pid) if pid != grandchild]
    assert len(child) == 1
    try:
        bench.kill()  # no clean-up runs in it: the measured command gets SIGTERM from the kernel
        bench.wait(timeout=10)
        assert gone_soon(child[0])  # PR_SET_PDEATHSIG
    finally:  # the command's own child is the command's to end (offboard stops its vehicle)
        if alive(grandchild):
            os.kill(grandchild, signal.SIGKILL)


# a vehicle-like child: ready on stdout, a long stderr, then SIGINT ends it with
# exit code 0 (handled) or is ignored (argv[1] == "ignore": a hung vehicle)
VEHICLE_LIKE = textwrap.dedent(
    """
    import signal, sys, time
    if sys.argv[1] == "ignore":
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    else:
        signal.signal(signal.SIGINT, lambda *_: sys.exit(0))
    sys.stderr.write("x" * 3000 + "stats END")
    sys.stderr.flush()
    print("ready", flush=True)
    time.sleep(60)
    """
)


@pytest.mark.parametrize("how", ["handle", "ignore"])
def test_stop_vehicle_interrupts_then_kills_and_keeps_the_stderr_tail(how):
    from tools.bench_procs import stop_vehicle

    p = subprocess.Popen([sys.executable, "-c", VEHICLE_LIKE, how], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)  # fmt: skip
    assert p.stdout.readline() == "ready\n"
    t0 = time.monotonic()
    rc, tail = stop_vehicle(p, timeout_s=1.0, tail_chars=9)
    assert tail == "stats END"
    if how == "handle":
        assert rc == 0
    else:
        assert rc == -signal.SIGKILL and time.monotonic() - t0 >= 1.0
    assert p.poll() is not None
