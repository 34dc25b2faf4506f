"""Tests of `gearjax._lyapunov`: Lyapunov spectra by Benettin's method.

Reference values (MODELS.md §5): Lorenz (sigma = 10, r = 28, b = 8/3) lambda = (0.906, 0, -14.57)
with sum -(sigma + 1 + b) = -13.667; Ueda-Duffing x'' + 0.05 x' + x^3 = 7.5 cos t, lambda1 = 0.0999.

Gear models are checked against the independent scipy reference (tests/reference_tangent.py):
lambda1 on the paper's chaotic Fig. 1 set against the reference's own Benettin/QR estimate (FD
one-period Jacobians of the reference flow), and the exponents on stable periodic orbits against
ln|mu_i| / pT of the reference's FD monodromy.  That the exponents of every model of the
x'' + 2 zeta x' + F(t, x) family sum to -2 zeta is kept as an identity of the tangent maps (the
trace of the Jacobian), not as a check of an exponent: it holds for any force law.

Run lengths were measured (docs/lyapunov.md): Lorenz over 5000 time units at tol 1e-9 gives
lambda1 = 0.910 +- 0.002 (block standard error), within the 0.01 asked; Ueda over 5000 forcing
periods 0.104 +- 0.001. The longer runs are marked slow.
"""

import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import period as ref_period
from reference import sato_reference
from reference_tangent import refine_orbit, sato_lyapunov, sato_monodromy, sato_period_map

import gearjax
from gearjax._integrate import poincare
from gearjax._lyapunov import (
    LyapunovResult,
    lyapunov_points,
    lyapunov_spectrum,
)
from gearjax._status import SolveFailedError, Status


def lorenz(t, y, args):
    sigma, r, b = 10.0, 28.0, 8.0 / 3.0
    return jnp.stack([sigma * (y[1] - y[0]), y[0] * (r - y[2]) - y[1], y[0] * y[1] - b * y[2]])


def ueda(t, y, args):
    return jnp.stack([y[1], -0.05 * y[1] - y[0] ** 3 + 7.5 * jnp.cos(t)])


LORENZ_SUM = -(10.0 + 1.0 + 8.0 / 3.0)

# One compiled configuration per model structure: every gear test below uses these lengths.
N_GEAR = 400
TSIT5 = diffrax.Tsit5()
# The settings these tests were written for, explicit since the package's defaults became
# gearjax.IntegrationOptions() (Tsit5 at 1e-9, events polished by solver): gear models Tsit5 at
# 1e-10 with event polishing, vector fields Dopri8 at 1e-10.
GEAR = dict(solver=TSIT5, rtol=1e-10, atol=1e-10, refine_events=True)
ODE = dict(solver=diffrax.Dopri8(), rtol=1e-10, atol=1e-10)


def _check_consistent(r: LyapunovResult, n_periods, n):
    assert r.exponents.shape == (n,) and r.spread.shape == (n,)
    assert r.running.shape == (n_periods, n)
    assert int(r.status) == Status.SUCCESS
    assert np.all(np.diff(np.asarray(r.exponents)) <= 0), "exponents not sorted descending"
    np.testing.assert_allclose(r.running[-1], r.exponents, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(float(r.sum), float(jnp.sum(r.exponents)), rtol=1e-13, atol=1e-15)


# -------------------------------------------------------------------------------------------------
# plain vector fields


def test_linear_diagonal_ode_exact_and_sorted():
    # y' = diag(-1, 0.5, -2) y: the exponents are the diagonal, sorted descending.
    rates = jnp.array([-1.0, 0.5, -2.0])
    r = lyapunov_spectrum(lambda t, y, args: args * y, jnp.ones(3), 0, 40, args=rates,
                          period=0.5, **ODE)
    _check_consistent(r, 40, 3)
    np.testing.assert_allclose(r.exponents, [0.5, -1.0, -2.0], atol=1e-8)
    # All blocks agree exactly for a linear autonomous system.
    assert np.all(np.asarray(r.spread) < 1e-8)


@pytest.mark.slow  # ~17 s; test_ueda_duffing and the gear cases stay
def test_lorenz():
    r = lyapunov_spectrum(lorenz, jnp.array([1.0, 1.0, 1.0]), 20, 5000, period=1.0, rtol=1e-9,
                          atol=1e-9)
    _check_consistent(r, 5000, 3)
    lam = np.asarray(r.exponents)
    assert abs(lam[0] - 0.906) < 0.01, lam
    assert abs(lam[1]) < 0.01, lam
    assert abs(lam[2] + 14.57) < 0.03, lam
    assert abs(float(r.sum) - LORENZ_SUM) < 1e-3, float(r.sum)
    # The convergence estimate is small here and covers the error of lambda1.
    spread = np.asarray(r.spread)
    assert 0 < spread[0] < 0.005
    assert abs(lam[0] - 0.9056) < 5 * spread[0] + 1e-3


@pytest.mark.slow
def test_lorenz_long():
    r = lyapunov_spectrum(lorenz, jnp.array([1.0, 1.0, 1.0]), 50, 20_000, period=1.0, **ODE)
    lam = np.asarray(r.exponents)
    assert abs(lam[0] - 0.906) < 0.005, lam
    assert abs(lam[1]) < 2e-3, lam
    assert abs(float(r.sum) - LORENZ_SUM) < 1e-5


def test_ueda_duffing():
    r = lyapunov_spectrum(ueda, jnp.array([2.5, 0.0]), 20, 5000, period=2 * math.pi, rtol=1e-9,
                          atol=1e-9)
    _check_consistent(r, 5000, 2)
    lam = np.asarray(r.exponents)
    assert abs(lam[0] - 0.0999) < 0.01, lam
    assert abs(float(r.sum) + 0.05) < 1e-6
    assert 0 < float(r.spread[0]) < 0.005


@pytest.mark.slow
def test_ueda_duffing_long():
    r = lyapunov_spectrum(ueda, jnp.array([2.5, 0.0]), 50, 20_000, period=2 * math.pi, **ODE)
    assert abs(float(r.exponents[0]) - 0.0999) < 0.008
    assert abs(float(r.sum) + 0.05) < 1e-7


def test_ode_failure_is_a_status():
    # y' = y^2 from y(0) = 1 blows up at t = 1.
    def blowup(t, y, args):
        return y**2

    r = lyapunov_spectrum(blowup, jnp.array([1.0]), 0, 3, period=2.0, max_steps=200,
                          throw=False)
    assert int(r.status) != Status.SUCCESS
    assert np.all(np.isnan(np.asarray(r.exponents))) and np.isnan(float(r.sum))
    with pytest.raises(SolveFailedError, match="lyapunov_spectrum failed"):
        lyapunov_spectrum(blowup, jnp.array([1.0]), 0, 3, period=2.0, max_steps=200)


# -------------------------------------------------------------------------------------------------
# gear models


GEAR_SETS = {
    "trapezoidal": dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0),
    "trapezoidal-smoothed": dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, smoothing=0.05),
    "rectangular": dict(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="rectangular"),
    "rectangular-smoothed": dict(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0,
                                 stiffness="rectangular", smoothing=0.05),
}
GEAR_CASES = {name: gearjax.SatoModel(**p) for name, p in GEAR_SETS.items()}


@pytest.mark.parametrize("name", list(GEAR_CASES))
def test_gear_trace_identity(name):
    """An identity, not a validation: ln|det J_k| = -2 zeta T for every one-period tangent map
    (the trace of the Jacobian of x'' + 2 zeta x' + F(t, x) is -2 zeta whatever F is), so the
    exponents sum to -2 zeta over every prefix. It checks the tangent maps' bookkeeping; a wrong
    force law passes it (see test_lambda1_chaotic_against_reference for the exponent itself)."""
    zeta = GEAR_SETS[name]["zeta"]
    r = lyapunov_spectrum(GEAR_CASES[name], jnp.zeros(2), 0, N_GEAR, **GEAR)
    _check_consistent(r, N_GEAR, 2)
    assert abs(float(r.sum) + 2 * zeta) < 1e-6
    # Every prefix too: the running sums are -2 zeta from the first period on.
    np.testing.assert_allclose(np.sum(np.asarray(r.running), axis=1), -2 * zeta,
                               atol=1e-6, rtol=0)


FIG1 = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal")
N_CHAOS, N_CHAOS_TRANSIENT, N_SHADOW = 200, 100, 40


def test_lambda1_chaotic_against_reference():
    """lambda1 on the paper's Fig. 1 set against the scipy reference's Benettin/QR estimate.

    Both start from the same state (the reference's, after a 100-period transient from rest) and
    average over the same 200 periods. While the two trajectories coincide (rtol 1e-10 here and
    1e-12 there, they separate like e^{lambda1 t}: measured ~1e-7 after 40 periods, 1e-3 after
    100) the running estimates must agree period by period to the tangent accuracy; after that
    they are two finite-time estimates of one exponent, which must agree within their block
    standard errors (measured: 0.0586 +- 0.0032 against 0.0581 +- 0.0046). A 1 % error in a
    stiffness level moves the trajectory by ~1e-2 within a few periods and fails the first check.
    Cost: ~6 s reference (5 one-period solves a period), ~12 s package (compilation included).
    """
    T = ref_period(FIG1["nu"])
    t0 = N_CHAOS_TRANSIENT * T
    y0 = sato_reference(0.08, 1.5, 3.5, 1.0, 7.0, law="trapezoidal", ts=[0.0, t0])[-1]
    ref = sato_lyapunov(FIG1, y0, t0, N_CHAOS)
    r = lyapunov_spectrum(gearjax.SatoModel(**FIG1), jnp.asarray(y0), 0, N_CHAOS, t0=t0,
                          **GEAR)
    _check_consistent(r, N_CHAOS, 2)
    order = np.argsort(-ref.logs.mean(axis=0))
    counts = np.arange(1, N_CHAOS + 1)[:, None]
    ref_running = (np.cumsum(ref.logs, axis=0) / (counts * T))[:, order]
    early = np.abs(np.asarray(r.running)[:N_SHADOW] - ref_running[:N_SHADOW])
    assert np.max(early) < 1e-6, np.max(early)
    lam, lam_ref = float(r.exponents[0]), float(ref.exponents[0])
    assert lam_ref > 4 * float(ref.spread[0]) > 0  # chaotic: positive beyond its uncertainty
    both = math.hypot(float(r.spread[0]), float(ref.spread[0]))
    assert abs(lam - lam_ref) < 4 * both, (lam, lam_ref, both)


@pytest.mark.slow
def test_gear_vmap_over_models_sum_rule():
    # The pure core vmaps over a batch of models (here damping ratios, with contact loss).
    base = GEAR_CASES["trapezoidal"]
    zetas = jnp.array([0.02, 0.08, 0.3])
    cfg = gearjax.IntegrationOptions(TSIT5, 1e-10, 1e-10, refine_events=True)

    @eqx.filter_jit
    def batch(z):
        def one(zeta):
            m = eqx.tree_at(lambda m: m.zeta, base, zeta)
            return lyapunov_points(m, cfg, jnp.zeros(2), 0, N_GEAR)

        return jax.vmap(one)(z)

    r = batch(zetas)
    assert r.exponents.shape == (3, 2) and r.running.shape == (3, N_GEAR, 2)
    np.testing.assert_array_equal(np.asarray(r.status), 0)
    np.testing.assert_allclose(r.sum, -2 * zetas, atol=1e-6, rtol=0)
    # Member 2 (strongly damped, a stable periodic response) equals the unbatched run. (The
    # others are chaotic here: batched and unbatched rounding differ, and finite-time
    # exponents of diverging trajectories differ by ~3e-4.)
    single = lyapunov_spectrum(eqx.tree_at(lambda m: m.zeta, base, zetas[2]), jnp.zeros(2), 0,
                               N_GEAR, options=cfg)
    np.testing.assert_allclose(r.exponents[2], single.exponents, atol=1e-10)
    np.testing.assert_allclose(r.running[2], single.running, atol=1e-10)


def _stable_orbit(model, p, n_transient):
    sec = poincare(model, jnp.zeros(2), n_transient, 3, solver=TSIT5, refine_events=True)
    y = sec.ys[0]
    assert float(jnp.max(jnp.abs(sec.ys[p] - y))) < 1e-9, "orbit not converged"
    return y


@pytest.mark.parametrize(
    "params,p,n_transient",
    [
        # Period 1 with contact loss (the orbit enters the backlash, x < 0 at the section).
        (dict(zeta=0.08, nu=1.5, B=2.0, B0=1.0, eta=7.0, stiffness="trapezoidal"), 1, 1500),
        # Period 2 with back-flank impacts (x < -eta at every other section point).
        (dict(zeta=0.08, nu=1.0, B=2.5, B0=1.0, eta=7.0, stiffness="trapezoidal"), 2, 1500),
    ],
)
def test_floquet_on_stable_orbit(params, p, n_transient):
    """On a stable p-periodic orbit the exponents are ln|mu_i| / pT, with mu_i the eigenvalues of
    the scipy reference's FD monodromy at the reference's orbit (the package's orbit state
    refined by Newton steps on the reference's p-period map)."""
    model = gearjax.SatoModel(**params)
    y_pkg = np.asarray(_stable_orbit(model, p, n_transient))
    pT = p * ref_period(params["nu"])
    y_orbit, residual = refine_orbit(sato_period_map(params), y_pkg, 0.0, pT)
    assert residual < 1e-10
    # The package's orbit is the reference's (the orbit is stable: well conditioned).
    assert np.max(np.abs(y_orbit - y_pkg)) < 1e-8
    mono = sato_monodromy(params, y_orbit, p=p)
    assert mono.fd_error < 1e-8
    mu = mono.multipliers
    assert np.all(np.isreal(mu)) and abs(abs(mu[0]) - abs(mu[1])) > 0.1, mu
    floquet = np.sort(np.log(np.abs(mu)) / pT)[::-1]

    r = lyapunov_spectrum(model, jnp.asarray(y_orbit), 0, N_GEAR, **GEAR)
    lam = np.asarray(r.exponents)
    period = pT / p
    # The Benettin estimate converges like 1/N (the alignment of Q costs a bounded log factor):
    assert np.all(np.abs(lam - floquet) < 5.0 / (N_GEAR * period)), (lam, floquet)
    # ... and once Q is aligned every further period contributes exactly ln|mu_i| / p, so the
    # estimate over the second half equals the reference's Floquet exponents, to the FD error of
    # the reference monodromy (~6e-10 in M; measured difference <= 1.6e-10).
    run = np.asarray(r.running)
    half = N_GEAR // 2
    late = (run[-1] * N_GEAR - run[half - 1] * half) / (N_GEAR - half)
    np.testing.assert_allclose(late, floquet, atol=1e-8, rtol=0)


# -------------------------------------------------------------------------------------------------
# input checks


MODEL = GEAR_CASES["trapezoidal"]


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(n_periods=0), r"n_periods = 0 is out of range; allowed: integer >= 1"),
        (dict(n_periods=2.5), r"n_periods = 2.5 is out of range"),
        (dict(n_transient=-1), r"n_transient = -1 is out of range; allowed: integer >= 0"),
        (dict(n_blocks=0), r"n_blocks = 0 is out of range; allowed: integer >= 1"),
        (dict(period=1.0), r"period = 1.0 is not allowed for a gear model"),
        (dict(args=(1.0,)), r"args = \(1.0,\) is not allowed for a gear model"),
        (dict(y0=jnp.zeros(3)), r"y0 must have shape \(2,\)"),
        (dict(y0=jnp.array([jnp.nan, 0.0])), r"y0 = \[nan, 0.0\] is not finite"),
        (dict(rtol=2.0), r"rtol = 2.0 is out of range; allowed: 0 < rtol < 1"),
    ],
)
def test_bad_input_gear(kwargs, match):
    call = dict(system=MODEL, y0=jnp.zeros(2), n_transient=0, n_periods=10)
    call.update(kwargs)
    with pytest.raises(ValueError, match=match):
        lyapunov_spectrum(**call)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(period=None), r"period = None: a vector field needs"),
        (dict(period=0.0), r"period = 0.0 is out of range; allowed: period > 0"),
        (dict(period=-1.0), r"period = -1.0 is out of range"),
        (dict(period=math.inf), r"period = inf is out of range"),
        (dict(y0=jnp.zeros((3, 1))), r"y0 must be a 1-D state vector of shape \(n,\)"),
        (dict(y0=jnp.zeros(2)), r"must return an array shaped like y0 \(2,\); got \(3,\)"),
        (dict(system=42), r"system = 42 is neither a gearjax model nor a callable"),
    ],
)
def test_bad_input_ode(kwargs, match):
    def field(t, y, args):
        return jnp.stack([y[0], y[0], y[0]])

    call = dict(system=field, y0=jnp.zeros(3), n_transient=0, n_periods=10, period=1.0)
    call.update(kwargs)
    with pytest.raises(ValueError, match=match):
        lyapunov_spectrum(**call)
