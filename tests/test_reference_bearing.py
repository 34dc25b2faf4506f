"""Tests of the numpy/scipy reference for the gear pair on bearings, ``tests/reference_bearing.py``.

The reference is checked against closed forms (the linear case's periodic steady state and its
monodromy ``expm(A T)``, the static equilibrium of ``docs/models.md``, ``det M = exp(trace T)``),
against the Sato reference in the rigid-bearing limit (error ``~ 1/kappa``), against a naive
integration of the by-value vector field, and against dense sampling of its own switching
functions.  Nothing here imports gearjax or jax (conftest.py does, for the package's own tests).
"""

import math

import numpy as np
import pytest
from reference import sato_reference
from reference_bearing import (
    BearingParams,
    as_params,
    bearing_dead_zone,
    bearing_flow,
    bearing_linear_monodromy,
    bearing_linear_steady_state,
    bearing_linear_system,
    bearing_monodromy_fd,
    bearing_poincare_sensitivity,
    bearing_reference,
    bearing_rhs,
    bearing_rhs_full,
    bearing_static_equilibrium,
    bearing_trace,
    initial_regions,
    insensitive_sections,
    switching_functions,
)
from scipy.integrate import solve_ivp

# Linear case: constant k0 = 1, B0 = 10 >> B = 1 so the mesh never separates (min delta = 8.8).
LINEAR = dict(zeta=0.1, nu=1.0, B=1.0, B0=10.0, eta=2.0, law=1.0, mu_p=1.0, mu_g=2.0,
              kappa_p=3.0, kappa_g=5.0, zeta_p=0.3, zeta_g=0.2, eta_p=0.0, eta_g=0.0)
# All three dead zones switching, back-flank contact included (nu = 0.8, Fig. 1-like mesh).
SWITCHING = dict(zeta=0.08, nu=0.8, B=3.5, B0=1.0, eta=2.0, law="trapezoidal", mu_p=1.0,
                 mu_g=2.0, kappa_p=3.0, kappa_g=5.0, zeta_p=0.1, zeta_g=0.05, eta_p=0.3,
                 eta_g=0.2)


def _T(d):
    return 2 * math.pi / d["nu"]


# --------------------------------------------------------------------------------------------------
# parameters, dead zones, vector fields
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name,value", [("mu_p", 0.0), ("mu_g", -1.0), ("kappa_p", 0.0),
                                        ("kappa_g", np.inf), ("zeta", -0.1), ("zeta_g", -1e-3),
                                        ("eta_p", -0.1), ("eta", -1.0), ("nu", 0.0),
                                        ("contact_ratio", 2.5), ("law", "triangular"),
                                        ("law", 0.0), ("B0", np.nan)])
def test_bad_parameters(name, value):
    with pytest.raises(ValueError, match=name):
        as_params(dict(SWITCHING, **{name: value}))


def test_params_from_dict():
    d = dict(SWITCHING)
    d["stiffness"] = d.pop("law")
    p = as_params(d)
    assert isinstance(p, BearingParams) and p.law == "trapezoidal" and p.eta_g == 0.2
    with pytest.raises(ValueError, match="once"):
        as_params(dict(d, law="rectangular"))
    with pytest.raises(TypeError):
        as_params({k: v for k, v in SWITCHING.items() if k != "kappa_g"})  # no silent default


def test_dead_zone_and_switching_functions():
    u = np.array([1.0, 0.3, 0.1, 0.0, -0.3, -2.0])
    np.testing.assert_array_equal(bearing_dead_zone(u, 0.3), [0.7, 0.0, 0.0, 0.0, 0.0, -1.7])
    np.testing.assert_array_equal(bearing_dead_zone(u, 0.0), u)
    np.testing.assert_array_equal(bearing_dead_zone(u, np.inf), 0.0 * u)
    y = [1.0, 0.0, 0.5, 0.0, 2.0, 0.0]  # delta = -0.5
    np.testing.assert_allclose(switching_functions(y, SWITCHING),
                               [-0.5, 1.5, 0.2, -0.8, 1.8, -2.2], rtol=0, atol=1e-15)


def test_rhs_of_the_region_is_the_full_field():
    """Away from every boundary, the region's smooth field equals the by-value field; in a wrong
    region it does not (each of the three dead zones)."""
    rng = np.random.default_rng(0)
    p = as_params(SWITCHING)
    T = _T(SWITCHING)
    n = 0
    for _ in range(200):
        y = rng.normal(scale=[3, 2, 0.6, 1, 0.6, 1])
        t = rng.uniform(0, 3 * T)
        if np.abs(switching_functions(y, p)).min() < 1e-3:
            continue
        regions = initial_regions(t, y, p)
        piece = (t - 1e-9, t + 1e-9)
        if np.abs(np.mod(t, T) - np.array([0, 0.05, 0.45, 0.5, 1.0]) * T).min() < 1e-6:
            continue
        full = bearing_rhs_full(t, y, p)
        np.testing.assert_allclose(bearing_rhs(t, y, regions, piece, p), full, rtol=1e-14,
                                   atol=1e-14)
        for j in range(3):
            wrong = list(regions)
            wrong[j] = (regions[j] + 2) % 3 - 1
            assert np.abs(bearing_rhs(t, y, tuple(wrong), piece, p) - full).max() > 1e-6
        n += 1
    assert n > 150


def test_full_field_literal():
    """The by-value field against the equations written out by hand at one state."""
    p = as_params(dict(SWITCHING, law=0.9, theta=0.4))
    y = [0.3, -0.2, -0.5, 0.7, 0.25, -0.1]  # delta = -0.45 (free), u_p -> -0.2, u_g -> 0.05
    t = 1.3
    w = 2 * 0.08 * (-0.2 + 0.7 + 0.1)
    expected = [-0.2, 1.0 + 3.5 * math.cos(0.8 * 1.3 + 0.4) - w, 0.7,
                -(2 * 0.1 * 0.7 + 3.0 * (-0.2) + w) / 1.0, -0.1,
                -(2 * 0.05 * (-0.1) + 5.0 * 0.05 - w) / 2.0]
    np.testing.assert_allclose(bearing_rhs_full(t, y, p), expected, rtol=1e-14, atol=1e-15)
    y2 = [2.0, -0.2, -0.5, 0.7, 0.25, -0.1]  # delta = 1.25: drive contact, k = 0.9
    w2 = 0.9 * 1.25 + w
    assert bearing_rhs_full(t, y2, p)[1] == pytest.approx(
        1.0 + 3.5 * math.cos(0.8 * 1.3 + 0.4) - w2, rel=1e-14)


def test_initial_regions_on_boundaries():
    p = as_params(dict(SWITCHING, B=0.0, law=1.0))
    # mesh at delta = 0, at rest: the bare load B0 > 0 pushes into contact
    assert initial_regions(0.0, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], p) == (1, 0, 0)
    # delta = 0 moving apart -> separated; delta = -eta moving down -> back contact
    assert initial_regions(0.0, [0.0, -1.0, 0.0, 0.0, 0.0, 0.0], p)[0] == 0
    assert initial_regions(0.0, [-2.0, -1.0, 0.0, 0.0, 0.0, 0.0], p)[0] == -1
    # pinion on +eta_p moving out / in; gear on -eta_g at rest pushed outwards by the mesh force
    assert initial_regions(0.0, [1.0, 0.0, 0.3, 1.0, 0.0, 0.0], p)[1] == 1
    assert initial_regions(0.0, [1.0, 0.0, 0.3, -1.0, 0.0, 0.0], p)[1] == 0
    assert initial_regions(0.0, [1.0, 0.0, -0.3, -1.0, 0.0, 0.0], p)[1] == -1
    # delta = 1 + 0.2 > 0: w > 0 pushes the gear towards +u: from -eta_g at rest it moves in
    assert initial_regions(0.0, [1.0, 0.0, 0.0, 0.0, -0.2, 0.0], p)[2] == 0
    assert initial_regions(0.0, [-5.0, 0.0, 0.0, 0.0, -0.2, 0.0], p)[2] == -1  # w < 0 pushes out


# --------------------------------------------------------------------------------------------------
# closed forms
# --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("regions", [(1, -1, 1), (0, 0, 1), (-1, 1, -1)])
def test_linear_system_is_the_field_of_the_mode(regions):
    """The hand-written (A, b0, bc) against the by-value field at states inside the mode."""
    p = as_params(dict(SWITCHING, law=0.9, theta=0.3))
    A, b0, bc = bearing_linear_system(p, regions)
    rng = np.random.default_rng(1)
    for _ in range(20):
        y = rng.normal(size=6)
        # place the state inside the mode
        y[2] = {1: 0.3 + abs(y[2]), 0: 0.1 * y[2] / (1 + abs(y[2])), -1: -0.3 - abs(y[2])}[
            regions[1]]
        y[4] = {1: 0.2 + abs(y[4]), 0: 0.1 * y[4] / (1 + abs(y[4])), -1: -0.2 - abs(y[4])}[
            regions[2]]
        d = {1: 0.1 + abs(y[0]), 0: -1.0 + 0.5 * y[0] / (1 + abs(y[0])), -1: -2.1 - abs(y[0])}[
            regions[0]]
        y[0] = d - y[2] + y[4]
        assert initial_regions(0.0, y, p) == regions
        t = rng.uniform(0, 10)
        lin = A @ y + b0 + bc * math.cos(p.nu * t + p.theta)
        np.testing.assert_allclose(lin, bearing_rhs_full(t, y, p), rtol=1e-13, atol=1e-13)


def test_static_equilibrium_closed_forms():
    """The doc's equilibrium: a zero of the field, and -A^-1 b0 of the contact mode."""
    d = dict(SWITCHING, B=0.0, law=0.8)
    ye = bearing_static_equilibrium(d)
    assert np.abs(bearing_rhs_full(0.7, ye, d)).max() < 1e-15
    np.testing.assert_allclose(bearing_linear_steady_state(d, 0.0), ye, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(ye[[2, 4]], [-(1 / 3 + 0.3), 1 / 5 + 0.2], rtol=1e-15)
    assert (ye[0] + ye[2] - ye[4]) == pytest.approx(1 / 0.8, rel=1e-14)


@pytest.mark.parametrize("clearances", [(0.0, 0.0), (0.3, 0.2)])
def test_linear_case_steady_state_and_monodromy(clearances):
    """Constant k, no mesh separation, the bearings either without clearance (one linear law) or
    with clearances held in contact (mode (1, -1, 1)): the reference against the complex linear
    solve and expm(A T).  Slowest decay rate of the mode: 0.053, so 80 periods leave ~1e-12 of
    the zero-state transient (measured 1e-11)."""
    d = dict(LINEAR, eta_p=clearances[0], eta_g=clearances[1])
    regions = (1, 1, 1) if clearances[0] == 0.0 else (1, -1, 1)
    T = _T(d)
    ts = np.linspace(0.0, T, 401)
    ss = bearing_linear_steady_state(d, ts, regions)
    h = np.array([switching_functions(y, d) for y in ss])
    assert h[:, 0].min() > 8.0  # the mesh never separates
    if clearances[0] > 0.0:
        assert h[:, 3].min() > 2.0 and h[:, 4].min() > 1.0  # both bearings stay in contact
    # starting on the steady state: stays on it, no switch
    y0 = ss[0]
    r = bearing_reference(d, y0, np.linspace(0.0, 5 * T, 41))
    assert sum(r.switches.values()) == 0
    err = np.abs(r.ys - bearing_linear_steady_state(d, r.ts, regions)).max()
    assert err < 1e-10, err
    # from rest (with clearances the bearings start inside them and switch once each): after
    # 80 periods the state is the steady state
    r = bearing_reference(d, np.zeros(6), 80 * T)
    assert r.final_regions == regions
    err = np.abs(r.ys[-1] - bearing_linear_steady_state(d, 80 * T, regions)).max()
    assert err < 1e-8, err
    # monodromy
    J = bearing_monodromy_fd(d, y0, 1)
    M = bearing_linear_monodromy(d, regions)
    assert np.abs(J - M).max() < 1e-6, np.abs(J - M).max()
    assert np.abs(M - np.eye(6)).max() > 0.1
    # the sensitivity helper is the largest entry of M^n
    S = bearing_poincare_sensitivity(d, y0, 2)
    np.testing.assert_allclose(S, [np.abs(M).max(), np.abs(M @ M).max()], rtol=1e-6)
    S_true = np.array([np.abs(M).max(), np.abs(M @ M).max()])
    assert abs(S_true[0] / S_true[1] - 1) > 1e-2
    thr = S_true.mean()
    mask = insensitive_sections(d, y0, 2, error=1.0, tol=thr)
    assert mask.tolist() == (S_true <= thr).tolist()


def test_static_equilibrium_from_rest():
    """B = 0, constant k: from rest (bearings inside their clearances) the reference settles on the
    doc's equilibrium; started there it stays, without a switch."""
    d = dict(SWITCHING, zeta=0.2, nu=1.0, B=0.0, law=0.8, zeta_p=0.5, zeta_g=0.5)
    T = _T(d)
    ye = bearing_static_equilibrium(d)
    r = bearing_reference(d, np.zeros(6), 40 * T)
    assert r.initial_regions == (1, 0, 0) and r.final_regions == (1, -1, 1)
    assert r.switches == {"mesh": 0, "pinion": 1, "gear": 1}
    err = np.abs(r.ys[-1] - ye).max()
    assert err < 1e-10, err
    r = bearing_reference(d, ye, 5 * T)
    assert r.initial_regions == (1, -1, 1) and sum(r.switches.values()) == 0
    assert np.abs(r.ys - ye).max() < 1e-13


def test_det_monodromy_is_exp_trace_with_switches():
    """Over one period with switches in all three dead zones (back-flank contact included), the
    FD monodromy has det = exp(trace T) (Liouville; no saltation).  Measured relative error
    1e-7 (h = 1e-6)."""
    d = SWITCHING
    T = _T(d)
    y0 = bearing_flow(d, np.zeros(6), 20 * T)
    r = bearing_reference(d, y0, np.array([21 * T]), t0=20 * T)
    assert min(r.switches.values()) >= 4
    assert any(reg[0] == -1 for reg in r.events.to_region)
    J = bearing_monodromy_fd(d, y0, 1, t0=20 * T)
    trace = -2 * 0.08 - 2 * (0.1 + 0.08) / 1.0 - 2 * (0.05 + 0.08) / 2.0
    assert bearing_trace(d) == pytest.approx(trace, rel=1e-15)
    rel = abs(np.linalg.det(J) / math.exp(trace * T) - 1)
    assert rel < 1e-6, rel


def test_rigid_bearing_limit():
    """eta_p = eta_g = 0, kappa_p = kappa_g = kappa -> inf: x tends to the Sato model's, with an
    error ~ 1/kappa.  Fig. 1 mesh at nu = 0.8: a period-1 orbit with contact loss every period
    (nu = 1.5 of that set is not periodic from rest: its Poincaré points still differ by O(1)
    after 80 periods).  Both start on the Sato orbit (reached from rest in 60 periods; bearings
    at rest, u = 0); the bearing modes (frequency sqrt(kappa), damped at (zeta_p + zeta)/mu =
    0.58, i.e. by 0.01 a period) and the O(1/kappa) start-up offset have decayed by period 8;
    errors in x over the sections 8..12.  Measured: 1.38, 0.127, 0.0126 for kappa = 1e2, 1e3,
    1e4 (slope -1.02); 15-30 s on 2 shared cores, most of it kappa = 1e4 (stiff: DOP853
    resolves the bearing oscillation)."""
    d = dict(zeta=0.08, nu=0.8, B=3.5, B0=1.0, eta=7.0, law="trapezoidal", mu_p=1.0, mu_g=1.0,
             zeta_p=0.5, zeta_g=0.5, eta_p=0.0, eta_g=0.0)
    T = _T(d)
    sato_args = dict(zeta=0.08, nu=0.8, B=3.5, B0=1.0, eta=7.0, law="trapezoidal")
    ys = sato_reference(**sato_args, ts=T * np.arange(62))
    assert np.abs(ys[-1] - ys[-2]).max() < 1e-9  # on the period-1 orbit
    y_orbit = ys[-1]
    ts = T * np.arange(13)
    sato = sato_reference(**sato_args, y0=y_orbit, ts=ts)
    kappas = np.array([1e2, 1e3, 1e4])
    errs = []
    for kappa in kappas:
        r = bearing_reference(dict(d, kappa_p=kappa, kappa_g=kappa),
                              [y_orbit[0], y_orbit[1], 0.0, 0.0, 0.0, 0.0], ts)
        assert r.switches["mesh"] >= 24 and r.switches["pinion"] == 0
        errs.append(np.abs(r.ys[8:, 0] - sato[8:, 0]).max())
    slope = np.polyfit(np.log(kappas), np.log(errs), 1)[0]
    assert -1.2 <= slope <= -0.8, (slope, errs)
    assert errs[-1] < 0.05, (slope, errs)


# --------------------------------------------------------------------------------------------------
# the piecewise machinery
# --------------------------------------------------------------------------------------------------


def test_against_naive_integration():
    """The event-driven reference against DOP853 on the by-value field with short steps (kinks
    and the trapezoidal law's kinks inside steps; no events).  Measured: 1.7e-10 over 1 period."""
    d = SWITCHING
    T = _T(d)
    y0 = bearing_flow(d, np.zeros(6), 10 * T)
    ts = 10 * T + np.linspace(0.0, T, 5)
    r = bearing_reference(d, y0, ts, t0=10 * T)
    assert min(r.switches.values()) >= 4
    p = as_params(d)
    sol = solve_ivp(lambda t, y: bearing_rhs_full(t, y, p), (ts[0], ts[-1]), y0,
                    method="DOP853", rtol=1e-12, atol=1e-12, max_step=5e-3, t_eval=ts)
    err = np.abs(sol.y.T - r.ys).max()
    assert err < 1e-6, err


def test_switch_counts_against_dense_sampling():
    """Each dead zone's switch count equals the region changes of densely sampled states, and
    the events are where the switching functions vanish."""
    d = SWITCHING
    T = _T(d)
    y0 = bearing_flow(d, np.zeros(6), 10 * T)
    ts = 10 * T + np.linspace(0.0, 2 * T, 4001)
    r = bearing_reference(d, y0, ts, t0=10 * T, dense=True)
    p = as_params(d)
    h = np.array([switching_functions(y, p) for y in r.ys])
    regions = np.stack([
        np.where(h[:, 0] >= 0, 1, np.where(h[:, 1] <= 0, -1, 0)),
        np.where(h[:, 2] >= 0, 1, np.where(h[:, 3] >= 0, -1, 0)),
        np.where(h[:, 4] >= 0, 1, np.where(h[:, 5] >= 0, -1, 0)),
    ], axis=1)
    counts = (regions[1:] != regions[:-1]).sum(axis=0)
    assert counts.tolist() == [r.switches["mesh"], r.switches["pinion"], r.switches["gear"]]
    assert min(counts) >= 6
    for t, a, b in zip(r.events.t, r.events.from_region, r.events.to_region):
        j = [a[i] != b[i] for i in range(3)].index(True)
        y = bearing_flow(d, y0, t, t0=10 * T)
        hh = switching_functions(y, p)
        assert min(abs(hh[2 * j]), abs(hh[2 * j + 1])) < 1e-9


def test_restart_consistency():
    d = SWITCHING
    T = _T(d)
    full = bearing_reference(d, np.zeros(6), 10 * T)
    half = bearing_reference(d, np.zeros(6), 5 * T)
    rest = bearing_reference(d, half.ys[-1], 10 * T, t0=5 * T)
    assert np.abs(rest.ys - full.ys[5:]).max() < 1e-9
    assert full.sections.all() and len(full.section_times) == 11
    s = full.switches_in(0.0, 5 * T)
    assert {k: s[k] + rest.switches[k] for k in s} == full.switches


def test_output_times():
    d = SWITCHING
    T = _T(d)
    r = bearing_reference(d, np.zeros(6), 2.5 * T)
    np.testing.assert_allclose(r.ts, [0.0, T, 2 * T, 2.5 * T], rtol=1e-15)
    assert r.sections.tolist() == [True, True, True, False]
    r2 = bearing_reference(d, np.zeros(6), 2.5 * T, t0=0.5 * T)
    np.testing.assert_allclose(r2.ts, [T, 2 * T, 2.5 * T], rtol=1e-15)  # t0 is no section time
    with pytest.raises(ValueError, match="t_end"):
        bearing_reference(d, np.zeros(6), -1.0)


def test_zero_clearance_watched_or_not():
    """eta_p = eta_g = 0: one linear bearing law; switching labels at u = 0 changes nothing."""
    d = dict(SWITCHING, eta_p=0.0, eta_g=0.0)
    T = _T(d)
    a = bearing_reference(d, np.zeros(6), 4 * T)
    b = bearing_reference(d, np.zeros(6), 4 * T, watch_zero_clearance=True)
    assert a.switches["pinion"] == a.switches["gear"] == 0
    assert b.switches["pinion"] > 0 and b.switches["gear"] > 0
    assert a.switches["mesh"] == b.switches["mesh"]
    assert np.abs(a.ys - b.ys).max() < 1e-10


def test_mesh_grazing_excursion():
    """A dip of depth 1e-8 into drive contact (the reference.py grazing test, with the bearings at
    rest inside their clearances): zeta = B = 0, B0 = -1, so delta = x = x0 + v0 t - t^2/2 peaks at
    t = v0 = 2 with 1e-8 and crosses 0 at 2 -/+ sqrt(2e-8).  Found by the extremum check only."""
    dd, v0 = 1e-8, 2.0
    d = dict(SWITCHING, zeta=0.0, B=0.0, B0=-1.0, eta=1000.0, law=1.0)
    y0 = [-v0**2 / 2 + dd, v0, 0.0, 0.0, 0.0, 0.0]
    depth = y0[0] + v0**2 / 2
    exact = [v0 - math.sqrt(2 * depth), v0 + math.sqrt(2 * depth)]
    r = bearing_reference(d, y0, np.linspace(0.0, 5.0, 5))
    assert [reg[0] for reg in r.events.to_region] == [1, 0]
    assert r.info["grazing_recovered"] >= 1
    np.testing.assert_allclose(r.events.t, exact, rtol=0, atol=1e-10)
    blind = bearing_reference(d, y0, np.linspace(0.0, 5.0, 5), grazing=False)
    assert len(blind.events) == 0


@pytest.mark.parametrize("which", ["pinion", "gear"])
def test_bearing_grazing_excursion(which):
    """A bearing touching its far-side clearance for 9e-3 (gear: 1.3e-2): B = zeta = zeta_b = 0;
    the mesh at its static deflection (w = 1) pushes the pinion towards -u (the gear towards +u),
    and it starts 1e-3 inside the +eta_p (-eta_g) boundary, moving out with the speed that (under
    w = 1) peaks ~1e-5 beyond it.  The extremum check finds the excursion; plain event detection
    misses it; a run with steps of 1e-4 sees it as ordinary crossings (measured: same times to
    2e-12, states to 1.2e-14).  Before the restart nudge this chattered (module docstring)."""
    d = dict(zeta=0.0, nu=1.0, B=0.0, B0=1.0, eta=2.0, law=1.0, mu_p=1.0, mu_g=2.0,
             kappa_p=3.0, kappa_g=5.0, zeta_p=0.0, zeta_g=0.0, eta_p=0.3, eta_g=0.2)
    eps, depth = 1e-3, 1e-5
    if which == "pinion":
        up, vp, ug, vg = 0.3 - eps, math.sqrt(2 * (eps + depth) / 1.0), 0.0, 0.0
    else:
        up, vp, ug, vg = 0.0, 0.0, -0.2 + eps, -math.sqrt(2 * (eps + depth) / 2.0)
    y0 = [1.0 - up + ug, 0.0, up, vp, ug, vg]
    ts = np.array([0.0, 0.1])
    r = bearing_reference(d, y0, ts)
    other = "gear" if which == "pinion" else "pinion"
    assert r.switches == {"mesh": 0, which: 2, other: 0}
    assert r.info["grazing_recovered"] >= 1
    assert bearing_reference(d, y0, ts, grazing=False).switches[which] == 0
    fine = bearing_reference(d, y0, ts, grazing=False, max_step=1e-4)
    assert fine.switches[which] == 2
    np.testing.assert_allclose(r.events.t, fine.events.t, rtol=0, atol=1e-10)
    assert np.abs(r.ys - fine.ys).max() < 1e-12
