"""The Müller model works wherever the Sato model does: sweeps, shooting, continuation, Lyapunov
spectra, the command line and the paper's figures.

References: the independent scipy integrator `tests/reference_muller.py` (finite differences of
it for monodromy matrices) and closed forms (Liouville: det M = exp(-2 zeta p T), the Lyapunov
exponents sum to -2 zeta). All tests use Tsit5 and a few mesh periods.
"""

import json
import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from paper_params import COMMON, MULLER_SETS, muller_flow, muller_ref, period

import gearjax as gj
from gearjax import _cli
from gearjax._paper import select_cases

# The model and the reference are built from the same literal dictionary (tests/paper_params.py),
# never from the model's stored fields; pitch errors drawn from a key are drawn again here from
# the literal f_pi, z and seed.
TSIT5 = diffrax.Tsit5()
PAPER = dict(COMMON)
# A damped set whose response is periodic: the pairs switch between free and drive contact
# (the tip relief a = 20 makes the entering pair free at first), never all at once.
DAMPED = dict(PAPER, zeta=0.2, eta=7.0, a=20.0, b=2.0)
ERRORS3 = np.array([0.5, -0.3, 0.1])


def drawn_errors(f_pi, z, seed):
    """The documented draw of per-tooth pitch errors: U(-f_pi, f_pi) from jax.random.key(seed)."""
    return np.asarray(jax.random.uniform(jax.random.key(seed), (z,), minval=-f_pi, maxval=f_pi))


# -- sweeps -----------------------------------------------------------------------------------


@pytest.mark.slow
def test_sweep_equals_loop_of_poincare_calls_every_z_periods():
    # Strongly damped: rounding differences between the vmapped and the single solves (XLA
    # fuses them differently) are not amplified. (At zeta = 0.08 the a = 0 member is chaotic
    # and they grow to 2e-11 in 12 periods.)
    model = gj.MullerModel(**DAMPED, pitch_errors=ERRORS3)
    z = model.error_period
    params = {"a": np.array([0.0, 10.0, 20.0]), "nu": np.array([1.4, 1.5, 1.6])}
    res = gj.sweep(model, params, np.zeros(2), 1, 3, every=z, solver=TSIT5, chunk_size=2,
                   progress=False, engine="diffrax")
    # The lane engine (the default) agrees to the tolerance.
    lanes = gj.sweep(model, params, np.zeros(2), 1, 3, every=z, solver=TSIT5, progress=False)
    assert np.all(res.ok) and res.ys.shape == (3, 3, 2) and np.all(lanes.ok)
    for i in range(3):
        d = DAMPED | dict(a=params["a"][i], nu=params["nu"][i], pitch_errors=ERRORS3)
        member = gj.MullerModel(**d)
        sec = gj.poincare(member, jnp.zeros(2), 1, 3, every=z, rtol=1e-9, atol=1e-9,
                          solver=TSIT5)
        assert np.max(np.abs(np.asarray(sec.ys) - res.ys[i])) < 1e-12
        assert np.max(np.abs(np.asarray(sec.ys) - lanes.ys[i])) < 1e-8
        np.testing.assert_allclose(res.ts[i], np.asarray(sec.ts), rtol=1e-15)
        np.testing.assert_allclose(res.ts[i], (1 + np.arange(3)) * z * period(d), rtol=1e-14)
    # The members differ (a and nu act), and the last one agrees with the scipy reference.
    assert np.min(np.abs(np.diff(res.ys[:, -1, 0]))) > 1e-3
    ref, _ = muller_ref(d, (0.0, 0.0), res.ts[2])
    assert np.max(np.abs(ref - res.ys[2])) < 1e-6


# -- periodic orbits and their monodromy ---------------------------------------------------------


ORBIT_CASES = {
    "period-1": (dict(), [0.52, 1.0], 1),
    # Pitch errors: the excitation has period 3T, and so has the orbit. (This case raised in
    # optimistix before the event condition was taken at its argmin: NaN event-time tangents
    # from the JVP of jnp.min.)
    "period-3-pitch-errors": (dict(pitch_errors=ERRORS3), [0.2, 0.8], 3),
}


# The period-3 case with pitch errors is slow (24 s): CI runs it with -m slow.
@pytest.mark.slow  # ~30 s a case; the default run keeps test_muller's reference comparisons
@pytest.mark.parametrize("case", [
    pytest.param(c, marks=pytest.mark.slow) if c == "period-3-pitch-errors" else c
    for c in ORBIT_CASES])
def test_periodic_orbit_monodromy_against_reference_fd(case):
    extra, guess, p = ORBIT_CASES[case]
    d = DAMPED | extra
    model = gj.MullerModel(**d)
    orbit = gj.find_periodic_orbit(model, guess, periods=p, solver=TSIT5)
    assert bool(orbit.converged) and bool(orbit.stable)
    pT = p * period(d)
    y0 = np.asarray(orbit.y0)
    # The orbit crosses contact switches (each is a located event) ...
    _, _, stats = gj.flow(model, 0.0, pT, orbit.y0, solver=TSIT5)
    assert int(stats.num_events) >= 3 * p
    # ... and is periodic for the independent reference too.
    assert np.max(np.abs(muller_flow(d, y0, pT) - y0)) < 1e-8
    h = 1e-5
    M_ref = np.stack([(muller_flow(d, y0 + h * e, pT) - muller_flow(d, y0 - h * e, pT)) / (2 * h)
                      for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(np.asarray(orbit.monodromy), M_ref, rtol=0, atol=1e-6)
    expected = math.exp(-2 * d["zeta"] * pT)
    assert abs(np.linalg.det(np.asarray(orbit.monodromy)) - expected) < 1e-8
    assert abs(np.prod(np.asarray(orbit.multipliers)).real - expected) < 1e-8


# -- continuation -------------------------------------------------------------------------------


@pytest.mark.slow
def test_continuation_in_a_stays_on_periodic_orbits():
    model = gj.MullerModel(**DAMPED)
    orbit = gj.find_periodic_orbit(model, [0.52, 1.0], solver=TSIT5)
    branch = gj.continuation(model, "a", orbit, (17.0, 20.0), step=0.5, max_steps=4,
                             direction=-1, solver=TSIT5)
    params = np.asarray(branch.params)
    states = np.asarray(branch.states)
    assert len(branch) >= 3 and params[0] == 20.0 and np.all(np.diff(params) < 0)
    T = period(DAMPED)
    for a, y in zip(params, states.reshape(len(branch), -1, 2)[:, 0]):
        d = DAMPED | dict(a=float(a))
        # On a periodic orbit of the model at that a: for the package's flow and for the
        # independent reference.
        y1, status, _ = gj.flow(gj.MullerModel(**d), 0.0, T, y, solver=TSIT5)
        assert int(status) == 0 and np.max(np.abs(np.asarray(y1) - y)) < 1e-8
        assert np.max(np.abs(muller_flow(d, y, T) - y)) < 1e-8
    mu = np.asarray(branch.multipliers)
    np.testing.assert_allclose(np.prod(mu, axis=-1).real, math.exp(-2 * 0.2 * T), atol=1e-8)
    assert np.all(np.asarray(branch.stable))
    # The orbit moves with a (the continuation did something).
    assert np.max(np.abs(states[-1] - states[0])) > 1e-3


# -- Lyapunov exponents ---------------------------------------------------------------------------


@pytest.mark.parametrize("smoothing", [None, 0.05], ids=["exact", "smoothed"])
def test_lyapunov_exponents_sum_to_minus_two_zeta(smoothing):
    model = gj.MullerModel(**PAPER, zeta=0.02, eta=7.0, a=20.0, b=2.0, f_pi=2.0, z=5,
                           key=jax.random.key(3), smoothing=smoothing)
    r = gj.lyapunov_spectrum(model, jnp.zeros(2), 0, 20, solver=TSIT5)
    assert bool(r.ok)
    assert abs(float(r.sum) + 2 * 0.02) < 1e-6
    np.testing.assert_allclose(np.sum(np.asarray(r.running), axis=1), -0.04, atol=1e-6, rtol=0)
    lam = np.asarray(r.exponents)
    assert lam[0] > lam[1] and lam[0] > -0.02  # not both at -zeta: the model is nonlinear


# -- the command line ----------------------------------------------------------------------------


@pytest.fixture
def cli(monkeypatch):
    """`gearjax._cli.main` in-process (`_setup_jax` would otherwise leave XLA_FLAGS set)."""
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=1")
    return _cli.main


@pytest.mark.slow
def test_cli_sweep_muller_with_pitch_errors(cli, tmp_path):
    assert cli(["sweep", "--model", "muller", "--param", "a=0:20:3", "--set", "zeta=0.08",
                "--set", "b=2", "--set", "f_pi=2", "--set", "z=3", "--set", "seed=0",
                "--every", "3", "--transient", "1", "--record", "2", "--out",
                str(tmp_path)]) == 0
    with np.load(tmp_path / "sweep.npz") as f:
        ys, ts = f["ys"], f["ts"]
        np.testing.assert_allclose(f["param_a"], [0.0, 10.0, 20.0])
    assert ys.shape == (3, 2, 2) and (tmp_path / "sweep.png").exists()
    # The last member, a = 20: the reference gets the errors drawn from the literal seed.
    d = dict(PAPER, zeta=0.08, eta=7.0, a=20.0, b=2.0, pitch_errors=drawn_errors(2.0, 3, 0))
    np.testing.assert_allclose(ts[2], [3 * period(d), 6 * period(d)])
    ref, _ = muller_ref(d, (0.0, 0.0), ts[2])
    assert np.max(np.abs(ref - ys[2])) < 1e-6


def test_cli_rejects_bad_muller_input(cli, tmp_path):
    with pytest.raises(SystemExit, match=r"--set z=2.5: allowed an integer"):
        cli(["orbit", "--model", "muller", "--set", "z=2.5", "--set", "f_pi=1",
             "--set", "seed=0"])
    with pytest.raises(SystemExit, match=r"contact_ratio = 2.5 is out of range"):
        cli(["orbit", "--model", "muller", "--set", "contact_ratio=2.5"])
    with pytest.raises(SystemExit, match=r"'fig9'.*allowed: fig1"):
        cli(["paper", "--cases", "fig1,fig9", "--out", str(tmp_path)])


@pytest.mark.slow
def test_cli_orbit_and_lyapunov_muller(cli, tmp_path, capsys):
    settings = ["--model", "muller", "--set", "zeta=0.2", "--set", "a=20", "--set", "b=2"]
    assert cli(["orbit", *settings, "--guess", "0.52,1.0", "--solver", "tsit5",
                "--out", str(tmp_path)]) == 0
    info = json.loads((tmp_path / "orbit.json").read_text())
    assert info["converged"] and info["stable"]
    T = 2 * math.pi / 1.5
    assert abs(np.prod(info["abs_multipliers"]) - math.exp(-2 * 0.2 * T)) < 1e-8
    y0 = np.array(info["y0"])
    assert np.max(np.abs(muller_flow(DAMPED, y0, T) - y0)) < 1e-8

    assert cli(["lyapunov", *settings, "--transient", "150", "--periods", "60",
                "--out", str(tmp_path)]) == 0
    lyap = json.loads((tmp_path / "lyapunov.json").read_text())
    assert abs(lyap["sum"] + 0.4) < 1e-6
    assert lyap["regime"] == "PERIODIC" and lyap["period"] == 1
    # The Floquet exponents of the orbit: ln|mu| / T.
    floquet = np.sort(np.log(info["abs_multipliers"]) / T)[::-1]
    assert np.all(np.abs(np.array(lyap["exponents"]) - floquet) < 5.0 / (60 * T))
    assert "exponents" in capsys.readouterr().out

    # Pitch errors on 17 teeth: the response locks to the excitation's period 17 T, longer than
    # classify's max_period of 16 sections; the command takes sections every 17 T.
    assert cli(["lyapunov", *settings, "--set", "f_pi=0.2", "--set", "z=17", "--set", "seed=0",
                "--transient", "150", "--periods", "60", "--solver", "tsit5",
                "--out", str(tmp_path)]) == 0
    lyap = json.loads((tmp_path / "lyapunov.json").read_text())
    assert lyap["section_every"] == 17
    assert lyap["regime"] == "PERIODIC" and lyap["period"] == 17


# -- the paper's figures --------------------------------------------------------------------------


@pytest.mark.slow
def test_paper_command_on_fig8_at_a_tiny_size(cli, tmp_path):
    assert cli(["paper", "--cases", "fig8", "--transient", "3", "--record", "4", "--phase",
                "2", "--solver", "tsit5", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    # One case, and the command line's provenance (model of the case, options, versions).
    assert list(summary) == ["fig8", "provenance"]
    assert summary["provenance"]["versions"]["gearjax"] == gj.__version__
    s = summary["fig8"]
    assert s["n_section_points"] == 4 and "negative" in s["paper_says"]
    assert (tmp_path / "fig8.png").stat().st_size > 10_000
    with np.load(tmp_path / "fig8.npz") as f:
        points, t, y, load = f["poincare"], f["t"], f["y"], f["load"]
        assert str(f["model"]) == "MullerModel" and float(f["a"]) == 20.0
    d = MULLER_SETS["fig8"]
    model = gj.MullerModel(**d)
    T = period(d)
    ref, _ = muller_ref(d, (0.0, 0.0), T * np.arange(3, 7))
    assert np.max(np.abs(points - ref)) < 1e-6
    assert t.shape == (2 * 64 + 1,) and abs(t[0] - 3 * T) < 1e-12
    np.testing.assert_allclose(load, np.asarray(gj.dynamic_load(model, t, y)), atol=1e-12)
    assert s["min_load"] == load.min() and s["max_load"] == load.max()
    assert s["back_contact"] == bool(load.min() < 0)


@pytest.mark.slow
def test_paper_random_pitch_sections_every_z_and_every_period(tmp_path):
    import matplotlib

    backend = matplotlib.get_backend()
    matplotlib.use("svg")  # paper_figures must not switch the caller's backend
    try:
        summary = gj.paper_figures(tmp_path, cases=["random_pitch"], n_transient=1, n_record=4,
                                   n_phase=1, solver=TSIT5, progress=False)
        assert matplotlib.get_backend() == "svg"
    finally:
        matplotlib.use(backend)
    case = gj.MULLER_CASES[-1]
    assert case.name == "random_pitch" and case.sections == (17, 1)
    model = case.model()
    expected = drawn_errors(2.0, 17, 0)
    np.testing.assert_array_equal(np.asarray(model.pitch_errors), expected)
    d = MULLER_SETS["fig8"] | dict(pitch_errors=expected)
    T = period(d)
    with np.load(tmp_path / "random_pitch.npz") as f:
        every_z, every_1 = f["poincare_every_17"], f["poincare_every_1"]
        assert int(f["n_transient"]) == 17  # rounded up to a multiple of z
        np.testing.assert_array_equal(f["poincare"], every_z)
        np.testing.assert_array_equal(f["pitch_errors"], np.asarray(expected))
    assert every_z.shape == (1, 2) and every_1.shape == (17, 2)
    np.testing.assert_array_equal(every_z, every_1[::17])
    # The set is chaotic: compare the first periods only (by period 34 the 1e-10 integration
    # errors have grown to 7e-6).
    ref, _ = muller_ref(d, (0.0, 0.0), T * np.arange(17, 21))
    assert np.max(np.abs(every_1[:4] - ref)) < 1e-6
    s = summary["random_pitch"]
    assert s["distinct_section_points_every"] == {"17": 1, "1": 17}
    assert s["pitch_errors"] == np.asarray(expected).round(6).tolist()
    assert (tmp_path / "random_pitch.png").stat().st_size > 10_000


def test_paper_cases_and_bad_input(tmp_path):
    names = [c.name for c in gj.MULLER_CASES]
    assert names == ["fig5", "fig6", "fig7", "fig8", "random_pitch"]
    for case in gj.MULLER_CASES:
        assert isinstance(case.model(), gj.MullerModel) and case.paper_says
    assert [c.name for c in select_cases("fig1, fig5")] == ["fig1", "fig5"]
    with pytest.raises(ValueError, match=r"cases has 'fig9', which is not a paper case; "
                                         r"allowed: fig1, .*random_pitch"):
        gj.paper_figures(tmp_path, cases=["fig9"])
    with pytest.raises(ValueError, match=r"n_record = 0 is out of range; allowed: integer >= 1"):
        gj.paper_figures(tmp_path, cases=["fig5"], n_record=0)
