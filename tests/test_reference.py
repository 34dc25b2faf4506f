"""Tests of the independent numpy/scipy references in ``tests/reference.py``.

The references are checked against each other (piecewise ``solve_ivp`` with events vs. the exact
piecewise closed form), against closed forms of the linear case, and against a naive integration.
Nothing here imports gearjax or jax (conftest.py does, for the package's own tests).

Conditioning note: with contact loss the Sato model stretches perturbations quickly (for the
Fig. 3 set, zeta = 0.02, eta = 7, rectangular law, a 1e-12 perturbation of x(0) grows to ~1e-8 in
20 periods), so tolerances of full-trajectory comparisons are set from the measured growth, and
the local (one-period) accuracy is tested separately with restarts.
"""

import math

import numpy as np
import pytest
from reference import (
    LinearPiece,
    backlash,
    breakpoints,
    choose_region,
    double_contact_time,
    linear_floquet_multipliers,
    linear_steady_state,
    period,
    rectangular_closed_form,
    sato_reference,
    sato_rhs,
    stiffness,
    stiffness_piece,
)
from scipy.integrate import solve_ivp
from scipy.linalg import expm

NU = 1.5
T = 2 * math.pi / NU
PAPER = dict(nu=1.5, B=3.5, B0=1.0)


# --------------------------------------------------------------------------------------------------
# stiffness and backlash
# --------------------------------------------------------------------------------------------------


def test_stiffness_values_and_breakpoints():
    tII = double_contact_time(NU, 1.5)
    assert tII == pytest.approx(0.5 * T, rel=1e-15)
    np.testing.assert_allclose(breakpoints("trapezoidal", NU), [0, 0.1 * tII, 0.9 * tII, tII, T])
    np.testing.assert_allclose(breakpoints("rectangular", NU), [0, tII, T])
    np.testing.assert_allclose(breakpoints("sinusoidal", NU), [0, T])
    np.testing.assert_allclose(breakpoints(0.8, NU), [0, T])
    n = 3  # a later period: the laws are T-periodic in absolute time
    c = np.array([0.05, 0.5, 0.95, 1.2, 1.9]) * tII
    np.testing.assert_allclose(
        stiffness("trapezoidal", n * T + c, NU), [0.8, 1.0, 0.8, 0.6, 0.6], rtol=1e-12
    )
    np.testing.assert_allclose(stiffness("rectangular", n * T + c, NU), [1, 1, 1, 0.6, 0.6])
    t = np.linspace(0, 3 * T, 7)
    np.testing.assert_allclose(stiffness("sinusoidal", t, NU), 0.8 + 0.2 * np.cos(NU * t))
    np.testing.assert_allclose(stiffness(0.7, t, NU), 0.7)
    # mean over one period: rectangular 0.8 (the sinusoidal law's mean), trapezoidal 0.78
    tt = (np.arange(200000) + 0.5) / 200000 * T
    assert stiffness("rectangular", tt, NU).mean() == pytest.approx(0.8, abs=1e-5)
    assert stiffness("trapezoidal", tt, NU).mean() == pytest.approx(0.78, abs=1e-5)
    with pytest.raises(ValueError):
        stiffness("triangular", t, NU)


@pytest.mark.parametrize("eps", [1.2, 1.5, 1.8])
def test_trapezoidal_continuity(eps):
    """The trapezoidal law is continuous at its kinks; the rectangular one jumps by 0.4."""
    for law, expected_jump in (("trapezoidal", 0.0), ("rectangular", 0.4)):
        offs = breakpoints(law, NU, eps)
        for n in (0, 7):
            for j in range(1, len(offs)):
                tb = n * T + offs[j]
                left = stiffness_piece(law, n * T + offs[j - 1], tb, NU, eps)(tb)
                nxt = offs[j + 1] if j + 1 < len(offs) else T + offs[1]
                right = stiffness_piece(law, tb, n * T + nxt, NU, eps)(tb)
                assert abs(abs(left - right) - expected_jump) < 1e-12, (law, n, j, left, right)
                # the pointwise law agrees with the piece formulas just inside each side
                d = 1e-9
                assert abs(float(stiffness(law, tb - d, NU, eps)) - left) < 1e-8
                assert abs(float(stiffness(law, tb + d, NU, eps)) - right) < 1e-8


def test_backlash():
    x = np.array([3.0, 0.0, -0.5, -2.0, -2.5, -9.0])
    np.testing.assert_array_equal(backlash(x, 2.0), [3.0, 0.0, 0.0, 0.0, -0.5, -7.0])
    np.testing.assert_array_equal(backlash(x, np.inf), [3.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def test_choose_region():
    eta = 2.0
    assert choose_region(0.1, -5.0, 0.0, eta) == 1
    assert choose_region(-0.1, 5.0, 0.0, eta) == 0
    assert choose_region(-2.1, 5.0, 0.0, eta) == -1
    assert choose_region(0.0, 1.0, -1.0, eta) == 1
    assert choose_region(0.0, -1.0, 1.0, eta) == 0
    assert choose_region(0.0, 0.0, 1.0, eta) == 1
    assert choose_region(0.0, 0.0, -1.0, eta) == 0
    assert choose_region(-eta, -1.0, 1.0, eta) == -1
    assert choose_region(-eta, 1.0, -1.0, eta) == 0
    assert choose_region(-eta, 0.0, -1.0, eta) == -1
    assert choose_region(-eta, 0.0, 1.0, eta) == 0


# --------------------------------------------------------------------------------------------------
# linear closed forms
# --------------------------------------------------------------------------------------------------


def test_linear_steady_state_solves_the_ode():
    zeta, k0, B, B0, theta = 0.05, 0.9, 0.7, 1.0, 0.4
    t = np.linspace(0.0, 10.0, 41)
    h = 1e-3
    x, v = linear_steady_state(zeta, k0, NU, B, B0, theta, t)
    xp, vp = linear_steady_state(zeta, k0, NU, B, B0, theta, t + h)
    xm, vm = linear_steady_state(zeta, k0, NU, B, B0, theta, t - h)
    np.testing.assert_allclose((xp - xm) / (2 * h), v, atol=1e-6)
    a = (vp - vm) / (2 * h)
    res = a + 2 * zeta * v + k0 * x - B * np.cos(NU * t + theta) - B0
    assert np.abs(res).max() < 1e-6
    # periodic with the mesh period
    x2, v2 = linear_steady_state(zeta, k0, NU, B, B0, theta, t + T)
    np.testing.assert_allclose(x2, x, atol=1e-13)
    np.testing.assert_allclose(v2, v, atol=1e-13)


@pytest.mark.parametrize("zeta,k", [(0.02, 1.0), (0.0, 0.6), (0.02, 0.0), (0.0, 0.0),
                                    (0.3, 0.09), (0.5, 0.1), (0.08, 0.6)])
def test_linear_piece_solves_the_ode(zeta, k):
    """Closed-form piece: initial condition and ODE residual (all damping cases, k = 0 included)."""
    ts0, x0, v0, B, theta, C = 2.3, 0.4, -1.1, 3.5, 0.2, 1.0 - 0.5 * k
    p = LinearPiece(ts0, x0, v0, zeta, k, NU, B, theta, C)
    x, v = p(0.0)
    assert abs(x - x0) < 1e-14 and abs(v - v0) < 1e-14
    tau = np.linspace(0.0, 5.0, 26)
    h = 1e-4
    xt, vt = p(tau)
    xp, vp = p(tau + h)
    xm, vm = p(np.abs(tau - h))
    vfd = (xp - xm) / (2 * h)
    afd = (vp - vm) / (2 * h)
    sl = slice(1, None)  # at tau = 0 the mirrored point is not a central difference
    np.testing.assert_allclose(vfd[sl], vt[sl], atol=1e-6)
    res = afd + 2 * zeta * vt + k * xt - B * np.cos(NU * (ts0 + tau) + theta) - C
    assert np.abs(res[sl]).max() < 1e-6


def test_linear_piece_against_expm():
    """Unforced piece (B = C = 0) equals expm of the constant system matrix."""
    for zeta, k in [(0.02, 1.0), (0.5, 0.1), (0.02, 0.0), (0.3, 0.09)]:
        p = LinearPiece(0.0, 0.7, -0.3, zeta, k, NU, 0.0, 0.0, 0.0)
        A = np.array([[0.0, 1.0], [-k, -2 * zeta]])
        for tau in (0.3, 2.0, 7.5):
            np.testing.assert_allclose(p(tau), expm(A * tau) @ [0.7, -0.3], rtol=1e-12, atol=1e-14)


def test_floquet_multipliers():
    for zeta, k0 in [(0.02, 1.0), (0.08, 0.6), (0.5, 0.1)]:
        mu = linear_floquet_multipliers(zeta, k0, T)
        M = expm(np.array([[0.0, 1.0], [-k0, -2 * zeta]]) * T)
        ev = np.linalg.eigvals(M)
        np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(ev.astype(complex)),
                                   rtol=1e-12, atol=1e-14)
        # product of multipliers = exp(trace * T) = exp(-2 zeta T)
        assert abs(np.prod(mu) - math.exp(-2 * zeta * T)) < 1e-14
    # and from the reference flow: the linear model's monodromy by exact differences of two runs
    zeta, k0 = 0.02, 1.0
    kw = dict(zeta=zeta, nu=NU, B=0.5, B0=1.0, eta=100.0, law=k0, ts=[0.0, T])
    base = sato_reference(y0=(1.0, 0.0), **kw)[-1]
    M = np.column_stack([sato_reference(y0=(1.0 + 1e-2, 0.0), **kw)[-1] - base,
                         sato_reference(y0=(1.0, 1e-2), **kw)[-1] - base]) / 1e-2
    mu = linear_floquet_multipliers(zeta, k0, T)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(M).astype(complex)),
                               np.sort_complex(mu), atol=1e-9)


# --------------------------------------------------------------------------------------------------
# sato_reference on the linear case
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("side", ["drive", "back"])
def test_sato_reference_constant_k_steady_state(side):
    """Constant k, no contact loss: starting on the closed-form steady state, stay on it 20 periods.

    drive: x stays in [0.6, 1.4] (g = x); back: B0 = -1 pushes onto the back flank, x stays below
    -eta (g = x + eta), and the steady state is shifted by -eta.
    """
    zeta, k0, B, theta, t0, eta = 0.05, 1.0, 0.5, 0.3, 0.7, 2.0
    B0 = 1.0 if side == "drive" else -1.0
    shift = 0.0 if side == "drive" else -eta
    ts = t0 + np.linspace(0.0, 20 * T, 161)
    xs, vs = linear_steady_state(zeta, k0, NU, B, B0, theta, ts)
    xs = xs + shift
    y0 = (xs[0], vs[0])
    kw = dict(zeta=zeta, nu=NU, B=B, B0=B0, eta=eta, theta=theta, law=k0, y0=y0, t0=t0, ts=ts)
    ys, ev = sato_reference(return_events=True, **kw)
    assert len(ev) == 0
    assert np.abs(ys[:, 0] - xs).max() < 1e-10
    assert np.abs(ys[:, 1] - vs).max() < 1e-10
    yc, evc = rectangular_closed_form(return_events=True, **kw)
    assert len(evc) == 0
    assert np.abs(yc[:, 0] - xs).max() < 1e-12
    assert np.abs(yc[:, 1] - vs).max() < 1e-12


# --------------------------------------------------------------------------------------------------
# solve_ivp reference vs. closed-form oracle with contact loss
# --------------------------------------------------------------------------------------------------


def _compare(eta, law="rectangular", periods=20, rtol=1e-12, per=8, **extra):
    ts = extra.pop("t0", 0.0) + np.linspace(0.0, periods * T, periods * per + 1)
    kw = dict(zeta=0.02, eta=eta, law=law, ts=ts, t0=ts[0], **PAPER)
    kw.update(extra)
    yr, er = sato_reference(return_events=True, rtol=rtol, atol=rtol, **kw)
    yc, ec = rectangular_closed_form(return_events=True, **kw)
    return ts, yr, er, yc, ec


@pytest.mark.parametrize("eta", [1.0, 2.0])
def test_rectangular_vs_closed_form_with_back_contact(eta):
    """Both flanks and separation occur; the two references agree to 1e-9 over 20 periods.

    Measured (2-core CPU): max |dy| ~ 9e-12 (eta = 2), 6e-12 (eta = 1); event times ~2e-12.
    """
    ts, yr, er, yc, ec = _compare(eta)
    assert len(ec) >= 10
    assert {1, 0, -1} <= set(ec.to_region)
    assert np.abs(yr - yc).max() < 1e-9
    # the same switches, in the same order, at the same times
    assert er.from_region == ec.from_region and er.to_region == ec.to_region
    assert np.abs(er.t - ec.t).max() < 1e-9


def test_rectangular_fig3_vs_closed_form():
    """Fig. 3 set (zeta = 0.02, eta = 7): contact loss in both directions.

    The flow amplifies errors ~1e4-fold in 20 periods, so the full-trajectory agreement is limited
    by the solver's local error times that growth.  Measured at rtol = atol = 1e-13 (8 outputs per
    period): max |dy| 5e-11 over the first 10 periods, 4e-9 over 20 (0.5e-9 .. 4e-9 depending on
    the output stops); at the default 1e-12 it is ~7e-10 / ~5e-8.
    """
    per = 8
    ts, yr, er, yc, ec = _compare(7.0, rtol=1e-13, per=per)
    assert {1, 0, -1} <= set(ec.to_region)
    err = np.abs(yr - yc).max(axis=1)
    assert err[: 10 * per + 1].max() < 1e-9
    assert err.max() < 1e-8
    assert er.to_region == ec.to_region
    assert np.abs(er.t - ec.t).max() < 1e-8


def test_rectangular_fig3_one_period_restarts():
    """Local accuracy without the chaotic amplification: restart the solve_ivp reference from the
    closed-form state at every period start, compare after one period (20 periods, 1e-10)."""
    ts = np.linspace(0.0, 20 * T, 20 * 4 + 1)
    kw = dict(zeta=0.02, eta=7.0, law="rectangular", **PAPER)
    yc = rectangular_closed_form(ts=ts, **kw)
    worst = 0.0
    for n in range(20):
        seg = ts[4 * n: 4 * n + 5]
        yr = sato_reference(y0=yc[4 * n], t0=seg[0], ts=seg, **kw)
        worst = max(worst, np.abs(yr - yc[4 * n: 4 * n + 5]).max())
    assert worst < 1e-10


def test_constant_law_with_contact_loss_vs_closed_form():
    """Constant k = 0.8 (float law) with impacts, nonzero t0, theta and initial state."""
    ts, yr, er, yc, ec = _compare(3.0, law=0.8, periods=10, t0=0.37, theta=0.5, y0=(0.3, -0.2))
    assert len(ec) >= 4 and 0 in ec.to_region
    assert np.abs(yr - yc).max() < 1e-9
    assert er.to_region == ec.to_region and np.abs(er.t - ec.t).max() < 1e-9


def test_comparison_can_fail():
    """A 1e-6 change of eta is seen by the comparison (the tests above are not vacuous)."""
    ts = np.linspace(0.0, 5 * T, 41)
    kw = dict(zeta=0.02, law="rectangular", ts=ts, **PAPER)
    yr = sato_reference(eta=2.0, **kw)
    yc = rectangular_closed_form(eta=2.0 + 1e-6, **kw)
    assert np.abs(yr - yc).max() > 1e-8


def test_closed_form_can_fail():
    """The closed form's agreement with an independent formula is not vacuous: started on the
    linear steady state of k0 = 0.9 (no contact loss), the closed form stays on it to 1e-12; with
    k0 changed by 1 % on its side only it leaves it by far more (measured: 2.4e-2, and the same
    for sato_reference)."""
    zeta, k0, B, B0, eta = 0.05, 0.9, 0.5, 1.0, 2.0
    ts = np.linspace(0.0, 10 * T, 81)
    xs, vs = linear_steady_state(zeta, k0, NU, B, B0, 0.0, ts)
    kw = dict(zeta=zeta, nu=NU, B=B, B0=B0, eta=eta, y0=(xs[0], vs[0]), ts=ts)
    exact = np.column_stack([xs, vs])
    assert np.abs(rectangular_closed_form(law=k0, **kw) - exact).max() < 1e-12
    assert np.abs(rectangular_closed_form(law=1.01 * k0, **kw) - exact).max() > 1e-4
    assert np.abs(sato_reference(law=1.01 * k0, **kw) - exact).max() > 1e-4


def _literal_k(law, t, low=0.6, frac=0.1, amp=0.2, contact_ratio=1.5):
    """The stiffness laws of MODELS.md section 1, written out again (t_II = (eps - 1) T)."""
    tII = (contact_ratio - 1.0) * T
    c = t % T
    if law == "trapezoidal":
        if c < frac * tII:
            return 4.0 * c / tII + 0.6
        if c < (1.0 - frac) * tII:
            return 1.0
        return -4.0 * c / tII + 4.6 if c < tII else low
    if law == "rectangular":
        return 1.0 if c < tII else low
    return 0.8 + amp * math.cos(NU * t)


def _naive_literal(law, ts, zeta, eta, max_step=2e-2, **change):
    """DOP853 on the plain right-hand side with the literal law, restarted at the law's own
    breakpoints (so that its jumps and kinks in t do not cross a step), but with no contact events:
    the kinks of g in x cost only local accuracy at max_step = 0.02 (measured: ~5e-11)."""
    tII, frac = 0.5 * T, change.get("frac", 0.1)
    offs = {"trapezoidal": [0.0, frac * tII, (1 - frac) * tII, tII], "rectangular": [0.0, tII],
            "sinusoidal": [0.0]}[law]
    stops = sorted({n * T + o for n in range(int(ts[-1] / T) + 2) for o in offs} | set(ts))
    stops = [s for s in stops if s <= ts[-1]]

    def rhs(t, y, lo, hi):
        x, v = y
        tt = min(max(t, lo + 1e-13 * (hi - lo)), hi - 1e-13 * (hi - lo))  # the piece's own formula
        g = x if x >= 0.0 else (0.0 if x > -eta else x + eta)
        k = _literal_k(law, tt, **change)
        return [v, 3.5 * math.cos(NU * t) + 1.0 - 2.0 * zeta * v - k * g]

    y, out = np.zeros(2), {0.0: np.zeros(2)}
    for lo, hi in zip(stops[:-1], stops[1:]):
        s = solve_ivp(rhs, (lo, hi), y, method="DOP853", rtol=1e-12, atol=1e-12,
                      max_step=max_step, args=(lo, hi))
        y = s.y[:, -1]
        out[hi] = y.copy()
    return np.array([out[t] for t in ts])


@pytest.mark.parametrize("law, change", [("trapezoidal", dict(low=0.606)),
                                         ("trapezoidal", dict(frac=0.101)),
                                         ("rectangular", dict(low=0.606)),
                                         ("sinusoidal", dict(amp=0.202))])
def test_each_law_against_its_literal_formula_and_can_fail(law, change):
    """Each stiffness law of the references equals the formula of MODELS.md written out here (2
    periods with contact loss, 1e-8; measured ~5e-11), and a 1 % change of one of its numbers (the
    single-contact level, the breakpoint fraction 0.1, the sinusoid's amplitude) on the literal
    side is detected (measured: 1.9e-5 for the fraction, ~1e-2 for the others). The rectangular law
    is checked in both references, solve_ivp and closed form."""
    zeta, eta = 0.02, 2.0
    ts = np.linspace(0.0, 2 * T, 17)
    refs = [sato_reference(zeta, NU, 3.5, 1.0, eta, law=law, ts=ts)]
    if law == "rectangular":
        refs.append(rectangular_closed_form(zeta, NU, 3.5, 1.0, eta, ts=ts))
    plain = _naive_literal(law, ts, zeta, eta)
    changed = _naive_literal(law, ts, zeta, eta, **change)
    for ref in refs:
        assert np.abs(ref - plain).max() < 1e-8
        assert np.abs(ref - changed).max() > 1e-6


def test_closed_form_grid_step_independence():
    """The oracle does not depend on its bracketing grid (beyond amplified rounding)."""
    ts = np.linspace(0.0, 10 * T, 81)
    kw = dict(zeta=0.02, eta=2.0, ts=ts, **PAPER)
    a, ea = rectangular_closed_form(return_events=True, **kw)
    b, eb = rectangular_closed_form(grid_step=0.004, return_events=True, **kw)
    assert ea.to_region == eb.to_region
    assert np.abs(a - b).max() < 1e-12 and np.abs(ea.t - eb.t).max() < 1e-12


# --------------------------------------------------------------------------------------------------
# sato_reference: trapezoidal/sinusoidal laws and robustness
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("law", ["trapezoidal", "sinusoidal"])
def test_against_naive_small_step_integration(law):
    """Naive DOP853 on the non-smooth RHS with max_step = 5e-3 (kinks then cost only local
    accuracy) agrees with the piecewise reference over 2 periods."""
    ts = np.linspace(0.0, 2 * T, 17)
    args = (0.02, NU, 3.5, 1.0, 2.0, 0.0, law)
    ya, ev = sato_reference(*args, ts=ts, return_events=True)
    assert len(ev) >= 2
    s = solve_ivp(lambda t, y: sato_rhs(t, y, *args), (0.0, ts[-1]), [0.0, 0.0], method="DOP853",
                  t_eval=ts, rtol=1e-12, atol=1e-12, max_step=5e-3)
    assert np.abs(s.y.T - ya).max() < 1e-8


def test_dense_output_and_tolerance_convergence():
    """Trapezoidal law, Fig. 1 set: dense output vs. exact stops, and rtol 1e-10 vs 1e-12."""
    ts = np.linspace(0.0, 10 * T, 10 * 7 + 1)
    kw = dict(zeta=0.08, eta=7.0, law="trapezoidal", ts=ts, **PAPER)
    y12, e12 = sato_reference(return_events=True, **kw)
    yd, ed = sato_reference(dense=True, return_events=True, **kw)
    y10 = sato_reference(rtol=1e-10, atol=1e-10, **kw)
    assert len(e12) >= 2
    assert np.abs(yd - y12).max() < 1e-10
    assert ed.to_region == e12.to_region and np.abs(ed.t - e12.t).max() < 1e-10
    assert 0 < np.abs(y10 - y12).max() < 1e-7


def test_restart_consistency():
    """Integrating 0 -> 10 T at once equals 0 -> 5 T then restarting from that state."""
    kw = dict(zeta=0.02, eta=2.0, law="trapezoidal", **PAPER)
    y_all = sato_reference(ts=T * np.arange(11), **kw)
    y_half = sato_reference(ts=T * np.arange(6), **kw)
    y_rest = sato_reference(y0=y_half[-1], t0=5 * T, ts=T * np.arange(5, 11), **kw)
    assert np.abs(y_rest - y_all[5:]).max() < 1e-9


def test_start_on_boundary():
    """Starting exactly at x = 0: v < 0 enters separation, v = 0 with B0 > 0 stays in contact;
    neither re-triggers an event at t0."""
    kw = dict(zeta=0.02, eta=2.0, law="rectangular", ts=np.linspace(0, T, 9), **PAPER)
    for y0, first_to in (((0.0, -0.5), 1), ((0.0, 0.0), 0), ((-2.0, 0.3), 1)):
        ys, ev = sato_reference(y0=y0, return_events=True, **kw)
        yc, ec = rectangular_closed_form(y0=y0, return_events=True, **kw)
        assert ev.t[0] > 1e-3 and ec.t[0] > 1e-3
        assert ev.to_region[0] == first_to
        assert ev.to_region == ec.to_region
        assert np.abs(ys - yc).max() < 1e-10


@pytest.mark.parametrize("grid_step", [0.02, 0.5])
def test_grazing_excursion(grid_step):
    """A dip of depth 1e-8 into drive contact lasting 2.8e-4, after a free flight.

    Separation with zeta = B = 0, B0 = -1: x = x0 + v0 t - t^2/2 peaks at t = v0 = 2 with
    x = delta = 1e-8, so it crosses 0 at 2 -/+ sqrt(2 delta) (the contact force ~1e-8 shifts this
    by < 1e-11).  Crossing times are ill-conditioned (|v| = 1.4e-4 there); measured errors
    ~3e-12 (closed form) and ~2e-12 (solve_ivp).  DOP853's steps on the quadratic are long: plain
    event detection misses the pair (grazing=False); the extremum check finds it; so does the
    closed form, even on a coarse grid (0.5).
    """
    d, v0 = 1e-8, 2.0
    kw = dict(zeta=0.0, nu=NU, B=0.0, B0=-1.0, eta=1000.0, law=1.0, y0=(-v0**2 / 2 + d, v0),
              ts=np.linspace(0.0, 5.0, 5))
    d_eff = kw["y0"][0] + v0**2 / 2  # the depth as represented in x0
    exact = [v0 - math.sqrt(2 * d_eff), v0 + math.sqrt(2 * d_eff)]
    yc, ec = rectangular_closed_form(return_events=True, grid_step=grid_step, **kw)
    assert ec.to_region == [1, 0]
    np.testing.assert_allclose(ec.t, exact, rtol=0, atol=1e-10)
    r = sato_reference(full=True, **kw)
    assert r.events.to_region == [1, 0] and r.info["grazing_recovered"] >= 1
    np.testing.assert_allclose(r.events.t, exact, rtol=0, atol=1e-10)
    assert np.abs(r.ys - yc).max() < 1e-12
    blind = sato_reference(full=True, grazing=False, **kw)
    assert len(blind.events) == 0  # the documented limitation of step-based event detection


def test_no_back_flank_eta_inf():
    ts = np.linspace(0.0, 5 * T, 21)
    kw = dict(zeta=0.02, eta=np.inf, law="rectangular", ts=ts, **PAPER)
    yr, er = sato_reference(return_events=True, **kw)
    yc, ec = rectangular_closed_form(return_events=True, **kw)
    assert -1 not in er.to_region and len(er) >= 2
    assert np.abs(yr - yc).max() < 1e-9


def test_long_run_300_periods():
    """Robustness: 300 periods of the Sato Fig. 6c set (trapezoidal, eta = 7), finite, with
    hundreds of events, Poincaré points bounded; and, in no-contact-loss conditions (B = 0.5,
    constant k), the Poincaré map converges to the closed-form steady state."""
    ts = T * np.arange(301)
    ys, ev = sato_reference(0.02, NU, 3.5, 1.0, 7.0, law="trapezoidal", ts=ts, return_events=True)
    assert np.isfinite(ys).all() and len(ev) > 100
    assert np.abs(ys).max() < 50
    ts = T * np.arange(101)  # transient e^{-zeta t} ~ 6e-19 after 100 periods at zeta = 0.1
    y = sato_reference(0.1, NU, 0.5, 1.0, 7.0, law=1.0, ts=ts)
    xs, vs = linear_steady_state(0.1, 1.0, NU, 0.5, 1.0, 0.0, ts[-1])
    assert abs(y[-1, 0] - xs) < 1e-10 and abs(y[-1, 1] - vs) < 1e-10


def test_period_helper():
    assert period(NU) == pytest.approx(T, rel=1e-15)
