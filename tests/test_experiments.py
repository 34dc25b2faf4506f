"""The experiments that write docs/paper_claims.md and docs/realistic_gears.md, at a tiny size.

Marked slow (each compiles several sweeps); `.ci/run` runs them after the default suite.
"""

import importlib.util
import json
import os

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _load(name):
    spec = importlib.util.spec_from_file_location(
        name, os.path.join(ROOT, "experiments", f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_paper_claims_writes_a_row_per_case_and_keeps_finished_cases(tmp_path):
    claims = _load("paper_claims")
    assert claims.main(["--quick", "--cases", "fig3", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "paper_claims.json").read_text())
    (case,) = data["results"]
    assert case["name"] == "fig3" and len(case["members"]) == 4 + 2
    for m in case["members"]:
        assert m["ok"]
        assert abs(m["sum"] + 2 * 0.02) < 1e-6  # Liouville, per member
    text = (tmp_path / "paper_claims.md").read_text()
    assert "| Fig. 3 |" in text and case["verdict"] in text
    # A rerun with the same settings takes the finished case from the store (no recomputation).
    before = (tmp_path / "paper_claims.json").stat().st_mtime_ns
    assert claims.main(["--quick", "--cases", "fig3", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "paper_claims.json").stat().st_mtime_ns == before


@pytest.mark.slow
def test_realistic_gears_maps_iso_ranges_and_reports(tmp_path):
    rg = _load("realistic_gears")
    assert rg.main(["--members", "4", "--transient", "10", "--record", "16", "--blocks", "2",
                    "--models", "sato,muller",
                    "--pairs", "small", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "realistic_gears.json").read_text())
    assert [r["model"] for r in data["results"]] == ["sato", "muller"]
    for result in data["results"]:
        members = result["members"]
        assert len(members) == 4
        for m in members:
            lo, hi = rg.RANGES["N"]
            assert lo <= m["N"] <= hi and 3 <= m["quality"] <= 10
            assert 0.03 <= m["zeta_phys"] <= 0.17
            if m["ok"]:
                assert np.isfinite(m["lambda1"])
        assert result["sum_error"] < 1e-6  # Liouville: every spectrum sums to -2 zeta
    # the Müller run takes sections every z1 = 20 periods (the pitch errors' period)
    assert data["results"][1]["every"] == 20
    assert "Of 4 realistic" in data["summary_lines"][0]
    assert (tmp_path / "realistic_gears.png").stat().st_size > 10_000
    assert "# Realistic spur gears" in (tmp_path / "realistic_gears.md").read_text()
