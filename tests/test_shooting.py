"""Periodic orbits by shooting: closed forms, an independent reference, and self-consistency.

The monodromy matrix and the Floquet multipliers are checked against central finite differences
of the independent event-driven scipy reference (tests/reference_tangent.py on
tests/reference.py, not gearjax) for orbits crossing the contact switches; that is also the test
that no saltation correction is needed (continuous vector field at x = 0 and x = -eta;
fixed-time jumps of the rectangular stiffness).

All tests use Tsit5 at rtol = atol = 1e-10 (`OPTIONS`; about twice as fast to compile as the
implicit Kvaerno5, and more accurate at rtol = 1e-10 on these problems); one slow test covers
Kvaerno5 with a Newton root finder (the package's default solver before `IntegrationOptions`).
"""

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from reference import linear_floquet_multipliers
from reference import linear_steady_state as ref_linear_steady_state
from reference_tangent import refine_orbit, sato_monodromy, sato_period_map

import gearjax as gj
from gearjax._shooting import (
    ConvergenceError,
    find_periodic_orbit,
    floquet_multipliers,
)

SOLVER = diffrax.Tsit5()
# Tsit5 at rtol = atol = 1e-10, the tolerance these tests were written for (the defaults,
# gj.IntegrationOptions(), are Tsit5 at 1e-9).
OPTIONS = gj.IntegrationOptions(solver=SOLVER, rtol=1e-10, atol=1e-10)
# gearjax.flow is not jitted itself (each eager call re-traces its while loop, ~4 s here).
flow = eqx.filter_jit(gj.flow)
PAPER = dict(nu=1.5, B=3.5, B0=1.0, eta=7.0)


def assert_liouville(orbit, zeta):
    """det M = mu_1 mu_2 = exp(-2 zeta p T) (trace of the Jacobian is -2 zeta everywhere)."""
    pT = float(orbit.period)
    expected = math.exp(-2 * zeta * pT)
    mu = np.asarray(orbit.multipliers)
    assert abs(np.prod(mu).real - expected) < 1e-8 * max(1.0, expected)
    assert abs(np.prod(mu).imag) < 1e-12
    assert abs(np.linalg.det(np.asarray(orbit.monodromy)) - expected) < 1e-8 * max(1.0, expected)


# ---------------------------------------------------------------------------------------------
# Linear case: closed forms


def linear_steady_state(zeta, nu, B, B0, k, theta):
    x, v = ref_linear_steady_state(zeta, k, nu, B, B0, theta, 0.0)
    return np.array([float(x), float(v)])


@pytest.mark.parametrize("periods,segments,theta", [
    (1, 1, 0.0), pytest.param(2, 3, 0.7, marks=pytest.mark.slow)])  # ~16 s; (1, 1) stays
def test_linear_closed_form(periods, segments, theta):
    zeta, nu, B, B0, k = 0.05, 1.3, 0.3, 1.0, 1.0
    model = gj.SatoModel(zeta=zeta, nu=nu, B=B, B0=B0, eta=50.0, theta=theta, stiffness=k)
    orbit = find_periodic_orbit(model, [0.0, 0.0], periods, segments=segments, options=OPTIONS)
    assert bool(orbit.converged) and int(orbit.status) == 0
    assert orbit.periods == periods and orbit.segments == segments
    expected = linear_steady_state(zeta, nu, B, B0, k, theta)
    np.testing.assert_allclose(np.asarray(orbit.y0), expected, rtol=0, atol=1e-9)
    # The affine map converges in one Newton step: three optimistix steps (the guess, the Newton
    # point, and the evaluation after the second, zero, step that passes the Cauchy test).
    assert int(orbit.n_iter) == 3 and float(orbit.residual) < 1e-12
    # Segment states are on the closed-form orbit too.
    pT = periods * 2 * math.pi / nu
    for i, y in enumerate(np.asarray(orbit.segment_states)):
        t = i * pT / segments
        A = B * np.exp(1j * (theta + nu * t)) / (k - nu ** 2 + 2j * zeta * nu)
        np.testing.assert_allclose(y, [B0 / k + A.real, (1j * nu * A).real], atol=1e-9)
    mu_exact = linear_floquet_multipliers(zeta, k, pT)
    mu = np.asarray(orbit.multipliers)
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(mu_exact), rtol=0, atol=1e-9)
    assert bool(orbit.stable)
    assert_liouville(orbit, zeta)


def test_floquet_multipliers_closed_form():
    rng = np.random.default_rng(0)
    for _ in range(20):
        M = rng.normal(size=(2, 2))
        mu = np.asarray(floquet_multipliers(jnp.asarray(M)))
        np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(np.linalg.eigvals(M)),
                                   atol=1e-13)
        assert abs(mu[0]) >= abs(mu[1])
    # Cancellation-free small root.
    M = jnp.asarray([[1e8, 0.0], [0.0, 1e-8]])
    np.testing.assert_allclose(np.asarray(floquet_multipliers(M)), [1e8, 1e-8], rtol=1e-14)


# ---------------------------------------------------------------------------------------------
# Monodromy against an independent integration (no saltation correction needed)

FD_CASES = {
    # unstable period-1 orbit at the paper's Fig. 1 set (crosses x = 0 twice per period)
    "paper-trapezoidal": (dict(zeta=0.08, stiffness="trapezoidal", **PAPER), [-1.07, 0.6]),
    # same with the rectangular law: stiffness jumps at fixed times
    "paper-rectangular": (dict(zeta=0.08, stiffness="rectangular", **PAPER), [-1.15, 0.59]),
    # resonant orbit hitting the back flank too (crosses x = 0 and x = -eta)
    "back-flank-rectangular": (dict(zeta=0.02, nu=0.61, B=0.1, B0=1.0, eta=7.0,
                                    stiffness="rectangular"), [6.2, -3.2]),
}


@pytest.mark.parametrize("case", [
    # ~25 s; the trapezoidal and back-flank cases stay in the default run
    pytest.param(c, marks=pytest.mark.slow) if c == "paper-rectangular" else c
    for c in FD_CASES])
def test_monodromy_against_reference_fd(case):
    params, guess = FD_CASES[case]
    model = gj.SatoModel(**params)
    orbit = find_periodic_orbit(model, guess, options=OPTIONS)
    T = 2 * math.pi / params["nu"]
    y0 = np.asarray(orbit.y0)
    # The orbit crosses the contact switches (each crossing is one located event).
    _, _, stats = flow(model, 0.0, T, orbit.y0, options=OPTIONS)
    n_events = int(stats.num_events)
    assert n_events >= 2
    if case.startswith("back-flank"):
        assert n_events >= 4
    ref = sato_monodromy(params, y0)
    assert ref.fd_error < 1e-6
    # The independent reference also sees a periodic orbit there ...
    assert np.max(np.abs(ref.y_end - y0)) < 1e-8
    # ... and Newton on the reference's own period map stays there.
    y_ref, residual = refine_orbit(sato_period_map(params), y0, 0.0, T)
    assert residual < 1e-10 and np.max(np.abs(y_ref - y0)) < 1e-8
    np.testing.assert_allclose(np.asarray(orbit.monodromy), ref.M, rtol=0, atol=1e-6)
    # The Floquet multipliers against the eigenvalues of the reference's FD monodromy.
    np.testing.assert_allclose(np.sort_complex(np.asarray(orbit.multipliers)),
                               np.sort_complex(ref.multipliers), rtol=0, atol=1e-6)
    assert_liouville(orbit, params["zeta"])


# ---------------------------------------------------------------------------------------------
# Unstable orbits, self-consistency


@pytest.mark.slow
def test_unstable_orbit_past_period_doubling():
    """At the paper's Fig. 1 set the period-1 orbit is unstable (multiplier -1.41)."""
    zeta = 0.08
    model = gj.SatoModel(zeta=zeta, stiffness="trapezoidal", **PAPER)
    orbit = find_periodic_orbit(model, [-1.0, 0.5], options=OPTIONS)
    mu = np.asarray(orbit.multipliers)
    assert not bool(orbit.stable)
    assert mu[0].real < -1.3 and abs(mu[0].imag) == 0
    assert_liouville(orbit, zeta)
    ref = sato_monodromy(dict(zeta=zeta, stiffness="trapezoidal", **PAPER), np.asarray(orbit.y0))
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(ref.multipliers), atol=1e-6)
    # Returns to itself under simulate (one and three periods: unstable, so errors grow).
    # (All Poincare runs of the tests use (300, 8): gearjax.poincare compiles per n_record.)
    T = float(model.period)
    sol = gj.simulate(model, orbit.y0, 3 * T, ts=[0.0, T, 2 * T, 3 * T], options=OPTIONS)
    ys = np.asarray(sol.ys)
    assert np.max(np.abs(ys[1] - ys[0])) < 1e-8
    assert np.max(np.abs(ys[3] - ys[0])) < 1e-7
    # Not reachable by simulation: from the zero state the attractor is elsewhere, and a
    # 1e-6 perturbation along the unstable direction grows like |mu|^n.
    sec = gj.poincare(model, jnp.zeros(2), 300, 8, options=OPTIONS)
    assert np.min(np.linalg.norm(np.asarray(sec.ys) - ys[0], axis=1)) > 0.1
    evals, evecs = np.linalg.eig(np.asarray(orbit.monodromy))
    v = np.real(evecs[:, np.argmax(np.abs(evals))])
    sec = gj.poincare(model, orbit.y0 + 1e-6 * v, 300, 8, options=OPTIONS)
    assert np.min(np.linalg.norm(np.asarray(sec.ys) - ys[0], axis=1)) > 0.1
    # Multiple shooting finds the same orbit.
    orbit4 = find_periodic_orbit(model, [-1.0, 0.5], segments=4, options=OPTIONS)
    np.testing.assert_allclose(np.asarray(orbit4.y0), ys[0], atol=1e-9)
    np.testing.assert_allclose(np.asarray(orbit4.monodromy), np.asarray(orbit.monodromy),
                               atol=1e-8)


@pytest.mark.slow
def test_period_two_orbit_returns_to_itself():
    """The stable period-2 orbit between the first two period doublings (zeta = 0.14)."""
    zeta = 0.14
    model = gj.SatoModel(zeta=zeta, stiffness="trapezoidal", **PAPER)
    sec = gj.poincare(model, jnp.zeros(2), 300, 8, options=OPTIONS)
    orbit = find_periodic_orbit(model, sec.ys[-1], 2, options=OPTIONS)
    assert bool(orbit.stable) and orbit.periods == 2
    T = float(model.period)
    sol = gj.simulate(model, orbit.y0, 2 * T, ts=[0.0, T, 2 * T], options=OPTIONS)
    ys = np.asarray(sol.ys)
    assert np.max(np.abs(ys[2] - ys[0])) < 1e-8
    assert np.max(np.abs(ys[1] - ys[0])) > 0.1  # a genuine period-2 orbit
    assert_liouville(orbit, zeta)
    ref = sato_monodromy(dict(zeta=zeta, stiffness="trapezoidal", **PAPER),
                         np.asarray(orbit.y0), p=2)
    assert np.max(np.abs(ref.y_end - ys[0])) < 1e-8
    np.testing.assert_allclose(np.sort_complex(np.asarray(orbit.multipliers)),
                               np.sort_complex(ref.multipliers), atol=1e-6)
    np.testing.assert_allclose(float(orbit.period), 2 * T, rtol=1e-15)


def test_damped_newton_from_far():
    """From the zero state (residual 2.4) the default damped Newton reaches the unstable orbit
    of the reference (tests/reference_tangent.py), the scipy period map's own fixed point."""
    model = gj.SatoModel(zeta=0.08, stiffness="trapezoidal", **PAPER)
    orbit = find_periodic_orbit(model, [0.0, 0.0], options=OPTIONS)
    assert bool(orbit.converged) and int(orbit.status) == 0
    assert float(orbit.residual) <= 1e-8 * (1 + np.max(np.abs(orbit.y0)))
    assert 3 <= int(orbit.n_iter) < 50
    params = dict(zeta=0.08, stiffness="trapezoidal", **PAPER)
    y_ref, residual = refine_orbit(sato_period_map(params), np.asarray(orbit.y0), 0.0,
                                   2 * math.pi / PAPER["nu"])
    assert residual < 1e-10 and np.max(np.abs(y_ref - np.asarray(orbit.y0))) < 1e-8
    assert "DampedNewton(rtol=1e-08" in orbit.provenance["root_finder"]


def test_not_converged_raises_or_flags():
    model = gj.SatoModel(zeta=0.08, stiffness="trapezoidal", **PAPER)
    with pytest.raises(ConvergenceError, match="did not converge"):
        find_periodic_orbit(model, [3.0, 3.0], max_iter=1, options=OPTIONS)
    # Out of budget is a flag with throw=False, not an exception (optimistix's throw=False).
    orbit = find_periodic_orbit(model, [3.0, 3.0], max_iter=1, options=OPTIONS, throw=False)
    assert not bool(orbit.converged) and int(orbit.n_iter) == 1
    # The same solve with a budget of 2 steps (the guess and one Newton step from it) is still
    # far from the orbit: not converged either.
    orbit = find_periodic_orbit(model, [-1.0, 0.5], max_iter=2, options=OPTIONS, throw=False)
    assert not bool(orbit.converged) and int(orbit.n_iter) == 2
    assert float(orbit.residual) > 1e-8


@pytest.mark.slow  # 40 s: three more compilations of the shooting solve (root_solve's own
# solver test stays in the default run)
def test_user_root_finder():
    """A root finder passed by the user is the one used (its step counts differ and the
    provenance names it), and optimistix's Newton and Levenberg-Marquardt find the orbit of
    the default damped Newton to 1e-9."""
    model = gj.SatoModel(zeta=0.08, stiffness="trapezoidal", **PAPER)
    default = find_periodic_orbit(model, [-1.0, 0.5], options=OPTIONS)
    orbits = {name: find_periodic_orbit(model, [-1.0, 0.5], options=OPTIONS, root_finder=rf)
              for name, rf in (("Newton", optx.Newton(rtol=1e-9, atol=1e-9)),
                               ("LevenbergMarquardt", optx.LevenbergMarquardt(1e-9, 1e-9)))}
    for name, orbit in orbits.items():
        assert bool(orbit.converged)
        assert orbit.provenance["root_finder"].startswith(name + "(rtol=1e-09")
        np.testing.assert_allclose(np.asarray(orbit.y0), np.asarray(default.y0), rtol=0,
                                   atol=1e-9)
        np.testing.assert_allclose(np.asarray(orbit.monodromy), np.asarray(default.monodromy),
                                   rtol=0, atol=1e-8)
    # Levenberg-Marquardt's trust region takes more (cheaper to reject) trial steps.
    assert int(orbits["LevenbergMarquardt"].n_iter) > int(default.n_iter)
    for bad in ("newton", optx.Newton, diffrax.Tsit5()):
        with pytest.raises(ValueError, match="root_finder = .* is not an optimistix solver"):
            find_periodic_orbit(model, [-1.0, 0.5], options=OPTIONS, root_finder=bad)


@pytest.mark.slow  # ~14 s; the default run keeps the default Newton's shooting tests
def test_root_solve_any_solver_and_final_state():
    """`root_solve` on a closed form: the root of (y0^2 + y1 - 2, y0 - y1^3) is (1, 1), with
    Jacobian [[2, 1], [1, -3]]. Every kind of optimistix solver works through its custom JVP
    (a reverse-mode minimiser, BFGS, included). Canary on optimistix's internals: for the
    Gauss-Newton family the residual, Jacobian and aux at the solution are read from the final
    solver state (no second evaluation, no second copy of the flow to compile); None here
    would mean that optimistix changed its state layout."""
    from gearjax._newton import _final_from_state, root_solve

    def fn(y, c):
        return jnp.stack([y[0] ** 2 + y[1] - c, y[0] - y[1] ** 3]), jnp.sum(y)

    y0, c = jnp.array([1.3, 0.4]), jnp.array(2.0)
    for solver in (gj.DampedNewton(1e-12, 1e-12), optx.LevenbergMarquardt(1e-12, 1e-12),
                   optx.Dogleg(1e-12, 1e-12), optx.Newton(1e-12, 1e-12),
                   optx.BFGS(1e-12, 1e-12)):
        sol = root_solve(fn, y0, solver, max_steps=200, args=c, has_aux=True,
                         accept=lambda y, f: jnp.linalg.norm(f) < 1e-10)
        assert bool(sol.converged), solver
        np.testing.assert_allclose(np.asarray(sol.value), [1.0, 1.0], atol=1e-9)
        np.testing.assert_allclose(np.asarray(sol.jacobian), [[2.0, 1.0], [1.0, -3.0]],
                                   atol=1e-8)
        assert abs(float(sol.aux) - 2.0) < 1e-9 and float(sol.residual_norm) < 1e-10
    for solver, fast in ((gj.DampedNewton(1e-12, 1e-12), True),
                         (optx.LevenbergMarquardt(1e-12, 1e-12), True),
                         (optx.Newton(1e-12, 1e-12), False)):
        sol = optx.root_find(fn, solver, y0, c, has_aux=True)
        final = _final_from_state(solver, sol, y0, fn, c)
        assert (final is not None) == fast, solver
        if fast:
            np.testing.assert_allclose(np.asarray(final[1]), np.asarray(fn(sol.value, c)[0]),
                                       atol=1e-15)


def test_option_checks():
    model = gj.SatoModel(zeta=0.08, stiffness="trapezoidal", **PAPER)
    with pytest.raises(ValueError, match="periods"):
        find_periodic_orbit(model, [0.0, 0.0], 0)
    with pytest.raises(ValueError, match="segments"):
        find_periodic_orbit(model, [0.0, 0.0], segments=0)
    with pytest.raises(ValueError, match="y0_guess"):
        find_periodic_orbit(model, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="newton_tol"):
        find_periodic_orbit(model, [0.0, 0.0], newton_tol=-1.0)
    with pytest.warns(UserWarning, match="stall"):
        find_periodic_orbit(model, [3.0, 3.0], newton_tol=1e-12, max_iter=1, options=OPTIONS,
                            throw=False)


@pytest.mark.slow
def test_implicit_solver_closed_form():
    """The implicit Kvaerno5 (with a Newton root finder) at tighter tolerances, linear case."""
    zeta, nu, B, B0, k = 0.05, 1.3, 0.3, 1.0, 1.0
    model = gj.SatoModel(zeta=zeta, nu=nu, B=B, B0=B0, eta=50.0, stiffness=k)
    kvaerno5 = diffrax.Kvaerno5(root_finder=diffrax.with_stepsize_controller_tols(optx.Newton)())
    orbit = find_periodic_orbit(model, [0.0, 0.0], rtol=1e-12, atol=1e-12, newton_tol=1e-9,
                                solver=kvaerno5)
    np.testing.assert_allclose(np.asarray(orbit.y0), linear_steady_state(zeta, nu, B, B0, k, 0.0),
                               atol=1e-9)
    assert_liouville(orbit, zeta)
