"""The shape rules of the code (docs/design.md "Packages"): the layering between the
packages, and the function length limit (complexity is ruff's C901, pyproject.toml).

- ``offboard`` and ``sim_bridge`` never import each other (MAVLink is their only
  contract); ``quadcore`` imports neither; quadcore's I/O lives in ``quadcore/io``.
- No function in offboard/ or sim_bridge/ is longer than 60 lines, except one whose
  reason is written above it (``# long:``, tools/function_lengths.py): the plant's
  unrolled RK4 step.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tools.function_lengths import long_functions

REPO = Path(__file__).resolve().parents[2]
IO_MODULES = {"socket", "select", "subprocess", "ctypes", "selectors", "asyncio"}


def imported(path: Path) -> set[str]:
    """The top-level names of every module ``path`` imports (anywhere in the file)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module)
    return out


def imports_of(package: str) -> dict[str, set[str]]:
    return {
        str(p.relative_to(REPO)): {m.split(".")[0] for m in imported(p)}
        for p in sorted((REPO / package).rglob("*.py"))
    }


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [("offboard", {"sim_bridge", "tools"}), ("sim_bridge", {"offboard", "tools"}),
     ("quadcore", {"offboard", "sim_bridge", "tools"})],
)  # fmt: skip
def test_the_packages_import_only_what_their_layer_may(package, forbidden):
    bad = {f: sorted(m & forbidden) for f, m in imports_of(package).items() if m & forbidden}
    assert bad == {}, f"{package} imports across the wall: {bad}"


def test_quadcore_outside_io_does_no_io():
    bad = {
        f: sorted(m & IO_MODULES)
        for f, m in imports_of("quadcore").items()
        if not f.startswith("quadcore/io/") and m & IO_MODULES
    }
    assert bad == {}, f"quadcore's pure modules import I/O: {bad}"


def test_the_layering_check_sees_an_import_across_the_wall(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from sim_bridge.vehicle import Vehicle\n    return Vehicle\n")
    assert "sim_bridge.vehicle" in imported(f)  # a function-local import counts too


def test_no_function_in_offboard_or_sim_bridge_is_longer_than_60_lines():
    found = long_functions(("offboard", "sim_bridge"), 60)
    assert [f for f in found if f.reason is None] == []
    exempt = {(f.path, f.name) for f in found}
    assert exempt <= {("sim_bridge/dynamics/plant.py", "QuadrotorPlant.step")}, exempt


def test_the_length_check_counts_a_long_function_and_reads_its_reason(tmp_path, monkeypatch):
    import tools.function_lengths as fl

    body = "\n".join(f"    x{i} = {i}" for i in range(70))
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "m.py").write_text(
        f"def short():\n    pass\n\n\n# long: unrolled for speed\ndef long():\n{body}\n\n\n"
        f"def too_long():\n{body}\n"
    )
    monkeypatch.setattr(fl, "REPO", tmp_path)
    found = {f.name: f for f in fl.long_functions(("pkg",), 60)}
    assert set(found) == {"long", "too_long"} and found["long"].lines == 71
    assert found["long"].reason == "unrolled for speed" and found["too_long"].reason is None
    assert fl.main(["pkg"]) == 1
