"""Pseudo-arclength continuation: a fold, period doublings, branch switching, plotting.

Every located bifurcation is checked four ways: two different step sizes give the same value
to 1e-6, the test function vanishes there, the independent scipy reference confirms it (its FD
monodromy, tests/reference_tangent.py, at the located parameter and at the package's orbit state
refined by Newton on the reference's period map: det(M + I) ~ 0 with a sign change a small
distance on either side for a period doubling; for a fold, det(M - I) ~ 0 there, two reference
orbits with opposite signs of det(M - I) just inside and none just outside), and brute-force
Poincare runs on both sides show the change of attractor (period 1 -> period 2 at a period
doubling; the upper orbit surviving on one side of a fold only). The bifurcation values are not
asserted as numbers from an earlier run of the package: the reference locates them.

Cases (Tsit5, rtol = atol = 1e-10):
- fold: Sato model, trapezoidal, zeta = 0.05, B = 0.2, B0 = 1, eta = 50: the primary resonance
  bends to low nu by contact loss (softening); its upper branch ends at a fold (measured: nu =
  0.5147524; there the reference's period map returns the package's state to 2e-10 with
  det(M - I) = 4e-9, and the sqrt-law extrapolation of the reference's two orbits just inside
  puts its fold 3e-7 away, the extrapolation's own O(delta) error).
- period doublings: the paper's set nu = 1.5, B = 3.5, B0 = 1, eta = 7, trapezoidal, continued in
  zeta: period 1 -> 2 (measured zeta = 0.1674147), period 2 -> 4 (zeta = 0.1133370); the
  reference's det(M + I) there is 2e-9 and 1.4e-7 against slopes 3.0 and 188 per unit zeta,
  i.e. the reference's period doublings lie within 1e-9 of the package's.
"""

import diffrax
import jax.numpy as jnp
import matplotlib
import numpy as np
import optimistix as optx
import pytest
from reference import period as ref_period
from reference_tangent import refine_orbit, sato_monodromy, sato_period_map

import gearjax as gj
from gearjax._continuation import (
    BifurcationPoint,
    Branch,
    continuation,
    switch_branch,
)
from gearjax._shooting import find_periodic_orbit

matplotlib.use("Agg")

SOLVER = diffrax.Tsit5()
# Tsit5 at rtol = atol = 1e-10, the tolerance these tests were written for (the defaults,
# gj.IntegrationOptions(), are Tsit5 at 1e-9).
OPTIONS = gj.IntegrationOptions(solver=SOLVER, rtol=1e-10, atol=1e-10)
FOLD_SET = dict(zeta=0.05, B=0.2, B0=1.0, eta=50.0, stiffness="trapezoidal")
PAPER = dict(nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal")


def attractor(model, y0):
    """Eight consecutive Poincare points after 300 periods (the shape used in all tests)."""
    return np.asarray(gj.poincare(model, jnp.asarray(y0), 300, 8, options=OPTIONS).ys)


def period_of(points, tol=1e-6):
    for p in (1, 2, 4):
        if np.max(np.abs(points[p:] - points[:-p])) < tol:
            return p
    return None


def assert_liouville(branch):
    """det M = exp(-2 zeta p T) at every point of the branch (to 1e-7: the tangent flow is not
    error-controlled by the step-size controller, and corrector points are converged to 1e-8)."""
    for i in range(len(branch)):
        model = branch.model_at(i)
        pT = branch.periods * float(model.period)
        expected = np.exp(-2 * float(model.zeta) * pT)
        assert abs(np.prod(branch.multipliers[i]).real - expected) < 1e-7


# ---------------------------------------------------------------------------------------------
# The reference's view of a located bifurcation


def reference_test_function(params, y, periods, sign, n_newton=6):
    """det(M + sign I) of the reference's FD monodromy at its orbit near `y` (`y` refined by
    Newton on the reference's `periods`-period map); returns (det, refined state, residual,
    monodromy)."""
    pT = periods * ref_period(params["nu"])
    y_ref, residual = refine_orbit(sato_period_map(params), y, 0.0, pT, n_newton=n_newton)
    mono = sato_monodromy(params, y_ref, p=periods)
    return np.linalg.det(mono.M + sign * np.eye(2)), y_ref, residual, mono


def assert_reference_period_doubling(base, param, value, y, periods, delta=1e-4):
    """The reference has a period doubling at `value`: det(M + I) vanishes there to the accuracy
    of the package's location (1e-6 in the parameter, the step-size agreement asserted above)
    and changes sign between value - delta and value + delta."""
    dets = {}
    for d in (-delta, 0.0, delta):
        det, y_ref, residual, mono = reference_test_function(
            dict(base, **{param: value + d}), y, periods, +1)
        assert residual < 1e-10, (d, residual)
        if d == 0.0:  # the package's orbit is the reference's (measured 3e-11, 1.2e-10)
            assert np.max(np.abs(y_ref - y)) < 1e-8, (y_ref, y)
        dets[d] = det
    assert dets[-delta] * dets[delta] < 0, dets
    slope = (dets[delta] - dets[-delta]) / (2 * delta)
    assert abs(dets[0.0] / slope) < 1e-6, (dets, slope)  # the reference's root, from value
    return dets, slope


# ---------------------------------------------------------------------------------------------
# A fold


@pytest.fixture(scope="module")
def fold_branches():
    model = gj.SatoModel(nu=0.55, **FOLD_SET)
    orbit = find_periodic_orbit(model, [4.2, 2.5], options=OPTIONS)
    assert bool(orbit.stable)
    return [continuation(model, "nu", orbit, (0.5, 0.55), step=h, direction=-1, options=OPTIONS)
            for h in (0.01, 0.023)]


def test_fold_located(fold_branches):
    values = []
    for br in fold_branches:
        assert isinstance(br, Branch) and br.termination == "bounds"
        # The branch turned: it ends on the upper bound again (the middle, unstable branch).
        assert br.params[0] == pytest.approx(0.55) and br.params[-1] == pytest.approx(0.55)
        assert br.params.min() > 0.5
        folds = br.bifurcations_of("fold")
        assert len(folds) == 1 and len(br.bifurcations) == 1
        f = folds[0]
        assert isinstance(f, BifurcationPoint) and f.located and f.periods == 1
        assert abs(f.test_value) < 1e-8  # det(M - I)
        assert abs(f.multipliers[np.argmin(np.abs(f.multipliers - 1))] - 1) < 1e-6
        # The fold is the minimum of nu along the branch (to the step grid's resolution).
        assert f.param_value <= br.params.min() + 1e-12
        # Stable before the fold, unstable after (the middle branch of the hysteresis loop).
        assert np.all(br.stable[: f.index + 1]) and not np.any(br.stable[f.index + 1:])
        assert_liouville(br)
        values.append(f.param_value)
    assert abs(values[0] - values[1]) < 1e-6


def test_fold_confirmed_by_reference(fold_branches):
    """At the located nu the package's orbit is a fixed point of the reference's period map and
    det(M - I) of the reference's FD monodromy vanishes. At a fold M - I is singular, so Newton
    on the reference's map is ill-conditioned there (a residual r moves the state by
    ~sqrt(r)): the residual at the package's state is the well-conditioned statement. The sign
    change of det(M - I) happens along the branch: just inside (nu + delta) the reference has
    two orbits near the fold state with opposite signs of det(M - I), at a distance growing like
    sqrt(delta) (which locates the reference's fold by extrapolation), just outside (nu - delta)
    none."""
    f = fold_branches[0].bifurcations[0]
    nu_f, y_f = f.param_value, np.asarray(f.y)
    params = dict(nu=nu_f, **FOLD_SET)
    mono = sato_monodromy(params, y_f)
    assert mono.fd_error < 1e-8
    assert np.max(np.abs(mono.y_end - y_f)) < 1e-8  # measured 2e-10
    assert abs(np.linalg.det(mono.M - np.eye(2))) < 1e-6  # measured 4e-9
    # Newton on the reference's map (which converges linearly at the double root: 20 steps)
    # stays within sqrt(residual) of the fold state, and det(M - I) stays small there (measured
    # 2e-5, against +-0.05 at delta = 1e-4).
    det0, y_ref, residual, _ = reference_test_function(params, y_f, 1, -1, n_newton=20)
    assert residual < 1e-10 and np.max(np.abs(y_ref - y_f)) < 1e-3
    assert abs(det0) < 1e-3
    null = np.linalg.svd(mono.M - np.eye(2))[2][-1]  # the reference's critical direction
    half_gap = {}
    for delta in (1e-4, 4e-4):
        inside = dict(FOLD_SET, nu=nu_f + delta)
        pair = []
        for s in (+1.0, -1.0):
            start = y_f + s * 4.0 * np.sqrt(delta) * null
            det, y_s, res_s, _ = reference_test_function(inside, start, 1, -1, n_newton=20)
            assert res_s < 1e-10, (delta, s, res_s)
            pair.append((det, y_s))
        (det_a, y_a), (det_b, y_b) = pair
        assert det_a * det_b < 0, (delta, det_a, det_b)  # the two sides of the fold
        half_gap[delta] = 0.5 * np.linalg.norm(y_a - y_b)
        assert half_gap[delta] > 1e-3
    # half_gap^2 is linear in nu near a fold: extrapolate to the reference's fold.
    g1, g4 = half_gap[1e-4] ** 2, half_gap[4e-4] ** 2
    nu_ref = nu_f + 1e-4 - g1 * 3e-4 / (g4 - g1)
    assert abs(nu_ref - nu_f) < 2e-6, (nu_ref, nu_f)  # measured 3e-7 (O(delta) curvature)
    # Outside, no orbit of the reference near the fold state: Newton stalls.
    outside = dict(FOLD_SET, nu=nu_f - 1e-4)
    _, residual = refine_orbit(sato_period_map(outside), y_f, 0.0, ref_period(nu_f - 1e-4),
                               n_newton=20)
    assert residual > 1e-6, residual


def test_fold_confirmed_by_brute_force(fold_branches):
    f = fold_branches[0].bifurcations[0]
    delta = 0.01
    # Inside the hysteresis region the upper orbit is an attractor near the fold state ...
    above = attractor(gj.SatoModel(nu=f.param_value + delta, **FOLD_SET), f.y)
    assert period_of(above) == 1
    assert np.linalg.norm(above[-1] - f.y) < 1.0
    # ... past the fold it is gone: the same start falls onto the lower branch, far away.
    below = attractor(gj.SatoModel(nu=f.param_value - delta, **FOLD_SET), f.y)
    assert period_of(below) == 1
    assert np.linalg.norm(below[-1] - f.y) > 2.5


def test_user_root_finder(fold_branches):
    """A corrector passed by the user is used (provenance, step counts) and lands on the same
    branch points as the default: the re-corrected start and the first point (corrected on the
    same hyperplane) agree to 1e-9; `switch_branch` would reuse it from `Branch.options`."""
    model = gj.SatoModel(nu=0.55, **FOLD_SET)
    br = fold_branches[0]
    lm = optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10)
    orbit = find_periodic_orbit(model, br.states[0], options=OPTIONS)
    mine = continuation(model, "nu", orbit, (0.5, 0.55), step=0.01, direction=-1, max_steps=2,
                        options=OPTIONS, root_finder=lm, locate=False, progress=False)
    assert mine.options["root_finder"] is lm
    assert mine.provenance["continuation"]["root_finder"].startswith(
        "LevenbergMarquardt(rtol=1e-10")
    np.testing.assert_allclose(mine.segment_states[:2], br.segment_states[:2], rtol=0,
                               atol=1e-9)
    np.testing.assert_allclose(mine.params[:2], br.params[:2], rtol=0, atol=1e-9)
    assert not np.array_equal(mine.newton_iters[:2], br.newton_iters[:2])


def test_parameter_derivative_in_nu(fold_branches):
    """dy*/dnu from the branch tangent (AD of the flow in nu, moving period and breakpoints)
    against central differences of orbits found independently at nu +- h."""
    br = fold_branches[0]
    tau = br.tangents[0]
    dy_dnu = tau[:2] / tau[2]
    h = 1e-4
    ys = []
    for nu in (0.55 + h, 0.55 - h):
        orbit = find_periodic_orbit(gj.SatoModel(nu=nu, **FOLD_SET), br.states[0], options=OPTIONS)
        ys.append(np.asarray(orbit.y0))
    fd = (ys[0] - ys[1]) / (2 * h)
    np.testing.assert_allclose(dy_dnu, fd, rtol=1e-5, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# Period doublings and branch switching


@pytest.fixture(scope="module")
def pd_branches():
    model = gj.SatoModel(zeta=0.08, **PAPER)
    orbit = find_periodic_orbit(model, [-1.07, 0.6], options=OPTIONS)
    assert not bool(orbit.stable)
    return [continuation(model, "zeta", orbit, (0.08, 0.2), step=h, options=OPTIONS)
            for h in (0.01, 0.027)]


def test_period_doubling_located(pd_branches):
    values = []
    for br in pd_branches:
        assert br.termination == "bounds" and br.params[-1] == pytest.approx(0.2)
        pds = br.bifurcations_of("period_doubling")
        assert len(pds) == 1 and len(br.bifurcations) == 1
        p = pds[0]
        assert p.located and abs(p.test_value) < 1e-8  # det(M + I)
        assert abs(p.multipliers[0] + 1) < 1e-6
        # Unstable (multiplier < -1) below the period doubling, stable above.
        assert not np.any(br.stable[: p.index + 1]) and np.all(br.stable[p.index + 1:])
        assert_liouville(br)
        values.append(p.param_value)
        # The default corrector, recorded by repr in the provenance.
        assert br.options["root_finder"] is None
        assert br.provenance["continuation"]["root_finder"].startswith(
            "DampedNewton(rtol=1e-08, atol=5.77350269")  # atol = newton_tol / sqrt(2m + 1)
    assert abs(values[0] - values[1]) < 1e-6


def test_period_doubling_confirmed_by_reference(pd_branches):
    p = pd_branches[0].bifurcations_of("period_doubling")[0]
    assert_reference_period_doubling(PAPER, "zeta", p.param_value, np.asarray(p.y), 1)


def test_period_doubling_confirmed_by_brute_force(pd_branches):
    p = pd_branches[0].bifurcations[0]
    delta = 0.015
    above = attractor(gj.SatoModel(zeta=p.param_value + delta, **PAPER), p.y)
    below = attractor(gj.SatoModel(zeta=p.param_value - delta, **PAPER), p.y)
    assert period_of(above) == 1
    assert period_of(below) == 2


@pytest.fixture(scope="module")
def period_two(pd_branches):
    return switch_branch(pd_branches[0], 0, bounds=(0.1, 0.2), step=0.01)


# Slow: ~115 s quiet (its own period-2 branch); switch_branch stays in tests/test_curves.py (slow)
# and CI
@pytest.mark.slow
def test_switch_to_period_two_and_next_doubling(pd_branches, period_two):
    b2 = period_two
    assert b2.periods == 2 and b2.segments == 2 and b2.termination == "bounds"
    # It starts at the period doubling of the period-1 branch (checked against the reference in
    # test_period_doubling_confirmed_by_reference).
    pd1 = pd_branches[0].bifurcations_of("period_doubling")[0].param_value
    assert b2.params[0] == pytest.approx(pd1, abs=1e-3)
    # Genuine period-2 orbits: the two half-period states differ.
    gap = np.max(np.abs(b2.segment_states[:, 0] - b2.segment_states[:, 1]), axis=1)
    assert np.all(gap[1:] > 1e-3)
    assert_liouville(b2)
    pds = b2.bifurcations_of("period_doubling")
    assert len(pds) == 1
    p = pds[0]
    assert p.periods == 2 and p.located and abs(p.test_value) < 1e-8
    # The reference's two-period monodromy at the located zeta: det(M + I) ~ 0, sign change.
    assert_reference_period_doubling(PAPER, "zeta", p.param_value, np.asarray(p.y), 2)
    # Brute force: period 2 above it, period 4 below it.
    delta = 0.005
    assert period_of(attractor(gj.SatoModel(zeta=p.param_value + delta, **PAPER), p.y)) == 2
    assert period_of(attractor(gj.SatoModel(zeta=p.param_value - delta, **PAPER), p.y)) == 4
    # A stable point of the period-2 branch is reproduced by simulation.
    i = int(np.flatnonzero(b2.stable)[len(np.flatnonzero(b2.stable)) // 2])
    pts = attractor(b2.model_at(i), b2.states[i])
    assert np.max(np.abs(pts[0] - b2.states[i])) < 1e-6 or \
        np.max(np.abs(pts[1] - b2.states[i])) < 1e-6


# ---------------------------------------------------------------------------------------------
# Options and plotting


def test_option_checks(fold_branches, pd_branches):
    model = gj.SatoModel(nu=0.55, **FOLD_SET)
    orbit = find_periodic_orbit(model, [4.2, 2.5], options=OPTIONS)
    with pytest.raises(ValueError, match="root_finder = 'newton' is not an optimistix solver"):
        continuation(model, "nu", orbit, (0.5, 0.6), root_finder="newton")
    with pytest.raises(ValueError, match="root_finder = .*Tsit5.* is not an optimistix solver"):
        switch_branch(pd_branches[0], 0, root_finder=SOLVER)
    with pytest.raises(ValueError, match="param = 'omega'"):
        continuation(model, "omega", orbit, (0.5, 0.6))
    with pytest.raises(ValueError, match="stiffness"):  # a static field is not a parameter
        continuation(model, "stiffness", orbit, (0.5, 0.6))
    with pytest.raises(ValueError, match="outside bounds"):
        continuation(model, "nu", orbit, (0.6, 0.7))
    with pytest.raises(ValueError, match="bounds"):
        continuation(model, "nu", orbit, (0.7, 0.5))
    with pytest.raises(ValueError, match="direction"):
        continuation(model, "nu", orbit, (0.5, 0.6), direction=0)
    with pytest.raises(ValueError, match="min_step <= step"):
        continuation(model, "nu", orbit, (0.5, 0.6), step=1e-9)
    with pytest.raises(ValueError, match="period-doubling"):
        switch_branch(fold_branches[0], 0)


def test_plot_branch(fold_branches, pd_branches):
    import matplotlib.pyplot as plt

    from gearjax._plot_branch import plot_branch

    br = fold_branches[0]
    fig, ax = plt.subplots()
    overlay = (np.full(4, 0.53), np.array([1.8, 1.85, 5.0, 5.05]))
    out = plot_branch(br, ax=ax, overlay=overlay)
    assert out is ax
    styles = {line.get_linestyle() for line in ax.get_lines()}
    assert "-" in styles and "--" in styles
    texts = [t.get_text() for t in ax.texts]
    assert any("fold" in t.lower() or "LP" in t for t in texts)
    assert len(ax.collections) >= 1  # overlay dots
    assert ax.get_xlabel() == "ν"  # gearjax.plot.SYMBOLS
    plot_branch(pd_branches[0], ax=ax, component=1, label="period 1")
    plt.close(fig)
    with pytest.raises(ValueError, match="component"):
        plot_branch(br, component=2)
