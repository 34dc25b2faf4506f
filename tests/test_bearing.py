"""The gear pair on flexible bearings with clearances, `gearjax.GearBearingModel`.

Unit tests of the model (shapes, checks, the vector field in all 27 contact modes against a
hand-written numpy formula of `docs/models.md` §3, the static equilibrium, the damping trace), the
reduction to the Sato model as the bearings become rigid, and the comparison with the independent
scipy reference `tests/reference_bearing.py`. Every expected value is computed here from the
literal parameters, never read back from the model.
"""

import itertools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax as gj

# A mesh that visits drive, free and back-flank contact at the paper's excitation, not chaotic
# (as tests/test_muller.py's SWITCHING), with loose bearings that open their clearances.
MESH = dict(nu=1.5, B=3.5, B0=1.0, zeta=0.08, eta=1.0)
BEARINGS = dict(mu_p=0.8, mu_g=1.3, kappa_p=4.0, kappa_g=6.0, zeta_p=0.04, zeta_g=0.06,
                eta_p=0.05, eta_g=0.08)


def numpy_field(p, t, y, mode):
    """docs/models.md §3 written out by hand for constant stiffness `p["stiffness"]`, in the
    contact `mode` (mesh, pinion bearing, gear bearing; 0 negative side, 1 inside, 2 positive)."""
    x, v, up, vp, ug, vg = y
    delta, ddelta = x + up - ug, v + vp - vg
    eta, eta_p, eta_g = p["eta"], p["eta_p"], p["eta_g"]
    g = {0: delta + eta, 1: 0.0, 2: delta}[mode[0]]
    gp = {0: up + eta_p, 1: 0.0, 2: up - eta_p}[mode[1]]
    gg = {0: ug + eta_g, 1: 0.0, 2: ug - eta_g}[mode[2]]
    w = p["stiffness"] * g + 2 * p["zeta"] * ddelta
    force = p["B0"] + p["B"] * math.cos(p["nu"] * t + p.get("theta", 0.0))
    return np.array([v, force - w, vp, (-2 * p["zeta_p"] * vp - p["kappa_p"] * gp - w) / p["mu_p"],
                     vg, (-2 * p["zeta_g"] * vg - p["kappa_g"] * gg + w) / p["mu_g"]])


def state_in(p, mode, rng):
    """A random state inside `mode` (each gap 0.1 to 1 away from its boundaries' side)."""
    eta, eta_p, eta_g = p["eta"], p["eta_p"], p["eta_g"]
    up = {0: -eta_p - rng.uniform(0.1, 1), 1: rng.uniform(-0.9, 0.9) * eta_p,
          2: eta_p + rng.uniform(0.1, 1)}[mode[1]]
    ug = {0: -eta_g - rng.uniform(0.1, 1), 1: rng.uniform(-0.9, 0.9) * eta_g,
          2: eta_g + rng.uniform(0.1, 1)}[mode[2]]
    delta = {0: -eta - rng.uniform(0.1, 1), 1: -rng.uniform(0.1, 0.9) * eta,
             2: rng.uniform(0.1, 1)}[mode[0]]
    v, vp, vg = rng.normal(size=3)
    return np.array([delta - up + ug, v, up, vp, ug, vg])


CONSTANT = dict(MESH, stiffness=1.3, theta=0.4, **BEARINGS)
MODES = list(itertools.product(range(3), repeat=3))


def test_shapes_and_names():
    m = gj.GearBearingModel(**MESH)
    assert isinstance(m, gj.AbstractPiecewiseModel)
    assert m.n_state == 6 and m.n_events == 6
    assert m.switching_names == ("separation", "back_flank", "pinion_bearing_lift",
                                 "pinion_bearing_opposite", "gear_bearing_lift",
                                 "gear_bearing_opposite")
    ys = jnp.asarray(np.random.default_rng(0).normal(size=(7, 6)))
    ts = jnp.linspace(0.0, 3.0, 7)
    assert m.switching_functions(ts, ys).shape == (7, 6)
    assert m.mesh_force(ts, ys).shape == (7,)
    assert m.vector_field(ts, ys).shape == (7, 6)
    assert m.initial_mode(0.0, ys[0]).shape == (3,)
    assert m.initial_mode(0.0, ys[0]).dtype == jnp.int32
    assert m.event_conditions(0.0, ys[0], jnp.array([1, 1, 1]), 0, 0.0).shape == (6,)
    smooth = gj.GearBearingModel(**MESH, smoothing=0.01)
    assert smooth.n_events == 0 and smooth.initial_mode(0.0, ys[0]).shape == (3,)
    # Defaults as documented.
    for name, value in dict(mu_p=1.0, mu_g=1.0, kappa_p=5.0, kappa_g=5.0, zeta_p=0.05,
                            zeta_g=0.05, eta_p=0.0, eta_g=0.0, theta=0.0,
                            contact_ratio=1.5).items():
        assert float(getattr(m, name)) == value, name


@pytest.mark.parametrize("name, value, allowed", [
    ("mu_p", 0.0, "mu_p > 0"), ("mu_g", -1.0, "mu_g > 0"), ("kappa_p", 0.0, "kappa_p > 0"),
    ("kappa_g", -2.0, "kappa_g > 0"), ("zeta_p", -0.1, "zeta_p >= 0"),
    ("zeta_g", -0.1, "zeta_g >= 0"), ("eta_p", -0.5, "eta_p >= 0"),
    ("eta_g", -0.5, "eta_g >= 0"), ("zeta", -1.0, "zeta >= 0"), ("nu", 0.0, "nu > 0"),
    ("contact_ratio", 2.5, "1 < contact_ratio < 2"), ("kappa_p", math.inf, "kappa_p > 0")])
def test_bad_parameters_are_refused_by_name(name, value, allowed):
    kwargs = dict(MESH, **{name: value})
    with pytest.raises(ValueError, match=name) as e:
        gj.GearBearingModel(**kwargs)
    assert allowed in str(e.value)
    # A model changed afterwards is refused by the entry points with the same message.
    good = gj.GearBearingModel(**MESH)
    bad = eqx.tree_at(lambda q: getattr(q, name), good, jnp.asarray(value))
    with pytest.raises(ValueError, match=allowed):
        gj.flow(bad, 0.0, 1.0, jnp.zeros(6))


def test_bad_stiffness_and_state_shape():
    with pytest.raises(ValueError, match="stiffness"):
        gj.GearBearingModel(**MESH, stiffness="parabolic")
    with pytest.raises(ValueError, match="stiffness"):
        gj.GearBearingModel(**MESH, stiffness=-1.0)
    with pytest.raises(ValueError, match=r"\(6,\)|6"):
        gj.flow(gj.GearBearingModel(**MESH), 0.0, 1.0, jnp.zeros(2))


@pytest.mark.parametrize("mode", MODES, ids=lambda m: "".join(map(str, m)))
def test_vector_field_in_every_mode(mode):
    m = gj.GearBearingModel(**CONSTANT)
    rng = np.random.default_rng(sum(d * 3**i for i, d in enumerate(mode)))
    trace = (-2 * CONSTANT["zeta"] - 2 * (CONSTANT["zeta_p"] + CONSTANT["zeta"]) / CONSTANT["mu_p"]
             - 2 * (CONSTANT["zeta_g"] + CONSTANT["zeta"]) / CONSTANT["mu_g"])
    for _ in range(3):
        y = state_in(CONSTANT, mode, rng)
        t = rng.uniform(0, 2 * math.pi / CONSTANT["nu"])
        want = numpy_field(CONSTANT, t, y, mode)
        seg = m.segment_vector_field(jnp.asarray(t), jnp.asarray(y), jnp.asarray(mode, jnp.int32),
                                     jnp.asarray(0, jnp.int32), jnp.asarray(0.0))
        np.testing.assert_allclose(np.asarray(seg), want, rtol=1e-13, atol=1e-13)
        # By value (the state is inside the mode) and the mode read off the state.
        np.testing.assert_allclose(np.asarray(m.vector_field(t, jnp.asarray(y))), want,
                                   rtol=1e-13, atol=1e-13)
        assert tuple(np.asarray(m.initial_mode(t, jnp.asarray(y)))) == mode
        # Inside the mode every event condition is positive.
        conds = m.event_conditions(t, jnp.asarray(y), jnp.asarray(mode, jnp.int32), 0, 0.0)
        assert np.all(np.asarray(conds) > 0)
        # The divergence is the constant damping trace in every mode.
        jac = jax.jacfwd(lambda q: m.segment_vector_field(
            jnp.asarray(t), q, jnp.asarray(mode, jnp.int32), jnp.asarray(0, jnp.int32),
            jnp.asarray(0.0)))(jnp.asarray(y))
        assert abs(float(jnp.trace(jac)) - trace) < 1e-13


def test_next_mode_steps_one_region_per_event():
    m = gj.GearBearingModel(**MESH, eta_p=0.1, eta_g=0.1)
    mode = jnp.array([2, 1, 0], jnp.int32)
    cases = {0: [1, 1, 0], 1: [3, 1, 0], 2: [2, 0, 0], 3: [2, 2, 0], 5: [2, 1, 1]}
    for event, want in cases.items():
        mask = jnp.arange(6) == event
        assert list(np.asarray(m.next_mode(mode, mask))) == want


def test_a_closed_bearing_has_no_events():
    # eta_p = eta_g = 0: the bearings are linear, their conditions are off and never inside.
    m = gj.GearBearingModel(**MESH)
    y = jnp.array([0.3, 0.1, 0.0, -0.2, 0.0, 0.4])
    mode = m.initial_mode(0.0, y)
    assert list(np.asarray(mode)) == [2, 2, 2]
    conds = np.asarray(m.event_conditions(0.0, y, mode, 0, 0.0))
    assert np.all(conds[2:] == 1.0)


def test_on_a_boundary_the_acceleration_decides():
    # At rest on the pinion bearing's boundary u_p = -eta_p with the mesh loaded, the mesh
    # force pushes the pinion further (u_p'' < 0): contact, region 0. Reversed load: inside.
    p = dict(MESH, eta_p=0.1, eta_g=0.1, B=0.0)
    m = gj.GearBearingModel(**p)
    y = np.array([0.5 + 0.1 + 0.1, 0.0, -0.1, 0.0, 0.1, 0.0])  # delta = 0.5 > 0
    assert list(np.asarray(m.initial_mode(0.0, jnp.asarray(y)))) == [2, 0, 2]
    y_back = np.array([-2.0 + 0.1 + 0.1, 0.0, -0.1, 0.0, 0.1, 0.0])  # delta = -2 (back flank)
    # On the back flank w = k (delta + eta) = -1 < 0 pulls both bearings into their clearances.
    assert list(np.asarray(m.initial_mode(0.0, jnp.asarray(y_back)))) == [0, 1, 1]


def test_switching_functions_by_hand():
    p = dict(MESH, **BEARINGS)
    m = gj.GearBearingModel(**p)
    y = np.array([0.7, 0.2, -0.3, 0.1, 0.4, -0.5])
    delta = 0.7 - 0.3 - 0.4
    want = [delta, delta + p["eta"], 0.3 - p["eta_p"], p["eta_p"] + 0.3, 0.4 - p["eta_g"],
            0.4 + p["eta_g"]]
    np.testing.assert_allclose(np.asarray(m.switching_functions(0.0, jnp.asarray(y))), want,
                               atol=1e-15)
    # The elastic mesh load k(t) g(delta, eta) (trapezoidal law: k = 1 at t = 0).
    assert abs(float(m.mesh_force(0.0, jnp.asarray(y))) - max(delta, 0.0)) < 1e-15


def test_static_equilibrium():
    # docs/models.md §3: w = B0, delta = B0/k0, u_p = -(B0/kappa_p + eta_p),
    # u_g = B0/kappa_g + eta_g, x = delta - u_p + u_g; written out from the literals.
    p = dict(zeta=0.08, nu=1.5, B=0.0, B0=1.0, eta=1.0, stiffness=1.25, **BEARINGS)
    m = gj.GearBearingModel(**p)
    delta = 1.0 / 1.25
    up = -(1.0 / 4.0 + 0.05)
    ug = 1.0 / 6.0 + 0.08
    want = np.array([delta - up + ug, 0.0, up, 0.0, ug, 0.0])
    np.testing.assert_allclose(np.asarray(m.static_equilibrium()), want, atol=1e-15)
    assert np.max(np.abs(np.asarray(m.vector_field(0.3, jnp.asarray(want))))) < 1e-14
    assert list(np.asarray(m.initial_mode(0.0, jnp.asarray(want)))) == [2, 0, 2]
    sol = gj.simulate(m, jnp.asarray(want), 5 * m.period, jnp.linspace(0, 5 * m.period, 6),
                      rtol=1e-12, atol=1e-12)
    # (The drift is the integration error: 4e-9 at the default 1e-9, 6e-11 at 1e-11.)
    assert np.max(np.abs(np.asarray(sol.ys) - want)) < 1e-10


def test_smoothed_dead_zones():
    delta = 0.01
    p = dict(MESH, **BEARINGS)
    exact = gj.GearBearingModel(**p, stiffness=1.0)
    smooth = gj.GearBearingModel(**p, stiffness=1.0, smoothing=delta)
    rng = np.random.default_rng(3)
    ys = jnp.asarray(rng.normal(scale=0.5, size=(200, 6)))
    # |g_delta - g| <= delta ln 2 per dead zone: the bearing accelerations differ by at most
    # (kappa + 1) delta ln 2 / mu (the mesh load enters them too).
    diff = np.abs(np.asarray(smooth.vector_field(0.0, ys) - exact.vector_field(0.0, ys)))
    bound = delta * math.log(2)
    assert np.all(diff[:, 1] <= bound * (1 + 1e-12))
    assert np.all(diff[:, 3] <= (4.0 + 1) * bound / 0.8 * (1 + 1e-12))
    assert np.all(diff[:, 5] <= (6.0 + 1) * bound / 1.3 * (1 + 1e-12))
    assert np.max(diff[:, 3]) > 0.1 * bound  # it is smoothed
    # A closed bearing is linear also when smoothed: the softplus pair is exactly s.
    shut = dict(MESH, stiffness=1.0, eta=0.0)
    a = gj.GearBearingModel(**shut, smoothing=delta).vector_field(0.0, ys)
    b = gj.GearBearingModel(**shut).vector_field(0.0, ys)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-12)


# -- the rigid-bearing limit ---------------------------------------------------------------------


def test_reduces_to_the_sato_model_like_one_over_kappa():
    # kappa_p = kappa_g = kappa, no clearances: the difference in x on the attracting orbit
    # (a period-2 orbit of the Sato model, after 60 transient periods in which the bearing
    # modes decay like exp(-0.13 t)) falls like 1/kappa (docs/models.md §3).
    sato = gj.SatoModel(**MESH)
    ref = np.asarray(gj.poincare(sato, jnp.zeros(2), 60, 4, rtol=1e-10, atol=1e-10).ys)
    kappas = np.array([100.0, 300.0, 1000.0, 3000.0])
    diffs = []
    for kappa in kappas:
        m = gj.GearBearingModel(**MESH, kappa_p=kappa, kappa_g=kappa)
        ys = np.asarray(gj.poincare(m, jnp.zeros(6), 60, 4, rtol=1e-10, atol=1e-10).ys)
        diffs.append(np.max(np.abs(ys[:, 0] - ref[:, 0])))
    slope = np.polyfit(np.log(kappas), np.log(diffs), 1)[0]
    assert abs(slope + 1.0) < 0.2, (slope, diffs)
    assert diffs[-1] < 5e-3


# -- against the independent scipy reference (tests/reference_bearing.py) ------------------------

# All three dead zones switching, back-flank contact included (tests/test_reference_bearing.py's
# SWITCHING, a Fig. 1-like mesh at nu = 0.8): 46 mesh, 47 pinion and 66 gear-bearing switches in
# 12 periods from rest; it settles on a period-1 orbit on the back flank (x = -14.96).
SWITCHING = dict(zeta=0.08, nu=0.8, B=3.5, B0=1.0, eta=2.0, stiffness="trapezoidal", mu_p=1.0,
                 mu_g=2.0, kappa_p=3.0, kappa_g=5.0, zeta_p=0.1, zeta_g=0.05, eta_p=0.3,
                 eta_g=0.2)
TRACE = (-2 * 0.08 - 2 * (0.1 + 0.08) / 1.0 - 2 * (0.05 + 0.08) / 2.0)
TIGHT = dict(rtol=1e-12, atol=1e-12)


def _period(p):
    return 2 * math.pi / p["nu"]


def test_poincare_points_against_the_reference():
    from reference_bearing import bearing_reference, insensitive_sections

    n = 12
    y0 = np.zeros(6)
    ref = bearing_reference(SWITCHING, y0, n * _period(SWITCHING))
    assert min(ref.switches.values()) > 40  # every dead zone switches, often
    m = gj.GearBearingModel(**SWITCHING)
    ps = gj.poincare(m, jnp.asarray(y0), 1, n, **TIGHT)
    # Where an error of 1e-11 (either integrator's, per period) cannot grow past 1e-7 (the
    # reference's finite-difference sensitivity): here all twelve sections.
    mask = insensitive_sections(SWITCHING, y0, n, 1e-11, 1e-7)
    assert mask.sum() >= 10
    diff = np.max(np.abs(np.asarray(ps.ys) - ref.section_states[1:]), axis=1)
    assert np.all(diff[mask] < 1e-7), diff
    # Measured: 3e-12 to 3e-11.


@pytest.mark.slow  # the lane engine's compilation for 6 states: ~1 min on 2 cores
def test_sweep_on_the_lane_engine_against_the_reference():
    from reference_bearing import bearing_reference

    nus = np.array([0.8, 1.1])
    n = 6
    m = gj.GearBearingModel(**SWITCHING)
    res = gj.sweep(m, {"nu": jnp.asarray(nus)}, jnp.zeros(6), 1, n, engine="lanes",
                   progress=False, **TIGHT)
    assert np.all(np.asarray(res.ok))
    for i, nu in enumerate(nus):
        p = dict(SWITCHING, nu=float(nu))
        ref = bearing_reference(p, np.zeros(6), n * _period(p))
        diff = np.max(np.abs(np.asarray(res.ys[i]) - ref.section_states[1:]))
        assert diff < 1e-7, (nu, diff)


def _fd_close(ad, fd, tol=1e-6):
    ad, fd = np.asarray(ad), np.asarray(fd)
    return np.max(np.abs(ad - fd)) <= tol * max(1.0, np.max(np.abs(fd)))


def test_monodromy_by_ad_against_finite_differences_of_the_reference():
    from reference_bearing import bearing_monodromy_fd

    m = gj.GearBearingModel(**SWITCHING)
    T = _period(SWITCHING)
    # A state 3 periods into the transient: the three dead zones switch in the next 2 periods.
    y3 = np.asarray(gj.flow(m, 0.0, 3 * T, jnp.zeros(6), **TIGHT)[0])
    jac = jax.jacfwd(lambda y: gj.flow(m, 3 * T, 5 * T, y, **TIGHT)[0])(jnp.asarray(y3))
    fd = bearing_monodromy_fd(SWITCHING, y3, 2, h=1e-5, t0=3 * T)
    assert _fd_close(jac, fd), np.max(np.abs(np.asarray(jac) - fd))
    # Liouville: det = exp(trace * time), no saltation at the switches.
    assert abs(np.linalg.det(np.asarray(jac)) / math.exp(TRACE * 2 * T) - 1) < 1e-6


@pytest.mark.slow  # shooting with 6x6 tangents plus 12 reference runs: ~50 s on 2 cores
def test_periodic_orbit_and_its_monodromy_against_the_reference():
    from reference_bearing import bearing_flow, bearing_monodromy_fd

    m = gj.GearBearingModel(**SWITCHING)
    T = _period(SWITCHING)
    guess = np.asarray(gj.flow(m, 0.0, 150 * T, jnp.zeros(6))[0])
    orbit = gj.find_periodic_orbit(m, jnp.asarray(guess), **TIGHT)
    assert bool(orbit.converged) and bool(orbit.stable)
    y = np.asarray(orbit.y0)
    assert y.shape == (6,) and np.asarray(orbit.monodromy).shape == (6, 6)
    # The reference returns to the same state after one period ...
    assert np.max(np.abs(bearing_flow(SWITCHING, y, T) - y)) < 1e-8
    # ... and its finite-difference monodromy is the orbit's.
    fd = bearing_monodromy_fd(SWITCHING, y, 1, h=1e-5)
    assert _fd_close(orbit.monodromy, fd), np.max(np.abs(np.asarray(orbit.monodromy) - fd))
    assert len(orbit.multipliers) == 6


@pytest.mark.parametrize("smoothing", [None, pytest.param(0.05, marks=pytest.mark.slow)],
                         ids=["exact", "smoothed"])  # (smoothed: one more compilation, ~30 s)
def test_lyapunov_spectrum_sums_to_the_damping_trace(smoothing):
    m = gj.GearBearingModel(**SWITCHING, smoothing=smoothing)
    res = gj.lyapunov_spectrum(m, jnp.zeros(6), 2, 20, progress=False, **TIGHT)
    assert res.exponents.shape == (6,)
    # -2 zeta - 2 (zeta_p + zeta)/mu_p - 2 (zeta_g + zeta)/mu_g, from the literals.
    assert abs(float(res.sum) - TRACE) < 1e-6, float(res.sum) - TRACE
