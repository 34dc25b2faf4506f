"""Tests of tests/reference_tangent.py: the reference's FD monodromy and its QR Lyapunov exponents.

Each function is checked against a closed form where one exists (constant stiffness and no contact
loss: the monodromy is expm(A pT), the multipliers exp((-zeta +- i sqrt(k0 - zeta^2)) pT), the
exponents -zeta +- Re sqrt(zeta^2 - k0)), against the Liouville identity det M = exp(-2 zeta pT)
on orbits that cross the contact switches, and against the other reference (Müller at a = b = 0
is the Sato model with the rectangular law).  A 1 % change of a parameter is shown to fail each
closed-form comparison, so the tolerances are tight enough to see a wrong model.

No gearjax, no jax: this is a test of the oracle.
"""

import math

import numpy as np
import pytest
from reference import linear_floquet_multipliers, linear_steady_state, period, sato_reference
from reference_tangent import (
    fd_jacobian,
    muller_monodromy,
    qr_lyapunov,
    refine_orbit,
    sato_lyapunov,
    sato_monodromy,
    sato_period_map,
)
from scipy.linalg import expm

# Constant stiffness, large backlash, small forcing: the response never loses contact.
LINEAR = dict(zeta=0.05, nu=1.3, B=0.3, B0=1.0, eta=50.0, stiffness=1.0)
# Overdamped (zeta^2 > k0): two distinct real multipliers.
OVERDAMPED = dict(zeta=0.3, nu=1.3, B=0.002, B0=1.0, eta=50.0, stiffness=0.05)
# The paper's Fig. 1 set (chaotic) and a stable period-1 orbit with contact loss.
FIG1 = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal")
PERIOD1 = dict(zeta=0.08, nu=1.5, B=2.0, B0=1.0, eta=7.0, stiffness="trapezoidal")


def _linear_state(params, t=0.0):
    x, v = linear_steady_state(params["zeta"], params["stiffness"], params["nu"], params["B"],
                               params["B0"], 0.0, t)
    return np.array([float(x), float(v)])


def _linear_monodromy(zeta, k0, span):
    return expm(np.array([[0.0, 1.0], [-k0, -2.0 * zeta]]) * span)


def test_fd_jacobian_of_a_smooth_map():
    def f(y):
        return np.array([math.sin(y[0]) * y[1], y[0] ** 3 + math.exp(y[1])])

    y = np.array([0.7, -0.3])
    exact = np.array([[math.cos(0.7) * -0.3, math.sin(0.7)], [3 * 0.7 ** 2, math.exp(-0.3)]])
    J, err = fd_jacobian(f, y, 1e-5)
    np.testing.assert_allclose(J, exact, atol=1e-9)
    assert 0 < err < 1e-8


@pytest.mark.parametrize("p", [1, 2])
def test_monodromy_linear_closed_form(p):
    T = period(LINEAR["nu"])
    y0 = _linear_state(LINEAR)
    m = sato_monodromy(LINEAR, y0, p=p)
    assert m.fd_error < 1e-9
    # The orbit is the closed-form steady state ...
    np.testing.assert_allclose(m.y_end, y0, atol=1e-10)
    # ... its monodromy expm(A pT), multipliers and determinant the closed forms.
    np.testing.assert_allclose(m.M, _linear_monodromy(0.05, 1.0, p * T), atol=1e-9)
    mu = linear_floquet_multipliers(0.05, 1.0, p * T)
    np.testing.assert_allclose(np.sort_complex(m.multipliers), np.sort_complex(mu), atol=1e-9)
    assert abs(np.linalg.det(m.M) - math.exp(-2 * 0.05 * p * T)) < 1e-9
    # It can fail: a 1 % larger damping ratio is seen at this tolerance.
    wrong = sato_monodromy(dict(LINEAR, zeta=0.0505), y0, p=p, check=False)
    assert np.max(np.abs(wrong.M - _linear_monodromy(0.05, 1.0, p * T))) > 1e-4
    # The monodromy of a linear system does not depend on the state (the forcing drops out).
    far = sato_monodromy(LINEAR, y0 + np.array([0.3, -0.2]), t0=0.4 * T, p=p, check=False)
    np.testing.assert_allclose(far.M, m.M, atol=1e-9)


def test_monodromy_liouville_across_contact_switches():
    # A stable period-1 orbit that enters the backlash every period (two contact switches).
    T = period(PERIOD1["nu"])
    ys, events = sato_reference(0.08, 1.5, 2.0, 1.0, 7.0, ts=T * np.arange(0, 301, 100),
                                return_events=True)
    y, res = refine_orbit(sato_period_map(PERIOD1), ys[-1], 0.0, T)
    assert res < 1e-10
    _, ev = sato_reference(0.08, 1.5, 2.0, 1.0, 7.0, y0=y, ts=[0.0, T], return_events=True)
    assert len(ev) >= 2 and 0 in ev.to_region
    m = sato_monodromy(PERIOD1, y)
    assert m.fd_error < 1e-8
    assert abs(np.linalg.det(m.M) - math.exp(-2 * 0.08 * T)) < 1e-8
    # A stable orbit: both multipliers inside the unit circle.
    assert np.all(np.abs(m.multipliers) < 1)
    # Step sizes 1e-4 and 1e-6 give the same matrix (the period map is smooth across the
    # transversal switches; the FD error is ~tol/h + h^2).
    for h in (1e-4, 1e-6):
        np.testing.assert_allclose(sato_monodromy(PERIOD1, y, h=h, check=False).M, m.M,
                                   atol=1e-7)


def test_muller_monodromy_equals_sato_rectangular():
    # No relief, no lead error, no pitch error, pair stiffness (0.5, 0.6): the Müller mesh
    # force is the Sato force with the rectangular law (2 x 0.5 in double, 0.6 in single contact).
    sato = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="rectangular")
    muller = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, a=0.0, b=0.0,
                  pitch_errors=(0.0,), pair_stiffness=(0.5, 0.6))
    y0 = np.array([-1.15, 0.59])  # near the unstable period-1 orbit (crosses x = 0 twice)
    ms = sato_monodromy(sato, y0)
    mm = muller_monodromy(muller, y0)
    assert ms.fd_error < 1e-7 and mm.fd_error < 1e-7
    np.testing.assert_allclose(mm.y_end, ms.y_end, atol=1e-9)
    np.testing.assert_allclose(mm.M, ms.M, atol=1e-6)
    T = period(1.5)
    assert abs(np.linalg.det(mm.M) - math.exp(-2 * 0.08 * T)) < 1e-7
    # With tip relief the model differs (so the comparison could fail), but Liouville holds.
    relief = muller_monodromy(dict(muller, a=1.0), y0)
    assert np.max(np.abs(relief.M - ms.M)) > 1e-3
    assert abs(np.linalg.det(relief.M) - math.exp(-2 * 0.08 * T)) < 1e-7


@pytest.mark.parametrize("params", [LINEAR, OVERDAMPED], ids=["underdamped", "overdamped"])
def test_qr_lyapunov_linear_closed_form(params):
    zeta, k0 = params["zeta"], params["stiffness"]
    T = period(params["nu"])
    n = 60
    est = sato_lyapunov(params, _linear_state(params), 0.0, n, check=True)
    root = math.sqrt(max(zeta ** 2 - k0, 0.0))
    exact = np.array([-zeta + root, -zeta - root])
    # The QR estimate converges like 1/N (the frame's alignment costs a bounded log factor).
    assert np.all(np.abs(est.exponents - exact) < 1.0 / (n * T)), (est.exponents, exact)
    # The sum is the log-determinant of the FD Jacobians: -2 zeta to the FD accuracy.
    assert abs(est.exponents.sum() + 2 * zeta) < 1e-8
    if root > 0:  # real distinct multipliers: once aligned, every period gives them exactly
        late = est.logs[n // 2:].mean(axis=0) / T
        np.testing.assert_allclose(np.sort(late)[::-1], exact, atol=1e-8)
    # It can fail: with 1 % more damping the sum is off by 2e-2 zeta, far above 1e-8.
    wrong = sato_lyapunov(dict(params, zeta=1.01 * zeta), _linear_state(params), 0.0, 4)
    assert abs(wrong.exponents.sum() + 2 * zeta) > 1e-2 * zeta


def test_qr_lyapunov_generic_map():
    # A linear map with known exponents (per unit time tau = 2): log(3)/2 and log(0.5)/2.
    # From the fixed point 0, so the state stays bounded and the differences exact.
    A = np.array([[3.0, 1.0], [0.0, 0.5]])
    est = qr_lyapunov(lambda y, ta, tb: A @ y, np.zeros(2), 0.0, 2.0, 40, h=1e-3)
    np.testing.assert_allclose(est.exponents, [math.log(3) / 2, math.log(0.5) / 2], atol=1e-12)
    with pytest.raises(ValueError, match="n_periods = 0"):
        qr_lyapunov(lambda y, ta, tb: y, np.zeros(2), 0.0, 1.0, 0)


def test_qr_lyapunov_periodic_orbit_equals_floquet():
    # Along a stable period-1 orbit with contact loss the exponents are ln|mu_i| / T of the FD
    # monodromy; once the frame is aligned every period contributes exactly those.
    T = period(PERIOD1["nu"])
    y, _ = refine_orbit(sato_period_map(PERIOD1), [-0.0722, 0.5529], 0.0, T)
    m = sato_monodromy(PERIOD1, y)
    floquet = np.sort(np.log(np.abs(m.multipliers)) / T)[::-1]
    est = sato_lyapunov(PERIOD1, y, 0.0, 40)
    late = est.logs[20:].mean(axis=0) / T
    np.testing.assert_allclose(np.sort(late)[::-1], floquet, atol=1e-7)


# Slow: ~17 s; the default run keeps test_lyapunov's chaotic lambda_1 against this reference
@pytest.mark.slow
def test_qr_lyapunov_chaotic_is_positive():
    # Fig. 1 of the paper: chaotic.  150 periods after a 100-period transient (~7 s).
    T = period(FIG1["nu"])
    y0 = sato_reference(0.08, 1.5, 3.5, 1.0, 7.0, ts=[0.0, 100 * T])[-1]
    est = sato_lyapunov(FIG1, y0, 100 * T, 150)
    assert est.exponents[0] > 0.02 and est.exponents[0] > 4 * est.spread[0], est.exponents
    assert abs(est.exponents.sum() + 2 * 0.08) < 1e-6
