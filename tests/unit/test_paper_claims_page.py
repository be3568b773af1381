"""The claims page's decisions (tools/paper_claims.py), on small rows of known shape.

The page decides "flies from K_m = ..." and "which controller tolerates the
slower ESC" from the study's rows; a wrong rule would write a wrong verdict
with right numbers. And it never writes a page from part of the study.
"""

from __future__ import annotations

import json

import pytest

from tools.paper_claims import Results, esc_verdict, first_flying_km, main, spread


def _rows(settled_by_km: dict[float, bool]) -> list[dict]:
    return [{"esc_gain_1_s": k, "settled": s} for k, s in settled_by_km.items()]


def test_flies_from_is_the_bottom_of_the_top_run_of_settled_gains():
    assert first_flying_km(_rows({10.0: False, 13.0: True, 12.0: False, 14.0: True})) == 13.0
    # a lucky low gain below a failing one does not count: every gain above must fly
    assert first_flying_km(_rows({10.0: True, 11.0: False, 12.0: True, 25.0: True})) == 12.0
    assert first_flying_km(_rows({10.0: True, 20.0: True})) == 10.0
    assert first_flying_km(_rows({10.0: False, 25.0: False})) is None


def test_spread_is_median_and_range_of_the_present_values():
    assert spread([0.3, 0.1, None, 0.2]) == "0.200 (0.100-0.300)"
    assert spread([None]) == "-"
    assert spread([2.5]) == "2.50"


def test_the_esc_verdict_goes_to_the_lower_critical_gain_per_rate():
    class Map:
        stab_rates = [50.0, 250.0]
        k = {("ibs", 50.0): 22.0, ("ibs_cf", 50.0): 17.0, ("ibs", 250.0): 11.7,
             ("ibs_cf", 250.0): 13.7}  # fmt: skip

        def kcrit(self, c, r):
            return self.k[(c, r)]

    assert esc_verdict(Map()) == {50.0: "IBS-CF", 250.0: "IBS"}


def test_a_missing_result_names_its_file_and_writes_no_page(tmp_path, capsys):
    out, stab = tmp_path / "paper", tmp_path / "stability"
    out.mkdir()
    stab.mkdir()
    (out / "metrics.json").write_text(json.dumps({"vehicle": "configs/vehicle/paper_plus.yaml"}))
    (out / "run.json").write_text("{}")
    with pytest.raises(FileNotFoundError, match="stability.json"):
        Results(out, stab)
    doc = tmp_path / "page.md"
    argv = ["--page-only", "--doc", str(doc), "--out", str(out), "--stability", str(stab)]
    assert main(argv) == 1
    assert "stability.json: missing" in capsys.readouterr().err
    assert not doc.exists()
