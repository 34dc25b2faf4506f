"""IntegrationOptions, the one set of defaults, and the public flow state (FlowState, advance).

- Every entry point's effective default is `IntegrationOptions()`: a spy on
  `IntegrationOptions.config` (which every flow call goes through to build its private
  configuration) records the options it is called on and stops the call there, before any
  integration; the record must equal `IntegrationOptions()` up to `max_segments`, which each
  entry point sizes for its span by design.
- A keyword shorthand overrides the field of `options`, the others stay.
- Bad options raise a ValueError naming the field.
- `advance` over two half-periods equals `flow` over one period bit for bit (the half period is
  a stiffness breakpoint at contact ratio 1.5, so the segments are the same), a failed state
  stays failed, and `jax.jacfwd` through `advance` matches central finite differences of the
  independent scipy reference (`tests/reference.py` `sato_reference`, via
  `tests/reference_tangent.py`).
"""

import dataclasses
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference_tangent import sato_monodromy

import gearjax as gj
from gearjax._continuation import PERIOD_DOUBLING, BifurcationPoint, Branch
from gearjax._options import merge_options

# An orbit that crosses x = 0 and x = -eta (4 located switches a period), the rectangular law
# (stiffness jumps at t = T/2 and T: contact ratio 1.5).
BACK_FLANK = dict(zeta=0.02, nu=0.61, B=0.1, B0=1.0, eta=7.0, stiffness="rectangular")
Y_BACK_FLANK = np.array([6.2, -3.2])
FIG1 = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal")


class _Built(BaseException):
    """Raised by the spy once an entry point has built its configuration (stops the call)."""


@pytest.fixture
def spy(monkeypatch):
    """Record the `IntegrationOptions` every flow configuration is built from, and stop there."""
    seen = []

    def config(self, span_periods=1.0):
        seen.append(self)
        raise _Built

    monkeypatch.setattr(gj.IntegrationOptions, "config", config)
    return seen


def _built_from(spy, call):
    with pytest.raises(_Built):
        call()
    assert spy, "no configuration was built"
    return spy[-1]


def _unsized(options):
    return options.replace(max_segments=None)


def _model(d=FIG1):
    return gj.SatoModel(**d)


def _orbit(model):
    """A stand-in `PeriodicOrbit` (continuation reads its states, periods and segments)."""
    z = jnp.zeros((), jnp.float64)
    return gj.PeriodicOrbit(model=model, y0=jnp.zeros(2), segment_states=jnp.zeros((1, 2)),
                            monodromy=jnp.eye(2), multipliers=jnp.zeros(2, jnp.complex128),
                            stable=jnp.asarray(True), residual=z,
                            n_iter=jnp.zeros((), jnp.int32), converged=jnp.asarray(True),
                            status=jnp.zeros((), jnp.int32), periods=1, segments=1)


def _branch(model, integration):
    """A stand-in `Branch` with one period doubling (what `switch_branch` reads)."""
    bp = BifurcationPoint(kind=PERIOD_DOUBLING, param="zeta", param_value=0.08,
                          y=np.zeros(2), segment_states=np.zeros((1, 2)),
                          multipliers=np.array([-1.0, 0.1]), test_value=0.0, index=0,
                          eigenvector=np.array([1.0, 0.0]), tangent=np.zeros(3), periods=1,
                          located=True, iterations=1, arclength=0.0)
    fields = {f.name: None for f in dataclasses.fields(Branch)}
    options = dict(step=0.01, max_steps=5, min_step=1e-6, max_step=0.2, param_weight=1.0,
                   newton_tol=1e-8, max_corrector_iter=8, locate=True, integration=integration)
    fields.update(param="zeta", bifurcations=[bp], model=model, periods=1, segments=1,
                  bounds=(0.05, 0.1), termination="bounds", options=options)
    return Branch(**fields)


def _lorenz(t, y, args):
    return jnp.stack([10 * (y[1] - y[0]), y[0] * (28 - y[2]) - y[1], y[0] * y[1] - 8 / 3 * y[2]])


def _entry_points(tmp_path):
    """Every entry point that integrates, called with its defaults (cheap: the spy stops it)."""
    model = _model()
    T = float(model.period)
    y0 = np.array([0.4, -0.8])
    ts = np.linspace(0.0, 2 * T, 21)
    return {
        "simulate": lambda: gj.simulate(model, y0, T),
        "flow": lambda: gj.flow(model, 0.0, T, y0),
        "poincare": lambda: gj.poincare(model, y0, 1, 2),
        "advance": lambda: gj.advance(model, gj.FlowState.start(model, 0.0, y0), T),
        "lyapunov_spectrum": lambda: gj.lyapunov_spectrum(model, y0, 1, 2),
        "lyapunov_spectrum (vector field)": lambda: gj.lyapunov_spectrum(
            _lorenz, np.ones(3), 1, 2, period=1.0),
        "find_periodic_orbit": lambda: gj.find_periodic_orbit(model, y0),
        "find_periodic_orbit (segments)": lambda: gj.find_periodic_orbit(model, y0, segments=2),
        "continuation": lambda: gj.continuation(model, "zeta", _orbit(model), (0.07, 0.09)),
        "switch_branch": lambda: gj.switch_branch(
            _branch(model, gj.IntegrationOptions()), 0),
        "fit": lambda: gj.fit(model, ts, np.sin(ts), ("zeta",)),
        "synthetic_transmission_error": lambda: gj.synthetic_transmission_error(
            model, y0, T, n_samples=5),
        "paper_figures": lambda: gj.paper_figures(tmp_path, n_transient=1, n_record=1,
                                                  n_phase=1, cases="fig1", progress=False),
    }


ENTRY_POINTS = list(_entry_points(None))


@pytest.mark.parametrize("name", ENTRY_POINTS)
def test_every_entry_point_defaults_to_integration_options(name, spy, tmp_path):
    built = _built_from(spy, _entry_points(tmp_path)[name])
    assert _unsized(built) == gj.IntegrationOptions(), (name, built)


def test_the_defaults():
    opts = gj.IntegrationOptions()
    assert isinstance(opts.solver, diffrax.Tsit5)
    assert (opts.rtol, opts.atol) == (1e-9, 1e-9)
    assert (opts.max_steps, opts.max_segments, opts.refine_events) == (None, None, None)
    cfg = opts.config()
    assert (cfg.max_steps, cfg.max_segments, cfg.refine_events) == (100_000, 128, False)
    assert opts.config(3.0).max_segments == opts.for_span(3.0).max_segments == 256
    # refine_events=None decides by solver (re-integrate to the switch unless the dense
    # output is accurate: Tsit5, Dopri5).
    assert gj.IntegrationOptions(solver=diffrax.Kvaerno5()).config().refine_events
    assert gj.IntegrationOptions(solver=diffrax.Dopri8()).config().refine_events
    assert not gj.IntegrationOptions(solver=diffrax.Dopri5()).config().refine_events
    assert gj.IntegrationOptions(max_segments=7).for_span(50.0).max_segments == 7
    assert not hasattr(gj, "default_solver")


SHORTHAND_CALLS = {
    "simulate": lambda m, o, **kw: gj.simulate(m, [0.4, -0.8], 1.0, options=o, **kw),
    "flow": lambda m, o, **kw: gj.flow(m, 0.0, 1.0, np.array([0.4, -0.8]), options=o, **kw),
    "poincare": lambda m, o, **kw: gj.poincare(m, [0.4, -0.8], 0, 1, options=o, **kw),
    "lyapunov_spectrum": lambda m, o, **kw: gj.lyapunov_spectrum(m, [0.4, -0.8], 0, 1,
                                                                 options=o, **kw),
    "find_periodic_orbit": lambda m, o, **kw: gj.find_periodic_orbit(m, [0.4, -0.8],
                                                                     options=o, **kw),
    "continuation": lambda m, o, **kw: gj.continuation(m, "zeta", _orbit(m), (0.07, 0.09),
                                                       options=o, **kw),
    "fit": lambda m, o, **kw: gj.fit(m, np.linspace(0, 4, 11), np.zeros(11), ("zeta",),
                                     options=o, **kw),
    "synthetic_transmission_error": lambda m, o, **kw: gj.synthetic_transmission_error(
        m, [0.4, -0.8], 4.0, n_samples=5, options=o, **kw),
}


@pytest.mark.parametrize("name", list(SHORTHAND_CALLS))
def test_a_shorthand_overrides_options(name, spy):
    # (Tolerances below the shooting's newton_tol = 1e-8, which warns above them.)
    options = gj.IntegrationOptions(solver=diffrax.Dopri5(), rtol=2e-9, atol=3e-10)
    built = _built_from(spy, lambda: SHORTHAND_CALLS[name](_model(), options, rtol=1e-11))
    assert _unsized(built) == gj.IntegrationOptions(solver=diffrax.Dopri5(), rtol=1e-11,
                                                    atol=3e-10), name
    # Without a shorthand the options are used as given.
    built = _built_from(spy, lambda: SHORTHAND_CALLS[name](_model(), options))
    assert _unsized(built) == options, name


def test_switch_branch_takes_the_branchs_options_and_overrides(spy):
    model = _model()
    theirs = gj.IntegrationOptions(rtol=1e-11, atol=1e-11, max_steps=5000)
    branch = _branch(model, theirs)
    assert _unsized(_built_from(spy, lambda: gj.switch_branch(branch, 0))) == theirs
    built = _built_from(spy, lambda: gj.switch_branch(branch, 0, rtol=1e-12,
                                                      max_solver_steps=7))
    assert _unsized(built) == theirs.replace(rtol=1e-12, max_steps=7)
    built = _built_from(spy, lambda: gj.switch_branch(branch, 0,
                                                      options=gj.IntegrationOptions()))
    assert _unsized(built) == gj.IntegrationOptions()
    with pytest.raises(ValueError, match="'tol'.*allowed"):
        gj.switch_branch(branch, 0, tol=1e-3)


@pytest.mark.slow  # ~14 s; test_options' merge tests stay
def test_a_shorthand_gives_the_same_flow_as_the_options():
    model = _model()
    T = float(model.period)
    y0 = np.array([0.4, -0.8])
    a = gj.flow(model, 0.0, T, y0, options=gj.IntegrationOptions(rtol=1e-6), rtol=1e-11,
                atol=1e-11)
    b = gj.flow(model, 0.0, T, y0, options=gj.IntegrationOptions(rtol=1e-11, atol=1e-11))
    loose = gj.flow(model, 0.0, T, y0, rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(a[0]), np.asarray(b[0]))
    assert int(a[2].num_accepted_steps) == int(b[2].num_accepted_steps) > int(
        loose[2].num_accepted_steps)


def test_merge_options():
    base = gj.IntegrationOptions(rtol=1e-6, max_steps=10)
    assert merge_options() == gj.IntegrationOptions()
    assert merge_options(base) is base
    assert merge_options(base, atol=1e-8) == gj.IntegrationOptions(rtol=1e-6, atol=1e-8,
                                                                   max_steps=10)
    assert merge_options(base, refine_events=False).refine_events is False
    with pytest.raises(ValueError, match=r"options = 'fast' is not an IntegrationOptions"):
        merge_options("fast")


@pytest.mark.parametrize("field,value,message", [
    ("rtol", 0.0, r"rtol = 0.0 is out of range; allowed: 0 < rtol < 1"),
    ("rtol", 2, r"rtol = 2 is out of range"),
    ("atol", float("nan"), r"atol = nan is out of range; allowed: 0 < atol < 1"),
    ("atol", True, r"atol = True is out of range"),
    ("max_steps", 0, r"max_steps = 0 is out of range; allowed: integer >= 1 or None"),
    ("max_steps", 2.5, r"max_steps = 2.5 is out of range"),
    ("max_segments", True, r"max_segments = True is out of range; allowed: integer >= 1"),
    ("refine_events", "yes", r"refine_events = 'yes'; allowed: None, True or False"),
    ("solver", "tsit5", r"solver = 'tsit5' is not a diffrax solver"),
])
def test_bad_options_name_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        gj.IntegrationOptions(**{field: value})
    with pytest.raises(ValueError, match=message):
        gj.IntegrationOptions().replace(**{field: value})
    if field != "solver":
        # The same check through a shorthand of an entry point, before any work.
        with pytest.raises(ValueError, match=message):
            gj.simulate(_model(), [0.0, 0.0], 1.0, **{field: value})


def test_bad_options_argument_and_bad_advance():
    model = _model()
    with pytest.raises(ValueError, match="options = .* is not an IntegrationOptions"):
        gj.simulate(model, [0.0, 0.0], 1.0, options=dict(rtol=1e-9))
    with pytest.raises(ValueError, match="options = .* is not an IntegrationOptions"):
        gj.find_periodic_orbit(model, [0.0, 0.0], options=diffrax.Tsit5())
    state = gj.FlowState.start(model, 1.0, [0.0, 0.0])
    with pytest.raises(ValueError, match=r"t1 = 0.5 is out of range; allowed: finite t1 >= "
                                         r"state.t = 1.0"):
        gj.advance(model, state, 0.5)
    with pytest.raises(ValueError, match="state = .* is not a FlowState"):
        gj.advance(model, np.zeros(2), 2.0)
    with pytest.raises(ValueError, match="y0 must have shape"):
        gj.FlowState.start(model, 0.0, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="not finite"):
        gj.FlowState.start(model, 0.0, [np.nan, 0.0])


# ---------------------------------------------------------------------------------------------
# FlowState and advance


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_advance_over_two_half_periods_is_flow_over_one_bit_for_bit():
    model = _model(BACK_FLANK)
    T = float(model.period)
    assert float(model.t_double) == T / 2  # contact ratio 1.5: T/2 is a stiffness breakpoint
    y1, status, stats = gj.flow(model, 0.0, T, Y_BACK_FLANK)
    start = gj.FlowState.start(model, 0.0, Y_BACK_FLANK)
    half = gj.advance(model, start, T / 2)
    end = gj.advance(model, half, T)
    assert int(half.stats.num_events) >= 1 and int(stats.num_events) >= 4
    np.testing.assert_array_equal(np.asarray(end.y), np.asarray(y1))
    assert float(end.t) == T and int(end.status) == int(status) == 0 and bool(end.ok)
    for name in ("num_accepted_steps", "num_rejected_steps", "num_segments", "num_events"):
        assert int(getattr(end.stats, name)) == int(getattr(stats, name)), name
    # The same chain under jit and vmap, against flow vmapped over the same batch (a batch
    # differs from a single call at the 1e-14 level, docs/integration.md "vmap and batch
    # composition"; the chain and the flow must not differ at all).
    chain = eqx.filter_jit(lambda s: gj.advance(model, gj.advance(model, s, T / 2), T))
    ys0 = jnp.stack([jnp.asarray(Y_BACK_FLANK), jnp.asarray(Y_BACK_FLANK) + 0.01])
    batch = jax.vmap(lambda y: chain(gj.FlowState.start(model, 0.0, y)))(ys0)
    batch_flow = jax.vmap(lambda y: gj.flow(model, 0.0, T, y)[0])(ys0)
    np.testing.assert_array_equal(np.asarray(batch.y), np.asarray(batch_flow))


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_a_failed_state_stays_failed():
    model = _model()
    T = float(model.period)
    tiny = gj.IntegrationOptions(max_steps=2)
    failed = gj.advance(model, gj.FlowState.start(model, 0.0, [0.4, -0.8]), T, tiny)
    assert int(failed.status) == gj.Status.MAX_STEPS and not bool(failed.ok)
    assert np.all(np.isnan(np.asarray(failed.y)))
    later = gj.advance(model, failed, 2 * T)  # default options: it would succeed from a state
    assert int(later.status) == gj.Status.MAX_STEPS and np.all(np.isnan(np.asarray(later.y)))
    assert int(later.stats.num_segments) == int(failed.stats.num_segments)  # no work done
    assert float(later.t) == 2 * T
    # The budget is the options' max_steps: the same call with the default budget succeeds.
    ok = gj.advance(model, gj.FlowState.start(model, 0.0, [0.4, -0.8]), T)
    assert bool(ok.ok) and np.all(np.isfinite(np.asarray(ok.y)))


# Slow: ~35 s; the default run keeps test_sato's jacfwd of one period against the reference
@pytest.mark.slow
def test_jacfwd_through_advance_against_reference_finite_differences():
    model = _model(BACK_FLANK)
    T = 2 * math.pi / BACK_FLANK["nu"]

    def period_map(y):
        state = gj.advance(model, gj.FlowState.start(model, 0.0, y), T / 2)
        return gj.advance(model, state, T).y

    J = np.asarray(jax.jacfwd(period_map)(jnp.asarray(Y_BACK_FLANK)))
    ref = sato_monodromy(BACK_FLANK, Y_BACK_FLANK)
    assert ref.fd_error < 1e-8
    # Measured with the defaults (Tsit5, 1e-9): 2.3e-8; with refine_events=True 1.3e-9.
    np.testing.assert_allclose(J, ref.M, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(period_map(jnp.asarray(Y_BACK_FLANK))), ref.y_end,
                               rtol=0, atol=1e-7)
    # Liouville: det = exp(-2 zeta T).
    assert abs(np.linalg.det(J) - math.exp(-2 * BACK_FLANK["zeta"] * T)) < 1e-7
