"""The mutation catalogue itself (tools/mutants.py, tools/mutant_catalogue.py).

Run with the fast tier, so that a code change that moves a mutant's edit site
fails at once, naming the mutant and the file, not only in CI's catalogue
stage. tools.mutants deselects this module while it runs mutants (a mutated
copy no longer matches its own mutant's edit, by construction).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tools.mutant_catalogue import CATALOGUE, COPY_ORACLES, Edit, Mutant
from tools.mutants import (
    DOC_BEGIN,
    DOC_END,
    CatalogueError,
    check_catalogue,
    mutated_texts,
    write_doc,
)

REPO = Path(__file__).resolve().parents[2]


def test_every_edit_site_matches_the_tree_exactly():
    assert check_catalogue(list(CATALOGUE), REPO) == []


def test_the_catalogue_spans_every_layer():
    layers = {m.layer for m in CATALOGUE}
    assert len(CATALOGUE) >= 30
    assert {
        "IBS", "IBS-CF", "translational", "controller", "plant", "mixer", "frames",
        "normalisation", "timing", "protocol",
    } <= layers  # fmt: skip
    # a law written in several places is mutated in all of them
    twins = [m for m in CATALOGUE if {e.path for e in m.edits} >= {"tools/bench_baselines.py"}]
    assert len(twins) >= 20
    # a wire scale has one home, which both ends use: its mutants edit it there
    scales = [m for m in CATALOGUE if m.layer == "normalisation"]
    assert len(scales) >= 6
    assert all({e.path for e in m.edits} == {"quadcore/wire/scales.py"} for m in scales)


def _tree(tmp_path: Path, text: str) -> Path:
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "law.py").write_text(text)
    return tmp_path


def test_a_stale_or_ambiguous_edit_names_the_mutant_and_the_file(tmp_path):
    root = _tree(tmp_path, "x = a - b\ny = a - b\n")
    stale = Mutant("m_stale", "plant", "-", (Edit("pkg/law.py", "a + b", "a - b"),), ("t",))
    with pytest.raises(CatalogueError, match=r"m_stale.*pkg/law.py.*occurs 0 times"):
        mutated_texts(stale, root)
    twice = Mutant("m_twice", "plant", "-", (Edit("pkg/law.py", "a - b", "a + b"),), ("t",))
    with pytest.raises(CatalogueError, match=r"m_twice.*occurs 2 times \(expected 1\)"):
        mutated_texts(twice, root)
    counted = Mutant("m_ok", "plant", "-", (Edit("pkg/law.py", "a - b", "a + b", 2),), ("t",))
    assert mutated_texts(counted, root)["pkg/law.py"][1] == "x = a + b\ny = a + b\n"
    broken = Mutant("m_syntax", "plant", "-", (Edit("pkg/law.py", "x = a", "x = (a", 1),), ("t",))
    with pytest.raises(CatalogueError, match=r"m_syntax.*does not compile"):
        mutated_texts(broken, root)
    assert (root / "pkg" / "law.py").read_text() == "x = a - b\ny = a - b\n"  # untouched


def test_copy_oracles_exist():
    for node in COPY_ORACLES:
        path, func = node.split("::")
        assert f"def {func}(" in (REPO / path).read_text(), node


def test_doc_table_replaces_only_the_marked_block(tmp_path):
    page = tmp_path / "mutants.md"
    page.write_text(f"# Title\n\nprose kept\n\n{DOC_BEGIN}\nold table\n{DOC_END}\n\nmore prose\n")
    report = {
        "date": "2026-01-01T00:00:00+00:00", "machine": "m", "command": "python -m tools.mutants",
        "jobs": 2, "baseline_s": 1.0, "total_s": 2.0,
        "verdicts": [
            {"name": "a", "layer": "plant", "breaks": "eq 1", "killed": True,
             "first_failure": "t::x", "phase": "hints", "seconds": 1.0, "flaky": []},
            {"name": "b", "layer": "plant", "breaks": "eq 2", "killed": False,
             "first_failure": "", "phase": "-", "seconds": 1.0, "flaky": []},
        ],
    }  # fmt: skip
    write_doc(page, json.loads(json.dumps(report)))
    text = page.read_text()
    assert text.startswith("# Title\n\nprose kept\n") and text.endswith("\nmore prose\n")
    assert "old table" not in text and "1 of 2 mutants killed" in text
    assert "| `b` | plant | eq 2 | **SURVIVED** |" in text
