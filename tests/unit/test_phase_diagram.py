"""docs/offboard.md's phase diagram is the transition table (tools/phase_diagram.py)."""

from __future__ import annotations

from offboard.link.phases import TRANSITIONS, Phase
from tools.phase_diagram import DOC, block, main, mermaid, render


def test_the_page_holds_the_diagram_of_the_current_table():
    assert block() in DOC.read_text(), "stale: run python -m tools.phase_diagram"
    assert main(["--check"]) == 0


def test_the_diagram_has_exactly_the_table_s_arrows():
    arrows = {tuple(line.split(" --> ")) for line in mermaid().splitlines() if " --> " in line}
    table = {(a.value, b.value) for a, nxt in TRANSITIONS.items() for b in nxt}
    assert arrows - {("    [*]", "wait_heartbeat"), ("    done", "[*]")} == {
        (f"    {a}", b) for a, b in table
    }
    assert all(Phase.DONE in nxt for p, nxt in TRANSITIONS.items() if p is not Phase.DONE)


def test_a_changed_table_makes_the_page_stale(tmp_path, monkeypatch):
    page = tmp_path / "offboard.md"
    page.write_text(render(DOC.read_text()))
    monkeypatch.setitem(TRANSITIONS, Phase.FLY, frozenset({Phase.DONE}))
    assert main(["--check", "--doc", str(page)]) == 1
    assert main(["--doc", str(page)]) == 0 and "fly --> safe" not in page.read_text()
