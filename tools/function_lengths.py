"""Functions longer than the project's limit (60 lines, the ``def`` to its last line).

``python -m tools.function_lengths [--max-lines N] [PATH ...]`` lists them (default
paths: offboard, sim_bridge) and exits 1 if any is not exempt. A function may be
longer only with its reason written right above it, as a comment that starts with
``# long:`` (the unrolled RK4 step of the plant is the one). Complexity is ruff's
C901 (pyproject.toml); tests/unit/test_code_shape.py runs this check.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path
from typing import NamedTuple

REPO = Path(__file__).resolve().parent.parent
MAX_LINES = 60
DEFAULT_PATHS = ("offboard", "sim_bridge")
EXEMPT_MARK = "# long:"


class LongFunction(NamedTuple):
    path: str  # relative to the repository
    name: str  # Class.method or function
    line: int
    lines: int
    reason: str | None  # the ``# long:`` comment above it, if any


def _functions(tree: ast.AST):
    """(qualified name, node) of every function, methods as Class.method."""
    stack = [("", tree)]
    while stack:
        prefix, node = stack.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield prefix + child.name, child
                stack.append((prefix + child.name + ".", child))
            elif isinstance(child, ast.ClassDef):
                stack.append((prefix + child.name + ".", child))


def _reason(source_lines: list[str], node: ast.AST) -> str | None:
    """The ``# long:`` comment block right above the function (or its decorators)."""
    first = min([node.lineno, *(d.lineno for d in node.decorator_list)]) - 1  # 0-based
    i = first - 1
    block = []
    while i >= 0 and source_lines[i].strip().startswith("#"):
        block.insert(0, source_lines[i].strip())
        i -= 1
    for j, line in enumerate(block):
        if line.startswith(EXEMPT_MARK):
            return " ".join(x.lstrip("# ") for x in block[j:])[len(EXEMPT_MARK) - 2 :].strip()
    return None


def long_functions(paths=DEFAULT_PATHS, max_lines: int = MAX_LINES) -> list[LongFunction]:
    out = []
    for root in paths:
        for p in sorted((REPO / root).rglob("*.py")):
            text = p.read_text()
            lines = text.splitlines()
            for name, node in _functions(ast.parse(text)):
                n = node.end_lineno - node.lineno + 1
                if n > max_lines:
                    rel = str(p.relative_to(REPO))
                    out.append(LongFunction(rel, name, node.lineno, n, _reason(lines, node)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="function_lengths", description=__doc__.split("\n")[0])
    ap.add_argument("paths", nargs="*", default=list(DEFAULT_PATHS))
    ap.add_argument("--max-lines", type=int, default=MAX_LINES)
    a = ap.parse_args(argv)
    found = long_functions(a.paths, a.max_lines)
    bad = [f for f in found if f.reason is None]
    for f in found:
        why = f"exempt: {f.reason}" if f.reason else "TOO LONG"
        print(f"{f.path}:{f.line} {f.name}: {f.lines} lines > {a.max_lines} ({why})")
    print(f"{len(bad)} function(s) over {a.max_lines} lines without a reason")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
