"""Every analysis on n states: a 4-state model whose answers are known independently.

The model (written here, subclassing `gearjax.AbstractPiecewiseModel`) is the Sato model for
states 0-1 (delegated to a `gj.SatoModel` field: its mode, events, pieces and switching
functions) plus an uncoupled linear damped oscillator driven at the mesh frequency, states 2-3:

    w'' + 2 zeta2 w' + omega2^2 w = F2 cos(nu t).

Its periodic response is the closed form w = Re(A e^{i nu t}), A = F2 / (omega2^2 - nu^2 +
2 i zeta2 nu); its Floquet multipliers are exp(lambda T), lambda = -zeta2 +- i sqrt(omega2^2 -
zeta2^2), T = 2 pi / nu; the trace of its Jacobian is -2 zeta - 2 zeta2 everywhere, so the
Lyapunov spectrum sums to that. The Sato part is checked against the package's own Sato model
(the tests of which compare it with the scipy references) and, for the grazing, against the
closed form of the linear case (tests/reference_orbits.py).
"""

import cmath
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest
from reference_orbits import linear_grazing_B
from scipy.optimize import brentq

import gearjax as gj
from gearjax._custom_types import Array, Float

matplotlib.use("Agg")

OPTS = dict(solver=diffrax.Tsit5(), rtol=1e-10, atol=1e-10)
# The orbits compared state by state with the Sato model's: the step-size controller sees all
# four states, so the two integrations take different steps and differ by their integration
# error; at 1e-12 that is well below the 1e-10 asserted.
FINE = dict(solver=diffrax.Tsit5(), rtol=1e-12, atol=1e-12)
LINEAR = dict(zeta2=0.1, omega2=1.3, F2=0.5)
# The fold of tests/test_continuation.py: the primary resonance of the Sato model bends to low
# nu (contact loss); its upper branch ends at a fold near nu = 0.5148.
FOLD_SET = dict(zeta=0.05, B=0.2, B0=1.0, eta=50.0, stiffness="trapezoidal")


class SatoPlusOscillator(gj.AbstractPiecewiseModel):
    """The Sato model (states 0, 1) and an uncoupled linear oscillator driven at the mesh
    frequency (states 2, 3). `nu` is this model's field: the Sato part is `sato` with it."""

    sato: gj.SatoModel
    nu: Float[Array, ""]
    zeta2: Float[Array, ""]
    omega2: Float[Array, ""]
    F2: Float[Array, ""]
    smoothing: None

    def __init__(self, sato, zeta2, omega2, F2):
        if not sato.exact:
            raise ValueError("sato must be the exact Sato model (smoothing None)")
        self.sato = sato
        self.smoothing = None
        self.nu = sato.nu
        self.zeta2 = jnp.asarray(zeta2, sato.nu.dtype)
        self.omega2 = jnp.asarray(omega2, sato.nu.dtype)
        self.F2 = jnp.asarray(F2, sato.nu.dtype)

    def check(self):
        type(self.sato).check(self.mesh)
        return gj.check_fields(self, [
            ("nu", "nu", dict(low=0.0, low_open=True, allowed="nu > 0")),
            ("zeta2", "zeta2", dict(low=0.0, allowed="zeta2 >= 0")),
            ("omega2", "omega2", dict(low=0.0, low_open=True, allowed="omega2 > 0")),
            ("F2", "F2", dict(allowed="any finite number")),
        ])

    @property
    def mesh(self):
        return eqx.tree_at(lambda s: s.nu, self.sato, self.nu)

    @property
    def n_state(self):
        return 4

    @property
    def n_events(self):
        return self.sato.n_events

    def piece_offsets(self):
        return self.mesh.piece_offsets()

    def initial_mode(self, t, y):
        return self.mesh.initial_mode(t, y[:2])

    def _linear(self, c, w, u):
        return jnp.stack([u, self.F2 * jnp.cos(self.nu * c) - 2 * self.zeta2 * u
                          - self.omega2**2 * w], axis=-1)

    def segment_vector_field(self, t, y, mode, piece, t_period):
        f = self.mesh.segment_vector_field(t, y[:2], mode, piece, t_period)
        return jnp.concatenate([f, self._linear(t - t_period, y[2], y[3])])

    def event_conditions(self, t, y, mode, piece, t_period):
        return self.mesh.event_conditions(t, y[:2], mode, piece, t_period)

    def next_mode(self, mode, event_mask):
        return self.mesh.next_mode(mode, event_mask)

    def enter_piece(self, t, y, mode, piece, t_period):
        return self.mesh.enter_piece(t, y[:2], mode, piece, t_period)

    def switching_functions(self, t, y):
        return self.mesh.switching_functions(t, jnp.asarray(y)[..., :2])

    def vector_field(self, t, y, args=None):
        f = self.mesh.vector_field(t, y[..., :2])
        c = jnp.mod(t, self.period)
        return jnp.concatenate([f, self._linear(c, y[..., 2], y[..., 3])], axis=-1)


def both(**sato):
    """The Sato model of `sato` and the 4-state model built on it."""
    s = gj.SatoModel(**sato)
    return s, SatoPlusOscillator(s, **LINEAR)


def linear_orbit(nu, zeta2=LINEAR["zeta2"], omega2=LINEAR["omega2"], F2=LINEAR["F2"]):
    """(w, w') at t = 0 of the closed-form periodic response."""
    A = F2 / (omega2**2 - nu**2 + 2j * zeta2 * nu)
    return np.array([A.real, (1j * nu * A).real])


def linear_multipliers(nu, zeta2=LINEAR["zeta2"], omega2=LINEAR["omega2"]):
    T = 2 * math.pi / nu
    lam = complex(-zeta2, math.sqrt(omega2**2 - zeta2**2))
    return np.array([cmath.exp(lam * T), cmath.exp(lam.conjugate() * T)])


def assert_same_multipliers(mu, expected, tol):
    """The multisets agree: each expected multiplier has its own match within `tol`."""
    mu = list(np.asarray(mu))
    assert len(mu) == len(expected)
    for e in expected:
        j = int(np.argmin([abs(m - e) for m in mu]))
        assert abs(mu[j] - e) < tol, (e, mu)
        mu.pop(j)


# ---------------------------------------------------------------------------------------------
# The model itself


def test_model_shapes_and_checks():
    sato, model = both(nu=0.55, **FOLD_SET)
    assert model.n_state == 4 and model.switching_names == ("separation", "back_flank")
    y = jnp.array([0.3, -0.1, 0.2, 0.4])
    np.testing.assert_allclose(np.asarray(model.vector_field(0.7, y))[:2],
                               np.asarray(sato.vector_field(0.7, y[:2])), rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="omega2"):
        SatoPlusOscillator(sato, zeta2=0.1, omega2=-1.0, F2=0.5)
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        gj.find_periodic_orbit(model, np.zeros(2), **OPTS)


# ---------------------------------------------------------------------------------------------
# Periodic orbits and continuation


@pytest.fixture(scope="module")
def orbits():
    sato, model = both(nu=0.55, **FOLD_SET)
    o2 = gj.find_periodic_orbit(sato, [4.2, 2.5], **FINE)
    o4 = gj.find_periodic_orbit(model, [4.2, 2.5, 0.0, 0.0], **FINE)
    return sato, model, o2, o4


def test_periodic_orbit_and_multipliers(orbits):
    sato, model, o2, o4 = orbits
    assert bool(o4.converged) and o4.y0.shape == (4,) and o4.monodromy.shape == (4, 4)
    np.testing.assert_allclose(np.asarray(o4.y0)[:2], np.asarray(o2.y0), rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(o4.y0)[2:], linear_orbit(0.55), rtol=0, atol=1e-8)
    expected = np.concatenate([np.asarray(o2.multipliers), linear_multipliers(0.55)])
    assert_same_multipliers(o4.multipliers, expected, 1e-8)
    # The monodromy is block diagonal (uncoupled parts): exactly zero above; below, the linear
    # part's numerical error depends on the Sato part's event times (its restarts), a
    # derivative of the integration error (measured 6e-12 at rtol 1e-12).
    M = np.asarray(o4.monodromy)
    assert np.max(np.abs(M[:2, 2:])) < 1e-12 and np.max(np.abs(M[2:, :2])) < 1e-9


@pytest.fixture(scope="module")
def fold_branches(orbits):
    sato, model, o2, o4 = orbits
    kw = dict(step=0.01, direction=-1, progress=False, **OPTS)
    return (gj.continuation(sato, "nu", o2, (0.5, 0.55), **kw),
            gj.continuation(model, "nu", o4, (0.5, 0.55), **kw))


@pytest.mark.slow  # about 5 min on 2 cores: two continuations with grazing tests at each point
def test_continuation_in_nu_matches_the_sato_branch(fold_branches):
    b2, b4 = fold_branches
    assert b4.termination == b2.termination == "bounds"
    assert b4.states.shape == (len(b4), 4) and b4.segment_states.shape == (len(b4), 1, 4)
    # The same branch (the points differ: the arclength metric counts all four states): every
    # point's Sato part is a periodic orbit of the Sato model at its nu, with the Sato model's
    # multipliers there (its own AD monodromy), and its linear part is the closed form.
    sato = b2.model
    for i in range(len(b4)):
        nu = float(b4.params[i])
        s = eqx.tree_at(lambda m: m.nu, sato, jnp.asarray(nu))
        T = 2 * math.pi / nu
        y = jnp.asarray(b4.states[i, :2])
        end, _, _ = gj.flow(s, 0.0, T, y, **OPTS)
        assert np.max(np.abs(np.asarray(end) - b4.states[i, :2])) < 1e-8
        M = np.asarray(jax.jacfwd(lambda y0, s=s, T=T: gj.flow(s, 0.0, T, y0, **OPTS)[0])(y))
        expected = np.concatenate([np.linalg.eigvals(M), linear_multipliers(nu)])
        assert_same_multipliers(b4.multipliers[i], expected, 1e-7)
        np.testing.assert_allclose(b4.states[i, 2:], linear_orbit(nu), rtol=0, atol=1e-8)
        assert b4.stable[i] == bool(np.all(np.abs(expected) < 1))
    # It covers the same range, through the same fold.
    assert abs(b4.params.min() - b2.params.min()) < 1e-6
    assert b4.grazing_tests.shape == (len(b4), 2)
    np.testing.assert_array_equal(np.sign(b4.grazing_tests[[0, -1]]),
                                  np.sign(b2.grazing_tests[[0, -1]]))
    assert [b.kind for b in b4.bifurcations] == [b.kind for b in b2.bifurcations] == ["fold"]
    f2, f4 = b2.bifurcations[0], b4.bifurcations[0]
    assert f4.located and abs(f4.param_value - f2.param_value) < 1e-7
    np.testing.assert_allclose(f4.y[:2], f2.y, rtol=0, atol=1e-5)
    assert f4.y.shape == (4,) and f4.eigenvector.shape == (4,)
    # The critical eigenvector lies in the Sato block.
    assert np.max(np.abs(f4.eigenvector[2:])) < 1e-6


# The linear case of tests/test_curves.py (constant stiffness k0 = 1, zeta = 0.1, B0 = 1): at
# B = 0.3 the orbit clears the tooth-separation boundary at nu = 0.8 and grazes it where
# linear_grazing_B(nu) = 0.3, near nu = 0.869 (on the way up the resonance).
LINEAR_SATO = dict(zeta=0.1, B=0.3, B0=1.0, eta=7.0, stiffness=1.0)
NU_GRAZE = brentq(lambda nu: linear_grazing_B(nu, 0.1, 1.0, 1.0) - 0.3, 0.8, 0.9, xtol=1e-14)


@pytest.fixture(scope="module")
def grazing_branch():
    _, model = both(nu=0.8, **LINEAR_SATO)
    orbit = gj.find_periodic_orbit(model, np.array([1.0, 0.0, 0.0, 0.0]), **OPTS)
    return gj.continuation(model, "nu", orbit, (0.8, 0.88), step=0.02, max_steps=40,
                           progress=False, **OPTS)


@pytest.mark.slow  # 3-4 min on 2 cores: the grazing location's compilation for 4 states
def test_grazing_on_the_sato_part_has_the_sato_kind(grazing_branch):
    br = grazing_branch
    kinds = [b.kind for b in br.bifurcations]
    assert kinds == ["grazing_separation"], kinds
    g = br.bifurcations[0]
    assert g.located
    assert abs(g.param_value - NU_GRAZE) < 1e-8
    assert abs(g.test_value) < 1e-8 and g.y.shape == (4,)
    assert br.grazing_tests.shape == (len(br), 2)
    # The grazing curve in (nu, F2): the Sato part does not see the oscillator's forcing, so
    # the curve is nu = NU_GRAZE whatever F2 (the 4-state grazing system, continued).
    curve = gj.bifurcation_curve(br, 0, "F2", bounds=(0.3, 0.7), step=0.05, max_steps=4,
                                 progress=False)
    assert curve.kind == "grazing_separation" and curve.states.shape[1] == 4
    assert np.ptp(curve.values["F2"]) > 0.05
    np.testing.assert_allclose(curve.values["nu"], NU_GRAZE, rtol=0, atol=1e-8)


# ---------------------------------------------------------------------------------------------
# Lyapunov spectra, sweeps, classification, regime maps


@pytest.mark.slow  # about 1.5 min on 2 cores (the 4-state tangent flow's compilation)
def test_lyapunov_spectrum_sums_to_the_trace():
    sato, model = both(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    r = gj.lyapunov_spectrum(model, np.zeros(4), 50, 100, **OPTS)
    assert r.exponents.shape == (4,)
    trace = -2 * 0.08 - 2 * LINEAR["zeta2"]
    assert abs(float(r.sum) - trace) < 1e-6
    assert np.all(np.diff(np.asarray(r.exponents)) <= 0)


# One grid and one set of settings for the sweep and the regime map, which share the compiled
# lane engine.
GRID = dict(nu=np.array([1.2, 1.5]), zeta2=np.array([0.1, 0.2]))
RUN = dict(n_transient=100, n_record=32, n_lyap_periods=40)


@pytest.fixture(scope="module")
def sweep_result():
    _, model = both(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    return gj.sweep(model, gj.grid(**GRID), np.zeros(4), RUN["n_transient"], RUN["n_record"],
                    lyapunov=True, classify=True, lyapunov_periods=RUN["n_lyap_periods"],
                    progress=False, **OPTS)


@pytest.mark.slow  # about 3 min on 2 cores (the lane engine with tangents, 4 states)
def test_sweep_with_lyapunov_and_classification(sweep_result):
    res = sweep_result
    n = RUN["n_record"]
    assert res.ys.shape == (4, n, 4) and res.exponents.shape == (4, 4)
    assert np.all(res.ok)
    trace = -2 * 0.08 - 2 * np.asarray(res.params["zeta2"])
    np.testing.assert_allclose(np.sum(res.exponents, axis=1), trace, rtol=0, atol=1e-6)
    # The linear part is on its closed-form orbit after the transient (decay e^{-0.1 t}).
    for k, (nu, z2) in enumerate(zip(res.params["nu"], res.params["zeta2"])):
        np.testing.assert_allclose(res.ys[k, :, 2:], np.tile(linear_orbit(nu, z2), (n, 1)),
                                   atol=1e-6)
    assert res.regime.shape == (4,)
    # The classification of the 4-state points agrees with that of the Sato part alone.
    cls = gj.classify(res.ys[:, :, :2])
    cls4 = gj.classify(res.ys)
    np.testing.assert_array_equal(np.asarray(cls4.code), np.asarray(cls.code))
    np.testing.assert_array_equal(np.asarray(cls4.period), np.asarray(cls.period))


def test_classify_quasiperiodic_points_in_four_dimensions():
    # A closed curve in R^4 (the section of a 2-torus): quasi-periodic by the closed-curve
    # test without exponents; a cloud filling a 4-ball is not.
    k = np.arange(200)
    phi = 2 * np.pi * k * (math.sqrt(5) - 1) / 2
    curve = np.stack([np.cos(phi), np.sin(phi), 0.5 * np.cos(phi + 1), 0.3 * np.sin(phi)], -1)
    cloud = np.random.default_rng(0).normal(size=(200, 4))
    cls = gj.classify(np.stack([curve, cloud]))
    assert [int(c) for c in cls.code] == [gj.Regime.QUASIPERIODIC, gj.Regime.UNRESOLVED]


@pytest.mark.slow  # shares the sweep's compilation; about 1 min more
def test_regime_map_runs_on_four_states(sweep_result):
    _, model = both(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    rmap = gj.regime_map(model, gj.grid(**GRID), np.zeros(4), *RUN.values(), progress=False,
                         **OPTS)
    assert rmap.points.shape == (4, RUN["n_record"], 4) and rmap.exponents.shape == (4, 4)
    # The same runs as the sweep's: the same exponents and regimes.
    np.testing.assert_array_equal(np.asarray(rmap.exponents), sweep_result.exponents)
    np.testing.assert_array_equal(np.asarray(rmap.code), sweep_result.regime)
    ax = gj.plot_regime_map(rmap)
    assert ax.get_xlabel() == "ν" and ax.get_ylabel() == "zeta2"


# ---------------------------------------------------------------------------------------------
# Plots pick the coordinate


@pytest.mark.slow  # needs the sweep fixture above
def test_plot_bifurcation_draws_component_two(sweep_result):
    res = sweep_result
    ax = gj.plot_bifurcation(res, component=2)
    offsets = ax.collections[0].get_offsets()
    np.testing.assert_array_equal(np.asarray(offsets)[:, 1], res.ys[:, :, 2].reshape(-1))
    assert ax.get_ylabel() == "y₂ (Poincaré section)"
    for bad in (4, -1, 1.5, True):
        with pytest.raises(ValueError, match=r"component = .* allowed: an integer 0\.\.3"):
            gj.plot_bifurcation(res, component=bad)


@pytest.mark.slow  # about 1.5 min on 2 cores (a 4-state continuation)
def test_plot_branch_draws_component_two():
    _, model = both(zeta=0.1, nu=0.8, B=0.3, B0=1.0, eta=7.0, stiffness=1.0)
    orbit = gj.find_periodic_orbit(model, np.array([1.0, 0.0, 0.0, 0.0]), **OPTS)
    br = gj.continuation(model, "nu", orbit, (0.78, 0.82), step=0.01, max_steps=5,
                         locate=False, progress=False, **OPTS)
    ax = gj.plot_branch(br, component=2)
    line = ax.get_lines()[0]
    np.testing.assert_array_equal(line.get_ydata(), br.segment_states[:, 0, 2])
    np.testing.assert_array_equal(line.get_xdata(), br.params)
    # ... which is the closed-form response of the linear part.
    np.testing.assert_allclose(line.get_ydata(), [linear_orbit(nu)[0] for nu in br.params],
                               atol=1e-8)
    assert ax.get_ylabel().startswith("y₂")
    with pytest.raises(ValueError, match=r"component = 4 .* allowed: an integer 0\.\.3"):
        gj.plot_branch(br, component=4)
    pts = np.tile(br.states[:1], (3, 1))
    ax = gj.plot_branch(br, component=3, overlay=(np.full(3, 0.8), pts))
    np.testing.assert_array_equal(np.asarray(ax.collections[0].get_offsets())[:, 1],
                                  pts[:, 3])


# ---------------------------------------------------------------------------------------------
# Fitting


# slow, for the default run's 10 min on 2 cores:
# ~33 s; tests/test_fit.py and test_user_model keep fitting in the default run
@pytest.mark.slow
def test_fit_recovers_a_linear_mode_parameter():
    _, true = both(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    y0 = np.array([0.5, 0.0, 0.2, -0.1])
    t1 = 4 * float(true.period)
    data = gj.synthetic_transmission_error(true, y0, t1, n_samples=120, noise=0.005,
                                           observation=2, **OPTS)
    assert data.states.shape == (120, 4)
    np.testing.assert_array_equal(data.clean, data.states[:, 2])
    guess = eqx.tree_at(lambda m: m.omega2, true, jnp.asarray(1.22))
    result = gj.fit(guess, data.t, data.te, ("omega2",), y0_guess=[0.5, 0.0, 0.15, 0.0],
                    observation=2, sigma=data.sigma, **OPTS)
    assert result.converged and result.y0.shape == (4,)
    err, se = result.params["omega2"] - LINEAR["omega2"], result.stderr["omega2"]
    assert 0 < se < 1e-2 and abs(err) < 4 * se, (err, se)
    # The observed component's initial state is recovered too; the unobserved Sato part is
    # not identified by this record (it does not enter the residuals) and is left alone.
    assert abs(result.y0[2] - 0.2) < 0.02 and abs(result.y0[3] + 0.1) < 0.05


def test_fit_refuses_what_a_four_state_model_cannot_do():
    _, model = both(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    ts = np.linspace(0.0, 8.0, 30)
    te = np.sin(ts)
    with pytest.raises(ValueError, match="y0_guess is needed"):
        gj.fit(model, ts, te, ("nu",))
    with pytest.raises(ValueError, match=r"observation = 4 is out of range; allowed: a state "
                                         r"component 0\.\.3"):
        gj.fit(model, ts, te, ("nu",), observation=4, y0_guess=np.zeros(4))
    with pytest.raises(ValueError, match=r"y0_guess = .* state of shape \(4,\)"):
        gj.fit(model, ts, te, ("nu",), y0_guess=np.zeros(2))


def test_grazing_kinds_of_other_switching_functions_are_drawn_and_named():
    # A model's own switching function (here named "clearance") gives the kind
    # "grazing_clearance": plot_branch marks it and plot_bifurcation_curves draws its curve,
    # each with a legend entry naming it (stand-ins: no integration needed).
    import types

    import matplotlib.pyplot as plt

    s = np.linspace(0.0, 1.0, 20)
    states = np.stack([1.0 + s, -s, 0.5 * s, s ** 2], axis=1)
    bif = types.SimpleNamespace(kind="grazing_clearance", param_value=0.5,
                                segment_states=states[10][None], arclength=0.5)
    branch = types.SimpleNamespace(param="nu", params=s, stable=np.ones(20, bool),
                                   segment_states=states[:, None, :], arclength=s,
                                   bifurcations=[bif], periods=1, segments=1)
    fig, ax = plt.subplots(layout="constrained")
    gj.plot_branch(branch, ax=ax, component=3)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "G:clearance: grazing, clearance" in labels
    marked = [ln for ln in ax.get_lines() if str(ln.get_gid()).endswith(":grazing_clearance")]
    assert len(marked) == 1 and marked[0].get_ydata()[0] == states[10, 3]
    plt.close(fig)
    curve = gj.BifurcationCurve(
        kind="grazing_clearance", params=("nu", "F2"), values={"nu": s, "F2": 2 * s},
        states=states, segment_states=states[:, None, :], multipliers=np.zeros((20, 4)),
        stable=np.ones(20, bool), grazing_times=s, arclength=s, special_points=[],
        termination="bounds", model=None, periods=1, segments=1, bounds={})
    fig, ax = plt.subplots(layout="constrained")
    gj.plot_bifurcation_curves(curve, ax=ax)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["G:clearance: grazing, clearance"]
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), 2 * s)
    plt.close(fig)
