"""The lean batched engine (issue 13): against the independent scipy references, against the
diffrax reference engine (`gj.poincare`), bit-identical across lanes and batch neighbours,
forward-mode derivatives against finite differences, grazing contacts, failures."""

import os
import subprocess
import sys
import textwrap

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from paper_params import MULLER_SETS, muller_ref
from reference import breakpoints, sato_reference
from scipy.integrate import solve_ivp

import gearjax as gj
from gearjax._engine import batch_models, fast_cos, fast_sin, run_sections, with_fast_trig

# The Fig. 1 set of Dyk, Krupa, Osinski (1994), nu swept (literal values, never read from a model).
ZETA, B, B0, ETA = 0.08, 3.5, 1.0, 7.0
LIT = dict(zeta=ZETA, B=B, B0=B0, eta=ETA)
NUS = np.array([0.9, 1.6, 2.3])
TOL = 1e-10


def _models(nus, **kw):
    return batch_models(gj.SatoModel(nu=1.5, **LIT, **kw), {"nu": np.asarray(nus, float)})


def _ref(nu, ts, law="trapezoidal", y0=(0.0, 0.0), **kw):
    return sato_reference(zeta=ZETA, nu=nu, B=B, B0=B0, eta=ETA, law=law, y0=y0, ts=ts, **kw)


def test_fast_cos_sin_are_within_a_few_ulp_of_numpy():
    rng = np.random.default_rng(0)
    x = np.concatenate([np.linspace(-10.0, 10.0, 20001), rng.uniform(-1e5, 1e5, 200_000),
                        np.pi / 2 * np.arange(-2000, 2000) + rng.normal(0, 1e-9, 4000)])
    for fast, ref in ((fast_cos, np.cos), (fast_sin, np.sin)):
        got = np.asarray(jax.jit(fast)(jnp.asarray(x)))
        want = ref(x)
        err = np.abs(got - want)
        # Absolute error within 1 ulp of 1; relative error within 4 ulp where the value is
        # not tiny (near a zero the absolute bound is the meaningful one).
        assert np.max(err) <= np.spacing(1.0)
        big = np.abs(want) > 1e-3
        assert np.max(err[big] / np.spacing(np.abs(want[big]))) <= 4


def test_with_fast_trig_replaces_the_models_cos():
    m = gj.SatoModel(nu=1.7, stiffness="sinusoidal", **LIT)
    leaves, static = eqx.partition(m, eqx.is_array)

    def vf(lv, t, y):
        return eqx.combine(lv, static).segment_vector_field(t, y, jnp.int32(2), jnp.int32(0), 0.0)

    fast = jax.jit(with_fast_trig(vf))
    plain = jax.jit(vf)
    ts = jnp.linspace(0.0, 3.7, 50)
    y = jnp.array([0.3, -0.2])
    a = jax.vmap(lambda t: fast(leaves, t, y))(ts)
    b = jax.vmap(lambda t: plain(leaves, t, y))(ts)
    assert float(jnp.max(jnp.abs(a - b))) < 1e-14
    hlo = jax.jit(with_fast_trig(vf)).lower(leaves, 0.3, y).compile().as_text()
    assert " cosine(" not in hlo and " cosine(" in plain.lower(leaves, 0.3, y).compile().as_text()


@pytest.mark.parametrize("law", ["trapezoidal", "rectangular", "sinusoidal", 0.8])
def test_engine_matches_scipy_reference_for_every_law(law):
    n_tr, n_rec = 6, 3
    sec = run_sections(_models(NUS, stiffness=law), np.zeros((3, 2)), n_tr, n_rec, rtol=TOL,
                       atol=TOL, lanes=2)
    assert np.all(np.asarray(sec.status) == 0)
    assert np.sum(np.asarray(sec.num_events)) > 0
    for i, nu in enumerate(NUS):
        ref = _ref(nu, 2 * np.pi / nu * np.arange(n_tr, n_tr + n_rec), law=law)
        assert np.max(np.abs(np.asarray(sec.ys[i]) - ref)) < 1e-8


@pytest.mark.parametrize("law", ["rectangular", "trapezoidal"])
def test_kvaerno5_engine_matches_scipy_reference(law):
    # The trapezoidal law's stiffness ramps in t inside a piece, so the stage Jacobian differs
    # from stage to stage: a Jacobian reused across the stages of a step (tried) made the
    # Newton test fail on most steps (more rejected than accepted steps, ~50x the work).
    n_tr, n_rec = 6, 3
    sec = run_sections(_models(NUS, stiffness=law), np.zeros((3, 2)), n_tr, n_rec,
                       solver=diffrax.Kvaerno5(), rtol=TOL, atol=TOL, lanes=3)
    assert np.all(np.asarray(sec.status) == 0)
    assert np.all(np.asarray(sec.num_rejected_steps) < 0.5 * np.asarray(sec.num_accepted_steps))
    for i, nu in enumerate(NUS):
        ref = _ref(nu, 2 * np.pi / nu * np.arange(n_tr, n_tr + n_rec), law=law)
        assert np.max(np.abs(np.asarray(sec.ys[i]) - ref)) < 1e-8


def _smoothed_reference(nu, delta, ts):
    """scipy DOP853 at 1e-12 on the smoothed Sato equation, from literal formulas: softplus
    backlash of width delta, trapezoidal law (2.4) with eps = 1.5, cut at its breakpoints."""
    T = 2 * np.pi / nu
    tII = 0.5 * T

    def k(t):
        c = t - np.floor(t / T) * T
        if c < 0.1 * tII:
            return 4 * c / tII + 0.6
        if c < 0.9 * tII:
            return 1.0
        if c < tII:
            return -4 * c / tII + 4.6
        return 0.6

    def rhs(t, y):
        x, v = y
        g = delta * np.logaddexp(0.0, x / delta) - delta * np.logaddexp(0.0, -(x + ETA) / delta)
        return [v, B * np.cos(nu * t) + B0 - 2 * ZETA * v - k(t) * g]

    offs = breakpoints("trapezoidal", nu)
    cuts = np.unique(np.concatenate([(np.arange(int(ts[-1] / T) + 2)[:, None] * T
                                      + offs[None, :]).ravel(), ts]))
    cuts = cuts[cuts <= ts[-1]]
    y, out, t = np.zeros(2), [], 0.0
    for t1 in cuts[1:]:
        y = solve_ivp(rhs, (t, t1), y, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        t = t1
        if np.any(np.isclose(ts, t1, rtol=0, atol=1e-12)):
            out.append(y)
    return np.array(out)


def test_smoothed_model_matches_scipy_reference_and_poincare():
    n_tr, n_rec, delta = 4, 3, 0.05
    nus = np.array([1.2, 2.1])
    sec = run_sections(_models(nus, smoothing=delta), np.zeros((2, 2)), n_tr, n_rec, rtol=TOL,
                       atol=TOL, lanes=2)
    assert np.all(np.asarray(sec.status) == 0)
    for i, nu in enumerate(nus):
        ref = _smoothed_reference(nu, delta, 2 * np.pi / nu * np.arange(n_tr, n_tr + n_rec))
        assert np.max(np.abs(np.asarray(sec.ys[i]) - ref)) < 1e-8
        pc = gj.poincare(gj.SatoModel(nu=nu, smoothing=delta, **LIT), np.zeros(2), n_tr, n_rec,
                         solver=diffrax.Tsit5(), rtol=TOL, atol=TOL)
        assert np.max(np.abs(np.asarray(sec.ys[i]) - np.asarray(pc.ys))) < 1e-8


def test_engine_equals_the_diffrax_reference_engine():
    # gj.poincare (diffeqsolve segments, bisection events) at the same tolerance, from a
    # non-zero state; n_transient = 0 returns the initial state first.
    y0 = np.array([[0.4, -0.8], [-3.0, 1.0], [0.1, 0.0]])
    nus = np.array([1.1, 1.9, 2.6])
    sec = run_sections(_models(nus), y0, 0, 4, rtol=TOL, atol=TOL, lanes=2)
    assert np.all(np.asarray(sec.status) == 0)
    for i, nu in enumerate(nus):
        pc = gj.poincare(gj.SatoModel(nu=nu, **LIT), y0[i], 0, 4, solver=diffrax.Tsit5(),
                         rtol=TOL, atol=TOL)
        np.testing.assert_array_equal(np.asarray(sec.ys[i, 0]), y0[i])
        assert np.max(np.abs(np.asarray(sec.ys[i]) - np.asarray(pc.ys))) < 1e-8
        ref = _ref(nu, 2 * np.pi / nu * np.arange(4), y0=y0[i])
        assert np.max(np.abs(np.asarray(sec.ys[i]) - ref)) < 1e-8


def test_member_results_are_bit_identical_across_lanes_and_neighbours():
    nus = np.array([0.7, 1.3, 1.55, 2.0, 2.45, 2.9])
    y0 = np.zeros((6, 2))
    runs = [run_sections(_models(nus), y0, 3, 2, lanes=L) for L in (1, 3, 8)]
    for r in runs[1:]:
        for field in ("ys", "status", "num_accepted_steps", "num_rejected_steps", "num_events"):
            np.testing.assert_array_equal(np.asarray(getattr(r, field)),
                                          np.asarray(getattr(runs[0], field)))
    # Another batch composition: a subset in another order, with a different neighbour.
    order = np.array([4, 1, 0])
    sub = run_sections(_models(np.append(nus[order], 1.77)), np.zeros((4, 2)), 3, 2, lanes=2)
    np.testing.assert_array_equal(np.asarray(sub.ys[:3]), np.asarray(runs[0].ys[order]))


# Slow: ~55 s (a subprocess per device count); the default run keeps the lanes/neighbours identity
@pytest.mark.slow
def test_member_results_are_bit_identical_across_device_counts():
    # Two forced host devices (a fresh process: the device count is fixed when JAX starts).
    script = textwrap.dedent("""
        import jax
        jax.config.update("jax_enable_x64", True)
        import numpy as np
        import gearjax as gj
        from gearjax._engine import batch_models, run_sections
        assert len(jax.devices()) == 2, jax.devices()
        nus = np.linspace(0.6, 2.9, 7)
        models = batch_models(gj.SatoModel(nu=1.5, zeta=0.08, B=3.5, B0=1.0, eta=7.0),
                              {"nu": nus})
        a = run_sections(models, np.zeros((7, 2)), 2, 2, lanes=2)
        b = run_sections(models, np.zeros((7, 2)), 2, 2, lanes=2, devices=jax.devices())
        same = all(np.array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)))
                   for f in ("ys", "status", "num_accepted_steps", "num_rejected_steps",
                             "num_events"))
        print("SAME", same, np.max(np.abs(np.asarray(a.ys) - np.asarray(b.ys))))
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "SAME True" in out.stdout, out.stdout


def test_jacfwd_through_the_engine_matches_reference_finite_differences():
    nu0, y00, n_tr, n_rec = 1.6, np.array([0.4, -0.8]), 2, 2

    def points(p):
        models = batch_models(gj.SatoModel(nu=1.5, **LIT), {"nu": p[2:3]})
        sec = run_sections(models, p[None, :2], n_tr, n_rec, rtol=1e-11, atol=1e-11, lanes=1)
        return sec.ys[0].reshape(-1)

    p0 = jnp.array([y00[0], y00[1], nu0])
    J = np.asarray(jax.jacfwd(points)(p0))

    def ref(p):
        nu = p[2]
        return _ref(nu, 2 * np.pi / nu * np.arange(n_tr, n_tr + n_rec), y0=p[:2]).reshape(-1)

    h = 1e-5
    Jfd = np.stack([(ref(np.asarray(p0) + h * e) - ref(np.asarray(p0) - h * e)) / (2 * h)
                    for e in np.eye(3)], axis=1)
    _, events = _ref(nu0, [0.0, 2 * np.pi / nu0 * (n_tr + n_rec)], y0=y00, return_events=True)
    assert len(events.t) >= 2  # the derivative goes through contact switches
    assert np.all(np.abs(J - Jfd) <= 2e-6 * (1 + np.abs(Jfd))), np.max(np.abs(J - Jfd))
    # jvp in nu alone agrees with the column of the Jacobian.
    _, t_nu = jax.jvp(points, (p0,), (jnp.array([0.0, 0.0, 1.0]),))
    np.testing.assert_allclose(np.asarray(t_nu), J[:, 2], rtol=1e-10, atol=1e-10)


def _grazing_start(depth, t_graze=1.0, nu=1.5):
    """A state at t = 0 whose trajectory, in drive contact (x > 0), reaches a local minimum
    x = -depth at t_graze: x dips below 0 for ~2 sqrt(2 depth / a) << one step. Built by
    integrating the drive-contact equation (literal formulas) backwards with scipy."""
    T = 2 * np.pi / nu
    tII = 0.5 * T

    def k(t):
        c = t - np.floor(t / T) * T
        return (4 * c / tII + 0.6 if c < 0.1 * tII else 1.0 if c < 0.9 * tII
                else -4 * c / tII + 4.6 if c < tII else 0.6)

    def drive(t, y):
        return [y[1], B * np.cos(nu * t) + B0 - 2 * ZETA * y[1] - k(t) * y[0]]

    sol = solve_ivp(drive, (t_graze, 0.0), [-depth, 0.0], method="DOP853", rtol=1e-13,
                    atol=1e-15, dense_output=True)
    ts = np.linspace(0.0, t_graze - 0.01, 500)
    assert np.min(sol.sol(ts)[0]) > 0  # in contact all the way to the graze
    return sol.y[:, -1]


def test_grazing_contact_inside_one_step_is_detected():
    nu, depth = 1.5, 1e-8
    y0 = _grazing_start(depth, nu=nu)
    ts = 2 * np.pi / nu * np.arange(1, 3)
    ref, events = _ref(nu, np.concatenate([[0.0], ts]), y0=y0, return_events=True)
    # The reference sees the excursion (two switches around t = 1) thanks to its extremum
    # check; without it, it sees two switches fewer.
    _, ev_plain = _ref(nu, np.concatenate([[0.0], ts]), y0=y0, return_events=True, grazing=False)
    assert np.sum(np.abs(events.t - 1.0) < 1e-3) == 2 and len(ev_plain.t) == len(events.t) - 2
    sec = run_sections(_models([nu]), y0[None], 1, 2, rtol=1e-9, atol=1e-9, lanes=1)
    assert int(sec.status[0]) == 0
    assert int(sec.num_events[0]) == len(events.t)
    assert np.max(np.abs(np.asarray(sec.ys[0]) - ref[1:])) < 1e-8


@pytest.mark.xfail(strict=True, reason="the diffrax reference engine (gj.poincare) detects a "
                   "contact switch only by the sign at step ends, so an excursion inside one "
                   "step is missed (issue 13); this test passes once it is detected")
def test_reference_engine_detects_the_grazing_contact():
    nu, depth = 1.5, 1e-8
    y0 = _grazing_start(depth, nu=nu)
    _, events = _ref(nu, [0.0, 2 * np.pi / nu * 2], y0=y0, return_events=True)
    pc = gj.poincare(gj.SatoModel(nu=nu, **LIT), y0, 1, 2, solver=diffrax.Tsit5(), rtol=1e-9,
                     atol=1e-9)
    assert int(pc.stats.num_events) == len(events.t)


def test_muller_model_with_pitch_errors_matches_its_reference():
    # The engine uses the model interface generically: per-pair contact modes (an int array),
    # enter_piece at every breakpoint, four conditions. Literal Fig. 8 set plus pitch errors.
    d = dict(MULLER_SETS["fig8"], pitch_errors=(0.3, -0.2, 0.1))
    nus = np.array([1.5, 1.65])
    models = batch_models(gj.MullerModel(**d), {"nu": nus})
    n_tr, n_rec = 2, 3
    sec = run_sections(models, np.zeros((2, 2)), n_tr, n_rec, rtol=TOL, atol=TOL, lanes=2)
    assert np.all(np.asarray(sec.status) == 0) and np.all(np.asarray(sec.num_events) > 0)
    for i, nu in enumerate(nus):
        ref, _ = muller_ref(dict(d, nu=nu), (0.0, 0.0),
                            2 * np.pi / nu * np.arange(n_tr, n_tr + n_rec))
        assert np.max(np.abs(np.asarray(sec.ys[i]) - ref)) < 1e-8


def test_failed_members_are_flagged_with_nan():
    nus = np.array([0.6, 2.4])
    full = run_sections(_models(nus), np.zeros((2, 2)), 4, 2, lanes=2)
    need = np.asarray(full.num_steps)
    assert need[0] > need[1]
    budget = int(need[1]) + 5  # enough for the second member only
    sec = run_sections(_models(nus), np.zeros((2, 2)), 4, 2, lanes=2, max_steps=budget)
    assert int(sec.status[0]) == gj.Status.MAX_STEPS and np.all(np.isnan(np.asarray(sec.ys[0])))
    assert int(sec.status[1]) == 0
    np.testing.assert_array_equal(np.asarray(sec.ys[1]), np.asarray(full.ys[1]))


def test_bad_engine_input():
    models = _models([1.0, 2.0])
    with pytest.raises(ValueError, match="n_record"):
        run_sections(models, np.zeros((2, 2)), 1, 0)
    with pytest.raises(ValueError, match="rtol"):
        run_sections(models, np.zeros((2, 2)), 1, 1, rtol=2.0)
    with pytest.raises(ValueError, match="solver"):
        run_sections(models, np.zeros((2, 2)), 1, 1, solver=diffrax.Euler())
    with pytest.raises(ValueError, match="leading batch axis"):
        run_sections(models, np.zeros((3, 2)), 1, 1)


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_batched_poincare_runs_on_the_lane_engine_and_matches_the_reference():
    # A batch of initial states of one model (basins, coexisting orbits): gj.poincare on the
    # lane engine, against the scipy reference from each state and against the diffrax path.
    model = gj.SatoModel(nu=1.6, **LIT)
    y0s = np.array([[0.0, 0.0], [0.5, -0.3], [2.0, 1.0], [-8.0, 0.2]])
    sec = gj.poincare(model, y0s, 4, 3, rtol=TOL, atol=TOL)
    assert sec.ys.shape == (4, 3, 2) and sec.ts.shape == (4, 3) and sec.status.shape == (4,)
    assert np.all(np.asarray(sec.status) == 0) and np.all(np.asarray(sec.stats.num_events) > 0)
    T = 2 * np.pi / 1.6
    for i, y0 in enumerate(y0s):
        ref = _ref(1.6, T * np.arange(4, 7), y0=tuple(y0))
        assert np.max(np.abs(np.asarray(sec.ys[i]) - ref)) < 1e-8
        np.testing.assert_allclose(np.asarray(sec.ts[i]), T * np.arange(4, 7), rtol=1e-15)
    ref_engine = gj.poincare(model, y0s, 4, 3, rtol=TOL, atol=TOL, engine="diffrax")
    assert np.max(np.abs(np.asarray(ref_engine.ys) - np.asarray(sec.ys))) < 1e-8
    with pytest.raises(ValueError, match="engine = 'lanes' needs a batch"):
        gj.poincare(model, y0s[0], 1, 1, engine="lanes")
    with pytest.raises(ValueError, match="engine = 'gpu' is not an engine"):
        gj.poincare(model, y0s, 1, 1, engine="gpu")
    # A member over its step budget (per member on the lane engine) raises, named.
    with pytest.raises(gj.SolveFailedError, match=r"1 member\(s\), first index 0"):
        gj.poincare(gj.SatoModel(nu=0.5, **LIT), np.array([[0.0, 0.0]]), 1, 2, max_steps=60)
    failed = gj.poincare(gj.SatoModel(nu=0.5, **LIT), np.array([[0.0, 0.0]]), 1, 2,
                         max_steps=60, throw=False)
    assert int(failed.status[0]) == gj.Status.MAX_STEPS and np.all(np.isnan(failed.ys))


def _linearized_tangent_step(cfg, static, args, leaves, s):
    """The tangent of one lane step by `jax.linearize` of the whole step (what the engine did
    before its variational step was written out), synchronised to the new time."""
    from gearjax._engine import _loop

    def prim_y(y):
        out = _loop._lane_step(cfg, static, *args, leaves, eqx.tree_at(lambda z: z.y, s, y))
        return (out.t, out.y), out

    _, lin, new = jax.linearize(prim_y, s.y, has_aux=True)
    dt, dy = jax.vmap(lin, in_axes=1, out_axes=(0, 1))(s.dy)
    model = eqx.combine(leaves, static)
    vf, _ = _loop._model_fns(static, cfg)
    f_new = vf(leaves, new.t, new.y, new.mode, new.piece, new.m.astype(s.y.dtype) * model.period)
    return dy - f_new[:, None] * dt[None, :]


@pytest.mark.parametrize("which", ["sato", "muller"])
def test_written_out_tangent_step_equals_linearize_of_the_lane_step(which):
    # The Lyapunov lanes (Tsit5) propagate the tangents by the step's variational equation,
    # written out: stage tangents, the dense output's tangent at a located switch and the
    # switch time's implicit-function tangent. Against jax.linearize of the whole lane step,
    # step by step from the same states, over steps with and without contact switches
    # (chaotic Fig. 1 members; the Muller model with pitch errors and profile terms, four
    # conditions). A perturbed tangent basis, so that both columns and their mixing count.
    import functools

    from gearjax._engine import _loop, _method

    n = 32
    if which == "sato":
        models = _models(np.linspace(1.2, 1.6, n))
    else:
        models = batch_models(
            gj.MullerModel(**dict(MULLER_SETS["fig8"], a=0.3, b=0.1,
                                  pitch_errors=(0.0, 0.3, -0.2, 0.1))),
            {"nu": np.linspace(1.3, 2.0, n)})
    leaves, static = eqx.partition(models, eqx.is_array)
    meth = _method.method_of(diffrax.Tsit5())
    cfg = _loop._Config(method=meth, rtol=1e-9, atol=1e-9, n_record=2, every=1, lanes=n,
                        fast_trig=True, window=10**6, n_blocks=1, block_size=10**6)
    s = jax.vmap(functools.partial(_loop._lane_init, cfg, static, 0.0))(
        leaves, jnp.arange(n, dtype=jnp.int32), jnp.zeros((n, 2)))
    basis = jnp.broadcast_to(jnp.array([[1.0, 0.3], [-0.2, 1.0]]), (n, 2, 2))
    s = eqx.tree_at(lambda q: (q.dy, q.lsum, q.lstat), s,
                    (basis, jnp.zeros((n, 2)), jnp.zeros((n, 4, 2))),
                    is_leaf=lambda x: x is None)
    args = (0.0, 0, 10**6, 10**9)  # t0, n_transient, stop, max_steps: never done
    # lyap_start beyond the run: no re-orthonormalisation, the raw step tangents compare.
    new_step = jax.jit(jax.vmap(functools.partial(_loop._lane_step_tangent, cfg, static, *args,
                                                  10**8)))
    lin_step = jax.jit(jax.vmap(functools.partial(_linearized_tangent_step, cfg, static, args)))
    plain = jax.jit(jax.vmap(functools.partial(_loop._lane_step, cfg, static, *args)))
    worst, worst_event, n_event = 0.0, 0.0, 0
    for _ in range(600):
        s = eqx.tree_at(lambda q: q.dy, s, basis)
        got, want = np.asarray(new_step(leaves, s).dy), np.asarray(lin_step(leaves, s))
        nxt = plain(leaves, s)
        rel = np.max(np.abs(got - want), axis=(1, 2)) / (1 + np.max(np.abs(want), axis=(1, 2)))
        ev = np.asarray(nxt.n_ev) > np.asarray(s.n_ev)
        worst = max(worst, float(rel.max()))
        if ev.any():
            n_event += int(ev.sum())
            worst_event = max(worst_event, float(rel[ev].max()))
        s = nxt
    assert n_event > 50
    assert worst < 1e-11 and worst_event < 1e-11


def test_block_spread_from_running_sums_equals_numpy_std_of_the_block_sums():
    # The Lyapunov lanes keep four running sums per exponent instead of every block's sum;
    # the spread they give equals numpy's std (ddof 1) of the block means over the window,
    # also when the blocks differ and the mean is large against the spread (cancellation).
    from gearjax._engine import _loop, _method

    rng = np.random.default_rng(1)
    window, nb = 60, 6
    cfg = _loop._Config(method=_method.method_of(diffrax.Tsit5()), rtol=1e-9, atol=1e-9,
                        n_record=2, every=1, lanes=2, fast_trig=True, window=window,
                        n_blocks=nb, block_size=window // nb)
    logs = -3.0 + 1e-4 * rng.normal(size=(window, 2)) + np.linspace(0, 1e-3, window)[:, None]
    lstat = jnp.zeros((4, 2))
    step = jax.jit(lambda st, lg, k: _loop._block_stats(cfg, st, lg, jnp.bool_(True), k))
    for k in range(window):
        lstat = step(lstat, jnp.asarray(logs[k]), jnp.int32(k))
    tau = 2 * np.pi / 1.5
    final = {"lsum": jnp.asarray(logs.sum(0))[None], "lstat": lstat[None]}
    exps, spread = _loop._exponents(final, cfg, jnp.asarray([tau]), jnp.zeros((1,), jnp.int32))
    blocks = logs.reshape(nb, window // nb, 2).sum(1) / (window // nb * tau)
    want = np.std(blocks, axis=0, ddof=1) / np.sqrt(nb)
    order = np.argsort(-logs.sum(0))
    np.testing.assert_allclose(np.asarray(exps[0]), logs.sum(0)[order] / (window * tau),
                               rtol=1e-14)
    np.testing.assert_allclose(np.asarray(spread[0]), want[order], rtol=1e-9)
