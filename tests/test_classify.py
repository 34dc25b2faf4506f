"""Tests of `gearjax._classify`: period detection, chaos threshold, regime maps and their plot."""

import math

import equinox as eqx
import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest
from reference import period as ref_period
from reference_tangent import refine_orbit, sato_monodromy, sato_period_map
from scipy.integrate import solve_ivp

import gearjax
from gearjax._classify import (
    Classification,
    Regime,
    RegimeMap,
    classify,
    plot_regime_map,
    regime_label,
    regime_map,
)
from gearjax._lyapunov import lyapunov_spectrum

matplotlib.use("Agg")


def _cycle(p, n, rng, noise=0.0):
    base = rng.normal(size=(p, 2)) * 3.0
    ys = np.tile(base, (n // p + 1, 1))[:n]
    return ys + noise * rng.normal(size=ys.shape)


# -------------------------------------------------------------------------------------------------
# classify on synthetic sequences


def test_periods_found_and_smallest():
    rng = np.random.default_rng(0)
    ys = np.stack([_cycle(p, 64, rng, 1e-9) for p in (1, 2, 3, 5, 16)])
    c = classify(ys)
    assert isinstance(c, Classification)
    np.testing.assert_array_equal(c.code, Regime.PERIODIC)
    np.testing.assert_array_equal(c.period, [1, 2, 3, 5, 16])
    # A period-17 cycle is beyond max_period = 16; with max_period = 17 it is found.
    long = _cycle(17, 64, rng)[None]
    assert int(classify(long).code[0]) != Regime.PERIODIC
    assert int(classify(long, max_period=17).period[0]) == 17


def test_tolerance_is_relative_to_scale():
    rng = np.random.default_rng(1)
    cycle = _cycle(2, 64, rng)
    noisy = cycle + 1e-4 * rng.normal(size=cycle.shape)
    assert int(classify(noisy).code) != Regime.PERIODIC
    assert int(classify(noisy, tol=1e-2).period) == 2
    # Scaled by max(1, max|y|): the same relative noise on a large orbit is still periodic.
    big = 1e4 * _cycle(3, 64, rng) + 1e-3 * rng.normal(size=(64, 2))
    assert int(classify(big).period) == 3


def _circle(n, omega=(math.sqrt(5) - 1) / 2, ratio=0.3):
    phase = 2 * math.pi * omega * np.arange(n)
    return np.stack([2.0 + np.cos(phase), -1.0 + ratio * np.sin(phase) + 0.05 * np.cos(2 * phase)],
                    axis=1)


def test_closed_curve_without_exponents():
    rng = np.random.default_rng(2)
    qp = _circle(200)
    cloud = rng.normal(size=(200, 2))
    c = classify(np.stack([qp, cloud]))
    np.testing.assert_array_equal(c.code, [Regime.QUASIPERIODIC, Regime.UNRESOLVED])
    np.testing.assert_array_equal(c.period, [0, 0])
    assert np.all(np.isnan(np.asarray(c.threshold)))
    # Too few points for the curve test: unresolved, not quasi-periodic.
    assert int(classify(qp[:20], max_period=8).code) == Regime.UNRESOLVED


def test_exponent_rules_and_threshold():
    rng = np.random.default_rng(3)
    ys = np.stack([rng.normal(size=(40, 2)) for _ in range(5)] + [_cycle(2, 40, rng)])
    lam = np.array([0.5, 1e-4, -0.05, 0.02, 0.02, -0.05])
    spread = np.array([0.01, 1e-4, 1e-3, 1e-2, 1e-4, 1e-3])
    c = classify(ys, lam, spread)
    np.testing.assert_array_equal(
        c.code,
        [Regime.CHAOTIC, Regime.QUASIPERIODIC, Regime.UNRESOLVED, Regime.QUASIPERIODIC,
         Regime.CHAOTIC, Regime.PERIODIC],
    )
    # threshold = max(3 spread, 1e-3)
    np.testing.assert_allclose(c.threshold, np.maximum(3 * spread, 1e-3))
    # A fixed threshold overrides the spread; spectra (batch, n) use their first column.
    c2 = classify(ys, np.stack([lam, lam - 1], axis=1), spread, chaos_threshold=0.03)
    np.testing.assert_array_equal(
        c2.code,
        [Regime.CHAOTIC, Regime.QUASIPERIODIC, Regime.UNRESOLVED, Regime.QUASIPERIODIC,
         Regime.QUASIPERIODIC, Regime.PERIODIC],
    )
    # No spread: the floor alone.
    c3 = classify(ys[:2], lam[:2])
    np.testing.assert_allclose(c3.threshold, 1e-3)


def test_failed_members():
    rng = np.random.default_rng(4)
    ys = np.stack([_cycle(1, 32, rng) for _ in range(4)])
    ys[0, 5, 1] = np.nan
    lam = np.array([-0.1, -0.1, np.nan, -0.1])
    c = classify(ys, lam, status=np.array([0, 0, 0, 3], np.int32))
    np.testing.assert_array_equal(
        c.code, [Regime.FAILED, Regime.PERIODIC, Regime.FAILED, Regime.FAILED]
    )
    np.testing.assert_array_equal(c.period, [0, 1, 0, 0])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(ys=np.zeros(10)), r"ys must have shape \(batch, n_record, n\)"),
        (dict(max_period=17), r"max_period = 17 is out of range; allowed: .* n_record // 2 = 16"),
        (dict(max_period=0), r"max_period = 0 is out of range"),
        (dict(tol=0.0), r"tol = 0.0 is out of range; allowed: tol > 0"),
        (dict(exponents=np.zeros(3)), r"exponents must have shape \(batch,\) or \(batch, n\)"),
        (dict(exponents=np.zeros(2), spread=np.zeros(5)), r"spread must have shape"),
        (dict(status=np.zeros(4, np.int32)), r"status must have shape \(batch,\) = \(2,\)"),
    ],
)
def test_classify_bad_input(kwargs, match):
    call = dict(ys=np.zeros((2, 32, 2)))
    call.update(kwargs)
    with pytest.raises(ValueError, match=match):
        classify(**call)


def test_regime_label():
    assert regime_label(Regime.PERIODIC, 4) == "period 4"
    assert regime_label(Regime.CHAOTIC) == "chaotic"
    assert regime_label(Regime.FAILED) == "failed"
    assert regime_label(Regime.TRANSIENT, 2) == "transient → period 2"
    assert regime_label(Regime.TRANSIENT, 0) == "periodic → aperiodic"
    # The existing codes keep their numbers (saved results and checkpoints hold them).
    assert [int(r) for r in Regime] == [0, 1, 2, 3, 4, 5]


def test_transient_window_rule():
    """A periodic tail of at least n // 8 points (and two cycles) after an aperiodic start:
    TRANSIENT with the tail's period; a shorter tail is not enough; a periodic head followed
    by aperiodic points: TRANSIENT with period 0."""
    rng = np.random.default_rng(5)
    n = 96  # n // 8 = 12
    cycle = _cycle(3, 40, rng)
    start = rng.normal(size=(n, 2))
    settles = np.concatenate([start[:n - 12], cycle[:12]])
    too_short = np.concatenate([start[:n - 11], cycle[:11]])
    leaves = np.concatenate([cycle[:12], start[:n - 12]])
    c = classify(np.stack([settles, too_short, leaves, _cycle(3, n, rng)]))
    np.testing.assert_array_equal(
        c.code, [Regime.TRANSIENT, Regime.UNRESOLVED, Regime.TRANSIENT, Regime.PERIODIC])
    np.testing.assert_array_equal(c.period, [3, 0, 0, 3])
    # With exponents too: the window rule comes before the exponent rules.
    c = classify(np.stack([settles, too_short]), np.array([0.01, 0.01]),
                 np.array([0.02, 0.02]))
    np.testing.assert_array_equal(c.code, [Regime.TRANSIENT, Regime.QUASIPERIODIC])
    # Records too short for windows (n < 8) keep the old rules: an aperiodic start and a
    # constant tail of four points is not a transient.
    short = np.concatenate([start[:3], np.repeat(cycle[:1], 4, axis=0)])
    assert int(classify(short, max_period=3).code) == Regime.UNRESOLVED
    assert int(classify(np.concatenate([short, cycle[:1]]), max_period=3).code) \
        == Regime.TRANSIENT


# -------------------------------------------------------------------------------------------------
# known answers from integrations


# Slow: ~45 s quiet; the default run keeps test_periods_found_and_smallest and the sweeps' classify
@pytest.mark.slow
def test_run_that_settles_late_is_transient_not_quasiperiodic():
    """The paper's Fig. 3 set (rectangular stiffness, ζ = 0.02, η = 7) from the zero state,
    800 mesh periods from t = 0 (Tsit5 at 1e-10): a chaotic transient that ends on the period-2
    orbit after 394 periods (measured). Before `Regime.TRANSIENT` it was called quasi-periodic:
    its λ1 (+0.017, measured) averages chaos and the orbit, and the block spread (0.018) is
    large because the blocks disagree, so |λ1| <= 3 s1."""
    import diffrax

    case = next(c for c in gearjax.SATO_CASES if c.name == "fig3")
    model = case.model()
    kw = dict(rtol=1e-10, atol=1e-10, solver=diffrax.Tsit5())
    ys = np.asarray(gearjax.poincare(model, np.zeros(2), 0, 800, **kw).ys)
    lyap = lyapunov_spectrum(model, np.zeros(2), 0, 800, n_blocks=10, **kw)
    lam, s1 = float(lyap.exponents[0]), float(lyap.spread[0])
    # The facts, by numpy: where the period-2 closure last fails.
    scale = max(1.0, float(np.abs(ys).max()))
    settle = np.flatnonzero(np.abs(ys[2:] - ys[:-2]).max(axis=1) >= 1e-6 * scale)[-1] + 1
    assert 300 < settle <= 800 - 800 // 8  # a chaotic start, a periodic tail >= n / 8
    # The exponents alone, by the old rule, say quasi-periodic.
    assert s1 > 5e-3 and abs(lam) <= 3 * s1
    c = classify(ys, lyap)
    assert (int(c.code), int(c.period)) == (Regime.TRANSIENT, 2)
    assert regime_label(c.code, c.period) == "transient → period 2"
    # As before: the settled end alone (the last quarter) is the period-2 orbit; the chaotic
    # head alone is aperiodic (unresolved by its points, chaotic with a chaotic run's exponent,
    # λ1 = 0.10 ± 0.003 for this set from (0, 0) on the lane engine).
    tail = classify(ys[-200:])
    assert (int(tail.code), int(tail.period)) == (Regime.PERIODIC, 2)
    head = ys[:settle - 10]
    assert int(classify(head).code) == Regime.UNRESOLVED
    assert int(classify(head, 0.10, 0.003).code) == Regime.CHAOTIC
    # The real periodic tail followed by the real chaotic head: a run that leaves the orbit.
    leaves = classify(np.concatenate([ys[settle:settle + 150], head]))
    assert (int(leaves.code), int(leaves.period)) == (Regime.TRANSIENT, 0)
    assert regime_label(leaves.code, leaves.period) == "periodic → aperiodic"


def _lorenz_np(t, y):
    return [10.0 * (y[1] - y[0]), y[0] * (28.0 - y[2]) - y[1], y[0] * y[1] - 8.0 / 3.0 * y[2]]


# slow, for the default run's 10 min on 2 cores (~35 s): the default run keeps the rules on
# synthetic exponents (test_exponent_rules_and_threshold) and tests/test_dynamic_factor.py's
# flag of the paper's chaotic set
@pytest.mark.slow
def test_lorenz_is_chaotic():
    def lorenz(t, y, args):
        return jnp.stack(_lorenz_np(t, y))

    r = lyapunov_spectrum(lorenz, jnp.array([1.0, 1.0, 1.0]), 20, 300, period=1.0, rtol=1e-8,
                          atol=1e-8)
    # The section points from an independent integrator, sampled at the same interval.
    sol = solve_ivp(_lorenz_np, (0, 84), [1.0, 1.0, 1.0], method="DOP853", rtol=1e-10,
                    atol=1e-10, t_eval=np.arange(20.0, 84.0))
    ys = sol.y.T[None]
    c = classify(ys, r)
    assert int(c.code[0]) == Regime.CHAOTIC
    assert float(r.exponents[0]) > float(c.threshold[0]) > 0
    # Without exponents the same points are not called periodic or quasi-periodic.
    assert int(classify(ys).code[0]) == Regime.UNRESOLVED


# Slow: ~35 s quiet; the default run keeps test_periods_found_and_smallest
@pytest.mark.slow
def test_linear_response_is_period_one():
    # Constant stiffness, no contact loss (B0/k0 = 1.25 > |A| for both B): the closed-form
    # steady state x = B0/k0 + Re(A e^{i nu t}), A = B / (k0 - nu^2 + 2 i zeta nu).
    zeta, nu, k0 = 0.1, 1.5, 0.8
    model = gearjax.SatoModel(zeta, nu, 0.3, 1.0, 50.0, stiffness=k0)
    b = np.array([0.3, 1.0])
    res = regime_map(model, {"B": b}, jnp.zeros(2), 250, 32, 100)
    np.testing.assert_array_equal(res.code, Regime.PERIODIC)
    np.testing.assert_array_equal(res.period, 1)
    np.testing.assert_array_equal(res.status, 0)
    amp = b / (k0 - nu**2 + 2j * zeta * nu)
    exact = np.stack([1.0 / k0 + amp.real, (1j * nu * amp).real], axis=1)
    np.testing.assert_allclose(res.points[:, -1], exact, atol=1e-9)
    np.testing.assert_allclose(res.exponents, -zeta, atol=2e-3)
    np.testing.assert_allclose(np.sum(np.asarray(res.exponents), axis=1), -2 * zeta, atol=1e-9)


@pytest.mark.slow
def test_regime_map_periodic_and_period_two():
    # Sinusoidal stiffness (the paper's Fig. 4 law, zeta = 0.08, eta = 7): at nu = 1.5 the
    # paper's B = 3.5 gives a period-2 orbit with contact loss, B = 1 a period-1 orbit.
    fig4 = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="sinusoidal")
    base = gearjax.SatoModel(**fig4)
    grid = gearjax.grid(nu=jnp.array([1.5, 2.0]), B=jnp.array([1.0, 3.5]))
    # At 1e-10 (regime_map's default before the one set of defaults; the reference checks below
    # need it).
    res = regime_map(base, grid, jnp.zeros(2), 800, 32, 100, chunk_size=3, rtol=1e-10,
                     atol=1e-10)
    assert isinstance(res, RegimeMap) and res.names == ("nu", "B")
    np.testing.assert_allclose(res.params["nu"], [1.5, 1.5, 2.0, 2.0])
    np.testing.assert_allclose(res.params["B"], [1.0, 3.5, 1.0, 3.5])
    np.testing.assert_array_equal(res.code, Regime.PERIODIC)
    np.testing.assert_array_equal(res.period, [1, 2, 1, 1])
    np.testing.assert_allclose(np.sum(np.asarray(res.exponents), axis=1), -0.16, atol=1e-6)
    # The points agree with gearjax.poincare (the diffrax reference engine) at the same
    # tolerance.
    member = eqx.tree_at(lambda m: m.B, base, jnp.asarray(3.5))
    sec = gearjax.poincare(member, jnp.zeros(2), 800, 32, solver=__import__("diffrax").Tsit5(),
                           refine_events=True, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(res.points[1], sec.ys, rtol=0, atol=1e-8)
    # The period-2 orbit touches the back flank or separates (not the linear response).
    assert float(jnp.min(res.points[1, :, 0])) < 0
    # Against the independent reference: the section points are on the reference's period-2
    # orbit (Newton on its two-period map), and the exponents are ln|mu_i| / 2T of its FD
    # monodromy, to the 1/N convergence of the Benettin estimate (N = 100 periods).
    y_pkg = np.asarray(res.points[1, -1])
    pT = 2 * ref_period(fig4["nu"])
    y_ref, residual = refine_orbit(sato_period_map(fig4), y_pkg, 0.0, pT)
    assert residual < 1e-10 and np.max(np.abs(y_ref - y_pkg)) < 1e-8
    mono = sato_monodromy(fig4, y_ref, p=2)
    floquet = np.sort(np.log(np.abs(mono.multipliers)) / pT)[::-1]
    assert np.all(np.abs(np.asarray(res.exponents[1]) - floquet) < 5.0 / (100 * pT / 2))


# -------------------------------------------------------------------------------------------------
# regime_map input checks, product_grid, plot


def test_product_grid_order():
    g = gearjax.grid(nu=jnp.array([1.0, 2.0, 3.0]), B=jnp.array([0.5, 1.5]))
    np.testing.assert_allclose(g["nu"], [1, 1, 2, 2, 3, 3])
    np.testing.assert_allclose(g["B"], [0.5, 1.5, 0.5, 1.5, 0.5, 1.5])


MODEL = gearjax.SatoModel(0.08, 1.5, 3.5, 1.0, 7.0)


@pytest.mark.parametrize(
    "grid,kwargs,match",
    [
        ({"mu": np.ones(2)}, {}, r"params has 'mu', which is not a numeric field of SatoModel"),
        ({"stiffness": np.ones(2)}, {}, r"params has 'stiffness', which is not a numeric field"),
        ({"nu": np.ones(2), "B": np.ones(3)}, {}, r"params arrays must have equal lengths"),
        ({"nu": np.array([1.0, -1.0])}, {}, r"nu = -1.0 is out of range; allowed: nu > 0"),
        ({"nu": np.ones((2, 2))}, {}, r"params\['nu'\] has shape \(2, 2\); allowed: a 1-D"),
        ({"nu": np.ones(2)}, dict(y0=np.zeros((3, 2))), r"y0 must have shape \(2,\) or"),
        ({"nu": np.ones(2)}, dict(n_record=8), r"max_period = 16 is out of range"),
        ({"nu": np.ones(2)}, dict(n_transient=-3), r"n_transient = -3 is out of range"),
        ({}, {}, r"grid must be a non-empty dict"),
        ({"nu": np.ones(2)}, dict(n_lyap_periods=-1), r"n_lyap_periods = -1 is out of range"),
    ],
)
def test_regime_map_bad_input(grid, kwargs, match):
    call = dict(model=MODEL, grid=grid, y0=np.zeros(2), n_transient=1, n_record=32,
                n_lyap_periods=2)
    call.update(kwargs)
    with pytest.raises(ValueError, match=match):
        regime_map(**call)


def _fake_map(nu, B, code, period):
    n = len(code)
    return RegimeMap(
        {"nu": jnp.asarray(nu), "B": jnp.asarray(B)}, jnp.asarray(code, jnp.int32),
        jnp.asarray(period, jnp.int32), jnp.zeros(n), jnp.zeros((n, 2)), jnp.zeros((n, 2)),
        jnp.zeros(n, jnp.int32), jnp.zeros((n, 4, 2)), ("nu", "B"),
    )


def test_plot_regime_map_categories_and_labels():
    g = gearjax.grid(nu=jnp.array([1.0, 2.0, 3.0]), B=jnp.array([0.5, 1.5]))
    code = [Regime.PERIODIC, Regime.PERIODIC, Regime.CHAOTIC, Regime.FAILED, Regime.PERIODIC,
            Regime.QUASIPERIODIC]
    period = [1, 2, 0, 0, 1, 0]
    ax = plot_regime_map(_fake_map(g["nu"], g["B"], code, period), title="test")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["period 1", "period 2", "quasi-periodic", "chaotic", "failed"]
    assert ax.get_xlabel() == "ν" and ax.get_ylabel() == "B"  # gearjax.plot.SYMBOLS
    # The legend sits right of the axes, inside the figure a plain savefig writes.
    fig = ax.figure
    fig.canvas.draw()
    box = ax.get_legend().get_window_extent()
    assert box.x1 <= fig.bbox.x1 + 0.5 and box.x0 >= ax.get_window_extent().x1
    mesh = ax.collections[0]
    # 3 x 2 cells, each coloured by its category (period 1 -> 0, ..., failed -> 4).
    np.testing.assert_array_equal(np.asarray(mesh.get_array()).reshape(2, 3),
                                  [[0, 3, 0], [1, 4, 2]])
    # Swapped axes, and a scattered (non-product) set of points.
    ax2 = plot_regime_map(_fake_map(g["nu"], g["B"], code, period), x="B", y="nu",
                          legend=False)
    assert ax2.get_xlabel() == "B" and ax2.get_legend() is None
    ax3 = plot_regime_map(_fake_map([1.0, 2.0, 2.5], [0.5, 0.7, 0.1], code[:3], period[:3]))
    assert len(ax3.collections[0].get_offsets()) == 3
    with pytest.raises(ValueError, match=r"'eta' is not a parameter of the map"):
        plot_regime_map(_fake_map(g["nu"], g["B"], code, period), y="eta")
    matplotlib.pyplot.close("all")
