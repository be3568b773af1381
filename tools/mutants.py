"""The mutation catalogue: named, physically meaningful wrong versions of the code,
each of which the fast test tier must catch.

    python -m tools.mutants                 # every mutant, 2 copies in parallel
    python -m tools.mutants --list          # the catalogue, nothing run
    python -m tools.mutants --only cf_eps_removed plant_gyro_sign
    python -m tools.mutants -k plant -k mixer --jobs 1
    python -m tools.mutants --doc docs/mutants.md

What it does (docs/mutants.md has the whole story):

1. every selected mutant's edit sites are checked against the source: each edit
   is an exact text replacement whose old text must occur exactly ``count``
   times (1 unless the mutant says otherwise) in its file, and the mutated file
   must still compile. A site that no longer matches is an error naming the
   mutant and the file (exit 2): the catalogue cannot rot silently when the
   code changes;
2. the git-tracked files (and new, not ignored ones) are copied into a temporary
   folder per parallel job (the real tree is never touched); the unmutated copy
   must pass every hint file of the selected mutants (the baseline), else the
   tool says so and stops;
3. per mutant, in a copy: apply the edits, run ``python -m pytest -m "not
   slow" -x`` with cwd = the copy (so the copy's code is imported) on the
   mutant's hint files first (its likely killers), and only if it survives
   them on the whole fast tier; restore the files. Hint files are run with the
   fast tier's marker expression, so a kill by a hint is a kill by the fast
   tier: the verdict is the one of running the whole fast tier;
4. a table (mutant, what it breaks, killed/survived, the first failing test,
   seconds), a JSON report under runs/mutants/ and, with ``--doc``, the
   Markdown table (date, machine, totals) between the markers of that page.
Exit 0 only if every mutant is killed (1 if any survived, 2 for catalogue or
baseline errors).

Why a named catalogue and not mutmut or cosmic-ray: those tools generate
operator swaps (``+`` -> ``-``, ``<`` -> ``<=``, constants +1) at every site
of a file, one site at a time. Here the interesting wrong programs are
misunderstandings, not typos: a sign convention (the gyroscopic term, FLU vs
FRD), an equation term left out (eps in eq 50, alpha2 in eq 46), a
normalisation read differently on *both* ends of the MAVLink wire, a law
changed consistently in every copy of it (the unrolled RK4 plant step, its
``derivative()``, the numpy benchmark twin). A single-site operator swap in a
law that exists twice is killed by the equality test between the copies,
which proves nothing about the physics; a multi-site, multi-file mutant is
outside what mutmut (one mutation per run, per site) or cosmic-ray (operator
plugins over an AST) generate. Random swaps also yield thousands of
equivalent or trivially-crashing mutants that would not run in a CI budget of
a few minutes. mutmut's useful idea - run the tests likely to kill first,
stop at the first failure - is kept (hint files, ``-x``); its machinery is
not needed for that, so it is not a dependency.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import datetime as dt
import json
import os
import platform
import queue
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from tools.mutant_catalogue import CATALOGUE, COPY_ORACLES, Edit, Mutant

REPO = Path(__file__).resolve().parent.parent
FAST_TIER = "not slow"
PYTEST_ARGS = ("-x", "-q", "-p", "no:cacheprovider", "-rfE")
DOC_BEGIN = "<!-- mutants:table:begin (written by python -m tools.mutants --doc) -->"
DOC_END = "<!-- mutants:table:end -->"
TIMEOUT_S = 600.0  # per pytest run; a mutant that hangs the tests is killed by it
MAX_FLAKY = 3  # tests that fail unmutated too, skipped before a kill is believed
# the catalogue's own test checks that every edit site matches the tree: in a
# mutated copy it fails by construction, so it never runs there
SELF_TEST = "tests/unit/test_mutant_catalogue.py"


class CatalogueError(Exception):
    """A mutant whose edit site does not match the source (names mutant and file)."""


@dataclass
class Verdict:
    name: str
    layer: str
    breaks: str
    killed: bool
    first_failure: str  # test node id, "timeout ...", or "" if it survived
    phase: str  # "hints" | "fast tier" | "-"
    seconds: float
    flaky: tuple[str, ...] = ()  # tests that failed on the unmutated copy too (not kills)


# ------------------------------------------------------------------ edits
def mutated_texts(m: Mutant, root: Path) -> dict[str, tuple[str, str]]:
    """{path: (original text, mutated text)} of mutant ``m`` against the tree at
    ``root``; raises CatalogueError if an edit does not match exactly ``count``
    times or the result does not compile."""
    texts: dict[str, tuple[str, str]] = {}
    for i, e in enumerate(m.edits, 1):
        path = root / e.path
        if e.path not in texts:
            if not path.is_file():
                raise CatalogueError(f"mutant {m.name}: edit {i}: no file {e.path}")
            original = path.read_text()
            texts[e.path] = (original, original)
        original, current = texts[e.path]
        n = current.count(e.old)
        if n != e.count:
            raise CatalogueError(
                f"mutant {m.name}: edit {i} in {e.path}: the old text occurs {n} times "
                f"(expected {e.count}); the source changed, update the catalogue: {e.old!r}"
            )
        if e.old == e.new:
            raise CatalogueError(f"mutant {m.name}: edit {i} in {e.path} changes nothing")
        texts[e.path] = (original, current.replace(e.old, e.new))
    for p, (_orig, new) in texts.items():
        if p.endswith(".py"):
            try:
                compile(new, p, "exec")
            except SyntaxError as err:
                raise CatalogueError(f"mutant {m.name}: {p} does not compile: {err}") from err
    return texts


def check_catalogue(mutants: list[Mutant], root: Path = REPO) -> list[str]:
    """Every problem of the selected mutants (empty if all edit sites match)."""
    problems = []
    names = [m.name for m in CATALOGUE]
    for dup in sorted({n for n in names if names.count(n) > 1}):
        problems.append(f"mutant name {dup} is used more than once")
    for m in mutants:
        try:
            mutated_texts(m, root)
        except CatalogueError as err:
            problems.append(str(err))
        for h in m.hints:
            if not (root / h.split("::")[0]).is_file():
                problems.append(f"mutant {m.name}: hint {h} is not a file of the tree")
        if not m.hints:
            problems.append(f"mutant {m.name}: no hint test file")
    for node in COPY_ORACLES:  # a renamed oracle would silently stay selected
        path, _, func = node.partition("::")
        f = root / path
        if not f.is_file() or f"def {func}(" not in f.read_text():
            problems.append(f"COPY_ORACLES: {node} does not exist")
    return problems


def tracked_files(root: Path = REPO) -> list[str]:
    """The tree's files as git sees them: tracked, plus new files not ignored (a
    test being written counts before it is committed; runs/ and caches do not)."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=root, capture_output=True, check=True,
    ).stdout  # fmt: skip
    return [p for p in out.decode().split("\0") if p]


def make_copy(dest: Path, files: list[str], root: Path = REPO) -> None:
    for rel in files:
        src = root / rel
        if not src.is_file():  # deleted in the worktree but still tracked
            continue
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, target)


# ------------------------------------------------------------------ pytest
def child_env() -> dict[str, str]:
    env = dict(os.environ)
    # no .pyc in the copy: a mutant of the same size written within the same
    # second as the original would otherwise be shadowed by a stale bytecode file
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    env.pop("PYTHONPATH", None)
    return env


# A "zygote" per copy: a Python process (cwd = the copy) that has imported the
# heavy third-party modules once (hypothesis alone costs 1-2 s per start on this
# machine) and forks one child per pytest run; the child imports the project
# (offboard, sim_bridge, quadcore, tools, tests) fresh from the copy, as a new
# interpreter would. The zygote imports nothing of the project. OpenBLAS is kept
# to one thread: its thread pool must not exist when the zygote forks.
# Hypothesis runs derandomized (the same examples every run: a verdict is
# reproducible) and without shrinking (a failing example is a kill already;
# shrinking it took minutes for some mutants), with no example database.
ZYGOTE = r"""
import json, os, sys
os.environ["OPENBLAS_NUM_THREADS"] = "1"
import numpy, scipy.linalg, yaml, hypothesis, pytest  # noqa: F401, E401
from pymavlink.dialects.v20 import common, ardupilotmega  # noqa: F401
from hypothesis import Phase, settings
settings.register_profile(
    "mutants", derandomize=True, database=None, print_blob=False,
    phases=[Phase.explicit, Phase.reuse, Phase.generate, Phase.target],
)
settings.load_profile("mutants")
for line in sys.stdin:
    req = json.loads(line)
    pid = os.fork()
    if pid == 0:
        rc = 3
        try:
            os.setpgid(0, 0)  # its own group: a timeout ends the tests' processes too
            null = os.open(os.devnull, os.O_RDONLY)
            os.dup2(null, 0)
            log = os.open(req["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(log, 1)
            os.dup2(log, 2)
            if "imports" in req:  # where this child's packages come from
                import importlib
                for name in req["imports"]:
                    print(importlib.import_module(name).__file__)
                rc = 0
            else:
                rc = int(pytest.main(req["args"]))
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(rc)
    print(json.dumps({"pid": pid}), flush=True)
    _pid, status = os.waitpid(pid, 0)
    print(json.dumps({"rc": os.waitstatus_to_exitcode(status)}), flush=True)
"""

_FAIL_RE = re.compile(r"^(FAILED|ERROR) (\S+)", re.M)


class PytestRunner:
    """Runs the fast tier (or some of its files) in one copy of the tree."""

    def __init__(self, copy: Path, oracles: bool, zygote: bool = True) -> None:
        self.copy = copy
        self.oracles = oracles
        self.log = copy.parent / f"{copy.name}.pytest.log"
        self.proc: subprocess.Popen | None = None
        self.child_pid: int | None = None  # the forked pytest run now, if any
        self.stopping = threading.Event()  # set by stop(): no further runs
        if zygote:
            self.proc = subprocess.Popen(
                [sys.executable, "-c", ZYGOTE], cwd=copy, env=child_env(),
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
            )  # fmt: skip
            self.lines: queue.Queue[str] = queue.Queue()
            threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)
        self.lines.put("")  # the zygote ended

    def args(self, targets: list[str], deselect: list[str]) -> list[str]:
        off = [*deselect, *([] if self.oracles else COPY_ORACLES), SELF_TEST]
        return [
            "-m",
            FAST_TIER,
            *PYTEST_ARGS,
            *(a for t in off for a in ("--deselect", t)),
            *targets,
        ]

    def run(self, targets: list[str], deselect: list[str] = ()) -> tuple[int, str, float]:
        """(exit code, first failing test or reason, seconds) of the fast tier on
        ``targets`` (all of it if empty) without ``deselect``; exit code -1 on timeout."""
        deselect = list(deselect)
        if self.stopping.is_set():
            return -1, "interrupted", 0.0
        # no failing examples saved by an earlier mutant (the no-zygote path has a database)
        shutil.rmtree(self.copy / ".hypothesis" / "examples", ignore_errors=True)
        t0 = time.monotonic()
        if self.proc is None:
            try:
                with open(self.log, "w") as log:
                    rc = subprocess.run(
                        [sys.executable, "-m", "pytest", *self.args(targets, deselect)],
                        cwd=self.copy,
                        env=child_env(), stdout=log, stderr=subprocess.STDOUT,
                        timeout=TIMEOUT_S,
                    ).returncode  # fmt: skip
            except subprocess.TimeoutExpired:
                return -1, f"timeout after {TIMEOUT_S:.0f} s", time.monotonic() - t0
        else:
            rc = self._run_forked(self.args(targets, deselect))
            if rc is None:
                return -1, f"timeout after {TIMEOUT_S:.0f} s", time.monotonic() - t0
        secs = time.monotonic() - t0
        out = self.log.read_text(errors="replace")
        found = _FAIL_RE.search(out)
        if found:
            return rc, found.group(2), secs
        return rc, " | ".join(out.strip().splitlines()[-3:]), secs

    def _run_forked(self, args: list[str], imports: list[str] | None = None) -> int | None:
        req = {"args": args, "log": str(self.log)}
        if imports is not None:
            req["imports"] = imports
        self.proc.stdin.write(json.dumps(req) + "\n")
        self.proc.stdin.flush()
        pid = json.loads(self.lines.get(timeout=60.0))["pid"]
        self.child_pid = pid
        if self.stopping.is_set():  # stop() came between the request and the fork
            self.kill_child()
        try:
            line = self.lines.get(timeout=TIMEOUT_S)
        except queue.Empty:
            self.kill_child()
            self.lines.get(timeout=60.0)
            return None
        finally:
            self.child_pid = None
        if not line:
            raise RuntimeError(f"the pytest zygote of {self.copy} ended")
        return json.loads(line)["rc"]

    def check_imports(self) -> str | None:
        """None if the copy's own packages are what its pytest runs import (through
        the zygote, as the runs do; else a fresh interpreter), else why not."""
        names = ["offboard", "sim_bridge", "quadcore", "tools", "tests.helpers"]
        if self.proc is not None:
            rc = self._run_forked([], imports=names)
            out = self.log.read_text(errors="replace")
        else:
            code = (
                f"import importlib\nfor n in {names!r}: print(importlib.import_module(n).__file__)"
            )
            p = subprocess.run(
                [sys.executable, "-c", code], cwd=self.copy, env=child_env(),
                capture_output=True, text=True,
            )  # fmt: skip
            rc, out = p.returncode, p.stdout + p.stderr
        if rc != 0:
            return out.strip()
        for f in out.split():
            if not Path(f).resolve().is_relative_to(self.copy.resolve()):
                return f"{f} is imported from outside the copy {self.copy}"
        return None

    def kill_child(self) -> None:
        """End the pytest run in progress and the processes its tests started (the
        process group the child made for itself)."""
        pid = self.child_pid
        if pid is not None:
            try:
                os.killpg(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def stop(self) -> None:
        """No further runs; the one in progress (if any) is ended."""
        self.stopping.set()
        self.kill_child()

    def close(self) -> None:
        if self.proc is not None:
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def run_mutant(m: Mutant, runner: PytestRunner, full_only: bool = False) -> Verdict:
    """Apply ``m`` to the runner's copy, run its hint files, then (if it survived
    them) the whole fast tier; the copy's files are restored whatever happens.

    The hint files passed unmutated in the baseline; a failure elsewhere in the
    fast tier is confirmed by running that test on the unmutated copy: if it fails
    there too it is flaky (a real-time test on a loaded machine), not a kill, and
    the fast tier is run again without it (at most MAX_FLAKY times)."""
    copy = runner.copy
    texts = mutated_texts(m, copy)
    t0 = time.monotonic()

    def apply(mutated: bool) -> None:
        for p, (orig, new) in texts.items():
            (copy / p).write_text(new if mutated else orig)

    flaky: list[str] = []
    try:
        apply(True)
        if not full_only:
            rc, first, _s = runner.run(list(m.hints))
            _check_rc(m, rc, first, "hints")
            if rc != 0:
                return Verdict(m.name, m.layer, m.breaks, True, first, "hints",
                               time.monotonic() - t0)  # fmt: skip
        while True:
            rc, first, _s = runner.run([], deselect=flaky)
            _check_rc(m, rc, first, "fast tier")
            if rc == 0:
                return Verdict(m.name, m.layer, m.breaks, False, "", "-", time.monotonic() - t0,
                               tuple(flaky))  # fmt: skip
            if rc < 0 or "::" not in first or len(flaky) >= MAX_FLAKY:
                break  # a timeout (or no test to blame) is a kill as it stands
            apply(False)
            rc0, _f, _s = runner.run([first])
            apply(True)
            if rc0 == 0:
                break  # passes unmutated: a real kill
            flaky.append(first)
        return Verdict(m.name, m.layer, m.breaks, True, first, "fast tier",
                       time.monotonic() - t0, tuple(flaky))  # fmt: skip
    finally:
        apply(False)


def _check_rc(m: Mutant, rc: int, first: str, phase: str) -> None:
    if rc in (3, 4, 5):  # internal error, usage error, nothing collected
        raise RuntimeError(f"mutant {m.name}: pytest exit {rc} ({phase}): {first}")


# ------------------------------------------------------------------ output
def format_table(verdicts: list[Verdict]) -> str:
    rows = [("mutant", "breaks", "verdict", "first failing test (phase)", "s")]
    for v in verdicts:
        verdict = "killed" if v.killed else "SURVIVED"
        where = f"{v.first_failure} ({v.phase})" if v.killed else "-"
        rows.append((v.name, v.breaks, verdict, where, f"{v.seconds:.1f}"))
    widths = [min(max(len(r[i]) for r in rows), cap) for i, cap in enumerate((34, 60, 8, 80, 6))]

    def cut(s: str, w: int) -> str:
        return s if len(s) <= w else s[: w - 1] + "~"

    lines = []
    for j, r in enumerate(rows):
        lines.append("  ".join(cut(c, w).ljust(w) for c, w in zip(r, widths, strict=True)))
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def machine() -> str:
    return (
        f"{platform.node()}, {platform.system()} {platform.machine()}, "
        f"{os.cpu_count()} CPUs, Python {platform.python_version()}"
    )


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def markdown(report: dict) -> str:
    v = report["verdicts"]
    killed = sum(1 for r in v if r["killed"])
    lines = [
        f"Run {report['date']} on {report['machine']}, `{report['command']}`: "
        f"**{killed} of {len(v)} mutants killed**, {len(v) - killed} survived; "
        f"catalogue run {report['total_s']:.0f} s with {report['jobs']} parallel copies "
        f"(baseline {report['baseline_s']:.0f} s)"
        + (
            "; the copy-against-copy tests were deselected."
            if report.get("copy_oracles_deselected", True)
            else "; the copy-against-copy tests were selected."
        ),
        "",
        "| mutant | layer | breaks | verdict | first failing test | phase | s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in v:
        verdict = "killed" if r["killed"] else "**SURVIVED**"
        first = f"`{r['first_failure']}`" if r["killed"] else "-"
        if r.get("flaky"):
            first += (
                " (failed unmutated too, not counted: "
                + ", ".join(f"`{t}`" for t in r["flaky"])
                + ")"
            )
        lines.append(
            f"| `{r['name']}` | {r['layer']} | {_cell(r['breaks'])} | {verdict} | {_cell(first)} | "
            f"{r['phase']} | {r['seconds']:.1f} |"
        )
    return "\n".join(lines)


def write_doc(path: Path, report: dict) -> None:
    """Replace the table between the markers of ``path`` (the rest of the page is
    prose kept by hand); a page without markers gets a new one with the table."""
    block = f"{DOC_BEGIN}\n{markdown(report)}\n{DOC_END}"
    if path.is_file():
        text = path.read_text()
        if DOC_BEGIN in text and DOC_END in text:
            head, rest = text.split(DOC_BEGIN, 1)
            _old, tail = rest.split(DOC_END, 1)
            path.write_text(head + block + tail)
            return
        path.write_text(text.rstrip("\n") + "\n\n" + block + "\n")
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# Mutation catalogue: latest run\n\n{block}\n")


# ------------------------------------------------------------------ main
def select(args: argparse.Namespace) -> list[Mutant]:
    chosen = list(CATALOGUE)
    if args.only:
        known = {m.name for m in CATALOGUE}
        unknown = [n for n in args.only if n not in known]
        if unknown:
            raise CatalogueError(f"unknown mutant(s): {', '.join(unknown)} (see --list)")
        chosen = [m for m in chosen if m.name in args.only]
    for pat in args.k or []:
        p = pat.lower()
        chosen = [m for m in chosen if p in f"{m.name} {m.layer} {m.breaks}".lower()]
    return chosen


def _sigterm(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def list_catalogue(mutants: list[Mutant]) -> str:
    lines = []
    for m in mutants:
        files = sorted({e.path for e in m.edits})
        lines.append(f"{m.name}  [{m.layer}]  {m.breaks}")
        lines.append(f"    edits: {len(m.edits)} in {', '.join(files)}")
        lines.append(f"    hints: {' '.join(m.hints)}")
    lines.append(f"{len(mutants)} mutants")
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m tools.mutants", description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", metavar="NAME", help="run only these mutants")
    ap.add_argument(
        "-k", action="append", metavar="SUBSTR",
        help="keep mutants whose name, layer or description contains SUBSTR (repeatable: all must)",
    )  # fmt: skip
    ap.add_argument("--list", action="store_true", help="print the catalogue and exit")
    ap.add_argument("--jobs", type=int, default=2, help="parallel copies (default 2)")
    ap.add_argument("--no-hints", action="store_true", help="run the whole fast tier per mutant")
    ap.add_argument(
        "--no-zygote", action="store_true",
        help="start a new interpreter per pytest run instead of forking a pre-imported one",
    )  # fmt: skip
    ap.add_argument(
        "--with-oracles", action="store_true",
        help="keep the copy-against-copy tests (COPY_ORACLES) selected; by default they are "
        "deselected so that a kill is always by a physics, law or protocol test",
    )  # fmt: skip
    ap.add_argument("--out", default="runs/mutants", help="folder of the JSON report")
    ap.add_argument("--doc", metavar="PATH", help="write the Markdown table into PATH")
    return ap


def _selected(args: argparse.Namespace) -> list[Mutant] | int:
    """The mutants to run, or an exit code (the list printed, a usage or catalogue error)."""
    if args.jobs < 1:
        print("--jobs must be at least 1", file=sys.stderr)
        return 2
    try:
        mutants = select(args)
    except CatalogueError as err:
        print(err, file=sys.stderr)
        return 2
    if args.list:
        print(list_catalogue(mutants))
        return 0
    if not mutants:
        print("no mutant selected", file=sys.stderr)
        return 2
    problems = check_catalogue(mutants)
    if problems:
        print("catalogue errors:", *problems, sep="\n  ", file=sys.stderr)
        return 2
    return mutants


def _baseline(runners: list[PytestRunner], mutants: list[Mutant]) -> float | None:
    """The copies import their own code and pass the hint files unmutated: the
    baseline's seconds, else None (said why)."""
    for r in runners:
        why = r.check_imports()
        if why:
            print(f"the copy does not import its own code: {why}", file=sys.stderr)
            return None
    hints = sorted({h for m in mutants for h in m.hints})
    print(f"baseline: the unmutated copy on {len(hints)} hint files ...", flush=True)
    rc, first, baseline_s = runners[0].run(hints)
    if rc != 0:
        print(
            f"baseline FAILED (pytest exit {rc}): {first}\n"
            "the unmutated tree does not pass the hint files; fix that first",
            file=sys.stderr,
        )
        return None
    print(f"baseline passed in {baseline_s:.1f} s; {len(mutants)} mutants, {len(runners)} jobs")
    return baseline_s


def _run_mutants(
    runners: list[PytestRunner], mutants: list[Mutant], no_hints: bool
) -> list[Verdict] | None:
    """Every mutant on the first free copy; None if interrupted (Ctrl-C, SIGTERM)."""
    free: queue.Queue[PytestRunner] = queue.Queue()
    for r in runners:
        free.put(r)
    lock = threading.Lock()
    stopping = threading.Event()

    def work(m: Mutant) -> Verdict | None:
        if stopping.is_set():
            return None
        runner = free.get()
        try:
            v = run_mutant(m, runner, no_hints)
        finally:
            free.put(runner)
        if stopping.is_set():
            return None  # its runs were cut short: no verdict
        with lock:
            tag = "killed  " if v.killed else "SURVIVED"
            print(f"  {tag} {v.name:34s} {v.seconds:6.1f} s  {v.first_failure}", flush=True)
        return v

    pool = concurrent.futures.ThreadPoolExecutor(len(runners))
    try:
        verdicts = list(pool.map(work, mutants))
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (below): stop the runs in progress
        stopping.set()
        for r in runners:
            r.stop()
        pool.shutdown(wait=True, cancel_futures=True)
        return None
    pool.shutdown()
    return verdicts


def _report(args: argparse.Namespace, argv: list[str] | None, verdicts: list[Verdict],
            jobs: int, baseline_s: float, total_s: float) -> int:  # fmt: skip
    """Print the table, write the JSON report (and the doc table); the exit code."""
    print()
    print(format_table(verdicts))
    survived = [v for v in verdicts if not v.killed]
    print(
        f"\n{len(verdicts) - len(survived)} killed, {len(survived)} survived, "
        f"{len(verdicts)} mutants in {total_s:.0f} s"
    )
    given = sys.argv[1:] if argv is None else argv
    report = {
        "date": dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": machine(),
        "command": " ".join(["python -m tools.mutants", *given]),
        "jobs": jobs,
        "copy_oracles_deselected": not args.with_oracles,
        "baseline_s": round(baseline_s, 1),
        "total_s": round(total_s, 1),
        "killed": len(verdicts) - len(survived),
        "survived": len(survived),
        "verdicts": [v.__dict__ | {"seconds": round(v.seconds, 2)} for v in verdicts],
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    print(f"report: {out / 'report.json'}")
    if args.doc:
        write_doc(Path(args.doc), report)
        print(f"table written into {args.doc}")
    return 1 if survived else 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    mutants = _selected(args)
    if isinstance(mutants, int):
        return mutants
    t_start = time.monotonic()
    files = tracked_files()
    jobs = min(args.jobs, len(mutants))
    signal.signal(signal.SIGTERM, _sigterm)
    with tempfile.TemporaryDirectory(prefix="mutants-", ignore_cleanup_errors=True) as tmp:
        runners = []
        try:
            for i in range(jobs):
                copy = Path(tmp) / f"copy{i}"
                make_copy(copy, files)
                runners.append(PytestRunner(copy, args.with_oracles, not args.no_zygote))
            baseline_s = _baseline(runners, mutants)
            if baseline_s is None:
                return 2
            verdicts = _run_mutants(runners, mutants, args.no_hints)
            if verdicts is None:
                print("interrupted: no report written", file=sys.stderr)
                return 130
        finally:
            for r in runners:
                r.stop()
                r.close()
    return _report(args, argv, verdicts, jobs, baseline_s, time.monotonic() - t_start)


__all__ = ["CATALOGUE", "Edit", "Mutant", "check_catalogue", "main", "mutated_texts"]

if __name__ == "__main__":
    sys.exit(main())
