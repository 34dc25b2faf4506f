"""A model's values are checked wherever they enter, and long calls show their progress.

- `model.check()` is the one range check of a model: the constructor runs it, and so does every
  entry point, so a model changed with `eqx.tree_at` (the README's advice) is refused with the
  constructor's message (issue 14: a `tree_at` zeta = -0.5 ran and returned x ~ -9e9). Traced
  values (inside `jit`) raise at run time through `equinox.error_if`; forward-mode AD through
  the checked flow still works.
- Array-valued scalar arguments at construction are refused, naming the parameter and `sweep`;
  the package's own batched models (`sweep`, `batch_models`, `vmap` over models) still work.
- `lyapunov_spectrum` and `continuation` show a tqdm bar (off with `progress=False`), and the
  result does not depend on it.

The refusals raise before anything is compiled, so they are cheap.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax as gj
from gearjax._engine import batch_models
from gearjax._lyapunov import lyapunov_points

MODEL = gj.SatoModel(zeta=0.2, nu=1.5, B=3.5, B0=1.0, eta=7.0)
MULLER = gj.MullerModel(zeta=0.2, nu=1.5, B=3.5, B0=1.0, eta=7.0, a=20.0, b=-3.0)
Y0 = jnp.zeros(2)
BAD_ZETA = eqx.tree_at(lambda m: m.zeta, MODEL, jnp.asarray(-0.5))
ZETA_MSG = r"zeta = -0\.5 is out of range; allowed: zeta >= 0"


def _orbit(model):
    # Built by hand (as tests/test_bad_input.py): the checks run before its numbers are used.
    eye = jnp.eye(2)
    return gj.PeriodicOrbit(
        model=model, y0=Y0, segment_states=Y0[None], monodromy=0.5 * eye,
        multipliers=jnp.full(2, 0.5 + 0j), stable=jnp.array(True), residual=jnp.array(0.0),
        n_iter=jnp.array(1), converged=jnp.array(True),
        status=jnp.array(0), periods=1, segments=1,
    )


def _record():
    ts = np.linspace(0.0, 4.0, 20)
    return ts, np.sin(ts)


ENTRY_POINTS = {
    "simulate": lambda m: gj.simulate(m, Y0, 3.0),
    "poincare": lambda m: gj.poincare(m, Y0, 1, 2),
    "poincare (batch)": lambda m: gj.poincare(m, jnp.zeros((3, 2)), 1, 2),
    "flow": lambda m: gj.flow(m, 0.0, 1.0, Y0),
    "FlowState.start": lambda m: gj.FlowState.start(m, 0.0, Y0),
    "advance": lambda m: gj.advance(m, gj.FlowState.start(MODEL, 0.0, Y0), 1.0),
    "sweep": lambda m: gj.sweep(m, {"nu": [1.4, 1.5]}, Y0, 1, 2, progress=False),
    "sweep (diffrax)": lambda m: gj.sweep(m, {"nu": [1.4, 1.5]}, Y0, 1, 2, progress=False,
                                          engine="diffrax"),
    "regime_map": lambda m: gj.regime_map(m, gj.grid(nu=[1.4, 1.5], B=[3.0, 3.5]), Y0, 1, 4, 0,
                                          max_period=2),
    "find_periodic_orbit": lambda m: gj.find_periodic_orbit(m, Y0),
    "continuation": lambda m: gj.continuation(m, "nu", _orbit(MODEL), (1.4, 1.6)),
    "lyapunov_spectrum": lambda m: gj.lyapunov_spectrum(m, Y0, 1, 2),
    "fit": lambda m: gj.fit(m, *_record(), ("eta", "B")),
    "synthetic_transmission_error": lambda m: gj.synthetic_transmission_error(
        m, Y0, 3.0, n_samples=10),
}


@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
def test_tree_at_out_of_range_is_refused_at_every_entry_point(entry):
    # The case: the README's advice (eqx.tree_at) skipped the constructor's check.
    with pytest.raises(ValueError, match=ZETA_MSG):
        ENTRY_POINTS[entry](BAD_ZETA)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("nu", 0.0, r"nu = 0\.0 is out of range; allowed: nu > 0"),
        ("eta", -1.0, r"eta = -1\.0 is out of range; allowed: eta >= 0"),
        ("contact_ratio", 2.0, r"contact_ratio = 2\.0 is out of range; allowed: 1 < "
                               r"contact_ratio < 2"),
        ("B", np.nan, r"B = .*nan.* is not finite; allowed: any finite number"),
    ],
)
def test_tree_at_messages_are_the_constructors(field, value, match):
    bad = eqx.tree_at(lambda m: getattr(m, field), MODEL, jnp.asarray(value))
    with pytest.raises(ValueError, match=match):
        gj.simulate(bad, Y0, 3.0)
    with pytest.raises(ValueError, match=match):
        gj.SatoModel(**(dict(zeta=0.2, nu=1.5, B=3.5, B0=1.0, eta=7.0) | {field: value}))


def test_muller_tree_at_is_refused_with_its_own_checks():
    with pytest.raises(ValueError, match=r"pitch_errors = .* is not finite"):
        gj.simulate(eqx.tree_at(lambda m: m.pitch_errors, MULLER, jnp.array([jnp.nan])), Y0,
                    3.0)
    # eta small enough that the drive- and back-flank zones overlap (eta + 2 min = -4.2): the
    # constructor's cross-field check, at the entry point too.
    overlap = eqx.tree_at(lambda m: m.eta, MULLER, jnp.asarray(0.0))
    with pytest.raises(ValueError, match=r"eta \+ 2 min\(a r\(xi\) \+ b xi\) = -4\.2.*overlap"):
        gj.poincare(overlap, Y0, 1, 2)
    with pytest.raises(ValueError, match=r"eta \+ 2 min\(a r\(xi\) \+ b xi\) = -4\.2.*overlap"):
        gj.MullerModel(zeta=0.2, nu=1.5, B=3.5, B0=1.0, eta=0.0, a=20.0, b=-3.0)


def test_sweep_checks_every_member():
    with pytest.raises(ValueError, match=ZETA_MSG):
        gj.sweep(MODEL, {"zeta": [0.1, -0.5, 0.2]}, Y0, 1, 2, progress=False)
    # Muller's cross-field check applies per member of a batch (member 1 overlaps).
    with pytest.raises(ValueError, match=r"eta \+ 2 min\(a r\(xi\) \+ b xi\) = -4\.2.*"
                                         r"eta = 0\.0\)"):
        gj.sweep(MULLER, {"eta": [7.0, 0.0]}, Y0, 1, 2, progress=False)
    # A swept field replaces the base model's value, bad or not.
    assert gj.sweep(BAD_ZETA, {"zeta": [0.2]}, Y0, 1, 2, progress=False).ok.all()


def test_check_returns_the_model_and_accepts_batches():
    assert MODEL.check() is MODEL
    batch = batch_models(MODEL, {"zeta": np.array([0.1, 0.2]), "nu": np.array([1.4, 1.5])})
    assert batch.check() is batch
    with pytest.raises(ValueError, match=ZETA_MSG):
        batch_models(MODEL, {"zeta": np.array([0.1, -0.5])}).check()


def test_continuation_bounds_outside_the_allowed_range():
    orbit = _orbit(MODEL)
    with pytest.raises(ValueError, match=r"bounds = \(-0\.1, 0\.3\) for zeta reach outside its "
                                         r"allowed range: zeta = -0\.1 is out of range; "
                                         r"allowed: zeta >= 0"):
        gj.continuation(MODEL, "zeta", orbit, (-0.1, 0.3))
    with pytest.raises(ValueError, match=r"for nu reach outside its allowed range: nu = 0\.0 "
                                         r"is out of range; allowed: nu > 0"):
        gj.continuation(MODEL, "nu", orbit, (0.0, 2.0))


def test_fit_bounds_outside_the_allowed_range():
    model = gj.SatoModel(zeta=0.05, nu=1.5, B=3.5, B0=1.0, eta=2.0)
    with pytest.raises(ValueError, match=r"bounds for 'zeta' = \(-0\.1, 1\.0\) reach outside "
                                         r"its allowed range: zeta = -0\.1 is out of range"):
        gj.fit(model, *_record(), ("zeta", "eta"), bounds={"zeta": (-0.1, 1.0)})


def test_traced_out_of_range_raises_at_run_time_and_jacfwd_works():
    T = float(MODEL.period)
    one_period = eqx.filter_jit(lambda m, y: gj.flow(m, 0.0, T, y)[0])
    y0 = jnp.array([0.1, 0.0])
    # A good model: the same as the eager call.
    np.testing.assert_array_equal(one_period(MODEL, y0), gj.flow(MODEL, 0.0, T, y0)[0])
    # The model's fields are tracers here: equinox.error_if raises when the program runs.
    with pytest.raises(eqx.EquinoxRuntimeError, match=r"zeta is out of range"):
        one_period(BAD_ZETA, y0)

    # Forward-mode AD in a checked field, through the checked flow: central differences.
    def in_zeta(z):
        return gj.flow(eqx.tree_at(lambda m: m.zeta, MODEL, z), 0.0, T, y0,
                       rtol=1e-11, atol=1e-11)[0]

    z = jnp.asarray(0.2)
    J = np.asarray(jax.jacfwd(in_zeta)(z))
    h = 1e-4  # truncation ~1e-9, integration noise ~1e-11 / h
    fd = (np.asarray(in_zeta(z + h)) - np.asarray(in_zeta(z - h))) / (2 * h)
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(J) > 1e-3)
    # Out of range under jacfwd: refused too.
    with pytest.raises(ValueError, match=r"zeta = -0\.5 is out of range"):
        jax.jacfwd(lambda y: gj.flow(BAD_ZETA, 0.0, T, y)[0])(y0)


@pytest.mark.parametrize(
    "build, name",
    [
        (lambda: gj.SatoModel(zeta=[0.1, 0.2], nu=1.5, B=3.5, B0=1.0, eta=7.0), "zeta"),
        (lambda: gj.SatoModel(zeta=0.1, nu=np.array([1.4, 1.5, 1.6]), B=3.5, B0=1.0, eta=7.0),
         "nu"),
        (lambda: gj.SatoModel(zeta=0.1, nu=1.5, B=3.5, B0=1.0, eta=7.0,
                              stiffness=jnp.ones(2)), "stiffness"),
        (lambda: gj.MullerModel(zeta=0.1, nu=jnp.ones(3), B=3.5, B0=1.0, eta=7.0), "nu"),
        (lambda: gj.MullerModel(zeta=0.1, nu=1.5, B=3.5, B0=1.0, eta=7.0, a=[1.0, 2.0]), "a"),
    ],
)
def test_array_valued_scalar_argument_names_it_and_sweep(build, name):
    field = "k0" if name == "stiffness" else name  # the field that holds a constant stiffness
    with pytest.raises(ValueError, match=rf"^{name} has shape \(\d,\); allowed: a scalar .*"
                                         rf"gearjax\.sweep\(model, \{{'{field}': values\}}"):
        build()


def test_batched_models_inside_the_package_still_work():
    # vmap over a function that builds one model (the fields are scalar tracers there).
    zetas = jnp.array([0.1, 0.2])
    periods = jax.vmap(lambda z: gj.SatoModel(zeta=z, nu=1.5, B=3.5, B0=1.0, eta=7.0).period)(
        zetas)
    np.testing.assert_allclose(periods, 2 * np.pi / 1.5)
    # sweep builds its batch with eqx.tree_at and checks it at once: members equal single runs.
    res = gj.sweep(MODEL, {"zeta": [0.15, 0.25]}, Y0, 2, 2, progress=False)
    for i, z in enumerate([0.15, 0.25]):
        single = gj.poincare(gj.SatoModel(zeta=z, nu=1.5, B=3.5, B0=1.0, eta=7.0), Y0, 2, 2)
        np.testing.assert_allclose(res.ys[i], single.ys, rtol=0, atol=1e-7)


# ---------------------------------------------------------------------------------------------
# progress bars


@pytest.mark.slow  # ~20 s; the sweep's pieces stay in test_results' checkpoint tests
def test_lyapunov_progress_bar_and_pieces_are_bit_identical(capsys):
    opts = gj.IntegrationOptions(solver=diffrax.Tsit5())
    shown = gj.lyapunov_spectrum(MODEL, Y0, 3, 9, n_blocks=4, options=opts, progress=True)
    err = capsys.readouterr().err
    assert "lyapunov_spectrum" in err and "12/12" in err, err
    quiet = gj.lyapunov_spectrum(MODEL, Y0, 3, 9, n_blocks=4, options=opts, progress=False)
    assert capsys.readouterr().err == ""
    # One jitted call of the whole run (no pieces): the same numbers, bit for bit.
    whole = eqx.filter_jit(lyapunov_points)(MODEL, opts.for_span(1), Y0, jnp.asarray(3), 9, 4,
                                            jnp.asarray(0.0))
    for r in (quiet, whole):
        for field in ("exponents", "spread", "running", "sum", "status"):
            np.testing.assert_array_equal(getattr(shown, field), getattr(r, field))
    assert bool(shown.ok) and np.all(np.isfinite(shown.running))


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_continuation_progress_bar(capsys):
    # A strongly damped period-1 orbit, continued three points in nu.
    model = gj.SatoModel(zeta=0.3, nu=1.5, B=0.5, B0=1.0, eta=7.0)
    opts = gj.IntegrationOptions(solver=diffrax.Tsit5(), rtol=1e-10, atol=1e-10)
    orbit = gj.find_periodic_orbit(model, Y0, options=opts)
    capsys.readouterr()
    shown = gj.continuation(model, "nu", orbit, (1.4, 1.6), max_steps=3, options=opts,
                            locate=False, progress=True)
    err = capsys.readouterr().err
    assert "continuation" in err and "3/3" in err and "nu = " in err, err
    quiet = gj.continuation(model, "nu", orbit, (1.4, 1.6), max_steps=3, options=opts,
                            locate=False, progress=False)
    assert capsys.readouterr().err == ""
    np.testing.assert_array_equal(shown.params, quiet.params)
    np.testing.assert_array_equal(shown.states, quiet.states)
    assert shown.params.shape == (3,) and shown.params[-1] > 1.5
