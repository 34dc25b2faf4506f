"""The Sato model and its integration, against independent references (tests/reference.py)."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from paper_params import SATO_SETS, period, rectangular_ref, sato_ref, section_times
from reference import backlash, linear_steady_state, stiffness

import gearjax as gj


def paper_set(name, **kw):
    """A literal parameter set (MODELS.md) with changes: the model and the reference are both
    built from it (never from the model's stored fields)."""
    return SATO_SETS[name] | kw


# -- accuracy against the independent references -------------------------------------------


@pytest.mark.parametrize("name", list(SATO_SETS))
def test_paper_sets_match_scipy_reference_over_10_periods(name):
    d = paper_set(name)
    ts = section_times(d, 10)
    sol = gj.simulate(gj.SatoModel(**d), jnp.zeros(2), ts[-1], ts=ts, rtol=1e-10, atol=1e-10)
    expected = sato_ref(d, (0.0, 0.0), ts)
    err = np.max(np.abs(np.asarray(sol.ys) - expected))
    assert sol.status == gj.Status.SUCCESS
    assert sol.stats.num_events > 0 or name == "constant_load"
    assert err < 1e-7, err


def test_tsit5_and_dopri8_also_match_reference():
    d = paper_set("fig3")
    model = gj.SatoModel(**d)
    ts = section_times(d, 10)
    expected = sato_ref(d, (0.0, 0.0), ts)
    for solver in (diffrax.Tsit5(), diffrax.Dopri8()):
        sol = gj.simulate(model, jnp.zeros(2), ts[-1], ts=ts, solver=solver, rtol=1e-10,
                          atol=1e-10)
        assert np.max(np.abs(np.asarray(sol.ys) - expected)) < 1e-7


def test_non_chaotic_set_over_hundreds_of_periods():
    # Constant external load (B = 0): the paper says the steady response is periodic.
    d = paper_set("constant_load")
    ts = section_times(d, 300)[::10]
    sol = gj.simulate(gj.SatoModel(**d), jnp.zeros(2), ts[-1], ts=ts, solver=diffrax.Tsit5())
    expected = sato_ref(d, (0.0, 0.0), ts)
    assert np.max(np.abs(np.asarray(sol.ys) - expected)) < 1e-7


def test_rectangular_law_matches_piecewise_closed_form():
    # Between switches the rectangular-law model is linear: an exact oracle without any ODE solver.
    d = paper_set("fig3", zeta=0.05, eta=2.0)
    ts = section_times(d, 20)
    exact, events = rectangular_ref(d, (0.0, 0.0), ts, return_events=True)
    sol = gj.simulate(gj.SatoModel(**d), jnp.zeros(2), ts[-1], ts=ts)
    assert len(events) > 10
    assert np.max(np.abs(np.asarray(sol.ys) - exact)) < 1e-8


def test_linear_case_equals_closed_form_steady_state():
    d = dict(zeta=0.05, nu=1.3, B=0.3, B0=1.0, eta=50.0, stiffness=1.0)
    ts = section_times(d, 10)
    args = (d["zeta"], d["stiffness"], d["nu"], d["B"], d["B0"], 0.0)
    x0, v0 = linear_steady_state(*args, np.asarray([0.0]))
    sol = gj.simulate(gj.SatoModel(**d), jnp.array([x0[0], v0[0]]), ts[-1], ts=ts)
    x, v = linear_steady_state(*args, ts)
    err = np.max(np.abs(np.asarray(sol.ys) - np.stack([x, v], -1)))
    assert sol.stats.num_events == 0
    assert err < 1e-8, err


def test_dynamic_load_is_k_times_g():
    d = paper_set("fig2")
    model = gj.SatoModel(**d)
    ts = np.linspace(0.0, 30.0, 301)
    sol = gj.simulate(model, jnp.zeros(2), ts[-1], ts=ts, solver=diffrax.Tsit5())
    ys = np.asarray(sol.ys)
    load = np.asarray(gj.dynamic_load(model, sol.ts, sol.ys))
    expected = stiffness(d["stiffness"], ts, d["nu"], 1.5) * backlash(ys[:, 0], d["eta"])
    np.testing.assert_allclose(load, expected, rtol=0, atol=1e-12)
    assert float(gj.dynamic_load(model, 0.0, jnp.array([-15.0, 0.0]))) < 0  # back flank


# -- convergence, events versus no events --------------------------------------------------


def _plain_solve(model, y0, t1, tol):
    """diffrax without events or breakpoints on the by-value vector field: kinks inside steps."""
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(model.vector_field), diffrax.Tsit5(), 0.0, t1, None, y0,
        stepsize_controller=diffrax.PIDController(rtol=tol, atol=tol), max_steps=1_000_000,
    )
    return np.asarray(sol.ys[-1])


@pytest.mark.slow
def test_error_falls_with_tolerance_with_events_and_stalls_without():
    d = paper_set("fig1")
    model = gj.SatoModel(**d)
    t1 = 5 * period(d)
    expected = sato_ref(d, (0.0, 0.0), [0.0, t1])[-1]
    tols = np.array([1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12])
    err_events, err_plain = [], []
    for tol in tols:
        sol = gj.simulate(model, jnp.zeros(2), t1, rtol=float(tol), atol=float(tol),
                          solver=diffrax.Tsit5())
        err_events.append(np.max(np.abs(np.asarray(sol.ys[-1]) - expected)))
        err_plain.append(np.max(np.abs(_plain_solve(model, jnp.zeros(2), t1, tol) - expected)))
    # With events: the error is proportional to the tolerance down to 1e-11 (the reference
    # itself is accurate to ~1e-12).
    slope_events = np.polyfit(np.log10(tols[:-1]), np.log10(err_events[:-1]), 1)[0]
    assert slope_events > 0.8, (slope_events, err_events)
    assert err_events[-2] < 1e-10
    # Without events the error stalls (kinks inside steps): no gain from 1e-10 to 1e-12.
    slope_plain = np.polyfit(np.log10(tols[-3:]), np.log10(err_plain[-3:]), 1)[0]
    assert slope_plain < 0.3, (slope_plain, err_plain)
    assert min(err_plain[-3:]) > 100 * err_events[-2], (err_plain, err_events)


# -- smoothed model ------------------------------------------------------------------------


@pytest.mark.parametrize("law", ["trapezoidal", "rectangular"])
def test_smoothed_error_falls_at_least_linearly_in_delta(law):
    d = paper_set("fig1", stiffness=law)
    t1 = 3 * period(d)
    exact = np.asarray(gj.simulate(gj.SatoModel(**d), jnp.zeros(2), t1,
                                   solver=diffrax.Tsit5()).ys[-1])
    deltas = np.array([0.08, 0.04, 0.02, 0.01])
    errs = []
    for delta in deltas:
        sm = gj.SatoModel(**paper_set("fig1", stiffness=law), smoothing=float(delta))
        y = np.asarray(gj.simulate(sm, jnp.zeros(2), t1, solver=diffrax.Tsit5()).ys[-1])
        errs.append(np.max(np.abs(y - exact)))
    slope = np.polyfit(np.log(deltas), np.log(errs), 1)[0]
    assert slope >= 0.9, (slope, errs)
    assert errs[-1] < errs[0] / 6


def test_smoothed_backlash_bound():
    x = jnp.linspace(-10.0, 3.0, 2001)
    for d in (0.1, 0.01):
        err = jnp.abs(gj.SatoModel(0.1, 1.5, 0, 1, 7.0, smoothing=d).mesh_force(
            0.3, jnp.stack([x, 0 * x], -1)) - gj.SatoModel(0.1, 1.5, 0, 1, 7.0).mesh_force(
            0.3, jnp.stack([x, 0 * x], -1)))
        assert float(jnp.max(err)) <= d * np.log(2) * 1.0000001


# -- differentiation and vmap --------------------------------------------------------------


def test_jacfwd_of_one_period_matches_reference_finite_differences():
    d = paper_set("fig1")
    model = gj.SatoModel(**d)
    T = period(d)
    y0 = np.array([0.4, -0.8])  # this orbit crosses x = 0 within the period
    J = np.asarray(jax.jacfwd(lambda y: gj.flow(model, 0.0, T, y)[0])(jnp.asarray(y0)))
    h = 1e-5
    Jfd = np.stack([(sato_ref(d, y0 + h * e, [0.0, T])[-1] - sato_ref(d, y0 - h * e, [0.0, T])[-1])
                    / (2 * h) for e in np.eye(2)], axis=1)
    _, events = sato_ref(d, y0, [0.0, T], return_events=True)
    assert len(events) >= 1
    np.testing.assert_allclose(J, Jfd, rtol=0, atol=1e-6)
    assert abs(np.linalg.det(J) - np.exp(-2 * d["zeta"] * T)) < 1e-8


@pytest.mark.slow
def test_vmap_over_parameters_equals_loop():
    base = gj.SatoModel(**paper_set("fig1"))
    nus = jnp.array([1.3, 1.5, 1.7])
    T = 10.0

    def one(nu):
        return gj.flow(eqx.tree_at(lambda m: m.nu, base, nu), 0.0, T, jnp.zeros(2),
                       solver=diffrax.Tsit5())[0]

    batched = jax.jit(jax.vmap(one))(nus)
    looped = jnp.stack([one(nu) for nu in nus])
    assert float(jnp.max(jnp.abs(batched - looped))) < 1e-12


def test_poincare_samples_are_the_states_at_multiples_of_T():
    d = paper_set("fig4")
    sec = gj.poincare(gj.SatoModel(**d), jnp.zeros(2), 3, 4, solver=diffrax.Tsit5())
    ts = section_times(d, 6)
    expected = sato_ref(d, (0.0, 0.0), ts)[3:7]
    assert sec.ys.shape == (4, 2)
    np.testing.assert_allclose(np.asarray(sec.ts), ts[3:7], rtol=1e-14)
    assert np.max(np.abs(np.asarray(sec.ys) - expected)) < 1e-7


# -- bad input and failures ----------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(eta=-1.0), "eta"),
        (dict(zeta=-0.1), "zeta"),
        (dict(nu=0.0), "nu"),
        (dict(nu=-1.0), "nu"),
        (dict(contact_ratio=1.0), "contact_ratio"),
        (dict(contact_ratio=2.3), "contact_ratio"),
        (dict(smoothing=0.0), "smoothing"),
        (dict(smoothing=-0.1), "smoothing"),
        (dict(B=float("nan")), "B"),
        (dict(zeta=float("inf")), "zeta"),
        (dict(stiffness="parabolic"), "stiffness"),
        (dict(stiffness=-1.0), "stiffness"),
    ],
)
def test_bad_parameters_raise_naming_the_parameter(kwargs, match):
    p = dict(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0) | kwargs
    with pytest.raises(ValueError, match=match) as info:
        gj.SatoModel(**p)
    assert "allowed" in str(info.value)


def test_bad_integration_input_raises():
    model = gj.SatoModel(**paper_set("fig1"))
    with pytest.raises(ValueError, match="t1"):
        gj.simulate(model, jnp.zeros(2), 0.0)
    with pytest.raises(ValueError, match="t1"):
        gj.simulate(model, jnp.zeros(2), -1.0)
    with pytest.raises(ValueError, match="y0"):
        gj.simulate(model, jnp.array([jnp.nan, 0.0]), 1.0)
    with pytest.raises(ValueError, match="y0"):
        gj.simulate(model, jnp.zeros(3), 1.0)
    with pytest.raises(ValueError, match="rtol"):
        gj.simulate(model, jnp.zeros(2), 1.0, rtol=0.0)
    with pytest.raises(ValueError, match="n_record"):
        gj.poincare(model, jnp.zeros(2), 1, 0)


def test_failed_solve_is_reported_not_returned_as_numbers():
    model = gj.SatoModel(**paper_set("fig1"))
    sol = gj.simulate(model, jnp.zeros(2), 20.0, max_steps=3, throw=False,
                      solver=diffrax.Tsit5())
    assert sol.status == gj.Status.MAX_STEPS
    assert np.all(np.isnan(np.asarray(sol.ys[-1])))
    with pytest.raises(gj.SolveFailedError, match="max_steps"):
        gj.simulate(model, jnp.zeros(2), 20.0, max_steps=3, solver=diffrax.Tsit5())
    sec = gj.poincare(model, jnp.zeros(2), 0, 3, max_segments=2, throw=False,
                      solver=diffrax.Tsit5())
    assert sec.status == gj.Status.MAX_SEGMENTS
    assert np.all(np.isnan(np.asarray(sec.ys[1:])))
