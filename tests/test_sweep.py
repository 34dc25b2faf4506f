"""Parameter sweeps: equal to loops, sharding-invariant, resumable, failures flagged."""

import json
import os
import subprocess
import sys
import textwrap
import time

import diffrax
import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest
from paper_params import SATO_SETS, sato_ref, section_times

import gearjax as gj

matplotlib.use("Agg")

BASE = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# The reference engine's sweep is the same computation as a loop of `poincare` calls (bit for bit
# up to the batch coupling of vmapped events); the lane engine agrees with it to the tolerance.
@pytest.mark.parametrize("engine, tol", [
    pytest.param("diffrax", 1e-12, marks=pytest.mark.slow),  # ~30 s; the lanes case stays
    ("lanes", 1e-8)])
def test_sweep_equals_loop_of_poincare_calls(engine, tol):
    model = gj.SatoModel(**BASE)
    params = {"nu": np.array([1.2, 1.45, 1.7, 2.2, 2.6]), "B": np.array([3.5, 3.0, 2.5, 2.0, 3.5])}
    res = gj.sweep(model, params, np.zeros(2), 3, 4, solver=diffrax.Tsit5(), chunk_size=2,
                   progress=False, engine=engine)
    assert res.ys.shape == (5, 4, 2) and res.status.shape == (5,)
    assert np.all(res.ok) and np.all(res.num_steps > 0)
    for i in range(5):
        m = gj.SatoModel(**(BASE | {"nu": params["nu"][i], "B": params["B"][i]}))
        sec = gj.poincare(m, jnp.zeros(2), 3, 4, rtol=1e-9, atol=1e-9, solver=diffrax.Tsit5())
        assert np.max(np.abs(np.asarray(sec.ys) - res.ys[i])) < tol
        np.testing.assert_allclose(res.ts[i], np.asarray(sec.ts), rtol=1e-15)


@pytest.mark.parametrize("engine, solver", [
    # The diffrax and Kvaerno5 members are slow (~20 and ~35 s); the default run keeps the
    # lane engine's default solver.
    pytest.param("diffrax", diffrax.Tsit5(), marks=pytest.mark.slow), ("lanes", None),
    pytest.param("lanes", diffrax.Kvaerno5(), marks=pytest.mark.slow)])
def test_sweep_members_match_scipy_reference(engine, solver):
    # Values, not only sweep == loop: each member against the independent scipy reference,
    # built from the same literal set (the Fig. 1 set with nu swept), never from the model.
    d = SATO_SETS["fig1"]
    nus = [1.3, 1.5, 1.8]
    res = gj.sweep(gj.SatoModel(**d), {"nu": np.array(nus)}, np.zeros(2), 2, 3,
                   solver=solver, rtol=1e-10, atol=1e-10, progress=False, engine=engine)
    assert np.all(res.ok) and res.ys.shape == (3, 3, 2)
    for i, nu in enumerate(nus):
        member = d | {"nu": nu}
        ts = section_times(member, 4)[2:]  # sections after 2 transient periods
        np.testing.assert_allclose(res.ts[i], ts, rtol=1e-14)
        expected = sato_ref(member, (0.0, 0.0), ts)
        assert np.max(np.abs(res.ys[i] - expected)) < 1e-7, (nu, res.ys[i] - expected)
    assert np.min(np.abs(np.diff(res.ys[:, -1, 0]))) > 1e-3  # nu acts: the members differ


@pytest.mark.slow  # ~27 s; the default run keeps test_engine's smoothed-model reference test
def test_sweep_of_smoothed_model_and_default_solver():
    model = gj.SatoModel(**BASE, smoothing=0.05)
    res = gj.sweep(model, {"zeta": np.array([0.05, 0.1])}, np.zeros(2), 1, 2, progress=False)
    assert res.info["engine"] == "lanes" and "Tsit5" in res.info["solver"]
    sec = gj.poincare(gj.SatoModel(**(BASE | {"zeta": 0.1}), smoothing=0.05), jnp.zeros(2), 1, 2,
                      rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(res.ys[1] - np.asarray(sec.ys))) < 1e-8


LYAP_BASE = dict(zeta=0.1, nu=1.5, B=3.5, B0=1.0, eta=7.0)
LYAP_NUS = np.array([1.2, 2.0, 2.6])  # periodic responses at zeta = 0.1 (no chaos amplification)


# The diffrax engine's variant is slow (37 s): CI runs it with -m slow.
# Slow: ~55 s; the default run keeps Lyapunov sweeps in test_bearing/test_nstate/test_user_model
@pytest.mark.slow
@pytest.mark.parametrize("engine", [pytest.param("diffrax", marks=pytest.mark.slow), "lanes"])
def test_sweep_with_lyapunov_equals_plain_sweep_and_lyapunov_spectrum(engine):
    model = gj.SatoModel(**LYAP_BASE)
    kw = dict(solver=diffrax.Tsit5(), progress=False, engine=engine)
    plain = gj.sweep(model, {"nu": LYAP_NUS}, np.zeros(2), 30, 16, **kw)
    res = gj.sweep(model, {"nu": LYAP_NUS}, np.zeros(2), 30, 16, lyapunov=True, n_blocks=4,
                   classify=True, max_period=8, **kw)
    # The tangents ride in the lanes after the transient, on the same trajectory. On the lane
    # engine not bit for bit: XLA fuses the tangent program's primal differently, a step's
    # state can differ in its last bit (as with the earlier `jax.linearize` tangents), and 16
    # periods with contact switches amplify that to ~1e-12 (measured 1.3e-12 on points of
    # size 10), a thousandth of the integration tolerance. The diffrax engine runs the same
    # flow program in both.
    assert np.max(np.abs(res.ys - plain.ys)) < (1e-12 if engine == "diffrax" else 1e-11)
    assert res.exponents.shape == (3, 2) and res.spread.shape == (3, 2)
    # Liouville: the spectrum sums to -2 zeta.
    assert np.max(np.abs(res.exponents.sum(axis=1) + 2 * 0.1)) < 1e-6
    for i, nu in enumerate(LYAP_NUS):
        ref = gj.lyapunov_spectrum(gj.SatoModel(**(LYAP_BASE | {"nu": nu})), np.zeros(2), 30, 16,
                                   n_blocks=4, solver=diffrax.Tsit5(), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(res.exponents[i], np.asarray(ref.exponents), atol=1e-8)
        np.testing.assert_allclose(res.spread[i], np.asarray(ref.spread), atol=1e-8)
    cls = gj.classify(res.ys, res.exponents, res.spread, status=res.status, max_period=8)
    assert res.regime.tolist() == np.asarray(cls.code).tolist()
    assert res.period.tolist() == np.asarray(cls.period).tolist()
    # these damped responses settle: none is called chaotic, at least one is periodic
    assert gj.Regime.CHAOTIC not in res.regime.tolist()
    assert gj.Regime.PERIODIC in res.regime.tolist()


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_lane_engine_lyapunov_with_an_implicit_solver():
    # Kvaerno5 re-steps onto located switches, so its lanes carry the tangents of (t, y, h), not
    # y alone: against lyapunov_spectrum on the diffrax path at a tight tolerance.
    model = gj.SatoModel(**LYAP_BASE)
    res = gj.sweep(model, {"nu": LYAP_NUS[:2]}, np.zeros(2), 30, 16, lyapunov=True, n_blocks=4,
                   solver=diffrax.Kvaerno5(), rtol=1e-10, atol=1e-10, progress=False)
    assert np.all(res.ok)
    for i, nu in enumerate(LYAP_NUS[:2]):
        ref = gj.lyapunov_spectrum(gj.SatoModel(**(LYAP_BASE | {"nu": nu})), np.zeros(2), 30, 16,
                                   n_blocks=4, solver=diffrax.Tsit5(), rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(res.exponents[i], np.asarray(ref.exponents), atol=1e-9)
    assert np.max(np.abs(res.exponents.sum(axis=1) + 2 * 0.1)) < 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["diffrax", "lanes"])
def test_sweep_with_lyapunov_every_two_periods_and_round_trip(tmp_path, engine):
    model = gj.SatoModel(**LYAP_BASE)
    kw = dict(solver=diffrax.Tsit5(), progress=False, engine=engine)
    plain = gj.sweep(model, {"nu": LYAP_NUS[:2]}, np.zeros(2), 5, 3, every=2, **kw)
    res = gj.sweep(model, {"nu": LYAP_NUS[:2]}, np.zeros(2), 5, 3, every=2, lyapunov=True,
                   checkpoint=tmp_path / "ck", **kw)
    assert np.max(np.abs(res.ys - plain.ys)) < 1e-12
    np.testing.assert_allclose(res.ts, plain.ts, rtol=1e-15)
    assert res.regime is None
    again = gj.sweep(model, {"nu": LYAP_NUS[:2]}, np.zeros(2), 5, 3, every=2, lyapunov=True,
                     checkpoint=tmp_path / "ck", **kw)  # resumed from the checkpoint
    assert np.array_equal(again.exponents, res.exponents)
    res.save(tmp_path / "r.nc")
    back = gj.load_sweep(tmp_path / "r.nc")
    assert np.array_equal(back.exponents, res.exponents)
    assert np.array_equal(back.spread, res.spread, equal_nan=True)
    with pytest.raises(ValueError, match="n_blocks"):
        gj.sweep(model, {"nu": [1.5]}, np.zeros(2), 1, 1, lyapunov=True, n_blocks=0, **kw)


# slow (~32 s; compile reuse, not results)
@pytest.mark.slow
def test_repeated_sweeps_reuse_the_compiled_runner():
    from gearjax._sweep import _make_runner

    model = gj.SatoModel(**BASE)
    kw = dict(solver=diffrax.Tsit5(), progress=False, engine="diffrax")
    gj.sweep(model, {"nu": [1.5, 1.6]}, np.zeros(2), 1, 2, **kw)
    before = _make_runner.cache_info()
    # other values, another model field, another transient: same shapes and settings
    gj.sweep(gj.SatoModel(**(BASE | {"eta": 5.0})), {"nu": [1.7, 1.8]}, np.zeros(2), 2, 2, **kw)
    after = _make_runner.cache_info()
    assert after.hits == before.hits + 1 and after.misses == before.misses


def test_grid_is_an_outer_product():
    g = gj.grid(nu=[1.0, 2.0, 3.0], B=[0.5, 1.5])
    assert g["nu"].tolist() == [1, 1, 2, 2, 3, 3]
    assert g["B"].tolist() == [0.5, 1.5] * 3


# A long mesh period (nu = 0.5) needs more steps than the budget allows: per segment on the
# diffrax engine, per member on the lane engine (measured: 335 steps for nu = 0.5, 109 for 3).
# The diffrax engine's case is slow (~31 s; the default run keeps the lane engine's).
@pytest.mark.parametrize("engine, budget", [
    pytest.param("diffrax", 60, marks=pytest.mark.slow), ("lanes", 200)])
def test_failed_member_is_flagged_warned_and_not_plotted(engine, budget):
    import matplotlib.pyplot as plt

    model = gj.SatoModel(**BASE)
    with pytest.warns(UserWarning, match=r"1 of 2 members failed.*nu=0\.5"):
        res = gj.sweep(model, {"nu": np.array([0.5, 3.0])}, np.zeros(2), 1, 2,
                       solver=diffrax.Tsit5(), max_steps=budget, progress=False, engine=engine)
    assert res.status.tolist() == [gj.Status.MAX_STEPS, gj.Status.SUCCESS]
    assert np.all(np.isnan(res.ys[0])) and np.all(np.isfinite(res.ys[1]))
    assert res.n_failed == 1
    ax = gj.plot_bifurcation(res)
    drawn = ax.collections[0].get_offsets()
    assert drawn.shape[0] == 2  # only the good member's two points
    assert np.allclose(np.asarray(drawn)[:, 0], 3.0)
    plt.close(ax.figure)


def test_bad_sweep_input():
    model = gj.SatoModel(**BASE)
    with pytest.raises(ValueError, match="stiffness_law|not a numeric field"):
        gj.sweep(model, {"stiffness_law": [1.0]}, np.zeros(2), 1, 1, progress=False)
    with pytest.raises(ValueError, match="equal lengths"):
        gj.sweep(model, {"nu": [1.0, 2.0], "B": [1.0]}, np.zeros(2), 1, 1, progress=False)
    with pytest.raises(ValueError, match="eta"):
        gj.sweep(model, {"eta": [1.0, -2.0]}, np.zeros(2), 1, 1, progress=False)
    with pytest.raises(ValueError, match="y0"):
        gj.sweep(model, {"nu": [1.0, 2.0]}, np.zeros((3, 2)), 1, 1, progress=False)


def _run_script(code, env_extra=None, timeout=600):
    env = dict(os.environ, PYTHONPATH=ROOT, **(env_extra or {}))
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env,
                          capture_output=True, text=True, timeout=timeout)


SWEEP_SCRIPT = """
import sys, numpy as np, jax, diffrax
jax.config.update("jax_enable_x64", True)
import gearjax as gj
model = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
nus = np.linspace(1.3, 2.4, 8)
def run(devices, checkpoint=None):
    return gj.sweep(model, {{"nu": nus}}, np.zeros(2), 2, 3, solver=diffrax.Tsit5(),
                    chunk_size=2, devices=devices, checkpoint=checkpoint, progress=False,
                    engine="diffrax")
{body}
"""


# slow (21-94 s; tests/test_engine.py keeps the bit-identity across lanes, neighbours and
# device counts in the default run): CI runs it with -m slow
@pytest.mark.slow
def test_lane_engine_sweep_is_bit_identical_across_devices_and_chunks_and_resumes(tmp_path):
    # The lane engine: a member's result depends on neither the device count nor the chunk
    # size, so a checkpoint written on one device resumes on two.
    import jax

    if len(jax.devices()) < 2:
        pytest.skip("needs two CPU devices (import gearjax on a machine with 2+ cores)")
    model = gj.SatoModel(**BASE)
    nus = np.linspace(1.3, 2.4, 7)
    kw = dict(solver=diffrax.Tsit5(), progress=False, lyapunov=True, n_blocks=2)
    one = gj.sweep(model, {"nu": nus}, np.zeros(2), 2, 3, devices=jax.devices()[:1],
                   chunk_size=3, checkpoint=tmp_path / "ck", **kw)
    two = gj.sweep(model, {"nu": nus}, np.zeros(2), 2, 3, chunk_size=7, **kw)
    for field in ("ys", "status", "num_steps", "num_events", "exponents", "spread"):
        assert np.array_equal(getattr(one, field), getattr(two, field), equal_nan=True), field
    # Drop the last chunk of the one-device checkpoint; resume it on both devices.
    chunks = sorted((tmp_path / "ck").glob("chunk_*.npz"))
    assert len(chunks) == 3
    chunks[-1].unlink()
    resumed = gj.sweep(model, {"nu": nus}, np.zeros(2), 2, 3, chunk_size=3,
                       checkpoint=tmp_path / "ck", **kw)
    assert np.array_equal(resumed.ys, one.ys) and np.array_equal(resumed.exponents,
                                                                 one.exponents)
    assert len(list((tmp_path / "ck").glob("chunk_*.npz"))) == 3


@pytest.mark.slow
def test_sharded_equals_unsharded_on_forced_host_devices():
    body = """
assert len(jax.devices()) == 2, jax.devices()
a = run(None)
b = run(jax.devices()[:1])
la = gj.sweep(model, {"nu": nus[:4]}, np.zeros(2), 2, 3, solver=diffrax.Tsit5(), chunk_size=2,
              lyapunov=True, progress=False, engine="diffrax")
lb = gj.sweep(model, {"nu": nus[:4]}, np.zeros(2), 2, 3, solver=diffrax.Tsit5(), chunk_size=2,
              lyapunov=True, devices=jax.devices()[:1], progress=False, engine="diffrax")
print("MAXDIFF", np.max(np.abs(a.ys - b.ys)), "LYAPDIFF",
      np.max(np.abs(la.exponents - lb.exponents)))
"""
    out = _run_script(SWEEP_SCRIPT.format(body=body),
                      {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"})
    assert out.returncode == 0, out.stderr[-3000:]
    diff, lyap_diff = (float(x) for x in out.stdout.split("MAXDIFF")[1].split("LYAPDIFF"))
    assert diff < 1e-12
    # Exponents: a member's events are root-found with the whole (batch-dependent) group, which
    # moves states at the 1e-14 level (docs/integration.md); the tangent maps through the event
    # times amplify that (measured 1.1e-11 here, on a chaotic member).
    assert lyap_diff < 1e-9


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_interrupted_sweep_resumes_bit_identically(tmp_path):
    ckpt = tmp_path / "ckpt"
    slow = """
import time, gearjax._sweep as S
orig = S._record_chunk
def slow_record(*args):
    orig(*args)
    time.sleep(30)  # give the test time to kill us after the first chunk
S._record_chunk = slow_record
run(None, checkpoint=sys.argv[1] if len(sys.argv) > 1 else {ckpt!r})
"""
    env = dict(os.environ, PYTHONPATH=ROOT)
    errlog = tmp_path / "stderr.txt"
    with open(errlog, "w") as err:
        proc = subprocess.Popen([sys.executable, "-c", SWEEP_SCRIPT.format(
            body=slow.format(ckpt=str(ckpt)))], env=env, stdout=subprocess.DEVNULL, stderr=err)
        deadline = time.time() + 300
        while time.time() < deadline:
            if ckpt.exists() and any(p.name.startswith("chunk_") for p in ckpt.iterdir()):
                break
            if proc.poll() is not None:
                raise AssertionError(errlog.read_text()[-3000:])
            time.sleep(0.2)
        proc.kill()
        proc.wait()
    chunks = sorted(p.name for p in ckpt.iterdir() if p.name.startswith("chunk_"))
    assert chunks == ["chunk_000000.npz"]  # interrupted after one of four chunks
    assert not any(p.name.endswith(".tmp") for p in ckpt.iterdir())
    with open(ckpt / "manifest.json") as f:  # recorded with its hash: it will be reused
        assert list(json.load(f)["chunks"]) == ["chunk_000000.npz"]

    body = f"""
resumed = run(None, checkpoint={str(ckpt)!r})
fresh = run(None)
print("EQUAL", bool(np.array_equal(resumed.ys, fresh.ys)
                    and np.array_equal(resumed.status, fresh.status)))
"""
    out = _run_script(SWEEP_SCRIPT.format(body=body))
    assert out.returncode == 0, out.stderr[-3000:]
    assert "EQUAL True" in out.stdout
    assert len([p for p in ckpt.iterdir() if p.name.startswith("chunk_")]) == 4


def test_checkpoint_of_a_different_sweep_is_refused(tmp_path):
    model = gj.SatoModel(**BASE)
    gj.sweep(model, {"nu": [1.5, 1.6]}, np.zeros(2), 1, 1, solver=diffrax.Tsit5(),
             checkpoint=tmp_path, progress=False)
    with pytest.raises(ValueError, match=r"different sweep: swept values of nu: 2 float64 "
                       r"values in \[1.5, 1.6\] in the checkpoint, 2 float64 values in "
                       r"\[1.5, 1.7\] in this call"):
        gj.sweep(model, {"nu": [1.5, 1.7]}, np.zeros(2), 1, 1, solver=diffrax.Tsit5(),
                 checkpoint=tmp_path, progress=False)


def test_sweep_result_round_trip(tmp_path):
    model = gj.SatoModel(**BASE)
    res = gj.sweep(model, {"nu": [1.5, 1.6]}, np.zeros(2), 1, 2, solver=diffrax.Tsit5(),
                   progress=False)
    res.save(tmp_path / "r.npz")  # the flat numpy archive (the .nc is in test_results.py)
    back = gj.load_sweep(tmp_path / "r.npz")
    assert np.array_equal(back.ys, res.ys) and back.params.keys() == res.params.keys()
    assert back.info == res.info and back.provenance == res.provenance


# The diffrax engine's variant is slow (22 s): CI runs it with -m slow.
@pytest.mark.slow  # ~16 s; test_results keeps the non-scalar field's xarray/netCDF test
@pytest.mark.parametrize("engine, tol", [pytest.param("diffrax", 1e-12, marks=pytest.mark.slow),
                                         ("lanes", 1e-8)])
def test_sweep_over_a_non_scalar_field_equals_loop(engine, tol):
    # One pitch-error vector per member (shape (batch, z)); sections every z periods. A damped
    # set: at zeta = 0.08 the batch-composition effect of vmapped events (docs/integration.md)
    # grows to 1.2e-11 over these 15 periods (a one-member sweep equals poincare bit for bit).
    base = gj.MullerModel(zeta=0.2, nu=1.5, B=3.5, B0=1.0, eta=7.0, a=20.0, b=2.0,
                          pitch_errors=np.zeros(3))
    errors = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1], [-0.4, 0.5, 0.0]])
    kw = dict(solver=diffrax.Tsit5(), progress=False, engine=engine)
    res = gj.sweep(base, {"pitch_errors": errors, "nu": [1.5, 1.5, 1.4]}, np.zeros(2), 2, 3,
                   every=3, **kw)
    for i in range(3):
        m = gj.MullerModel(zeta=0.2, nu=[1.5, 1.5, 1.4][i], B=3.5, B0=1.0, eta=7.0, a=20.0,
                           b=2.0, pitch_errors=errors[i])
        sec = gj.poincare(m, jnp.zeros(2), 2, 3, every=3, rtol=1e-9, atol=1e-9,
                          solver=diffrax.Tsit5())
        assert np.max(np.abs(np.asarray(sec.ys) - res.ys[i])) < tol
    assert np.max(np.abs(res.ys[1] - res.ys[0])) > 1e-3  # the errors matter
    with pytest.raises(ValueError, match=r"pitch_errors.*shape"):
        gj.sweep(base, {"pitch_errors": np.zeros((3, 4))}, np.zeros(2), 1, 1, **kw)
