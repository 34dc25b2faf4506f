"""Periodic orbits by shooting: closed forms, an independent reference, and self-consistency.

The monodromy matrix is checked against central finite differences of an independent
event-driven scipy integration (written below, not gearjax) for orbits crossing the contact
switches; that is also the test that no saltation correction is needed (continuous vector field
at x = 0 and x = -eta; fixed-time jumps of the rectangular stiffness).

All tests use Tsit5 (about twice as fast to compile as the default Kvaerno5, and more accurate
at rtol = 1e-10 on these problems); one slow test covers the default solver.
"""

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import gearjax as gj
from gearjax._shooting import (
    ConvergenceError,
    find_periodic_orbit,
    floquet_multipliers,
)

SOLVER = diffrax.Tsit5()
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
# An independent reference: piecewise DOP853 with the contact region carried explicitly.


def _piece_offsets(law, T, eps):
    t2 = (eps - 1.0) * T
    if law == "trapezoidal":
        return [0.0, 0.1 * t2, 0.9 * t2, t2, T]
    if law == "rectangular":
        return [0.0, t2, T]
    raise ValueError(law)


def _piece_stiffness(law, j, T, eps):
    t2 = (eps - 1.0) * T
    if law == "trapezoidal":
        return [lambda c: 4 * c / t2 + 0.6, lambda c: 1.0, lambda c: -4 * c / t2 + 4.6,
                lambda c: 0.6][j]
    return [lambda c: 1.0, lambda c: 0.6][j]


def reference_flow(zeta, nu, B, B0, eta, law, y0, t1, eps=1.5, tol=1e-12):
    """x'' + 2 zeta x' + k(t) g(x) = B cos(nu t) + B0 from t = 0 to t1 (scipy only).

    Time is cut at every stiffness breakpoint; inside a piece the region r (+1 drive contact,
    0 separated, -1 back contact) is fixed and the right-hand side is the region's affine law;
    terminal events at x = 0 and x = -eta end the solve and switch the region.
    """
    T = 2 * math.pi / nu
    offs = _piece_offsets(law, T, eps)
    y = np.array(y0, float)
    x, v = y
    if x > 0 or (x == 0 and v >= 0):
        region = 1
    elif x < -eta or (x == -eta and v <= 0):
        region = -1
    else:
        region = 0
    t, n = 0.0, 0
    while t < t1:
        for j in range(len(offs) - 1):
            b = min(n * T + offs[j + 1], t1)
            if b <= t:
                continue
            kf = _piece_stiffness(law, j, T, eps)
            while t < b:
                base = n * T

                def rhs(s, yy, region=region, kf=kf, base=base):
                    g = yy[0] if region == 1 else (yy[0] + eta if region == -1 else 0.0)
                    return [yy[1], B * math.cos(nu * s) + B0 - 2 * zeta * yy[1]
                            - kf(s - base) * g]

                events = []  # (event function, new region)
                if region == 1:
                    events.append((lambda s, yy: yy[0], 0, -1))
                elif region == 0:
                    events.append((lambda s, yy: yy[0], 1, +1))
                    events.append((lambda s, yy: yy[0] + eta, -1, -1))
                else:
                    events.append((lambda s, yy: yy[0] + eta, 0, +1))
                fns = []
                for fn, _, direction in events:
                    fn.terminal, fn.direction = True, direction
                    fns.append(fn)
                sol = solve_ivp(rhs, (t, b), y, method="DOP853", rtol=tol, atol=tol, events=fns)
                if sol.status == 1:
                    which = next(i for i, te in enumerate(sol.t_events) if len(te))
                    t, y = sol.t_events[which][0], sol.y_events[which][0].copy()
                    region = events[which][1]
                else:
                    t, y = b, sol.y[:, -1].copy()
            if t >= t1:
                break
        n += 1
    return y


def reference_monodromy(params, y0, T, h=1e-5):
    def phi(y):
        return reference_flow(params["zeta"], params["nu"], params["B"], params["B0"],
                              params["eta"], params["stiffness"], y, T)

    cols = [(phi(y0 + h * e) - phi(y0 - h * e)) / (2 * h) for e in np.eye(2)]
    return np.stack(cols, axis=1), phi(y0)


# ---------------------------------------------------------------------------------------------
# Linear case: closed forms


def linear_steady_state(zeta, nu, B, B0, k, theta):
    A = B * np.exp(1j * theta) / (k - nu ** 2 + 2j * zeta * nu)
    return np.array([B0 / k + A.real, (1j * nu * A).real])


@pytest.mark.parametrize("periods,segments,theta", [(1, 1, 0.0), (2, 3, 0.7)])
def test_linear_closed_form(periods, segments, theta):
    zeta, nu, B, B0, k = 0.05, 1.3, 0.3, 1.0, 1.0
    model = gj.SatoModel(zeta=zeta, nu=nu, B=B, B0=B0, eta=50.0, theta=theta, stiffness=k)
    orbit = find_periodic_orbit(model, [0.0, 0.0], periods, segments=segments, solver=SOLVER)
    assert bool(orbit.converged) and int(orbit.status) == 0
    assert orbit.periods == periods and orbit.segments == segments
    expected = linear_steady_state(zeta, nu, B, B0, k, theta)
    np.testing.assert_allclose(np.asarray(orbit.y0), expected, rtol=0, atol=1e-9)
    # The affine map converges in one Newton step (+ the polishing one).
    hist = orbit.newton_history
    assert hist.shape == (int(orbit.n_iter) + 1,) and hist[-1] < 1e-12 and hist[0] > 0.1
    # Segment states are on the closed-form orbit too.
    pT = periods * 2 * math.pi / nu
    for i, y in enumerate(np.asarray(orbit.segment_states)):
        t = i * pT / segments
        A = B * np.exp(1j * (theta + nu * t)) / (k - nu ** 2 + 2j * zeta * nu)
        np.testing.assert_allclose(y, [B0 / k + A.real, (1j * nu * A).real], atol=1e-9)
    omega = math.sqrt(k - zeta ** 2)
    mu_exact = np.exp((-zeta + 1j * omega * np.array([1, -1])) * pT)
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


@pytest.mark.parametrize("case", list(FD_CASES))
def test_monodromy_against_reference_fd(case):
    params, guess = FD_CASES[case]
    model = gj.SatoModel(**params)
    orbit = find_periodic_orbit(model, guess, solver=SOLVER)
    T = 2 * math.pi / params["nu"]
    y0 = np.asarray(orbit.y0)
    # The orbit crosses the contact switches (each crossing is one located event).
    _, _, stats = flow(model, 0.0, T, orbit.y0, solver=SOLVER)
    n_events = int(stats.num_events)
    assert n_events >= 2
    if case.startswith("back-flank"):
        assert n_events >= 4
    M_ref, y_ref = reference_monodromy(params, y0, T)
    # The independent reference also sees a periodic orbit there.
    assert np.max(np.abs(y_ref - y0)) < 1e-8
    np.testing.assert_allclose(np.asarray(orbit.monodromy), M_ref, rtol=0, atol=1e-6)
    assert_liouville(orbit, params["zeta"])


# ---------------------------------------------------------------------------------------------
# Unstable orbits, self-consistency


@pytest.mark.slow
def test_unstable_orbit_past_period_doubling():
    """At the paper's Fig. 1 set the period-1 orbit is unstable (multiplier -1.41)."""
    zeta = 0.08
    model = gj.SatoModel(zeta=zeta, stiffness="trapezoidal", **PAPER)
    orbit = find_periodic_orbit(model, [-1.0, 0.5], solver=SOLVER)
    mu = np.asarray(orbit.multipliers)
    assert not bool(orbit.stable)
    assert mu[0].real < -1.3 and abs(mu[0].imag) == 0
    assert_liouville(orbit, zeta)
    # Returns to itself under simulate (one and three periods: unstable, so errors grow).
    # (All Poincare runs of the tests use (300, 8): gearjax.poincare compiles per n_record.)
    T = float(model.period)
    sol = gj.simulate(model, orbit.y0, 3 * T, ts=[0.0, T, 2 * T, 3 * T], solver=SOLVER)
    ys = np.asarray(sol.ys)
    assert np.max(np.abs(ys[1] - ys[0])) < 1e-8
    assert np.max(np.abs(ys[3] - ys[0])) < 1e-7
    # Not reachable by simulation: from the zero state the attractor is elsewhere, and a
    # 1e-6 perturbation along the unstable direction grows like |mu|^n.
    sec = gj.poincare(model, jnp.zeros(2), 300, 8, solver=SOLVER)
    assert np.min(np.linalg.norm(np.asarray(sec.ys) - ys[0], axis=1)) > 0.1
    evals, evecs = np.linalg.eig(np.asarray(orbit.monodromy))
    v = np.real(evecs[:, np.argmax(np.abs(evals))])
    sec = gj.poincare(model, orbit.y0 + 1e-6 * v, 300, 8, solver=SOLVER)
    assert np.min(np.linalg.norm(np.asarray(sec.ys) - ys[0], axis=1)) > 0.1
    # Multiple shooting finds the same orbit.
    orbit4 = find_periodic_orbit(model, [-1.0, 0.5], segments=4, solver=SOLVER)
    np.testing.assert_allclose(np.asarray(orbit4.y0), ys[0], atol=1e-9)
    np.testing.assert_allclose(np.asarray(orbit4.monodromy), np.asarray(orbit.monodromy),
                               atol=1e-8)


@pytest.mark.slow
def test_period_two_orbit_returns_to_itself():
    """The stable period-2 orbit between the first two period doublings (zeta = 0.14)."""
    zeta = 0.14
    model = gj.SatoModel(zeta=zeta, stiffness="trapezoidal", **PAPER)
    sec = gj.poincare(model, jnp.zeros(2), 300, 8, solver=SOLVER)
    orbit = find_periodic_orbit(model, sec.ys[-1], 2, solver=SOLVER)
    assert bool(orbit.stable) and orbit.periods == 2
    T = float(model.period)
    sol = gj.simulate(model, orbit.y0, 2 * T, ts=[0.0, T, 2 * T], solver=SOLVER)
    ys = np.asarray(sol.ys)
    assert np.max(np.abs(ys[2] - ys[0])) < 1e-8
    assert np.max(np.abs(ys[1] - ys[0])) > 0.1  # a genuine period-2 orbit
    assert_liouville(orbit, zeta)
    np.testing.assert_allclose(float(orbit.period), 2 * T, rtol=1e-15)


def test_history_and_damping():
    model = gj.SatoModel(zeta=0.08, stiffness="trapezoidal", **PAPER)
    orbit = find_periodic_orbit(model, [0.0, 0.0], solver=SOLVER)
    h = orbit.newton_history
    assert bool(orbit.converged)
    assert np.all(np.isfinite(h)) and h[-1] <= 1e-8 * (1 + np.max(np.abs(orbit.y0)))
    assert np.all(np.diff(h) < 0)  # the damped iteration decreases the residual monotonically
    assert np.all(np.isnan(np.asarray(orbit.history)[len(h):]))


def test_not_converged_raises_or_flags():
    model = gj.SatoModel(zeta=0.08, stiffness="trapezoidal", **PAPER)
    with pytest.raises(ConvergenceError, match="did not converge"):
        find_periodic_orbit(model, [3.0, 3.0], max_iter=1, solver=SOLVER)
    orbit = find_periodic_orbit(model, [3.0, 3.0], max_iter=1, solver=SOLVER, throw=False)
    assert not bool(orbit.converged) and int(orbit.n_iter) <= 1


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
        find_periodic_orbit(model, [3.0, 3.0], newton_tol=1e-12, max_iter=1, solver=SOLVER,
                            throw=False)


@pytest.mark.slow
def test_default_solver_closed_form():
    """The default (Kvaerno5) solver at tighter tolerances, linear case."""
    zeta, nu, B, B0, k = 0.05, 1.3, 0.3, 1.0, 1.0
    model = gj.SatoModel(zeta=zeta, nu=nu, B=B, B0=B0, eta=50.0, stiffness=k)
    orbit = find_periodic_orbit(model, [0.0, 0.0], rtol=1e-12, atol=1e-12, newton_tol=1e-9)
    np.testing.assert_allclose(np.asarray(orbit.y0), linear_steady_state(zeta, nu, B, B0, k, 0.0),
                               atol=1e-9)
    assert_liouville(orbit, zeta)
