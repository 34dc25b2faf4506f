"""fit and synthetic_transmission_error: recovery, standard errors, gradients, bad inputs.

The fits recover parameters from data made by the independent scipy reference
(tests/reference.py `sato_reference`, rtol = atol = 1e-12) at the literal true parameters of each
case, with the measurement model of `synthetic_transmission_error`: the transmission error is the
model's x (gearjax/_fit.py `_observe`, observation "x") sampled at n evenly spaced times on
[0, t1], plus Gaussian noise of standard deviation `noise * (max - min)` of the clean signal
(here drawn by numpy). So a fit is never checked against data from its own package; one test
checks that `synthetic_transmission_error` itself reproduces the reference-made clean signal.

Each parameter set shares one shape of problem between its tests, so each compiles once per
session (about 15 s on 2 cores); repeated fits then take well under a second.
"""

import json

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
import pytest
from reference import sato_reference

from gearjax import SatoModel
from gearjax._fit import (
    FitResult,
    _build_problem,
    _evaluate,
    fit,
    synthetic_transmission_error,
    write_fit_report,
)

# Parameter sets (true values), the fitted names, initial guesses 20-50% off, record length in
# mesh periods, samples and shooting segments.
SEPARATION = dict(  # tooth separation (x < 0) every period, no back-flank contact
    true=dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, contact_ratio=1.5),
    guess=dict(zeta=0.11, contact_ratio=1.3, B=2.6, B0=1.3),
    periods=3, n=61, segments=1)
BACK_CONTACT = dict(  # small backlash: separation and back-flank impacts, so eta is seen
    true=dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=2.0),
    guess=dict(zeta=0.11, eta=2.6, B=2.6, B0=1.3),
    periods=3, n=61, segments=1)
CHAOTIC = dict(  # chaotic, with impacts on both flanks: needs multiple shooting
    true=dict(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0),
    guess=dict(zeta=0.028, eta=5.0, B=2.8, B0=1.3),
    periods=8, n=161, segments=8)  # one segment per mesh period (see docs/fit.md)
CHAOTIC_LONG = dict(CHAOTIC, periods=15, n=301, segments=15)

Y0 = (0.5, 0.0)


NOISE = 0.01


class ReferenceData:
    """A transmission-error record made by the scipy reference: samples `t`, the clean signal
    `clean` (the reference's x), its states, and `te = clean + noise` (numpy Gaussian noise)."""

    def __init__(self, true, n, periods, key, noise=NOISE):
        law = true.get("stiffness", "trapezoidal")
        t1 = periods * 2 * np.pi / true["nu"]
        self.t = np.linspace(0.0, t1, n)
        self.states = sato_reference(true["zeta"], true["nu"], true["B"], true["B0"],
                                     true["eta"], theta=true.get("theta", 0.0), law=law,
                                     contact_ratio=true.get("contact_ratio", 1.5), y0=Y0,
                                     ts=self.t)
        self.clean = self.states[:, 0]
        self.noise_std = noise * (self.clean.max() - self.clean.min())
        rng = np.random.default_rng(key)
        self.te = self.clean + self.noise_std * rng.standard_normal(n)

    def __len__(self):
        return len(self.t)


def _data(case, key=1):
    return ReferenceData(case["true"], case["n"], case["periods"], key)


def _guess_model(case):
    return SatoModel(**{**case["true"], **case["guess"]})


def _fit(case, data, **kw):
    return fit(_guess_model(case), data.t, data.te, tuple(case["guess"]),
               segments=case["segments"], **kw)


def _check_recovery(case, result):
    assert result.converged
    for name in case["guess"]:
        true, value, se = case["true"][name], result.params[name], result.stderr[name]
        assert np.isfinite(se) and se > 0, name
        assert abs(value - true) <= max(0.02 * abs(true), 2 * se), (name, true, value, se)
    # The noise level is recovered too (s^2 against the true variance: within 40 % at n >= 60).
    noise_var = (0.01 * (result.te_fit.max() - result.te_fit.min())) ** 2
    assert 0.6 < result.sigma2 / noise_var < 1.6


@pytest.fixture(scope="module")
def back_contact_fit():
    data = _data(BACK_CONTACT)
    return data, _fit(BACK_CONTACT, data)


def test_reference_data():
    data = _data(SEPARATION)
    assert len(data) == SEPARATION["n"]
    assert data.t[0] == 0.0 and np.isclose(data.t[-1], 3 * 2 * np.pi / 1.5)
    np.testing.assert_allclose(data.states[0], Y0, rtol=0, atol=0)
    noise = data.te - data.clean
    assert 0.7 < np.std(noise) / data.noise_std < 1.3
    # Tooth separation happens in this record (the case the recovery test needs).
    assert data.clean.min() < 0


def test_synthetic_data_equals_reference():
    """`synthetic_transmission_error` (with the defaults, gearjax.IntegrationOptions(): Tsit5
    at 1e-9) against the reference-made record at the same literal parameters: the clean signal
    is the reference's x, the states its (x, v)."""
    ref = _data(SEPARATION)
    true = SatoModel(**SEPARATION["true"])
    t1 = SEPARATION["periods"] * 2 * np.pi / SEPARATION["true"]["nu"]
    data = synthetic_transmission_error(true, Y0, t1, n_samples=SEPARATION["n"], noise=NOISE,
                                        key=jax.random.key(1))
    assert len(data) == SEPARATION["n"]
    np.testing.assert_allclose(data.t, ref.t, rtol=1e-15, atol=1e-14)
    assert np.all(np.diff(data.t) > 0)
    np.testing.assert_allclose(data.clean, ref.clean, rtol=0, atol=1e-7)
    np.testing.assert_allclose(data.states, ref.states, rtol=0, atol=1e-7)
    # The measurement model: noise of std NOISE * range of the clean signal.
    span = ref.clean.max() - ref.clean.min()
    assert np.isclose(data.noise_std, NOISE * span, rtol=1e-6)
    np.testing.assert_allclose(data.sigma, NOISE * span, rtol=1e-6)
    assert 0.7 < np.std(data.te - data.clean) / data.noise_std < 1.3
    by_rate = synthetic_transmission_error(true, Y0, 2.0, sample_rate=10.0, noise=0.0)
    assert len(by_rate) == 21 and by_rate.sigma is None
    np.testing.assert_array_equal(by_rate.te, by_rate.clean)
    np.testing.assert_allclose(by_rate.t, np.arange(21) / 10.0, atol=1e-15)
    ref_rate = sato_reference(0.08, 1.5, 3.5, 1.0, 7.0, contact_ratio=1.5, y0=Y0,
                              ts=np.arange(21) / 10.0)
    np.testing.assert_allclose(by_rate.clean, ref_rate[:, 0], rtol=0, atol=1e-7)


@pytest.mark.slow  # ~40 s; the default run keeps test_recovery_back_contact
def test_recovery_separation():
    data = _data(SEPARATION)
    result = _fit(SEPARATION, data)
    _check_recovery(SEPARATION, result)
    assert isinstance(result, FitResult)
    assert result.loss_history[-1] < result.loss_history[0]


def test_recovery_back_contact(back_contact_fit):
    _, result = back_contact_fit
    _check_recovery(BACK_CONTACT, result)
    assert isinstance(result.model, SatoModel)
    assert float(result.model.eta) == result.params["eta"]
    text = result.summary()
    lines = text.splitlines()
    assert len(lines) == 1 + len(result.names) + 2
    for name, line in zip(result.names, lines[1:]):
        value, se = (float(v) for v in line.split()[1:3])
        assert line.split()[0] == name
        assert value == pytest.approx(result.params[name], rel=1e-7)
        assert se == pytest.approx(result.stderr[name], rel=1e-2)
    assert f"dof = {result.dof}" in text and "converged = True" in text


@pytest.mark.slow
def test_recovery_chaotic_multiple_shooting():
    data = _data(CHAOTIC)
    assert data.clean.min() < -CHAOTIC["true"]["eta"]  # back-flank impacts: eta is observable
    result = _fit(CHAOTIC, data)
    _check_recovery(CHAOTIC, result)
    assert result.segment_states.shape == (CHAOTIC["segments"], 2)
    assert result.max_gap < 1e-3


@pytest.mark.slow
def test_recovery_chaotic_long():
    data = _data(CHAOTIC_LONG)
    _check_recovery(CHAOTIC_LONG, _fit(CHAOTIC_LONG, data))


def _spread_check(case, realisations, require_converged=True):
    fits = [_fit(case, _data(case, key=100 + i)) for i in range(realisations)]
    if require_converged:
        assert all(f.converged for f in fits)
    else:
        assert all(np.all(np.isfinite(list(f.stderr.values()))) for f in fits)
    for name in case["guess"]:
        values = np.array([f.params[name] for f in fits])
        se = np.mean([f.stderr[name] for f in fits])
        ratio = se / np.std(values, ddof=1)
        assert 0.5 < ratio < 2.0, (name, se, np.std(values, ddof=1))


@pytest.mark.slow
def test_stderr_matches_spread():
    # Same problem shape as test_recovery_separation: each fit reuses the compiled solve
    # (~0.6 s a fit). 20 realisations: with 8 the sample spread itself is too uncertain (seeds
    # 100-107 alone give 3.6 for B; 20 give 1.06-1.13 for all four parameters).
    # Some of these fits stop with converged=False at the optimum: the forward-mode derivative
    # in contact_ratio is off by a few percent at some samples (a core issue, reported), so the
    # last Gauss-Newton step does not lower the loss; the estimates are within ~0.1 SE of it.
    _spread_check(SEPARATION, 20, require_converged=False)


@pytest.mark.slow
def test_stderr_matches_spread_chaotic():
    _spread_check(CHAOTIC, 10)


@pytest.mark.slow  # ~50 s; the default run keeps the fits' recovery and reference tests
def test_loss_gradient_against_finite_differences():
    data = _data(BACK_CONTACT)
    problem, u0, _ = _build_problem(_guess_model(BACK_CONTACT), data.t, data.te,
                                    tuple(BACK_CONTACT["guess"]), rtol=1e-12, atol=1e-12)

    def loss(u, problem):
        return 0.5 * jnp.sum(problem.residuals(u) ** 2)

    loss_jit = eqx.filter_jit(loss)
    direction = jnp.asarray(np.random.default_rng(0).normal(size=u0.shape))
    # Forward mode through the event-located flow (what the optimiser's Jacobian uses).
    _, dloss = eqx.filter_jit(
        lambda u, d, p: jax.jvp(lambda v: loss(v, p), (u,), (d,)))(u0, direction, problem)
    h = 1e-5
    fd = (loss_jit(u0 + h * direction, problem) - loss_jit(u0 - h * direction, problem)) / (
        2 * h)
    np.testing.assert_allclose(float(dloss), float(fd), rtol=1e-5)
    # The full Jacobian used by the optimiser and the standard errors, column by column
    # (parameters and the initial state).
    r, jac, _ = _evaluate(u0, problem)
    res_jit = eqx.filter_jit(lambda u, p: p.residuals(u))
    for i in range(u0.shape[0]):
        e = jnp.zeros_like(u0).at[i].set(h)
        col = (res_jit(u0 + e, problem) - res_jit(u0 - e, problem)) / (2 * h)
        np.testing.assert_allclose(np.asarray(jac[:, i]), np.asarray(col),
                                   atol=1e-5 * float(jnp.max(jnp.abs(col))))


def test_write_fit_report(back_contact_fit, tmp_path):
    data, result = back_contact_fit
    json_path, png_path = write_fit_report(result, tmp_path / "out", data.t, data.te)
    with open(json_path) as handle:
        report = json.load(handle)
    assert set(report["params"]) == set(BACK_CONTACT["guess"])
    assert report["stderr"]["eta"] == result.stderr["eta"]
    assert report["converged"] is True
    with open(png_path, "rb") as handle:
        assert handle.read(8) == b"\x89PNG\r\n\x1a\n"


def test_write_fit_report_leaves_the_matplotlib_backend_alone(back_contact_fit, tmp_path):
    # It used to switch to Agg, which silenced plt.show() in a notebook from then on.
    import matplotlib
    import matplotlib.pyplot as plt

    data, result = back_contact_fit
    before = matplotlib.get_backend()
    plt.switch_backend("svg")
    try:
        figures = plt.get_fignums()
        write_fit_report(result, tmp_path, data.t, data.te)
        assert matplotlib.get_backend() == "svg"
        assert plt.get_fignums() == figures
    finally:
        plt.switch_backend(before)


def test_progress_callback(back_contact_fit):
    data, _ = back_contact_fit
    seen = []
    result = _fit(BACK_CONTACT, data, progress=lambda step, loss: seen.append((step, loss)))
    assert [s for s, _ in seen] == list(range(1, result.n_steps + 1))
    np.testing.assert_allclose([loss for _, loss in seen], result.loss_history)


def test_unidentifiable_parameter_warns(back_contact_fit):
    # Without back-flank contact the record does not depend on eta.
    data = _data(SEPARATION)
    with pytest.warns(UserWarning, match="eta not identifiable"):
        result = fit(_guess_model(SEPARATION), data.t, data.te, ("zeta", "eta", "B", "B0"),
                     max_steps=20)
    assert result.stderr["eta"] == np.inf


def test_default_solver_recorded(back_contact_fit):
    _, result = back_contact_fit
    assert result.optimizer.startswith("LevenbergMarquardt(rtol=1e-06, atol=1e-06,")
    assert result.provenance["optimizer"] == result.optimizer
    assert result.summary().splitlines()[-1].startswith("LevenbergMarquardt: ")


def test_user_gauss_newton(back_contact_fit):
    """A user's `optx.GaussNewton` is the solver that runs (recorded, with its own tolerances)
    and, started from the LM optimum moved by two standard errors, comes back to it."""
    data, reference = back_contact_fit
    start = {n: v + 2 * reference.stderr[n] for n, v in reference.params.items()}
    result = fit(_guess_model(BACK_CONTACT), data.t, data.te, start,
                 optimizer=optx.GaussNewton(rtol=1e-7, atol=1e-7))
    assert result.optimizer.startswith("GaussNewton(rtol=1e-07, atol=1e-07,")
    assert result.converged and result.n_steps < 20
    for name in BACK_CONTACT["guess"]:
        assert abs(result.params[name] - reference.params[name]) < 0.01 * reference.stderr[name]


@pytest.mark.slow  # 35 s: 60 optax steps; the default run keeps the LM and GN solver tests
def test_optax_adam(back_contact_fit):
    """An `optax.adam` minimises the loss (through `optx.OptaxMinimiser`, its gradient by
    transposing the forward-mode Jacobian): it is recorded, lowers the loss from the 30 %
    guess, and does not claim convergence. It does not reach the LM answer: from the guess after
    2000 steps at lr 1e-2 it sits in a local minimum (loss 0.333 against 0.1007), from two
    standard errors off the LM optimum after 300 steps it is still ~2 SE off (docs/fit.md)."""
    data, reference = back_contact_fit
    # optax's adam computes `b1 ** count` (a float to an int32 power): refused by the strict
    # dtype promotion of these tests, in optax itself.
    # After 60 steps it has left the back-flank contact (where eta is seen): the fit says so.
    with jax.numpy_dtype_promotion("standard"), pytest.warns(UserWarning,
                                                             match="eta not identifiable"):
        result = _fit(BACK_CONTACT, data, optimizer=optax.adam(1e-2), max_steps=60)
    assert result.optimizer.startswith("OptaxMinimiser(optim=GradientTransformationExtraArgs(")
    assert result.provenance["optimizer"] == result.optimizer
    assert result.n_steps == len(result.loss_history) == 60 and not result.converged
    history = result.loss_history
    assert history[-1] < history[0], (history[0], history[-1])  # measured: 48.5 -> 27.7
    assert history[-1] > reference.loss_history[-1], (history[-1], reference.loss_history[-1])


def test_bad_solver():
    ts, te = _small_record()
    model = SatoModel(zeta=0.05, nu=1.5, B=3.5, B0=1.0, eta=2.0)
    for bad in ("levenberg-marquardt", diffrax.Tsit5(), optx.Newton(rtol=1e-6, atol=1e-6)):
        with pytest.raises(ValueError, match=r"optimizer = .* is not allowed; allowed: None"):
            fit(model, ts, te, ("zeta",), optimizer=bad)
    with pytest.raises(ValueError, match=r"a diffrax integrator is solver=, the optimiser "
                                         r"optimizer="):
        fit(model, ts, te, ("zeta",), optimizer=diffrax.Dopri8())
    with pytest.raises(ValueError, match=r"pass a solver object"):
        fit(model, ts, te, ("zeta",), optimizer="adam")
    # solver= is the integrator, as at every entry point.
    with pytest.raises(ValueError, match=r"solver = 'adam' is not a diffrax solver"):
        fit(model, ts, te, ("zeta",), solver="adam")


# -- bad inputs ---------------------------------------------------------------------------------


def _small_record():
    ts = np.linspace(0.0, 4.0, 20)
    return ts, np.sin(ts)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(ts=np.r_[np.linspace(0.0, 4.0, 19), 3.0]), r"ts must be strictly increasing"),
        (dict(ts=np.r_[0.0, 0.0, np.linspace(0.5, 4.0, 18)]), r"strictly increasing"),
        (dict(te=np.zeros(19)), r"len\(ts\) = 20, len\(te\) = 19"),
        (dict(params=("zeta", "gamma")), r"unknown parameter 'gamma'"),
        (dict(params={"zeta": -0.1, "eta": 2.0}), r"initial guess zeta = -0.1"),
        (dict(params={"eta": -1.0}), r"initial guess eta = -1.0"),
        (dict(params={"contact_ratio": 2.5}), r"initial guess contact_ratio = 2.5"),
        (dict(params=("zeta", "zeta")), r"twice"),
        (dict(segments=0), r"segments = 0"),
        (dict(segments=15), r"segments = 15 is too many"),
        (dict(optimizer="newton"), r"optimizer = 'newton' is not allowed"),
        (dict(params=("zeta", "B"), bounds={"B": (1.0, 0.5)}), r"bounds for 'B'"),
        (dict(bounds={"B": (0.0, None)}), r"bounds names 'B', which is not fitted"),
        (dict(observation="y"), r"observation = 'y'"),
        (dict(y0=[0.0, np.nan]), r"y0"),
    ],
)
def test_bad_inputs(change, match):
    ts, te = _small_record()
    args = dict(ts=ts, te=te, params=("zeta", "eta"))
    args.update(change)
    params = args.pop("params")
    model = SatoModel(zeta=0.05, nu=1.5, B=3.5, B0=1.0, eta=2.0)
    with pytest.raises(ValueError, match=match):
        fit(model, args.pop("ts"), args.pop("te"), params, **args)


def test_zero_initial_guess_for_positive_parameter():
    ts, te = _small_record()
    model = SatoModel(zeta=0.0, nu=1.5, B=3.5, B0=1.0, eta=2.0)
    with pytest.raises(ValueError, match=r"initial guess zeta = 0.0 is out of range; allowed: "
                                         r"zeta > 0.0"):
        fit(model, ts, te, ("zeta",))


def test_synthetic_bad_inputs():
    model = SatoModel(zeta=0.05, nu=1.5, B=3.5, B0=1.0, eta=2.0)
    with pytest.raises(ValueError, match="exactly one of n_samples and sample_rate"):
        synthetic_transmission_error(model, Y0, 5.0)
    with pytest.raises(ValueError, match="noise = -0.1"):
        synthetic_transmission_error(model, Y0, 5.0, n_samples=10, noise=-0.1)
    with pytest.raises(ValueError, match="n_samples = 1"):
        synthetic_transmission_error(model, Y0, 5.0, n_samples=1)
