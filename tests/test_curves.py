"""Grazing on branches and two-parameter bifurcation curves, against independent references.

Every check is against something the package did not compute:

- the closed form of the linear case (constant stiffness, orbit clear of every contact:
  tests/reference_orbits.py `linear_grazing_B`, `linear_minimum`): the tooth-separation grazing
  point on a branch, the branch's clearance min x, and the grazing curve in (nu, B) through the
  resonance, to 1e-8;
- the independent scipy integrator (tests/reference_orbits.py `orbit_check`, on
  tests/reference.py and tests/reference_muller.py, tolerance 1e-12): at points along each
  computed curve the package's orbit state closes on itself under the reference flow, the
  reference's finite-difference multiplier is +1 (fold) or -1 (period doubling) to 1e-6, and
  for grazing the reference's minimum of the switching function over the period is 0 to 1e-7.

Each case shares one branch and its curves between its tests (module fixtures), so each
compiles once; the branch with grazing location and the extended systems compile for one to a
few minutes each on 2 cores, so the whole file runs in the slow suite (which CI runs).
"""

import diffrax
import numpy as np
import pytest
from reference_orbits import linear_grazing_B, linear_grazing_time, linear_minimum, orbit_check

import gearjax as gj

OPTS = dict(solver=diffrax.Tsit5(), rtol=1e-10, atol=1e-10)

# The linear case: constant stiffness k0 = 1; at nu = 0.8 the orbit grazes at B = 0.394.
ZETA, K0, B0 = 0.1, 1.0, 1.0


def _sato_params(model, **values):
    p = dict(zeta=float(model.zeta), nu=float(model.nu), B=float(model.B),
             B0=float(model.B0), eta=float(model.eta), theta=float(model.theta),
             contact_ratio=float(model.contact_ratio),
             stiffness=float(model.k0) if model.stiffness == "constant" else model.stiffness)
    p.update(values)
    return p


@pytest.fixture(scope="module")
def linear_branch():
    model = gj.SatoModel(zeta=ZETA, nu=0.8, B=0.3, B0=B0, eta=7.0, stiffness=K0)
    orbit = gj.find_periodic_orbit(model, np.array([1.0, 0.0]), **OPTS)
    return gj.continuation(model, "B", orbit, (0.05, 0.42), step=0.04, max_steps=40,
                           progress=False, **OPTS)


@pytest.mark.slow  # 2-3 min on 2 cores: the grazing location's first compilation
def test_grazing_point_on_a_branch_matches_the_closed_form(linear_branch):
    br = linear_branch
    grazings = br.bifurcations_of("grazing_separation")
    assert len(grazings) == 1
    g = grazings[0]
    assert g.located
    assert abs(g.param_value - linear_grazing_B(0.8, ZETA, K0, B0)) < 1e-8
    t_ref, y_ref = linear_grazing_time(0.8, ZETA, K0, B0)
    assert abs(g.time - t_ref) < 1e-6  # the time of a quadratic tangency is O(sqrt(error))
    assert abs(g.test_value) < 1e-8
    # No back-flank grazing: eta = 7 is far away.
    assert br.bifurcations_of("grazing_back_flank") == []
    # The branch's clearance, min x over each orbit, is the closed-form minimum while the orbit
    # is clear of the contact boundary (before the grazing).
    before = br.params < g.param_value
    assert before.sum() >= 3
    want = np.array([linear_minimum(0.8, ZETA, K0, b, B0)[0] for b in br.params[before]])
    assert np.max(np.abs(br.grazing_tests[before, 0] - want)) < 1e-8
    assert np.all(br.grazing_tests[before, 0] > 0) and np.any(br.grazing_tests[:, 0] < 0)
    assert np.all(br.grazing_tests[:, 1] > 0)  # never near the back flank


@pytest.mark.slow  # about 2 min on 2 cores (the grazing system's compilation)
def test_linear_grazing_curve_through_resonance(linear_branch):
    br = linear_branch
    g = br.bifurcations_of("grazing_separation")[0]
    parts = [gj.bifurcation_curve(br, g, "nu", bounds=(0.6, 1.4), branch_bounds=(0.05, 2.0),
                                  step=0.05, direction=d, max_steps=80, progress=False)
             for d in (+1, -1)]
    nus = np.concatenate([c.values["nu"] for c in parts])
    Bs = np.concatenate([c.values["B"] for c in parts])
    assert all(c.termination == "bounds" for c in parts)
    assert nus.min() == pytest.approx(0.6, abs=1e-9) and nus.max() == pytest.approx(1.4, abs=1e-9)
    assert np.any(np.abs(nus - 1.0) < 0.05)  # through the resonance
    want = np.array([linear_grazing_B(nu, ZETA, K0, B0) for nu in nus])
    assert np.max(np.abs(Bs - want)) < 1e-8
    c = parts[0]
    assert c.kind == "grazing_separation" and c.params == ("B", "nu")
    t_ref = np.array([linear_grazing_time(nu, ZETA, K0, B0)[0] for nu in c.values["nu"]])
    assert np.max(np.abs(c.grazing_times - t_ref)) < 1e-5
    # Clear of every contact, the orbit is the damped linear one: stable throughout.
    assert np.all(c.stable)


@pytest.mark.slow  # shares the branch fixture above; bad input is refused before any work
def test_bifurcation_curve_refuses_bad_input(linear_branch):
    br = linear_branch
    g = br.bifurcations_of("grazing_separation")[0]
    with pytest.raises(ValueError, match="param = 'B' is the branch's own parameter"):
        gj.bifurcation_curve(br, g, "B", bounds=(0.1, 1.0))
    with pytest.raises(ValueError, match="param = 'kappa'"):
        gj.bifurcation_curve(br, g, "kappa", bounds=(0.1, 1.0))
    with pytest.raises(ValueError, match=r"bounds for nu = \(-1.0, 2.0\) reach outside"):
        gj.bifurcation_curve(br, g, "nu", bounds=(-1.0, 2.0))
    with pytest.raises(ValueError, match="starting value nu = 0.8 lies outside"):
        gj.bifurcation_curve(br, g, "nu", bounds=(1.0, 2.0))
    with pytest.raises(ValueError, match="cannot be continued"):
        gj.bifurcation_curve(br, "grazing", "nu", bounds=(0.5, 2.0))
    with pytest.raises(ValueError, match="root_finder"):
        gj.bifurcation_curve(br, g, "nu", bounds=(0.5, 2.0), root_finder="newton")
    with pytest.raises(ValueError, match="branch must be a Branch"):
        gj.bifurcation_curve(g, g, "nu", bounds=(0.5, 2.0))


# ---------------------------------------------------------------------------------------------
# The paper's Fig. 1 set: period doubling and tooth-separation grazing in (nu, B)


@pytest.fixture(scope="module")
def fig1_branch():
    model = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    orbit = gj.find_periodic_orbit(model, np.array([-1.07, 0.6]), segments=2, **OPTS)
    return gj.continuation(model, "nu", orbit, (1.0, 2.2), step=0.05, max_steps=60,
                           progress=False, **OPTS)


@pytest.fixture(scope="module")
def fig1_curves(fig1_branch):
    br = fig1_branch
    out = {}
    for kind in ("period_doubling", "grazing_separation"):
        bp = br.bifurcations_of(kind)[0]
        out[kind] = gj.bifurcation_curve(br, bp, "B", bounds=(2.0, 4.0), step=0.1,
                                         max_steps=40, direction=-1, progress=False)
    return out


def _check_points(curve, n=3):
    idx = np.unique(np.linspace(0, len(curve) - 1, n).round().astype(int))
    return [(i, {nm: float(curve.values[nm][i]) for nm in curve.params}) for i in idx]


@pytest.mark.slow  # about 5 min on 2 cores (branch, two curves, their compilation)
def test_fig1_period_doubling_curve_on_the_reference(fig1_branch, fig1_curves):
    c = fig1_curves["period_doubling"]
    assert c.kind == "period_doubling" and c.params == ("nu", "B")
    assert len(c) >= 5 and c.values["B"].min() < 2.5
    for i, vals in _check_points(c):
        p = _sato_params(c.model, **vals)
        chk = orbit_check("sato", p, c.states[i], periods=1)
        assert chk.closure < 1e-7, (i, vals, chk.closure)
        ref = orbit_check("sato", p, c.states[i], periods=1, refine=True)
        mu = ref.multipliers[np.argmin(np.abs(ref.multipliers + 1))]
        assert abs(mu - (-1.0)) < 1e-6, (i, vals, ref.multipliers)
        assert abs(np.min(np.abs(c.multipliers[i] + 1))) < 1e-6


@pytest.mark.slow  # shares the fixtures above
def test_fig1_grazing_curve_on_the_reference(fig1_curves):
    c = fig1_curves["grazing_separation"]
    assert c.kind == "grazing_separation" and len(c) >= 5
    for i, vals in _check_points(c):
        p = _sato_params(c.model, **vals)
        ref = orbit_check("sato", p, c.states[i], periods=1, refine=True, monodromy=False)
        assert ref.refine_residual < 1e-10
        assert np.max(np.abs(ref.y0 - c.states[i])) < 1e-7
        assert abs(ref.h_s.value) < 1e-7, (i, vals, ref.h_s)
        assert abs(ref.h_s.time - c.grazing_times[i]) < 1e-3


# ---------------------------------------------------------------------------------------------
# Folds and a cusp: the linear-stiffness case, where separation bends the resonance


@pytest.fixture(scope="module")
def fold_curves(linear_branch):
    """Both folds of the bent resonance at nu = 0.8, continued in nu towards the resonance."""
    model = linear_branch.model
    orbit = gj.find_periodic_orbit(model, np.array([1.0, 0.0]), **OPTS)
    br = gj.continuation(model, "B", orbit, (0.05, 0.6), step=0.04, max_steps=60,
                         progress=False, **OPTS)
    folds = br.bifurcations_of("fold")
    return br, [gj.bifurcation_curve(br, f, "nu", bounds=(0.6, 1.2), branch_bounds=(0.05, 2.0),
                                     step=0.05, max_steps=40, direction=+1, progress=False)
                for f in folds]


@pytest.mark.slow  # about 4 min on 2 cores
def test_fold_curves_meet_at_a_cusp_and_are_folds_on_the_reference(fold_curves):
    br, curves = fold_curves
    assert len(curves) == 2
    cusps = [c.special_points_of("cusp") for c in curves]
    assert all(len(cs) == 1 and cs[0].located for cs in cusps)
    a, b = cusps[0][0].values, cusps[1][0].values
    # Both fold curves end in the same cusp (continued from different folds).
    assert abs(a["nu"] - b["nu"]) < 1e-6 and abs(a["B"] - b["B"]) < 1e-6
    for c, (cusp,) in zip(curves, cusps):
        # At the cusp the fold curve turns back in nu: its nu is the curve's largest.
        assert cusp.values["nu"] >= c.values["nu"].max() - 1e-9
        # Folds exist only where the orbit separates: above the linear grazing curve.
        assert cusp.values["B"] > linear_grazing_B(cusp.values["nu"], ZETA, K0, B0)
        for i, vals in _check_points(c):
            # At a fold the orbit is not hyperbolic (M - I is singular): Newton on the
            # reference's period map drifts along the null direction (measured: 8e-5 from a
            # residual of 1e-12), so the package's own state is checked: the reference flow
            # closes on it and its finite-difference multiplier there is +1.
            p = _sato_params(c.model, **vals)
            ref = orbit_check("sato", p, c.states[i], periods=1)
            assert ref.closure < 1e-8, (i, vals, ref.closure)
            mu = ref.multipliers[np.argmin(np.abs(ref.multipliers - 1))]
            assert abs(mu - 1.0) < 1e-6, (i, vals, ref.multipliers)


# ---------------------------------------------------------------------------------------------
# The Müller model: tip relief and a linear profile term


@pytest.fixture(scope="module")
def muller_curves():
    model = gj.MullerModel(zeta=0.08, nu=1.5, B=1.0, B0=1.0, eta=7.0, a=0.5, b=0.1)
    orbit = gj.find_periodic_orbit(model, np.array([0.62, 0.46]), segments=2, **OPTS)
    br = gj.continuation(model, "B", orbit, (0.5, 2.2), step=0.1, max_steps=40,
                         progress=False, **OPTS)
    out = {}
    for kind in ("grazing_separation", "period_doubling"):
        bp = br.bifurcations_of(kind)[0]
        out[kind] = gj.bifurcation_curve(br, bp, "nu", bounds=(1.45, 1.55), step=0.02,
                                         max_steps=8, progress=False)
    return br, out


def _muller_params(model, **values):
    p = dict(zeta=float(model.zeta), nu=float(model.nu), B=float(model.B),
             B0=float(model.B0), eta=float(model.eta), theta=float(model.theta),
             contact_ratio=float(model.contact_ratio), a=float(model.a), b=float(model.b),
             pitch_errors=np.asarray(model.pitch_errors).tolist(),
             pair_stiffness=np.asarray(model.pair_stiffness).tolist())
    p.update(values)
    return p


@pytest.mark.slow  # about 8 min on 2 cores (the Müller reference is slow)
def test_muller_grazing_and_period_doubling_curves_on_the_reference(muller_curves):
    br, curves = muller_curves
    g = curves["grazing_separation"]
    assert len(g) >= 3
    for i, vals in _check_points(g, n=2):
        p = _muller_params(g.model, **vals)
        ref = orbit_check("muller", p, g.states[i], periods=1, refine=True, monodromy=False,
                          samples=400)
        assert np.max(np.abs(ref.y0 - g.states[i])) < 1e-7
        assert abs(ref.h_s.value) < 1e-7, (i, vals, ref.h_s)
    pd = curves["period_doubling"]
    assert len(pd) >= 3
    for i, vals in _check_points(pd, n=2):
        p = _muller_params(pd.model, **vals)
        ref = orbit_check("muller", p, pd.states[i], periods=1, refine=True)
        mu = ref.multipliers[np.argmin(np.abs(ref.multipliers + 1))]
        assert abs(mu - (-1.0)) < 1e-6, (i, vals, ref.multipliers)
