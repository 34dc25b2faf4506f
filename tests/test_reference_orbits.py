"""Tests of tests/reference_orbits.py: orbit checks and switching-function minima of the references.

Against closed forms (the linear case, constant stiffness: the steady state, its Floquet
multipliers exp((-zeta +- i sqrt(k0 - zeta^2)) T), the minimum of x and its time, the grazing
amplitude B at which min x = 0), against the other reference (Müller at a = b = 0 is the Sato
model with the rectangular law) and against brute force (the minimum as the least of a fine grid
of integration end points, with the switching functions written out here from
``reference_muller.deviation`` per time rather than per piece). The grazing amplitude is shown to
separate orbits that keep contact from orbits that lose it (a 0.1 % change of B flips the sign of
min x), so a wrong grazing formula fails.

No gearjax, no jax: this is a test of the oracle.
"""

import math

import numpy as np
import pytest
from reference import linear_floquet_multipliers, linear_steady_state, period, sato_reference
from reference_muller import MullerParams, deviation, muller_reference, teeth_in_mesh
from reference_orbits import (
    linear_amplitude,
    linear_grazing_B,
    linear_grazing_time,
    linear_minimum,
    linear_orbit_state,
    orbit_check,
    switching_minima,
)
from reference_tangent import sato_monodromy

FIG1 = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal")
FIG8 = dict(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0, a=20.0, b=2.0)  # Müller, Fig. 8


def _mod_distance(a, b, T):
    """Distance of ``a`` and ``b`` on the circle of circumference ``T``."""
    d = math.fmod(a - b, T)
    return min(abs(d), T - abs(d))


# ---------------------------------------------------------------------------------------------
# The linear case: closed forms


LINEAR_CASES = [  # (nu, zeta, k0, B0, theta, periods, t0)
    (1.3, 0.05, 1.0, 1.0, 0.0, 1, 0.0),
    (0.7, 0.1, 1.4, 0.8, 0.7, 2, 1.1),
]


@pytest.mark.parametrize("nu,zeta,k0,B0,theta", [c[:5] for c in LINEAR_CASES])
def test_linear_grazing_closed_form(nu, zeta, k0, B0, theta):
    """The grazing B and time against the reference's complex-form steady state on a grid."""
    T = 2 * math.pi / nu
    B = linear_grazing_B(nu, zeta, k0, B0)
    t_g, y_g = linear_grazing_time(nu, zeta, k0, B0, theta)
    assert 0.0 <= t_g < T
    np.testing.assert_allclose(y_g, [0.0, 0.0], rtol=0, atol=1e-14)
    ts = np.linspace(0.0, T, 200001)
    x, _ = linear_steady_state(zeta, k0, nu, B, B0, theta, ts)
    i = int(np.argmin(x))
    assert abs(x[i]) < 1e-9  # grid spacing 3e-5: x - min <= x'' dt^2 / 8
    assert _mod_distance(ts[i], t_g, T) <= ts[1]
    # 0.1 % either side: the minimum changes sign (the formula is the boundary).
    for f, sign in ((1 - 1e-3, 1.0), (1 + 1e-3, -1.0)):
        x, _ = linear_steady_state(zeta, k0, nu, f * B, B0, theta, ts)
        assert sign * x.min() > 0.9e-3 * B0 / k0
    # The amplitude/phase form of linear_minimum against the complex form, at another B.
    x_min, t_min = linear_minimum(nu, zeta, k0, -0.4 * B, B0, theta)
    x, _ = linear_steady_state(zeta, k0, nu, -0.4 * B, B0, theta, ts)
    assert abs(x_min - x.min()) < 1e-9 and _mod_distance(ts[np.argmin(x)], t_min, T) <= ts[1]
    G, _ = linear_amplitude(nu, zeta, k0)
    assert abs(G * B - B0 / k0) < 1e-15


@pytest.mark.parametrize("nu,zeta,k0,B0,theta,periods,t0", LINEAR_CASES)
def test_linear_grazing_on_reference(nu, zeta, k0, B0, theta, periods, t0):
    """At the closed-form grazing B the Sato reference (stiffness k0) closes the closed-form
    orbit and its minimum of x is 0 to 1e-10, at the closed-form time."""
    T = 2 * math.pi / nu
    B = linear_grazing_B(nu, zeta, k0, B0)
    params = dict(zeta=zeta, nu=nu, B=B, B0=B0, eta=3.0, theta=theta, stiffness=k0)
    y0 = linear_orbit_state(nu, zeta, k0, B, B0, theta, t0)
    c = orbit_check("sato", params, y0, periods=periods, t0=t0, monodromy=False)
    assert c.closure < 1e-11  # measured 5e-13
    assert abs(c.h_s.value) < 1e-10 and c.h_s.kind == "interior"  # measured 3e-13
    assert t0 <= c.h_s.time <= t0 + periods * T
    t_g, y_g = linear_grazing_time(nu, zeta, k0, B0, theta)
    assert _mod_distance(c.h_s.time, t_g, T) < 1e-9
    np.testing.assert_allclose(c.h_s.state, y_g, rtol=0, atol=1e-10)
    # The back flank is eta further off: h_b = x + eta has its minimum at the same place.
    assert abs(c.h_b.value - 3.0) < 1e-10 and abs(c.h_b.time - c.h_s.time) < 1e-9


def test_linear_below_grazing_multipliers_and_minimum():
    """Clear of contact (B = 0.6 B_graze): FD multipliers, the minimum and its time."""
    nu, zeta, k0, B0 = 1.3, 0.05, 1.0, 1.0
    B = 0.6 * linear_grazing_B(nu, zeta, k0, B0)
    params = dict(zeta=zeta, nu=nu, B=B, B0=B0, eta=50.0, stiffness=k0)
    y0 = linear_orbit_state(nu, zeta, k0, B, B0)
    c = orbit_check("sato", params, y0)
    T = period(nu)
    assert c.closure < 1e-11 and c.fd_error < 1e-6
    mu = linear_floquet_multipliers(zeta, k0, T)
    np.testing.assert_allclose(sorted(c.multipliers, key=np.imag), sorted(mu, key=np.imag),
                               rtol=0, atol=1e-7)
    x_min, t_min = linear_minimum(nu, zeta, k0, B, B0)
    assert x_min > 0.39 * B0 / k0  # 0.4 = 1 - 0.6 of the way to grazing
    assert abs(c.h_s.value - x_min) < 1e-10 and _mod_distance(c.h_s.time, t_min, T) < 1e-9
    assert abs(c.h_b.value - (x_min + 50.0)) < 1e-10


def test_linear_grazing_separates_contact_loss():
    """0.1 % below the grazing B the reference's orbit keeps contact (min x ~ +1e-3), 0.1 % above
    it loses contact (min x < 0): the closed form is the boundary. The orbits are the reference's
    own (Newton on its period map from the closed-form state)."""
    nu, zeta, k0, B0 = 1.3, 0.05, 1.0, 1.0
    Bg = linear_grazing_B(nu, zeta, k0, B0)
    mins = {}
    for f in (1 - 1e-3, 1 + 1e-3):
        params = dict(zeta=zeta, nu=nu, B=f * Bg, B0=B0, eta=50.0, stiffness=k0)
        y0 = linear_orbit_state(nu, zeta, k0, f * Bg, B0)
        c = orbit_check("sato", params, y0, refine=True, monodromy=False)
        assert c.refine_residual < 1e-11 and c.closure < 1e-11
        mins[f] = c.h_s.value
    assert abs(mins[1 - 1e-3] - 1e-3 * B0 / k0) < 1e-10  # still the linear orbit
    assert mins[1 + 1e-3] < -0.5e-3 * B0 / k0


# ---------------------------------------------------------------------------------------------
# Sato with contact loss


def test_sato_contact_loss_orbit():
    """Fig. 1 set: the period-1 orbit by Newton on the reference's map from a Poincaré point after
    a transient loses contact (min x < 0, at v = 0); its FD multipliers agree with
    sato_monodromy at another step and obey Liouville; the minimum agrees with the least of the
    dense samples on a fine grid; those samples agree with integration end points."""
    T = period(FIG1["nu"])
    kw = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, law="trapezoidal")
    y_transient = sato_reference(**kw, y0=(0.0, 0.0), ts=[0.0, 60 * T])[-1]
    c = orbit_check("sato", FIG1, y_transient, refine=True, n_newton=12)
    assert c.refine_residual < 1e-11 and c.closure < 1e-11
    assert c.h_s.value < -0.5 and c.h_s.kind == "interior"  # measured -1.114
    assert abs(c.h_s.state[1]) < 1e-9  # dh_s/dt = v vanishes at the minimum
    assert abs(c.h_b.value - (c.h_s.value + 7.0)) < 1e-12
    assert c.fd_error < 1e-6
    ref = sato_monodromy(FIG1, c.y0, h=2e-5)
    np.testing.assert_allclose(c.multipliers, ref.multipliers, rtol=0, atol=1e-6)
    assert abs(np.prod(c.multipliers).real - math.exp(-2 * 0.08 * T)) < 1e-7
    # Brute force: the least of 20001 dense samples (spacing 2e-4: within 1e-7 of the minimum).
    ts = np.linspace(0.0, T, 20001)
    ys = sato_reference(**kw, y0=c.y0, ts=ts, dense=True)
    i = int(np.argmin(ys[:, 0]))
    assert c.h_s.value <= ys[i, 0] + 1e-12 and ys[i, 0] - c.h_s.value < 1e-7
    assert abs(ts[i] - c.h_s.time) <= ts[1]
    # The dense samples the minimiser brackets with, against integration end points.
    ends = sato_reference(**kw, y0=c.y0, ts=ts[::500])
    assert np.max(np.abs(ends - ys[::500])) < 1e-10  # measured 8e-12


# ---------------------------------------------------------------------------------------------
# Müller


def _muller_h(p, t, y, which):
    """h_s = max_j (x - e_j), h_b = min_j (x + eta + eb_j) over the teeth in mesh at t."""
    devs = [deviation(p, n, t) for n in teeth_in_mesh(p, t)]
    if which == "s":
        return max(y[0] - e for e, _, _ in devs)
    return min(y[0] + p.eta + eb for _, eb, _ in devs)


def _brute_minimum(p, y0, t0, t1, which):
    """Least h on a grid of 1001 integration end points, then on 201 around its least sample."""
    ts = np.linspace(t0, t1, 1001)
    ys, _ = muller_reference(p, y0, ts, t0=t0, rtol=1e-12, atol=1e-12)
    i = int(np.argmin([_muller_h(p, t, y, which) for t, y in zip(ts, ys)]))
    lo, hi = ts[max(i - 1, 0)], ts[min(i + 1, len(ts) - 1)]
    fine = np.linspace(lo, hi, 201)
    ys, _ = muller_reference(p, y0, np.concatenate([[t0], fine]), t0=t0, rtol=1e-12, atol=1e-12)
    hs = [_muller_h(p, t, y, which) for t, y in zip(fine, ys[1:])]
    j = int(np.argmin(hs))
    return hs[j], fine[j], fine[1] - fine[0]


def test_muller_minimum_two_ways():
    """Fig. 8 set, one mesh period after a transient of 22: the minima of h_s (in drive contact,
    entry zone) and h_b (back-flank contact) agree with brute force to 1e-8."""
    p = MullerParams(0.02, 1.5, 3.5, 1.0, 7.0, 1.5, 20.0, 2.0)
    t0 = 22 * p.T
    y0 = muller_reference(p, (0.0, 0.0), [t0])[0][-1]
    m_s, m_b = switching_minima("muller", FIG8, y0, p.T, t0)
    for m, which in ((m_s, "s"), (m_b, "b")):
        value, t, dt = _brute_minimum(p, y0, t0, t0 + p.T, which)
        assert m.value <= value + 1e-12 and value - m.value < 1e-8, (which, m, value)
        assert abs(t - m.time) <= dt
    assert m_s.kind == "interior" and m_b.kind == "interior"
    assert m_b.value < 0.0  # Fig. 8: the back flank is touched (the paper's negative load)


def test_muller_minimum_at_tooth_exit():
    """Pitch errors (0.6, -0.4, 0.1), a = b = 0: when tooth 30 (error 0.6) leaves mesh at 31.5 T
    the max over the pairs drops by 1.0 to the remaining pair's gap; with theta = 4 the gap is
    opening there (v > 0), so the minimum over a window around the exit is that one-sided limit,
    the value of the per-time formula at the exit (tooth 30 is out of mesh at (30 + eps) T)."""
    theta, errors = 4.0, (0.6, -0.4, 0.1)
    d = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=100.0, a=0.0, b=0.0, pitch_errors=errors,
             theta=theta)
    p = MullerParams(0.08, 1.5, 3.5, 1.0, 100.0, 1.5, 0.0, 0.0, errors, theta=theta)
    t0, t_exit = 31.45 * p.T, 31.5 * p.T
    y0 = muller_reference(p, (0.0, 0.0), [t0])[0][-1]
    m_s, _ = switching_minima("muller", d, y0, 0.1 * p.T, t0)
    assert m_s.kind == "break" and abs(m_s.time - t_exit) < 1e-12
    y_exit = muller_reference(p, y0, [t_exit], t0=t0)[0][-1]
    assert y_exit[1] > 1.0  # opening
    assert abs(m_s.value - _muller_h(p, t_exit, y_exit, "s")) < 1e-12
    ts = np.linspace(t0, t0 + 0.1 * p.T, 1001)
    ys, _ = muller_reference(p, y0, ts, t0=t0)
    hs = np.array([_muller_h(p, t, y, "s") for t, y in zip(ts, ys)])
    assert hs.min() >= m_s.value - 1e-12
    # just before the exit the leaving pair still rules: h is 1.0 higher
    before = ts < t_exit - 1e-9
    assert hs[before].min() > m_s.value + 0.5


def test_muller_equals_sato_rectangular():
    """Müller at a = b = 0 without pitch errors is the Sato model with the rectangular law: the
    Sato reference's period-1 orbit closes on the Müller reference, with the same minima."""
    sato = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="rectangular")
    muller = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, a=0.0, b=0.0)
    s = orbit_check("sato", sato, [-1.15, 0.59], refine=True, monodromy=False)
    assert s.refine_residual < 1e-11
    m = orbit_check("muller", muller, s.y0, monodromy=False)
    assert m.closure < 1e-9
    assert s.h_s.value < 0.0  # the orbit loses contact
    for a, b in ((s.h_s, m.h_s), (s.h_b, m.h_b)):
        assert abs(a.value - b.value) < 1e-9 and abs(a.time - b.time) < 1e-7


# ---------------------------------------------------------------------------------------------
# Bad input


@pytest.mark.parametrize("call,match", [
    (lambda: orbit_check("duffing", FIG1, [0.0, 0.0]), "model_name"),
    (lambda: orbit_check("sato", FIG1, [0.0, 0.0], periods=0), "periods"),
    (lambda: orbit_check("sato", FIG1, [0.0, 0.0, 0.0]), "y0"),
    (lambda: orbit_check("sato", dict(FIG1, smoothing=0.1), [0.0, 0.0]), "smoothing"),
    (lambda: switching_minima("sato", FIG1, [0.0, 0.0], -1.0), "span"),
    (lambda: switching_minima("sato", FIG1, [0.0, 0.0], 1.0, samples=4), "samples"),
    (lambda: linear_grazing_B(1.0, 0.1, 0.0, 1.0), "k0"),
    (lambda: linear_grazing_B(1.0, -0.1, 1.0, 1.0), "zeta"),
    (lambda: linear_grazing_B(0.0, 0.1, 1.0, 1.0), "nu"),
    (lambda: linear_grazing_B(1.0, 0.1, 1.0, -1.0), "B0"),
    (lambda: linear_grazing_B(1.0, 0.0, 1.0, 1.0), "resonance"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
