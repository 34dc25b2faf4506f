"""The Müller spring-palisade model: Sato equivalence, the scipy reference, inputs, batching.

The independent reference is `tests/reference_muller.py` (numpy/scipy only). All tests use
Tsit5 (fast to compile) except where the default Kvaerno5 is named.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from paper_params import COMMON, MULLER_SETS, muller_params, muller_ref, period, section_times
from reference_muller import mesh_force

import gearjax as gj
from gearjax._models.muller import MullerModel, torques_to_excitation

# Every comparison with the reference builds the model and the reference from the same literal
# dictionary (tests/paper_params.py), never from the model's stored fields.
TSIT5 = diffrax.Tsit5()
PAPER = dict(COMMON)
FIG8 = MULLER_SETS["fig8"]
# Drive, free and back-flank contact, yet not chaotic: rounding differences stay ~1e-12 over 50
# periods (with the paper's Fig. 3 set they grow to 1e-5, chaos amplifying rounding).
SWITCHING = dict(PAPER, zeta=0.08, eta=1.0)
# Five literal pitch errors (jax.random.uniform(key(3), (5,), -2, 2), rounded to 1e-4).
ERRORS5 = (1.4616, -0.1872, -1.0458, -1.1831, -0.7305)


# -- the Sato model is the special case a = b = 0, no pitch errors --------------------------


@pytest.mark.parametrize("solver, tol", [pytest.param(TSIT5, 1e-11, marks=pytest.mark.slow),
                                         (None, 1e-10)], ids=["tsit5", "kvaerno5"])
def test_equals_sato_rectangular_over_50_periods(solver, tol):
    muller = MullerModel(**SWITCHING, contact_ratio=1.5)
    sato = gj.SatoModel(**SWITCHING, stiffness="rectangular", contact_ratio=1.5)
    # Eight samples a period, off the breakpoints (test_sampling_on_period_starts: t = nT).
    ts = period(SWITCHING) * (np.arange(50 * 8 + 1) + 0.3) / 8
    kw = dict(ts=ts, solver=solver, rtol=tol, atol=tol)
    a = gj.simulate(muller, jnp.zeros(2), ts[-1], **kw)
    b = gj.simulate(sato, jnp.zeros(2), ts[-1], **kw)
    ys = np.asarray(b.ys)
    assert ys[:, 0].min() < -1.0 and np.any((ys[:, 0] < 0) & (ys[:, 0] > -1.0))  # back, free
    assert int(a.stats.num_events) == int(b.stats.num_events) > 50
    assert np.max(np.abs(np.asarray(a.ys) - ys)) < 1e-10
    load_a = gj.dynamic_load(muller, a.ts, a.ys)
    load_b = gj.dynamic_load(sato, a.ts, a.ys)
    assert np.max(np.abs(np.asarray(load_a - load_b))) < 1e-12


def test_equals_sato_on_the_chaotic_fig3_set_over_10_periods():
    p = dict(PAPER, zeta=0.02, eta=7.0)
    muller = MullerModel(**p, contact_ratio=1.4)
    sato = gj.SatoModel(**p, stiffness="rectangular", contact_ratio=1.4)
    ts = section_times(p, 10, phase=0.7)
    a = gj.simulate(muller, jnp.zeros(2), ts[-1], ts=ts, solver=TSIT5, rtol=1e-11, atol=1e-11)
    b = gj.simulate(sato, jnp.zeros(2), ts[-1], ts=ts, solver=TSIT5, rtol=1e-11, atol=1e-11)
    assert np.max(np.abs(np.asarray(a.ys) - np.asarray(b.ys))) < 1e-10


def test_sampling_on_period_starts():
    # Flow calls that end on t = nT, which differs from the breakpoint m T + T in its last
    # bits: the integrator steps onto the breakpoint (within rounding of t1) and calls
    # enter_piece there, so the next call does not start the period with the previous period's
    # mode. (The model once needed a parity bit and a short first piece for this.)
    muller = MullerModel(**SWITCHING)
    sato = gj.SatoModel(**SWITCHING, stiffness="rectangular")
    ts = section_times(SWITCHING, 50)
    a = gj.simulate(muller, jnp.zeros(2), ts[-1], ts=ts, solver=TSIT5, rtol=1e-11, atol=1e-11)
    b = gj.simulate(sato, jnp.zeros(2), ts[-1], ts=ts, solver=TSIT5, rtol=1e-11, atol=1e-11)
    assert np.max(np.abs(np.asarray(a.ys) - np.asarray(b.ys))) < 1e-10


# -- back flank -------------------------------------------------------------------------------


@pytest.mark.parametrize("profile", [dict(a=0.0, b=0.0), dict(a=20.0, b=2.0)],
                         ids=["fig5", "fig7"])
def test_results_do_not_depend_on_eta_when_back_flank_never_touches(profile):
    ys = []
    for eta in (100.0, 1000.0):
        model = MullerModel(**PAPER, zeta=0.02, eta=eta, **profile)
        ts = section_times(PAPER, 40, phase=0.3)
        sol = gj.simulate(model, jnp.zeros(2), ts[-1], ts=ts, solver=TSIT5)
        ys.append(np.asarray(sol.ys))
        assert np.all(np.asarray(gj.dynamic_load(model, sol.ts, sol.ys)) >= 0)
    assert ys[0][:, 0].min() > -100.0 + 20.0  # far from the back flank
    assert np.max(np.abs(ys[0] - ys[1])) < 1e-12


def test_fig8_dynamic_load_goes_negative():
    model = MullerModel(**FIG8)
    T = period(FIG8)
    ts = np.linspace(0.0, 40 * T, 40 * 16 + 1)
    sol = gj.simulate(model, jnp.zeros(2), ts[-1], ts=ts, solver=TSIT5)
    load = np.asarray(gj.dynamic_load(model, sol.ts, sol.ys))
    late = ts > 20 * T  # after the transient
    assert load[late].min() < -0.5  # back-flank contact, every cycle of the steady response
    assert load[late].max() > 2.0
    # The same set with eta = 100 (Fig. 7) never reaches the back flank.
    model7 = MullerModel(**{**FIG8, "eta": 100.0})
    sol7 = gj.simulate(model7, jnp.zeros(2), ts[-1], ts=ts, solver=TSIT5)
    assert np.asarray(gj.dynamic_load(model7, sol7.ts, sol7.ys)).min() >= 0


# -- against the independent scipy reference ----------------------------------------------


def errors_set(zeta=0.02):
    """The Fig. 8 set with five literal pitch errors and contact ratio 1.6."""
    return FIG8 | dict(zeta=zeta, contact_ratio=1.6, pitch_errors=ERRORS5)


# Fig. 8 + errors is chaotic: over 20 periods the errors grow from ~1e-10 (measured: Tsit5 at
# 1e-11 2e-8, Kvaerno5 at 1e-12 6e-8, but Kvaerno5 at 1e-11 9e-7); with zeta = 0.08 they stay
# small (Kvaerno5 at 1e-11: 2.5e-9), but the back flank is never reached.
@pytest.mark.parametrize(
    "zeta, solver, tol, both_flanks",
    [(0.02, TSIT5, 1e-11, True), (0.02, None, 1e-12, True), (0.08, None, 1e-11, False)],
    ids=["fig8-tsit5", "fig8-kvaerno5", "damped-kvaerno5"],
)
def test_matches_scipy_reference_with_pitch_errors_and_profile(zeta, solver, tol, both_flanks):
    d = errors_set(zeta)
    model = MullerModel(**d)
    ts = section_times(d, 40) / 2  # 20 periods, at t = nT and nT + T/2
    ref, n_switches = muller_ref(d, (0.0, 0.0), ts)
    sol = gj.simulate(model, jnp.zeros(2), ts[-1], ts=ts, solver=solver, rtol=tol, atol=tol)
    assert n_switches > 20
    load = np.asarray(gj.dynamic_load(model, sol.ts, sol.ys))
    assert (load.min() < 0) == both_flanks and load.max() > 0
    assert np.max(np.abs(np.asarray(sol.ys) - ref)) < 1e-7


def test_mesh_force_matches_reference_by_value():
    d = errors_set()
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 20 * period(d), 400)
    x = rng.uniform(-14, 10, 400)
    force = np.asarray(MullerModel(**d).mesh_force(t, np.stack([x, np.zeros_like(x)], -1)))
    p = muller_params(d)
    expected = np.array([mesh_force(p, ti, xi) for ti, xi in zip(t, x)])
    assert np.max(np.abs(force - expected)) < 1e-12
    assert np.any(force < 0) and np.any(force == 0) and np.any(force > 0)


def test_large_amplitude_with_close_pair_boundaries():
    # Two pairs whose drive boundaries are close (a, b small) crossed within one solver step at
    # |v| ~ 25: the case that needs the event hysteresis (without it switches were missed and
    # the trajectory blew up).
    d = dict(PAPER, zeta=0.02, eta=7.0, a=2.0 * 2.25, b=0.2 * 1.5)
    T = period(d)
    y0 = np.array([9.5, 3.6])
    ts = section_times(d, 20, t0=141 * T, phase=0.3)
    sol = gj.simulate(MullerModel(**d), y0, ts[-1], ts=ts, t0=141 * T, solver=TSIT5)
    ref, _ = muller_ref(d, y0, ts, t0=141 * T)
    assert np.abs(ref[:, 0]).max() > 8
    assert np.max(np.abs(np.asarray(sol.ys) - ref)) < 1e-7


# -- pitch errors -------------------------------------------------------------------------------


def test_pitch_errors_from_a_key_are_reproducible():
    key = jax.random.key(42)
    a = MullerModel(**FIG8, f_pi=2.0, z=17, key=key)
    b = MullerModel(**FIG8, f_pi=2.0, z=17, key=jax.random.key(42))
    c = MullerModel(**FIG8, f_pi=2.0, z=17, key=jax.random.key(43))
    ea, eb, ec = (np.asarray(m.pitch_errors) for m in (a, b, c))
    assert ea.shape == (17,) and a.z == 17 and a.error_period == 17
    # The documented draw: uniform in [-f_pi, f_pi] from the key, one error per tooth.
    drawn = jax.random.uniform(jax.random.key(42), (17,), minval=-2.0, maxval=2.0)
    np.testing.assert_array_equal(ea, np.asarray(drawn))
    assert np.array_equal(ea, eb)
    assert not np.allclose(ea, ec)
    assert np.all(np.abs(ea) <= 2.0) and np.ptp(ea) > 1.0
    given = MullerModel(**FIG8, pitch_errors=ea)
    assert np.array_equal(np.asarray(given.pitch_errors), ea) and given.error_period == 17
    assert MullerModel(**FIG8).error_period == 1


def test_tooth_n_mod_z_enters_at_period_n():
    errors = np.array([0.0, 3.0, 0.0])
    model = MullerModel(**PAPER, zeta=0.02, eta=7.0, pitch_errors=errors)
    T = period(PAPER)
    # In the single-contact zone only the pair that entered at the period start is in mesh:
    # with x = 0.5, in period n it pushes only when its tooth stands proud (n = 1 mod 3).
    for n in range(7):
        f = float(model.mesh_force(jnp.asarray((n + 0.75) * T), jnp.asarray([0.5, 0.0])))
        expected = 0.6 * (0.5 + 3.0) if n % 3 == 1 else 0.6 * 0.5
        assert abs(f - expected) < 1e-12


# -- bad input --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(contact_ratio=1.0), "contact_ratio = 1.0"),
        (dict(contact_ratio=2.0), "contact_ratio = 2.0"),
        (dict(contact_ratio=2.5), "contact_ratio = 2.5"),
        (dict(f_pi=-1.0, z=5, key=jax.random.key(0)), "f_pi = -1.0"),
        (dict(f_pi=1.0, z=0, key=jax.random.key(0)), "z = 0"),
        (dict(f_pi=1.0, z=2.5, key=jax.random.key(0)), "z = 2.5"),
        (dict(f_pi=1.0, key=jax.random.key(0)), "z = None"),
        (dict(f_pi=1.0, z=4), "key = None"),
        (dict(pitch_errors=np.zeros(4), z=5), "pitch_errors has length 4"),
        (dict(pitch_errors=np.zeros((2, 2))), "pitch_errors has shape (2, 2)"),
        (dict(pair_stiffness=(0.5, 0.5, 0.6)), "pair_stiffness has shape (3,)"),
        (dict(eta=-1.0), "eta = -1.0"),
        (dict(smoothing=0.0), "smoothing = 0.0"),
        (dict(smoothing=-0.1), "smoothing = -0.1"),
        (dict(pair_stiffness=(0.5, -0.6)), "pair_stiffness = -0.6"),
        (dict(a=-40.0), "a = -40.0"),
    ],
)
def test_bad_input_raises_naming_parameter_value_and_range(kwargs, message):
    with pytest.raises(ValueError, match="allowed") as info:
        MullerModel(**(dict(PAPER, zeta=0.02, eta=7.0) | kwargs))
    assert message in str(info.value)


def test_torques_to_excitation_as_printed():
    B, B0 = torques_to_excitation(P=1000.0, delta_P=700.0, i=2.0)
    assert B0 == 1.0
    assert abs(B - 0.7 / (4.0 / 5.0)) < 1e-15
    with pytest.raises(ValueError, match="P = 0"):
        torques_to_excitation(P=0, delta_P=1.0, i=2.0)
    with pytest.raises(ValueError, match="i = -1"):
        torques_to_excitation(P=1.0, delta_P=1.0, i=-1)


# -- the rest of the package -------------------------------------------------------------------


def test_poincare_every_z_periods_with_errors_drawn_from_a_key():
    # Errors drawn by the model from a key; the reference gets the same draw, made here by
    # jax.random from the literal f_pi, z and seed (not read from the model).
    z, f_pi, seed = 5, 2.0, 3
    d = errors_set() | dict(pitch_errors=None)
    model = MullerModel(**(d | dict(f_pi=f_pi, z=z, key=jax.random.key(seed))))
    assert model.error_period == z
    drawn = np.asarray(jax.random.uniform(jax.random.key(seed), (z,), minval=-f_pi, maxval=f_pi))
    sec = gj.poincare(model, jnp.zeros(2), 2, 4, every=z, solver=TSIT5, rtol=1e-11, atol=1e-11)
    expected_ts = (2 + np.arange(4)) * z * period(d)
    assert np.allclose(np.asarray(sec.ts), expected_ts)
    ref, _ = muller_ref(d | dict(pitch_errors=drawn), (0.0, 0.0), expected_ts)
    assert np.max(np.abs(np.asarray(sec.ys) - ref)) < 1e-7


@pytest.mark.slow  # ~17 s; the default run keeps test_muller_everywhere's sweep over a
def test_vmap_over_a_equals_loop():
    model = MullerModel(**FIG8, f_pi=1.0, z=5, key=jax.random.key(1))
    values = jnp.asarray([0.0, 5.0, 20.0])
    t1 = 6.3 * period(FIG8)

    def one(a):
        y1, status, _ = gj.flow(eqx.tree_at(lambda m: m.a, model, a), 0.0, t1, jnp.zeros(2),
                                solver=TSIT5, rtol=1e-10, atol=1e-10)
        return y1, status

    batched, status = jax.jit(jax.vmap(one))(values)
    single = jax.jit(one)
    loop = np.stack([np.asarray(single(a)[0]) for a in values])
    assert np.all(np.asarray(status) == gj.Status.SUCCESS)
    assert np.max(np.abs(np.asarray(batched) - loop)) < 1e-12
    assert np.min(np.abs(np.diff(loop[:, 0]))) > 1e-3  # a changes the result


def test_smoothed_model_converges_to_exact():
    exact = MullerModel(**SWITCHING, a=5.0, b=1.0)
    ts = section_times(SWITCHING, 5, phase=0.3)
    ref = np.asarray(gj.simulate(exact, jnp.zeros(2), ts[-1], ts=ts, solver=TSIT5).ys)
    errs = []
    for delta in (1e-2, 1e-3):
        smooth = MullerModel(**SWITCHING, a=5.0, b=1.0, smoothing=delta)
        assert smooth.n_events == 0
        sol = gj.simulate(smooth, jnp.zeros(2), ts[-1], ts=ts, solver=TSIT5)
        errs.append(np.max(np.abs(np.asarray(sol.ys) - ref)))
    assert errs[1] < errs[0] / 5 and errs[1] < 1e-2
