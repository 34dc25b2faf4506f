"""A model of the user's own, written once as a `gearjax.SwitchedModel`, through every analysis.

The bilinear oscillator with one clearance (Shaw & Holmes, J. Sound Vib. 90(1), 1983),

    x'' + 2 zeta x' + x + alpha (x - g) H(x - g) = F cos(nu t),

is linear on each side of the stop, so its solution between switches is a closed form: every
analysis is checked against `tests/reference_bilinear.py` (closed-form pieces, switches polished
by brentq; no ODE solver, no gearjax), or against the linear oscillator's closed form for a
response that never reaches the gap. The class below is the one of `docs/user_models.md`.
"""

import math
import os
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_bilinear as ref
from scipy.optimize import brentq

import gearjax as gj


class Bilinear(gj.SwitchedModel):
    """x'' + 2 zeta x' + x + alpha (x - g) H(x - g) = F cos(nu t): a stop beyond the gap g."""

    zeta: float
    alpha: float
    gap: float
    F: float
    nu: float

    n_state = 2

    @property
    def switching_names(self):
        return ("clearance",)

    def switching_surfaces(self, t, y):
        return jnp.stack([self.gap - y[0]])          # the clearance, > 0 while free

    def region_vector_field(self, t, y, side, piece, t_period):
        x, v = y[0], y[1]
        k = jnp.where(side[0] < 0, self.alpha, 0.0)  # the stop's stiffness, where engaged
        a = self.F * jnp.cos(self.nu * t) - 2 * self.zeta * v - x - k * (x - self.gap)
        return jnp.stack([v, a])

    def check(self):
        return gj.check_fields(self, [
            ("zeta", "zeta", dict(low=0.0, allowed="zeta >= 0")),
            ("alpha", "alpha", dict(low=0.0, allowed="alpha >= 0")),
            ("gap", "gap", dict(allowed="any finite gap")),
            ("F", "F", dict(allowed="any finite amplitude")),
            ("nu", "nu", dict(low=0.0, low_open=True, allowed="nu > 0")),
        ])


P = dict(zeta=0.05, alpha=4.0, gap=1.0, F=0.5)
TOL = dict(rtol=1e-12, atol=1e-12)


def model_at(nu, **kw):
    return Bilinear(**{**P, **kw}, nu=nu)


def args(nu, **kw):
    p = {**P, **kw}
    return p["zeta"], p["alpha"], p["gap"], p["F"], nu


# -- the class: fields, interface, checks ------------------------------------------------------


def test_numbers_become_float_arrays_and_the_interface_follows():
    m = model_at(1.0)
    assert all(isinstance(getattr(m, f), jax.Array) and getattr(m, f).dtype == jnp.float64
               for f in ("zeta", "alpha", "gap", "F", "nu"))
    assert m.n_state == 2 and m.n_events == 1 and m.switching_names == ("clearance",)
    assert m.smoothing is None and m.exact
    np.testing.assert_array_equal(m.piece_offsets(), [0.0, 2 * np.pi])
    y = jnp.array([1.5, 0.3])
    # The mode is the side vector (-1: the clearance is closed, the stop engaged); the event
    # condition is positive inside it, and a crossing flips it.
    mode = m.initial_mode(0.0, y)
    assert mode.dtype == jnp.int32 and mode.tolist() == [-1]
    np.testing.assert_allclose(m.event_conditions(0.0, y, mode, 0, 0.0), [0.5])
    assert m.next_mode(mode, jnp.array([True])).tolist() == [1]
    assert m.next_mode(mode, jnp.array([False])).tolist() == [-1]
    # By value, broadcast over times and states (the field of the side each state is on).
    ys = jnp.array([[0.5, 0.2], [1.5, -0.1]])
    ts = jnp.array([0.0, 1.0])
    f = m.vector_field(ts, ys)
    expect = [[0.2, 0.5 - 0.02 - 0.5], [-0.1, 0.5 * np.cos(1.0) + 0.01 - 1.5 - 4.0 * 0.5]]
    np.testing.assert_allclose(f, expect, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(m.switching_functions(ts, ys), [[0.5], [-0.5]])


def test_initial_side_on_the_stop_follows_the_flow():
    m = model_at(1.0)
    on = m.gap
    # Moving into the stop (-1, engaged), or away from it (+1, free); at rest the acceleration
    # decides.
    assert m.initial_mode(0.0, jnp.stack([on, 0.1])).tolist() == [-1]
    assert m.initial_mode(0.0, jnp.stack([on, -0.1])).tolist() == [1]
    # At rest at t = 0: a = F - g = -0.5 < 0, back off the stop; with F = 2, a = 1 > 0, into it.
    assert m.initial_mode(0.0, jnp.stack([on, 0.0])).tolist() == [1]
    assert model_at(1.0, F=2.0).initial_mode(0.0, jnp.stack([on, 0.0])).tolist() == [-1]
    for x, v, t, F in [(1.0, 0.1, 0.0, 0.5), (1.0, -0.1, 0.0, 0.5), (1.0, 0.0, 0.0, 0.5),
                       (1.0, 0.0, 0.0, 2.0), (1.0, 0.0, np.pi / 2, 1.0),
                       (1.0 + 1e-3, -5.0, 0.3, 0.5)]:
        mode = model_at(1.0, F=F).initial_mode(t, jnp.array([x, v]))
        engaged = ref.initial_side(x, v, t, P["zeta"], 1.0, F, 1.0) > 0
        assert mode.tolist() == [-1 if engaged else 1]


def test_bad_parameters_and_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="zeta = -0.1 is out of range; allowed: zeta >= 0"):
        model_at(1.0, zeta=-0.1)
    with pytest.raises(ValueError, match="nu = 0.0 is out of range; allowed: nu > 0"):
        model_at(0.0)
    # Every entry point re-checks: a model changed with tree_at is refused by name.
    bad = eqx.tree_at(lambda m: m.alpha, model_at(1.0), jnp.asarray(-1.0))
    with pytest.raises(ValueError, match="alpha = -1.0 is out of range"):
        gj.poincare(bad, jnp.zeros(2), 1, 1)

    class Scalar(Bilinear):
        def switching_surfaces(self, t, y):
            return self.gap - y[0]                   # a scalar, not an array (S,)

    with pytest.raises(ValueError, match=r"switching_surfaces\(t, y\) has shape \(\)"):
        Scalar(**P, nu=1.0)

    class ThreeStates(Bilinear):
        def region_vector_field(self, t, y, side, piece, t_period):
            return jnp.stack([y[1], -y[0], y[0]])

    with pytest.raises(ValueError, match=r"region_vector_field returns shape \(3,\)"):
        ThreeStates(**P, nu=1.0)


def test_check_continuity_passes_the_bilinear_field_and_catches_a_jump():
    m = model_at(1.0)
    ts = jnp.linspace(0.0, 6.0, 7)
    ys = jnp.stack([jnp.full(7, 1.0), jnp.linspace(-2.0, 2.0, 7)], axis=-1)
    jumps = gj.check_continuity(m, ts, ys)
    assert jumps.shape == (7, 1) and np.all(jumps <= 1e-15)
    off = gj.check_continuity(m, 0.0, jnp.array([[1.0, 0.0], [0.3, 0.0]]))
    assert off[0, 0] == 0.0 and np.isnan(off[1, 0])

    class Preloaded(Bilinear):
        # A stop that pushes with a preload as soon as it engages: the force jumps by 0.2.
        def region_vector_field(self, t, y, side, piece, t_period):
            f = super().region_vector_field(t, y, side, piece, t_period)
            return f - jnp.where(side[0] < 0, jnp.stack([0.0, 0.2]), 0.0)

    with pytest.raises(ValueError, match="jumps by 0.2 across surface 'clearance'"):
        gj.check_continuity(Preloaded(**P, nu=1.0), ts, ys)
    with pytest.raises(ValueError, match="no point"):
        gj.check_continuity(m, 0.0, jnp.array([0.3, 0.0]))


# -- trajectories and sections against the closed form -----------------------------------------


def test_simulate_matches_the_closed_form_through_the_switches():
    nu = 1.0
    T = 2 * np.pi / nu
    ts = np.linspace(0.0, 6 * T, 61)
    sol = gj.simulate(model_at(nu), jnp.zeros(2), ts[-1], ts=ts, **TOL)
    want, switches = ref.bilinear_flow(*args(nu), [0.0, 0.0], ts, return_switches=True)
    assert int(sol.stats.num_events) == len(switches) >= 6
    np.testing.assert_allclose(sol.ys, want, rtol=0, atol=1e-9)


def test_poincare_matches_the_closed_form_one_state_and_a_batch():
    # nu = 0.78: a period-2 response, one engagement of the stop every other period (measured
    # with the reference: multipliers of modulus 0.45).
    nu = 0.78
    T = 2 * np.pi / nu
    n = 12
    y0s = np.array([[0.0, 0.0], [1.2, -0.5], [-0.8, 0.9]])
    want = np.stack([ref.bilinear_flow(*args(nu), y, T * np.arange(n)) for y in y0s])
    sec = gj.poincare(model_at(nu), jnp.asarray(y0s[0]), 0, n, **TOL)
    np.testing.assert_allclose(sec.ys, want[0], rtol=0, atol=1e-8)
    lanes = gj.poincare(model_at(nu), jnp.asarray(y0s), 0, n, **TOL)   # the lane engine
    np.testing.assert_allclose(lanes.ys, want, rtol=0, atol=1e-8)


def test_a_response_below_the_gap_is_the_linear_closed_form():
    # nu = 1.8: the linear steady state's amplitude 0.222 stays below the gap 1; started on it,
    # the section repeats it, no switch ever happens, and the orbit's multipliers are the
    # linear oscillator's, exp((-zeta +- i sqrt(1 - zeta^2)) T).
    nu = 1.8
    T = 2 * np.pi / nu
    y_ss = ref.linear_steady_state(P["zeta"], P["F"], nu, 0.0)
    sec = gj.poincare(model_at(nu), jnp.asarray(y_ss), 0, 12, **TOL)
    np.testing.assert_allclose(sec.ys, np.broadcast_to(y_ss, (12, 2)), rtol=0, atol=1e-11)
    assert int(sec.stats.num_events) == 0
    orbit = gj.find_periodic_orbit(model_at(nu), jnp.asarray(y_ss) + 0.01, **TOL,
                                   newton_tol=1e-10)
    np.testing.assert_allclose(orbit.y0, y_ss, rtol=0, atol=1e-10)
    mu = np.exp((-P["zeta"] + 1j * math.sqrt(1 - P["zeta"] ** 2)) * T)
    np.testing.assert_allclose(np.sort_complex(np.asarray(orbit.multipliers)),
                               np.sort_complex(np.array([mu, np.conj(mu)])), rtol=0, atol=1e-9)


# -- periodic orbits, Floquet, Lyapunov --------------------------------------------------------


@pytest.mark.parametrize("nu, periods", [(1.0, 1), (0.78, 2)])
def test_periodic_orbit_and_monodromy_match_the_closed_form(nu, periods):
    T = 2 * np.pi / nu
    guess = ref.bilinear_flow(*args(nu), [0.0, 0.0], [0.0, 200 * T])[-1]
    orbit = gj.find_periodic_orbit(model_at(nu), jnp.asarray(guess), periods, **TOL,
                                   newton_tol=1e-10)
    assert orbit.converged and orbit.stable
    y = np.asarray(orbit.y0)
    # A fixed point of the reference's period map, which switches on the way.
    back, switches = ref.bilinear_flow(*args(nu), y, [0.0, periods * T], return_switches=True)
    assert len(switches) >= 2
    np.testing.assert_allclose(back[-1], y, rtol=0, atol=1e-9)
    # The monodromy matrix by AD against central differences of the reference.
    fd = ref.period_map_jacobian(*args(nu), y, periods)
    np.testing.assert_allclose(orbit.monodromy, fd, rtol=0, atol=1e-6)
    # Liouville: the divergence is -2 zeta on both sides.
    np.testing.assert_allclose(np.linalg.det(np.asarray(orbit.monodromy)),
                               np.exp(-2 * P["zeta"] * periods * T), rtol=1e-9)


# The diffrax path's spectrum (~35 s, mostly compilation); the default run checks the same
# identity on the lane engine, in the sweep test below.
@pytest.mark.slow
def test_lyapunov_spectrum_sums_to_minus_two_zeta():
    nu = 0.78
    res = gj.lyapunov_spectrum(model_at(nu), jnp.zeros(2), 20, 40, progress=False, **TOL)
    np.testing.assert_allclose(float(np.sum(res.exponents)), -2 * P["zeta"], rtol=0, atol=1e-6)
    assert np.all(np.asarray(res.exponents) < 0)   # the period-2 orbit is stable


def test_sweep_with_lyapunov_and_classification_on_the_lane_engine():
    nus = np.array([0.78, 1.0, 1.2, 1.8])
    n_transient, n_record = 100, 16
    res = gj.sweep(model_at(1.0), {"nu": nus}, jnp.zeros(2), n_transient, n_record,
                   lyapunov=True, classify=True, progress=False, **TOL)
    assert res.ok.all()
    for i, nu in enumerate(nus):
        T = 2 * np.pi / nu
        want = ref.bilinear_flow(*args(nu), [0.0, 0.0],
                                 T * np.arange(n_transient, n_transient + n_record))
        np.testing.assert_allclose(res.ys[i], want, rtol=0, atol=1e-8, err_msg=f"nu = {nu}")
    np.testing.assert_allclose(res.exponents.sum(axis=1), -2 * P["zeta"], rtol=0, atol=1e-6)
    assert [gj.regime_label(r, p) for r, p in zip(res.regime, res.period)] == [
        "period 2", "period 1", "period 1", "period 1"]
    assert np.all(res.exponents[:, 0] < 0)



# -- continuation and the grazing curve ----------------------------------------------------------

CONT = dict(rtol=1e-11, atol=1e-11, newton_tol=1e-10)
# Where the free response's amplitude |A(nu)| reaches the gap g = 1 (the closed form).
NU_GRAZE = brentq(lambda nu: ref.grazing_gap(P["zeta"], P["F"], nu) - P["gap"], 0.69, 0.73,
                  xtol=1e-15)


@pytest.fixture(scope="module")
def branch():
    # From the linear orbit at nu = 0.69 up through the grazing (nu = 0.71069) and the period
    # doubling that follows it.
    nu0 = 0.69
    y_ss = ref.linear_steady_state(P["zeta"], P["F"], nu0, 0.0)
    orbit = gj.find_periodic_orbit(model_at(nu0), jnp.asarray(y_ss), **CONT)
    return gj.continuation(model_at(nu0), "nu", orbit, (nu0, 0.73), step=0.005, max_steps=40,
                           progress=False, **CONT)


# Continuation with its grazing and period-doubling location compiles a few solves (~1-2 min on
# 2 cores): in the slow suite, like the other continuation tests.
@pytest.mark.slow
def test_continuation_locates_the_grazing_and_the_period_doubling(branch):
    # Below the grazing the branch is the linear oscillator's orbit.
    below = branch.params < NU_GRAZE - 1e-6
    assert below.sum() >= 3
    np.testing.assert_allclose(
        branch.states[below], ref.linear_steady_state(P["zeta"], P["F"], branch.params[below],
                                                      0.0), rtol=0, atol=1e-8)
    grazings = [b for b in branch.bifurcations if "grazing" in b.kind]
    assert len(grazings) == 1 and "clearance" in grazings[0].kind
    graze = grazings[0]
    np.testing.assert_allclose(graze.param_value, NU_GRAZE, rtol=0, atol=1e-7)
    np.testing.assert_allclose(graze.y, ref.linear_steady_state(P["zeta"], P["F"], NU_GRAZE, 0.0),
                               rtol=0, atol=1e-7)
    # The period doubling just past it: the reference's monodromy there has a multiplier -1.
    pds = [b for b in branch.bifurcations if b.kind == "period_doubling"]
    assert len(pds) == 1 and NU_GRAZE < pds[0].param_value < 0.72
    mu = np.linalg.eigvals(ref.period_map_jacobian(*args(pds[0].param_value), pds[0].y))
    assert np.min(np.abs(mu + 1)) < 1e-6


@pytest.mark.slow
def test_the_grazing_curve_in_nu_and_gap_is_the_linear_amplitude(branch):
    # The grazing of the free orbit, continued in (nu, g): g = |A(nu)| = F / |1 - nu^2 + 2 i
    # zeta nu|, the closed form of the linear steady state's amplitude (its mean is 0).
    index = next(i for i, b in enumerate(branch.bifurcations) if "grazing" in b.kind)
    curve = gj.bifurcation_curve(branch, index, "gap", bounds=(0.8, 1.3),
                                 branch_bounds=(0.5, 1.0), step=0.02, max_steps=60,
                                 progress=False)
    nu, gap = curve.values["nu"], curve.values["gap"]
    assert len(nu) >= 10 and np.ptp(gap) > 0.2
    np.testing.assert_allclose(gap, ref.grazing_gap(P["zeta"], P["F"], nu), rtol=0, atol=1e-7)
    # It touches where the steady state is at its maximum x = g (v = 0 there).
    t_star = curve.grazing_times
    touch = ref.linear_steady_state(P["zeta"], P["F"], nu, t_star)
    np.testing.assert_allclose(touch[:, 0], gap, rtol=0, atol=1e-7)
    np.testing.assert_allclose(touch[:, 1], 0.0, rtol=0, atol=1e-6)


# -- fitting ------------------------------------------------------------------------------------


# slow, for the default run's 10 min on 2 cores:
# ~29 s; tests/test_fit.py keeps fitting in the default run
@pytest.mark.slow
def test_fit_recovers_the_parameters_of_a_closed_form_record():
    # 61 noise-free samples of x over 3 periods of the period-1 response at nu = 1 (two
    # switches a period), computed by the closed form; zeta, alpha and the initial state are
    # fitted from a guess 40 % and 12 % off.
    nu = 1.0
    T = 2 * np.pi / nu
    y_true = ref.bilinear_flow(*args(nu), [0.0, 0.0], [0.0, 100 * T])[-1]
    ts = np.linspace(0.0, 3 * T, 61)
    x = ref.bilinear_flow(*args(nu), y_true, ts)[:, 0]
    result = gj.fit(model_at(nu, zeta=0.07, alpha=3.5), ts, x, ("zeta", "alpha"), rtol=1e-11,
                    atol=1e-11, tol=1e-10)
    assert result.converged
    np.testing.assert_allclose([result.params["zeta"], result.params["alpha"]],
                               [P["zeta"], P["alpha"]], rtol=0, atol=1e-8)
    np.testing.assert_allclose(result.y0, y_true, rtol=0, atol=1e-8)


def test_the_documented_class_is_this_one():
    # docs/user_models.md's code block runs as written and defines the same model.
    path = os.path.join(os.path.dirname(__file__), os.pardir, "docs", "user_models.md")
    with open(path, encoding="utf-8") as f:
        blocks = re.findall(r"^```python\n(.*?)^```\s*$", f.read(), flags=re.S | re.M)
    assert len(blocks) == 1
    space = {}
    exec(compile(blocks[0], "user_models.md", "exec"), space)
    doc = space["model"]
    assert type(doc).__name__ == "Bilinear" and doc.switching_names == ("clearance",)
    ts = jnp.linspace(0.0, 5.0, 6)
    ys = jnp.stack([jnp.linspace(0.0, 2.0, 6), jnp.linspace(1.0, -1.0, 6)], axis=-1)
    mine = model_at(1.0)
    np.testing.assert_array_equal(doc.vector_field(ts, ys), mine.vector_field(ts, ys))
    np.testing.assert_array_equal(doc.switching_functions(ts, ys),
                                  mine.switching_functions(ts, ys))
    with pytest.raises(ValueError, match="alpha = -1.0 is out of range"):
        type(doc)(zeta=0.05, alpha=-1.0, gap=1.0, F=0.5, nu=1.0)
