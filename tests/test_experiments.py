"""The experiments that write docs/paper_claims.md, docs/realistic_gears.md,
docs/bearing_regime_map.md and docs/relief_design.md, at a tiny size.

Marked slow (each compiles several sweeps); `.ci/run` runs them after the default suite. The
measures of experiments/bifurcation_curves.py (docs/bifurcation_curves.md) are checked on a
synthetic map, in the default run (its full run takes 20 min: curves and a 200 x 200 map).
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


class _Line:
    """A straight 'curve' from (nu0, B0) to (nu1, B1): what `measures` reads of a curve."""

    def __init__(self, kind, nu, B):
        self.kind = kind
        self.values = {"nu": np.asarray(nu, float), "B": np.asarray(B, float)}

    def __len__(self):
        return len(self.values["nu"])


def test_bifurcation_curves_measures_on_a_synthetic_map():
    """experiments/bifurcation_curves.py's measures, on a map whose regions the lines bound
    exactly (all 1.0), and on one where they do not (0.0): no integration involved."""
    bc = _load("bifurcation_curves")
    import gearjax as gj

    nus, Bs = np.linspace(1, 3, 5), np.linspace(0.5, 3.5, 13)
    above = Bs[None, :] > nus[:, None] + 0.05
    code = np.full(above.shape, int(gj.Regime.PERIODIC))
    period = np.where(above, 2, 1)
    curves = [_Line("period_doubling", [1.0, 3.0], [1.05, 3.05]),
              _Line("grazing_separation", [1.0, 3.0], [1.05, 3.05])]
    m = bc.measures(curves, nus, Bs, code, period, above)
    for k in (1, 2, 3):
        assert m["period_doubling"][k]["fraction"] == 1.0
        assert m["period_doubling"][k]["pairs"] == 4  # the column nu = 3 ends on the curve
    assert m["grazing_separation"]["fraction_next_to_curve"] == 1.0
    assert m["grazing_separation"]["fraction_in_columns"] == 1.0
    # The same lines over a map with everything period 1 and separation on the wrong side.
    m = bc.measures(curves, nus, Bs, code, np.ones_like(period), ~above)
    assert m["period_doubling"][1]["fraction"] == 0.0
    assert m["period_doubling"][1]["pairs_seen"] == {"period 1 | period 1": 4}
    assert m["grazing_separation"]["fraction_in_columns"] == 0.0
    # A curve drawn twice (from two seeds) crosses each column once.
    m = bc.measures(curves + [_Line("period_doubling", [1.0, 3.0], [1.06, 3.06])], nus, Bs,
                    code, period, above)
    assert m["period_doubling"][1]["pairs"] == 4


@pytest.mark.slow  # compiles four sweeps with tangents (one a 6-state model); ~2 min
def test_bearing_regime_map_writes_its_measures(tmp_path):
    exp = _load("bearing_regime_map")
    exp.main(["--n-nu", "3", "--n-c", "2", "--c-max", "1.0", "--transient", "5",
              "--periods", "8", "--out", str(tmp_path)])
    data = json.loads((tmp_path / "bearing_regime_map.json").read_text())
    assert data["members"] == 6 and data["failed"] == 0
    assert [r["clearance"] for r in data["rows"]] == [0.0, 1.0]
    assert len(data["regimes"]) == 6 and len(data["sato"]["regimes"]) == 3
    # The six exponents of every member sum to the damping trace (docs/models.md §3), which is
    # -2 zeta - 2 (zeta_b + zeta) / mu twice at the script's bearings.
    assert data["damping_trace"] == pytest.approx(-2 * 0.08 - 4 * (0.05 + 0.08))
    assert data["lyapunov_sum_max_error"] < 1e-6
    text = (tmp_path / "bearing_regime_map.md").read_text()
    assert "What the bearing clearances change, measured" in text
    assert f"{data['sato']['chaotic']} of 3 values of ν" in text
    for name in ("bearing_regime_map.png", "bearing_bifurcation.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    # The text can be rewritten from the JSON alone.
    (tmp_path / "bearing_regime_map.md").unlink()
    exp.main(["--md-only", "--out", str(tmp_path)])
    assert (tmp_path / "bearing_regime_map.md").read_text() == text


@pytest.mark.slow  # two dynamic_factor compilations (two stiffness laws) and a bisection; ~2 min
def test_dynamic_factor_iso_writes_the_curves_beside_iso(tmp_path):
    import gearjax as gj

    exp = _load("dynamic_factor_iso")
    assert exp.main(["--n-speeds", "5", "--transient", "20", "--record", "4", "--settle", "20",
                     "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "dynamic_factor_iso.json").read_text())
    N = np.asarray(data["N"])
    assert np.allclose(N, np.linspace(0.2, 2.0, 5))
    # ISO's column is the pair's own method-B value at those speeds, not recomputed here.
    pair = gj.SpurGearPair(**exp.PAIR)
    assert np.allclose(data["iso"], pair.iso_dynamic_factor(N=N), rtol=1e-12)
    for law in exp.LAWS:
        c = data["curves"][law]
        assert c["failed"] == 0 and len(c["up"]) == 5
        assert all(k >= 1.0 - 1e-9 for k in c["up"] + c["down"])  # a peak is never below static
    text = (tmp_path / "dynamic_factor_iso.md").read_text()
    assert "| trapezoidal | subcritical |" in text
    assert (tmp_path / "dynamic_factor_iso.png").stat().st_size > 10_000


@pytest.mark.slow  # compiles the orbit gradient, a sweep and the K_v curves; ~5 min
def test_relief_design_gradient_optimum_agrees_with_the_grid(tmp_path):
    """experiments/relief_design.py at reduced sizes (a 7 x 7 grid, four curve speeds): the
    gradient optimum of the tip relief lies in the best grid cell or a neighbour and is no
    worse; the grid's steady states are the shooting orbits; the gradient through the orbits
    equals central differences of the objective (orbits found again)."""
    exp = _load("relief_design")
    assert exp.main(["--quick", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "relief_design.json").read_text())
    v, opt = data["verdict"], data["optimum"]
    a_axis, b_axis = np.asarray(data["grid"]["a"]), np.asarray(data["grid"]["b"])
    J_grid = np.asarray(data["grid"]["J"])
    # The verdict recomputed from the stored grid and optimum, not read from the script.
    best = np.unravel_index(np.argmin(J_grid), J_grid.shape)
    cell = (np.argmin(np.abs(a_axis - opt["a"])), np.argmin(np.abs(b_axis - opt["b"])))
    assert max(abs(best[0] - cell[0]), abs(best[1] - cell[1])) <= 1
    assert opt["J"] <= J_grid[best]
    assert v["best_index"] == [int(best[0]), int(best[1])]
    # The objective is the mean of the per-speed peaks, and the grid's J is theirs.
    assert opt["J"] == pytest.approx(np.mean(opt["peaks"]), rel=1e-12)
    assert np.allclose(J_grid, np.mean(data["grid"]["peaks"], axis=0), rtol=1e-12)
    # Two routes to the same steady state: the sweep's last point against shooting.
    assert abs(v["best_J"] - v["best_J_by_shooting"]) < 1e-6
    assert max(data["grid"]["closure_max"]) < 1e-6
    # The implicit gradient against central differences of J.
    assert data["finite_difference"]["relative_error"] < 1e-4
    # The relief helps, and the optimum stays inside the box.
    assert opt["J"] < 0.75 * data["start_J"]
    lo_a, hi_a = data["bounds"]["a"]
    lo_b, hi_b = data["bounds"]["b"]
    assert all(lo_a <= it["a"] <= hi_a and lo_b <= it["b"] <= hi_b
               for it in data["iterations"])
    # The K_v curves: the optimum's is lower than the start's inside the speed range of J.
    N = np.asarray(data["curves"]["N"])
    inside = (N >= min(data["speeds"])) & (N <= max(data["speeds"]))
    assert np.any(inside)
    for sweep in ("up", "down"):
        start = np.asarray(data["curves"]["start"][sweep])
        after = np.asarray(data["curves"]["optimum"][sweep])
        assert np.all(after[inside] < start[inside])
    # ISO's K_v is computed with the design's physical relief C_a = a xi_e^2 delta_ref.
    assert data["curves"]["optimum"]["C_a_um"] == pytest.approx(
        opt["a"] * data["scale"]["xi_e"] ** 2 * data["scale"]["delta_ref_um"], rel=1e-12)
    assert (tmp_path / "relief_design.png").stat().st_size > 10_000
    text = (tmp_path / "relief_design.md").read_text()
    assert "# Profile relief by gradient" in text and f"{opt['J']:.4f}" in text
    # The page and the figure can be rewritten from the JSON alone.
    (tmp_path / "relief_design.md").unlink()
    assert exp.main(["--replot", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "relief_design.md").read_text() == text
