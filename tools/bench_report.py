"""What tools/bench.py makes of its N runs: the figures aggregated across runs,
the targets judged on the worst run, the printed table and docs/performance.md.

Rules (issue 10):

- a figure is the median of the runs with the min..max across runs beside it
  (within a run it is itself usually a median over repeats, with p25..p75);
- a target is met only if every run that ran its section measured it and the
  worst run meets it (the max for an upper bound, the min for a lower bound, the
  largest magnitude for "within"); otherwise it is shown not met, with the worst
  value; every target is listed, one whose section no run ran as "not run";
- the page has no number of its own: everything on it is formatted from the
  bench.json of the same invocation through :class:`Page`, which records the
  JSON path of every piece it inserts (tests/unit/test_bench.py checks the page
  with :func:`unsourced_numbers`).
"""

from __future__ import annotations

import math
import re
import statistics
from dataclasses import asdict, dataclass
from typing import Any

AGG_KEYS = ("median_of_runs", "min_of_runs", "max_of_runs", "runs")


# ------------------------------------------------------------- aggregation
def _is_num(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def finite_or_none(obj: Any) -> Any:
    """The same structure with NaN and infinities as None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_or_none(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


_MISSING = object()


def aggregate(values: list[Any]) -> Any:
    """One structure from the runs' structures (``values``, one per run, a run
    that lacks the item gives None): a number becomes {median_of_runs,
    min_of_runs, max_of_runs, runs}; a string or flag the same in every run
    stays as it is, else becomes {runs}; dicts are aggregated key by key."""
    present = [v for v in values if v is not None and v is not _MISSING]
    if present and all(isinstance(v, dict) for v in present):
        keys: list[str] = []
        for v in present:
            keys += [k for k in v if k not in keys]
        return {
            k: aggregate([v.get(k) if isinstance(v, dict) else None for v in values]) for k in keys
        }
    runs = [None if v is _MISSING else v for v in values]
    if not present or all(_is_num(v) or v is None for v in present):
        nums = [v for v in runs if _is_num(v)]
        if not nums:
            return {"median_of_runs": None, "min_of_runs": None, "max_of_runs": None, "runs": runs}
        return {
            "median_of_runs": statistics.median(nums),
            "min_of_runs": min(nums),
            "max_of_runs": max(nums),
            "runs": runs,
        }
    if present and len({repr(v) for v in runs}) == 1:
        return present[0]
    return {"runs": runs}


def is_agg_number(d: object) -> bool:
    return isinstance(d, dict) and set(d) == set(AGG_KEYS)


def get_path(data: Any, path: tuple) -> Any:
    """data[path[0]][path[1]]...; None where the path does not exist."""
    for k in path:
        if isinstance(data, dict) and k in data:
            data = data[k]
        elif isinstance(data, list) and isinstance(k, int) and -len(data) <= k < len(data):
            data = data[k]
        else:
            return None
    return data


# ----------------------------------------------------------------- targets
@dataclass(frozen=True)
class Target:
    """A performance target of an issue. ``path`` leads into a run's
    ``sections``; ``op`` is "<=", ">=" or "within" (|value| <= limit)."""

    what: str
    issue: str
    path: tuple[str, ...]
    op: str
    limit: float
    unit: str


def ran(section: str, run: dict) -> bool:
    """Whether ``run`` ran ``section`` (a run that failed to start ran what it selected)."""
    return section in run.get("sections_selected", run.get("sections", {}))


def judge(target: Target, runs: list[dict]) -> dict:
    """The target against every run that ran its section (all of them, but for a
    section run in the first run only, --once): per-run values, worst, verdict
    ("not run" when no run ran its section)."""
    runs_all, runs = runs, [r for r in runs if ran(target.path[0], r)]
    values = [get_path(r.get("sections", {}), target.path) for r in runs]
    values = [v if _is_num(v) else None for v in values]
    nums = [v for v in values if v is not None]
    if target.op == "<=":
        ok = [v <= target.limit for v in nums]
        worst = max(nums) if nums else None
    elif target.op == ">=":
        ok = [v >= target.limit for v in nums]
        worst = min(nums) if nums else None
    elif target.op == "within":
        ok = [abs(v) <= target.limit for v in nums]
        worst = max(nums, key=abs) if nums else None
    else:
        raise ValueError(f"unknown target op {target.op!r}")
    measured = len(nums)
    if not runs:
        verdict = "not run"
    elif measured == 0:
        verdict = "not measured"
    else:  # a run that did not measure it cannot show it met
        verdict = "met" if measured == len(runs) and all(ok) else "not met"
    return {
        **asdict(target),
        "path": list(target.path),
        "runs": values,
        "runs_total": len(runs),  # the runs that ran its section
        "runs_of_invocation": len(runs_all),
        "runs_measured": measured,
        "runs_missed": sum(not x for x in ok),
        "median_of_runs": statistics.median(nums) if nums else None,
        "min_of_runs": min(nums) if nums else None,
        "max_of_runs": max(nums) if nums else None,
        "worst": worst,
        "met": verdict == "met",
        "verdict": verdict,
    }


# -------------------------------------------------------------------- page
NUMBER_RE = re.compile(r"(?<![A-Za-z_\d.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
_MARK_RE = re.compile("\x00(\\d+)\x01")
KEY = "key"  # the spec of a piece that is a JSON key, not a value


def format_value(v: Any, spec: str = "s3") -> str:
    """``spec`` "sN": N significant digits without an exponent (3 -> 0.0123, 12.3,
    1234); any other spec is Python's format spec."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, str):
        return v
    if isinstance(v, dict) and "runs" in v and all(x is None for x in v["runs"]):
        return "n/a"  # measured in no run (e.g. a figure of a feature the run turned off)
    if isinstance(v, dict) and set(v) == {"runs"}:  # a label that differs by run
        seen = [x for i, x in enumerate(v["runs"]) if x is not None and x not in v["runs"][:i]]
        return " / ".join(format_value(x, spec) for x in seen) or "n/a"
    if isinstance(v, int | float):
        if spec.startswith("s") and spec[1:].isdigit():
            if isinstance(v, int) or v == 0 or not math.isfinite(v):
                return str(v)
            decimals = int(spec[1:]) - 1 - math.floor(math.log10(abs(v)))
            return f"{v:.{max(0, decimals)}f}"
        return format(v, spec)
    return str(v)


class Page:
    """Text built from ``data`` only. :meth:`val` inserts a marker for the value
    at a path (formatted with ``spec``) and records it; :meth:`final` replaces the
    markers. So the marked text shows what the page typed itself (no number may
    be there) and what it took from the JSON (every piece re-checkable)."""

    def __init__(self, data: dict) -> None:
        self.data = data
        self.pieces: list[tuple[tuple, str, str]] = []  # (path, spec, text)

    def val(self, path: tuple, spec: str = "s3") -> str:
        text = format_value(get_path(self.data, path), spec)
        self.pieces.append((tuple(path), spec, text))
        return f"\x00{len(self.pieces) - 1}\x01"

    def key(self, path: tuple) -> str:
        """The name of the item at ``path`` (a JSON key, e.g. ``250Hz``)."""
        self.pieces.append((tuple(path), KEY, str(path[-1])))
        return f"\x00{len(self.pieces) - 1}\x01"

    def agg(self, path: tuple, spec: str = "s3") -> str:
        """An aggregated number: median, and [min..max] when the runs differ."""
        d = get_path(self.data, path)
        if not is_agg_number(d):
            return self.val(path, spec)
        med = self.val((*path, "median_of_runs"), spec)
        lo, hi = (format_value(d[k], spec) for k in ("min_of_runs", "max_of_runs"))
        if lo == hi:
            return med
        lo, hi = self.val((*path, "min_of_runs"), spec), self.val((*path, "max_of_runs"), spec)
        return f"{med} [{lo}..{hi}]"

    def final(self, marked: str) -> str:
        return _MARK_RE.sub(lambda m: self.pieces[int(m[1])][2], marked)


def unsourced_numbers(marked: str, page: Page) -> list[str]:
    """Numbers the page typed itself (outside the markers), and pieces that do not
    format from the JSON at their path: both must be empty."""
    bad = NUMBER_RE.findall(_MARK_RE.sub(" ", marked))
    for path, spec, text in page.pieces:
        if spec == KEY:
            parent = get_path(page.data, path[:-1])
            if not (isinstance(parent, dict) and path[-1] in parent and text == path[-1]):
                bad.append(f"{text} (no key {'/'.join(map(str, path))})")
        elif format_value(get_path(page.data, path), spec) != text:
            bad.append(f"{text} (not {'/'.join(map(str, path))})")
    return bad


# ----------------------------------------------------------- whole table
def render_table(page: Page, root: tuple = ("aggregate",)) -> str:
    """Every aggregated figure, indented by section: median [min..max] of runs;
    a within-run summary also shows its p25..p75 (median over runs)."""
    lines: list[str] = []
    sections = get_path(page.data, (*root, "sections")) or {}
    for name in sections:
        lines.append(f"== {page.key((*root, 'sections', name))}")
        _render(page, (*root, "sections", name), lines, "  ")
    if get_path(page.data, (*root, "comparisons")):
        lines.append("== comparisons (each run's own figures, then across runs)")
        _render(page, (*root, "comparisons"), lines, "  ")
    return "\n".join(lines)


def _render(page: Page, path: tuple, lines: list[str], ind: str) -> None:
    node = get_path(page.data, path)
    for k, v in node.items():
        p = (*path, k)
        name = page.key(p) + " " * max(0, 40 - len(k))
        if is_agg_number(v):
            lines.append(f"{ind}{name} {page.agg(p, 's4')}")
        elif isinstance(v, dict) and "median" in v and is_agg_number(v["median"]):
            extra = ""
            if is_agg_number(v.get("p25")) and is_agg_number(v.get("p75")):
                extra = (
                    f"  (within run p25..p75 {page.val((*p, 'p25', 'median_of_runs'), 's4')}.."
                    f"{page.val((*p, 'p75', 'median_of_runs'), 's4')})"
                )
            if is_agg_number(v.get("p99")):
                extra += f"  p99 {page.agg((*p, 'p99'), 's4')}"
            lines.append(f"{ind}{name} {page.agg((*p, 'median'), 's4')}{extra}")
        elif isinstance(v, dict) and set(v) == {"runs"}:
            lines.append(f"{ind}{name} differs by run: " + ", ".join(
                page.val((*p, "runs", i)) for i in range(len(v["runs"]))
            ))  # fmt: skip
        elif isinstance(v, dict):
            lines.append(f"{ind}{page.key(p)}:")
            _render(page, p, lines, ind + "  ")
        else:
            lines.append(f"{ind}{name} {page.val(p, 's4')}")
