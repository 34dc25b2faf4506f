"""Tests of the independent Müller reference ``tests/reference_muller.py`` (numpy/scipy only).

The reference is checked against the other references of ``tests/reference.py`` (the Sato model
with the rectangular law, by ``solve_ivp`` and by the exact piecewise closed form), against the
mesh force of ``/work/shared/MODELS.md`` section 3 written out by hand, against the static
equilibria of the quasi-static mesh, and on a constructed grazing touch. Each comparison is shown
to fail on a 1 % change of one parameter on one side. Nothing here imports gearjax or jax.

Conditioning: the Sato-equivalence cases below are chosen non-chaotic: a 1e-9 change of the
initial state grows at most 1.0 .. 3.5-fold over their 30 periods (measured with the closed form,
and asserted by ``_growth`` so that the tolerance's premise is checked, not assumed). The
references' local errors are ~1e-12 per solve or less (DOP853 at rtol = atol = 1e-12 for
``sato_reference``, 1e-13 for ``muller_reference``; the closed form is exact to rounding), so with
that growth the trajectories should agree to ~1e-11. Measured: Müller vs closed form <= 3e-12,
Müller vs Sato solve_ivp <= 3.1e-11 (the Sato integration's own error: it is as far from the
closed form), switch times <= 3e-12. The tolerance 1e-9 leaves a factor 30 over that and is
still 2e4 times below what a 1 % change of one parameter does (``test_comparison_can_fail``:
2e-2 .. 8e-2).
"""

import math

import numpy as np
import pytest
from reference import rectangular_closed_form, sato_reference
from reference_muller import MullerParams, mesh_force, muller_reference

TOL = 1e-9

# Non-chaotic Sato-equivalence cases (measured growth of a 1e-9 perturbation over 30 periods):
CASES = {
    # drive, free and back contact; growth 1.02
    "both-flanks": dict(zeta=0.08, B=3.5, eta=1.0, eps=1.5),
    # light damping, both flanks; growth 1.55
    "both-flanks-light": dict(zeta=0.02, B=3.5, eta=2.0, eps=1.5),
    # long double contact, both flanks; growth 1.25
    "eps-1.8": dict(zeta=0.05, B=3.5, eta=1.5, eps=1.8),
    # short double contact, separation only, nonzero t0, theta and initial state; growth 3.45
    "eps-1.3-offsets": dict(zeta=0.08, B=3.5, eta=7.0, eps=1.3, t0=0.37, theta=0.5,
                            y0=(0.3, -0.2)),
    # no back flank (eta = inf), separation; growth 1.0
    "eta-inf": dict(zeta=0.08, B=2.0, eta=math.inf, eps=1.5),
}
NU = 1.5
T = 2 * math.pi / NU


def _setup(case, periods=30, per=8):
    c = dict(case)
    t0, y0, theta = c.pop("t0", 0.0), c.pop("y0", (0.0, 0.0)), c.pop("theta", 0.0)
    eps = c.pop("eps")
    ts = t0 + np.linspace(0.0, periods * T, periods * per + 1)
    sato = dict(nu=NU, B0=1.0, theta=theta, contact_ratio=eps, law="rectangular", t0=t0, y0=y0,
                ts=ts, **c)
    muller = dict(nu=NU, B0=1.0, theta=theta, contact_ratio=eps, **c)
    return ts, t0, y0, sato, muller


def _growth(sato_kw, d=1e-9):
    """Largest growth of a perturbation ``d`` of x(t0) or v(t0) along the run (closed form)."""
    base = rectangular_closed_form(**sato_kw)
    worst = 0.0
    for dy in ((d, 0.0), (0.0, d)):
        kw = dict(sato_kw, y0=np.add(sato_kw["y0"], dy))
        worst = max(worst, np.abs(rectangular_closed_form(**kw) - base).max() / d)
    return worst


# --------------------------------------------------------------------------------------------------
# (a) a = b = 0, no pitch errors, (0.5, 0.6): the Sato model with the rectangular law
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(CASES))
def test_equals_sato_rectangular(name):
    """30 periods, 8 samples a period: Müller reference = Sato solve_ivp = Sato closed form.

    The same switches at the same times (a tie, both pairs of the double zone switching at one
    instant, is one switch of the Müller reference and one event of the Sato references).
    """
    ts, t0, y0, sato_kw, muller_kw = _setup(CASES[name])
    assert _growth(sato_kw) < 5.0  # the premise of TOL (module docstring)
    ys, es = sato_reference(return_events=True, **sato_kw)
    yc, ec = rectangular_closed_form(return_events=True, **sato_kw)
    p = MullerParams(pitch_errors=(0.0,), pair_stiffness=(0.5, 0.6), **muller_kw)
    ym, n_switches, info = muller_reference(p, y0, ts, t0=t0, return_events=True)
    expected = {1, 0} if name in ("eps-1.3-offsets", "eta-inf") else {1, 0, -1}
    assert expected == set(ec.to_region) and len(ec) >= 20
    assert np.abs(ym - ys).max() < TOL
    assert np.abs(ym - yc).max() < TOL
    assert n_switches == len(ec) == len(es)
    t_switch = np.array([s[0] for s in info["switches"]])
    assert np.abs(t_switch - ec.t).max() < TOL
    # the contact state entered at each switch is the Sato region entered
    region = {"drive": 1, "free": 0, "back": -1}
    assert [region[s[3]] for s in info["switches"]] == list(ec.to_region)


def test_mesh_force_equals_sato_load_by_value():
    """a = b = 0: mesh force = k(t) g(x, eta) of the rectangular law, away from the jumps."""
    p = MullerParams(zeta=0.02, nu=NU, B=3.5, B0=1.0, eta=2.0)
    tII = 0.5 * T
    rng = np.random.default_rng(3)
    for _ in range(400):
        n, c, x = rng.integers(-3, 40), rng.uniform(0.001, 0.999) * T, rng.uniform(-5.0, 5.0)
        k = 1.0 if c < tII else 0.6
        g = x if x >= 0 else (x + 2.0 if x <= -2.0 else 0.0)
        assert abs(mesh_force(p, n * T + c, x) - k * g) < 1e-14


@pytest.mark.parametrize("y_p", [0.3, -0.45])
def test_equal_pitch_errors_shift_the_sato_solution(y_p):
    """All teeth with the same error y_p: the dead zone of every pair is shifted rigidly by
    -y_p (drive contact at x >= -y_p, back contact at x <= -eta - y_p), so u = x + y_p obeys the
    Sato equation: x(t) = u(t) - y_p with u(t0) = x(t0) + y_p."""
    ts, t0, y0, sato_kw, muller_kw = _setup(CASES["both-flanks"])
    p = MullerParams(pitch_errors=(y_p, y_p, y_p), **muller_kw)
    ym, _ = muller_reference(p, y0, ts, t0=t0)
    yc = rectangular_closed_form(**dict(sato_kw, y0=(y0[0] + y_p, y0[1])))
    assert np.abs(ym[:, 0] + y_p - yc[:, 0]).max() < TOL
    assert np.abs(ym[:, 1] - yc[:, 1]).max() < TOL


# --------------------------------------------------------------------------------------------------
# (b) the mesh force by value, by hand from MODELS.md section 3
# --------------------------------------------------------------------------------------------------


def test_mesh_force_literal_values():
    """F = sum_j c_j [max(0, x - e_j) - max(0, -x - eta - e^b_j)] with, for tooth n (entered at
    nT, error y_p[n mod 3]), xi = (t - nT)/(eps T), e = -y_p + a r(xi) + b xi, e^b = +y_p + a r +
    b xi, r = (1/3 - xi)^2 on xi < 1/3, 0 on [1/3, 2/3), (xi - 2/3)^2 beyond (eps = 1.5), c =
    0.5 in the double zones and 0.6 in the single zone. Every number below is worked by hand.
    """
    p = MullerParams(zeta=0.02, nu=NU, B=3.5, B0=1.0, eta=2.0, contact_ratio=1.5, a=0.9, b=0.6,
                     pitch_errors=(0.3, -0.2, 0.1), pair_stiffness=(0.5, 0.6))
    # t = 4.2 T, double zone: tooth 4 (y_p = -0.2) entered 0.2 T ago, xi = 0.2/1.5 = 2/15,
    # r = (1/3 - 2/15)^2 = 1/25: e4 = 0.2 + 0.9/25 + 0.6 * 2/15 = 0.316, e4b = -0.084;
    # tooth 3 (y_p = 0.3), xi = 1.2/1.5 = 0.8, r = (0.8 - 2/3)^2 = 4/225:
    # e3 = -0.3 + 0.9 * 4/225 + 0.48 = 0.196, e3b = 0.796.
    t = 4.2 * T
    cases = [
        (1.0, 0.5 * (1.0 - 0.316) + 0.5 * (1.0 - 0.196)),  # two pairs on the drive flank
        (0.25, 0.5 * (0.25 - 0.196)),  # only tooth 3 (the lower dead zone) touches
        (0.1, 0.0),  # both free
        (-2.5, -0.5 * (2.5 - 2.0 + 0.084)),  # tooth 4 on the back flank, tooth 3 free
        (-3.0, -0.5 * (3.0 - 2.0 + 0.084) - 0.5 * (3.0 - 2.0 - 0.796)),  # both on the back
    ]
    # t = 4.7 T, single zone: only tooth 4, xi = 0.7/1.5 = 7/15, r = 0: e4 = 0.2 + 0.28 = 0.48,
    # e4b = -0.2 + 0.28 = 0.08 (tooth 3 is out of mesh since 4.5 T), c = 0.6.
    t2 = 4.7 * T
    cases2 = [(1.0, 0.6 * (1.0 - 0.48)), (0.4, 0.0), (-2.5, -0.6 * (2.5 - 2.0 - 0.08))]
    # t = 5.2 T: tooth 5 (y_p[2] = 0.1) has entered: e5 = -0.1 + 0.036 + 0.08 = 0.016; tooth 4,
    # now the leaving pair, xi = 0.8: e4 = 0.2 + 0.016 + 0.48 = 0.696.
    t3 = 5.2 * T
    cases3 = [(0.5, 0.5 * (0.5 - 0.016)), (1.0, 0.5 * (1.0 - 0.016) + 0.5 * (1.0 - 0.696))]
    # t = -0.3 T (before t = 0): tooth -1 (y_p[2] = 0.1) in its single zone, xi = 0.7/1.5:
    # e = -0.1 + 0.28 = 0.18.
    t4 = -0.3 * T
    cases4 = [(1.0, 0.6 * (1.0 - 0.18))]
    for tt, cs in ((t, cases), (t2, cases2), (t3, cases3), (t4, cases4)):
        for x, expected in cs:
            assert abs(mesh_force(p, tt, x) - expected) < 1e-14, (tt / T, x)


# --------------------------------------------------------------------------------------------------
# (c) B = 0, B0 = 1, eta = inf: Müller's own model reaches the static deflections
# --------------------------------------------------------------------------------------------------


def _static(ys, c, B0, eta):
    """Static deflection of pairs with errors ``ys`` and stiffness ``c``: the x with
    sum_j c (x + y_j)^+ - c (-x - eta - y_j)^+ = B0, found over contact sets by hand-algebra."""
    ys = sorted(ys)
    sols = []
    for m in range(1, len(ys) + 1):
        if B0 > 0:  # the m pairs with the largest errors touch the drive flank
            sel = ys[-m:]
            x = (B0 / c - sum(sel)) / m
            rest = ys[:-m]
            if all(x + y >= 0 for y in sel) and all(x + y < 0 for y in rest):
                sols.append(x)
        else:  # the m pairs with the smallest errors touch the back flank
            sel = ys[:m]
            x = (B0 / c - sum(sel)) / m - eta
            rest = ys[m:]
            if all(x + eta + y <= 0 for y in sel) and all(x + eta + y > 0 for y in rest):
                sols.append(x)
    assert len(sols) == 1
    return sols[0]


@pytest.mark.parametrize("B0, eta", [(1.0, math.inf), (-1.0, 2.0)])
def test_static_deflection_is_reached(B0, eta):
    """Slow mesh (nu = 0.05, T = 126) and damping 0.7: in each zone (63 long) the transient decays
    by e^{-0.7 * 56} ~ 1e-17 before the sample, so x is the static deflection of the pairs then in
    mesh: single zone x = B0/0.6 - y_n (drive) or B0/0.6 - eta - y_n (back), double zone the
    equilibrium of the two pairs (with y_p = (0, 0.5, 3) one of them is free in two of the three
    double zones). Tooth n enters at nT with error y_p[n mod 3].
    """
    nu, y_p = 0.05, (0.0, 0.5, 3.0)
    Tm = 2 * math.pi / nu
    p = MullerParams(zeta=0.7, nu=nu, B=0.0, B0=B0, eta=eta, contact_ratio=1.5,
                     pitch_errors=y_p)
    ts = np.sort(np.concatenate([(np.arange(1, 7) + 0.45) * Tm, (np.arange(1, 7) + 0.95) * Tm]))
    ym, n_switches = muller_reference(p, (0.0, 0.0), ts)
    eta_f = eta if math.isfinite(eta) else 0.0
    for t, (x, v) in zip(ts, ym):
        n = int(t // Tm)
        if t - n * Tm < 0.5 * Tm:
            expected = _static([y_p[n % 3], y_p[(n - 1) % 3]], 0.5, B0, eta_f)
        else:
            expected = _static([y_p[n % 3]], 0.6, B0, eta_f)
        assert abs(x - expected) < 1e-10, (t / Tm, x, expected)
        assert abs(v) < 1e-10
    # one pair is free at some samples: the contact switches were located
    assert n_switches >= 6


# --------------------------------------------------------------------------------------------------
# (d) the comparisons can fail
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("change", ["c_single", "c_double", "contact_ratio", "zeta",
                                    "pitch_sign"])
def test_comparison_can_fail(change):
    """A 1 % change of one parameter on the Müller side (or the opposite pitch-error sign) is seen
    by the comparisons above, by far more than their tolerance (measured over 10 periods: 5e-2
    c_single, 3.3e-2 c_double, 7.7e-2 contact ratio, 2.2e-2 zeta, 1.2 the pitch-error sign)."""
    ts, t0, y0, sato_kw, muller_kw = _setup(CASES["both-flanks"], periods=10)
    kw = dict(muller_kw, pair_stiffness=(0.5, 0.6))
    y_p = 0.0
    if change == "c_single":
        kw["pair_stiffness"] = (0.5, 0.606)
    elif change == "c_double":
        kw["pair_stiffness"] = (0.505, 0.6)
    elif change == "contact_ratio":
        kw["contact_ratio"] = 1.515
    elif change == "zeta":
        kw["zeta"] = 1.01 * kw["zeta"]
    else:
        y_p = 0.3
        kw["pitch_errors"] = (y_p,)
    ym, _ = muller_reference(MullerParams(**kw), y0, ts, t0=t0)
    if change == "pitch_sign":
        # the shift of test_equal_pitch_errors_shift_the_sato_solution, with the sign reversed
        yc = rectangular_closed_form(**dict(sato_kw, y0=(y0[0] - y_p, y0[1])))
        err = np.abs(ym[:, 0] - y_p - yc[:, 0]).max()
    else:
        yc = rectangular_closed_form(**sato_kw)
        err = np.abs(ym - yc).max()
    assert err > 1e3 * TOL


# --------------------------------------------------------------------------------------------------
# grazing
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("flank", ["drive", "back"])
def test_grazing_touch_is_found(flank):
    """A flank touched by 1e-8 for 2.8e-4, in free flight, with a moving boundary (a, b != 0).

    zeta = B = 0 and B0 = -1 (drive) or +1 (back): x = x0 + v0 t + B0 t^2/2. Tooth 0 (error
    y_p) is in its entry zone for t < (eps - 1) T = 6.3 (nu = 0.5), where xi = t/(eps T) and
    r = (1/3 - xi)^2, so its gap (x - e for the drive flank, -x - eta - e^b for the back flank) is
    the quadratic c0 + c1 t + c2 t^2 with c2 = -1/2 - a/(eps T)^2; x0 and v0 are chosen so that
    its maximum, at t = 2, is 1e-8. It crosses zero at the two roots of that quadratic. (The
    contact force, ~1e-8 for 2.8e-4, moves the second root by < 1e-12; tooth -1, the other pair
    in mesh, stays 0.4 - b/eps = 0.2 away.) DOP853's steps on the quadratic are ~1 long: without
    the extremum check (grazing=False) the touch is missed; with it both switches are found.
    Measured: switch times within 2.2e-11 of the roots (their conditioning: the gap's slope
    there is 1.4e-4, so a 3e-15 error of the gap, x ~ 2 to 18, is 2e-11 in time).
    """
    nu, eps, a, b, eta, depth, t_top = 0.5, 1.5, 1.0, 0.3, 20.0, 1e-8, 2.0
    L = eps * 2 * math.pi / nu  # time in mesh
    xi_e = (eps - 1) / eps
    s = 1.0 if flank == "drive" else -1.0  # gap = s x + ...
    y_p = 0.4 * s
    # gap = s x + const - a (xi_e - t/L)^2 - b t/L, with s x = s x0 + s v0 t - t^2/2
    const = y_p if flank == "drive" else -eta - y_p
    c2 = -0.5 - a / L**2
    c1 = -2.0 * c2 * t_top
    v0 = s * (c1 - 2.0 * a * xi_e / L + b / L)
    x0 = s * (depth + c1**2 / (4 * c2) - const + a * xi_e**2)
    c0 = s * x0 + const - a * xi_e**2  # as represented in floating point
    disc = math.sqrt(c1**2 - 4 * c2 * c0)
    roots = sorted([(-c1 + disc) / (2 * c2), (-c1 - disc) / (2 * c2)])
    assert 2.5e-4 < roots[1] - roots[0] < 3e-4
    p = MullerParams(zeta=0.0, nu=nu, B=0.0, B0=-s, eta=eta, contact_ratio=eps, a=a, b=b,
                     pitch_errors=(y_p, 0.0))
    ts = [0.0, 5.0]
    ym, n, info = muller_reference(p, (x0, v0), ts, return_events=True)
    assert n == 2 and info["grazing_recovered"] >= 1
    state = flank
    assert [(tooth, old, new) for _, tooth, old, new in info["switches"]] == [
        (0, "free", state), (0, state, "free")]
    np.testing.assert_allclose([sw[0] for sw in info["switches"]], roots, rtol=0, atol=1e-10)
    # the touch leaves the free flight unchanged to ~1e-12
    x5 = x0 + v0 * 5.0 - s * 12.5
    assert abs(ym[-1, 0] - x5) < 1e-10 and abs(ym[-1, 1] - (v0 - s * 5.0)) < 1e-10
    blind, n_blind = muller_reference(p, (x0, v0), ts, grazing=False)
    assert n_blind == 0  # what plain step-end event detection does (the reason for the check)
