"""The benchmark's child processes never outlive their measurement.

A measured command (a whole ``offboard`` run, the Monte Carlo sweep, one run of
the benchmark) is started by :func:`run_bounded` in a process group of its own,
so that it and everything it starts (the bundled ``sim_bridge``, Dask workers)
can be ended together:

- on a timeout, Ctrl-C or SIGTERM the group gets SIGINT once (what a Ctrl-C at
  a terminal would send it: offboard and sim_bridge stop cleanly), then SIGKILL
  after a grace period;
- after the command has exited, whatever it left in its group (a stray vehicle:
  a bug of the command) is killed and counted, so a measurement that leaks a
  process says so (``left_behind``) instead of loading the next one;
- with ``die_with_parent`` the child gets SIGTERM if the process that started it
  dies (Linux ``PR_SET_PDEATHSIG``), even by SIGKILL.

Groups nest: a benchmark run is one group, and each offboard run inside it
another, ended by the run_bounded of that run (and with it, if it is killed).

:func:`interrupt_on_signals` makes SIGTERM end this process as Ctrl-C does, and
Ctrl-C end it even where it was started with SIGINT ignored, so the same clean-up
runs (tests/unit/test_bench_procs.py).

:func:`stop_vehicle` stops one ``sim_bridge`` child the way the tools that drive
a vehicle from a GCS end their session (SIGINT, then SIGKILL if it hangs).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from quadcore.io.realtime import die_with_parent as _die_with_parent


@dataclass
class Finished:
    """A command run to its end: exit code, output (None when not captured), and
    the processes it left in its group that were killed after it exited."""

    returncode: int
    stdout: str | None
    stderr: str | None
    left_behind: list[str]


def group_members(pgid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the live processes of process group ``pgid``
    (Linux /proc, else none known; zombies excluded: they hold nothing)."""
    out: list[tuple[int, str]] = []
    if not Path("/proc/self/stat").exists():
        return out
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            if fields[0] == "Z" or int(fields[2]) != pgid:
                continue
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, IndexError, ValueError):
            continue
        out.append((int(d.name), cmd.strip()))
    return out


def _signal_group(pgid: int, sig: int) -> None:
    try:
        os.killpg(pgid, sig)
    except ProcessLookupError:
        pass


def _kill_group(pgid: int, wait_s: float = 2.0) -> list[str]:
    """SIGKILL what is left of group ``pgid``; its members' command lines."""
    left = group_members(pgid)
    if left:
        _signal_group(pgid, signal.SIGKILL)
        end = time.monotonic() + wait_s
        while group_members(pgid) and time.monotonic() < end:
            time.sleep(0.02)
    return [cmd for _pid, cmd in left]


def run_bounded(
    cmd: list[str],
    *,
    cwd: Path | None = None,
    timeout_s: float | None = None,
    capture: bool = True,
    grace_s: float = 10.0,
    die_with_parent: bool = True,
    env: dict[str, str] | None = None,
) -> Finished:
    """``cmd`` to its end in a process group of its own (see the module docstring).
    Raises subprocess.TimeoutExpired after ``timeout_s``, and re-raises Ctrl-C,
    once the whole group has ended either way. ``die_with_parent`` needs a fork
    without other threads running (preexec_fn): leave it off in a process that
    may have started threads (Dask)."""
    # output to files, not pipes: a process left behind holding a pipe would keep
    # the read from ending after the command has exited
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        p = subprocess.Popen(
            cmd,
            cwd=cwd,
            env=env,
            stdout=out if capture else None,
            stderr=err if capture else None,
            text=True,
            start_new_session=True,
            preexec_fn=_die_with_parent if die_with_parent else None,
        )
        try:
            p.wait(timeout=timeout_s)
        except BaseException:  # timeout, Ctrl-C, SIGTERM (interrupt_on_signals): end it all
            try:
                _signal_group(p.pid, signal.SIGINT)
                p.wait(timeout=grace_s)
            except (subprocess.TimeoutExpired, KeyboardInterrupt):  # a second Ctrl-C: kill now
                pass
            finally:
                _kill_group(p.pid)
                p.kill()
                p.wait()
            raise
        # a helper that ends on its parent's exit (multiprocessing's resource
        # tracker) may take a moment: only what is still there after it is left behind
        end = time.monotonic() + 1.0
        while group_members(p.pid) and time.monotonic() < end:
            time.sleep(0.05)
        left = _kill_group(p.pid)
        if left:
            print(f"bench: {cmd[:4]} left {left} running: killed", file=sys.stderr, flush=True)
        texts = []
        for f in (out, err):
            f.seek(0)
            texts.append(f.read() if capture else None)
    return Finished(p.returncode, texts[0], texts[1], left)


def stop_vehicle(
    proc: subprocess.Popen,
    *,
    sig: int = signal.SIGINT,
    timeout_s: float = 10.0,
    tail_chars: int | None = None,
) -> tuple[int, str]:
    """Stop a ``sim_bridge`` child started with ``stderr=PIPE`` (text): ``sig`` if it
    still runs (SIGINT: it stops cleanly and prints its stats line), SIGKILL after
    ``timeout_s``. -> (exit code, its stderr, the last ``tail_chars`` of it if given)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        _out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        _out, err = proc.communicate()
    err = err or ""
    return proc.returncode, err if tail_chars is None else err[-tail_chars:]


def interrupt_on_signals() -> dict[int, object]:
    """SIGINT and SIGTERM raise KeyboardInterrupt here, so that every ``finally`` and
    :func:`run_bounded` ends what this process started. SIGINT too, explicitly: a
    process that inherited it ignored (a background job of a non-interactive shell,
    ``cmd &``, starts so, and Python then installs no handler) would otherwise run on
    through a Ctrl-C to its group. Returns the handlers replaced."""

    def handler(signum: int, _frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")

    return {
        signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
        signal.SIGTERM: signal.signal(signal.SIGTERM, handler),
    }
