"""Bad input at the entry points: a clear ValueError naming the parameter, its value and the
allowed range, raised before anything is traced or integrated; on the command line a one-line
message naming the option and exit status 2 (as argparse's own errors), with no traceback.

Every call here is cheap when the check works: it raises before compiling anything.
"""

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax as gj
from gearjax import _cli

MODEL = gj.SatoModel(zeta=0.2, nu=1.5, B=3.5, B0=1.0, eta=7.0)
Y0 = jnp.zeros(2)


# ---------------------------------------------------------------------------------------------
# simulate


@pytest.mark.parametrize(
    "ts, match",
    [
        ([0.0, 2.0, 1.0], r"ts\[2\] = 1\.0 < ts\[1\] = 2\.0.*allowed: increasing times in "
                          r"\[t0, t1\] = \[0\.0, 3\.0\]"),
        ([-0.5, 1.0], r"ts\[0\] = -0\.5 is outside \[t0, t1\] = \[0\.0, 3\.0\]"),
        ([1.0, 3.5], r"ts\[1\] = 3\.5 is outside \[t0, t1\] = \[0\.0, 3\.0\]"),
        ([1.0, np.nan], r"ts\[1\] = nan is not finite"),
        ([], r"ts must be a non-empty 1-D array of times; got shape \(0,\)"),
        ([[0.0, 1.0]], r"ts must be a non-empty 1-D array of times; got shape \(1, 2\)"),
    ],
)
def test_simulate_bad_ts(ts, match):
    with pytest.raises(ValueError, match=match):
        gj.simulate(MODEL, Y0, 3.0, ts)


def test_simulate_ts_outside_with_t0():
    with pytest.raises(ValueError, match=r"ts\[0\] = 0\.5 is outside \[t0, t1\] = \[1\.0, 3\.0\]"):
        gj.simulate(MODEL, Y0, 3.0, [0.5, 2.0], t0=1.0)


@pytest.mark.parametrize("t0", [np.nan, np.inf])
def test_simulate_bad_t0(t0):
    with pytest.raises(ValueError, match=rf"t0 = {t0!r} is not finite"):
        gj.simulate(MODEL, Y0, 3.0, t0=t0)


@pytest.mark.parametrize("solver", ["tsit5", diffrax.Tsit5, object()])
def test_simulate_solver_not_a_diffrax_solver(solver):
    with pytest.raises(ValueError, match=r"solver = .* is not a diffrax solver; allowed: an "
                                         r"instance of diffrax.AbstractSolver"):
        gj.simulate(MODEL, Y0, 3.0, solver=solver)


@pytest.mark.parametrize("name", ["max_steps", "max_segments"])
@pytest.mark.parametrize("value", [0, -3, 2.5, True, "10"])
def test_simulate_bad_budgets(name, value):
    with pytest.raises(ValueError, match=rf"{name} = {value!r} is out of range; allowed: "
                                         r"integer >= 1"):
        gj.simulate(MODEL, Y0, 3.0, **{name: value})


def test_simulate_bad_refine_events():
    with pytest.raises(ValueError, match=r"refine_events = 'yes'; allowed: None, True or False"):
        gj.simulate(MODEL, Y0, 3.0, refine_events="yes")


@pytest.mark.parametrize("name", ["rtol", "atol"])
# (None is not bad: a shorthand left at None comes from the options, tests/test_options.py.)
@pytest.mark.parametrize("value", [-1e-9, 0.0, 1.0, np.nan, "1e-9"])
def test_simulate_bad_tolerances(name, value):
    with pytest.raises(ValueError, match=rf"{name} = {value!r} is out of range; allowed: "
                                         rf"0 < {name} < 1"):
        gj.simulate(MODEL, Y0, 3.0, **{name: value})


# ---------------------------------------------------------------------------------------------
# poincare


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(every=0), r"every = 0 is out of range; allowed: integer >= 1"),
        (dict(every=-2), r"every = -2 is out of range; allowed: integer >= 1"),
        (dict(every=1.5), r"every = 1\.5 is out of range; allowed: integer >= 1"),
        (dict(every=True), r"every = True is out of range; allowed: integer >= 1"),
        (dict(n_transient=-1), r"n_transient = -1 is out of range; allowed: integer >= 0"),
        (dict(n_record=2.0), r"n_record = 2\.0 is out of range; allowed: integer >= 1"),
        (dict(max_steps=0), r"max_steps = 0 is out of range; allowed: integer >= 1"),
    ],
)
def test_poincare_bad_options(kwargs, match):
    call = dict(n_transient=0, n_record=2)
    call.update(kwargs)
    with pytest.raises(ValueError, match=match):
        gj.poincare(MODEL, Y0, call.pop("n_transient"), call.pop("n_record"), **call)


# ---------------------------------------------------------------------------------------------
# sweep and grid


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(chunk_size=0), r"chunk_size = 0 is out of range; allowed: integer >= 1"),
        (dict(chunk_size=-4), r"chunk_size = -4 is out of range; allowed: integer >= 1"),
        (dict(chunk_size=2.5), r"chunk_size = 2\.5 is out of range; allowed: integer >= 1"),
        (dict(chunk_size=True), r"chunk_size = True is out of range; allowed: integer >= 1"),
        (dict(vmap_size=0), r"vmap_size = 0 is out of range; allowed: None or an integer >= 1"),
        (dict(vmap_size=1.5), r"vmap_size = 1\.5 is out of range; allowed: None or an integer"),
        (dict(vmap_size=True), r"vmap_size = True is out of range; allowed: None or an integer"),
        (dict(devices=[]), r"devices = \[\] is empty; allowed: a non-empty list of jax devices"),
        (dict(every=0), r"every = 0 is out of range; allowed: integer >= 1"),
        (dict(max_segments=0, engine="diffrax"),
         r"max_segments = 0 is out of range; allowed: integer >= 1"),
        (dict(max_segments=5), r"max_segments = 5 applies to engine='diffrax' only"),
        (dict(refine_events=True), r"refine_events = True applies to engine='diffrax' only"),
        (dict(engine="numba"), r"engine = 'numba' is not an engine; allowed: 'lanes'"),
        (dict(lanes=0), r"lanes = 0 is out of range; allowed: integer >= 1"),
        (dict(t0=float("nan")), r"t0 = nan is out of range; allowed: a finite number"),
        (dict(solver=__import__("diffrax").Euler()), r"is not supported by the engine"),
        (dict(lyapunov=True, lyapunov_periods=0),
         r"lyapunov_periods = 0 is out of range; allowed: integer >= 1"),
        (dict(solver="tsit5"), r"solver = 'tsit5' is not a diffrax solver"),
    ],
)
def test_sweep_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gj.sweep(MODEL, {"nu": [1.4, 1.5]}, Y0, 1, 2, progress=False, **kwargs)


@pytest.mark.parametrize(
    "params, match",
    [
        ({}, r"params = \{\} is empty; allowed: a non-empty dict of name -> array"),
        (None, r"params = None is not a dict; allowed: a non-empty dict of name -> array"),
        ({"nu": []}, r"params\['nu'\] has no values; allowed: at least one value per member"),
        ({"nu": [], "B": []}, r"params\['nu'\] has no values"),
    ],
)
def test_sweep_bad_params(params, match):
    with pytest.raises(ValueError, match=match):
        gj.sweep(MODEL, params, Y0, 1, 2, progress=False)


def test_grid_needs_an_axis():
    with pytest.raises(ValueError, match=r"grid needs at least one axis"):
        gj.grid()
    with pytest.raises(ValueError, match=r"grid axis 'nu' is empty"):
        gj.grid(nu=[], B=[1.0])


# ---------------------------------------------------------------------------------------------
# continuation


@pytest.fixture(scope="module")
def orbit():
    # Built by hand, not by `find_periodic_orbit` (13 s of compilation here): the options are
    # checked before the orbit's numbers are used, so only its type and sizes matter.
    eye = jnp.eye(2)
    return gj.PeriodicOrbit(
        model=MODEL, y0=Y0, segment_states=Y0[None], monodromy=0.5 * eye,
        multipliers=jnp.full(2, 0.5 + 0j), stable=jnp.array(True), residual=jnp.array(0.0),
        n_iter=jnp.array(1), converged=jnp.array(True),
        status=jnp.array(0), periods=1, segments=1,
    )


@pytest.mark.parametrize(
    "bounds, match",
    [
        ((1.4,), r"bounds = \(1\.4,\) must be a pair \(low, high\) of numbers"),
        ((1.4, 1.5, 1.6), r"bounds = \(1\.4, 1\.5, 1\.6\) must be a pair \(low, high\)"),
        (None, r"bounds = None must be a pair \(low, high\) of numbers"),
        ("ab", r"bounds = 'ab' must be a pair \(low, high\) of numbers"),
        (((1.4,), (1.6,)), r"bounds = \(\(1\.4,\), \(1\.6,\)\) must be a pair"),
        ((1.4, np.nan), r"bounds = \(1\.4, nan\) is out of range; allowed: finite low < high"),
        ((1.4, np.inf), r"bounds = \(1\.4, inf\) is out of range; allowed: finite low < high"),
        ((1.6, 1.4), r"bounds = \(1\.6, 1\.4\) is out of range; allowed: finite low < high"),
        ((1.5, 1.5), r"bounds = \(1\.5, 1\.5\) is out of range; allowed: finite low < high"),
    ],
)
def test_continuation_malformed_bounds(orbit, bounds, match):
    with pytest.raises(ValueError, match=match):
        gj.continuation(MODEL, "nu", orbit, bounds)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(max_steps=0), r"max_steps = 0 is out of range; allowed: integer >= 1"),
        (dict(max_steps=2.5), r"max_steps = 2\.5 is out of range; allowed: integer >= 1"),
        (dict(step=-0.01), r"step = -0\.01 is out of range; allowed: a positive number"),
        (dict(param_weight=-1.0), r"param_weight = -1\.0; allowed: a positive number"),
        (dict(newton_tol=0.0), r"newton_tol = 0\.0 is out of range; allowed: 0 < newton_tol"),
        (dict(max_corrector_iter=0), r"max_corrector_iter = 0 is out of range; allowed: integer"),
        (dict(rtol=-1e-9), r"rtol = -1e-09 is out of range; allowed: 0 < rtol < 1"),
    ],
)
def test_continuation_bad_options(orbit, kwargs, match):
    with pytest.raises(ValueError, match=match):
        gj.continuation(MODEL, "nu", orbit, (1.4, 1.6), **kwargs)


# ---------------------------------------------------------------------------------------------
# find_periodic_orbit, lyapunov_spectrum, fit


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(periods=1.5), r"periods = 1\.5 is out of range; allowed: integer >= 1"),
        (dict(periods=2.0), r"periods = 2\.0 is out of range; allowed: integer >= 1"),
        (dict(periods=True), r"periods = True is out of range; allowed: integer >= 1"),
        (dict(segments=1.5), r"segments = 1\.5 is out of range; allowed: integer >= 1"),
        (dict(max_iter=0), r"max_iter = 0 is out of range; allowed: integer >= 1"),
        (dict(newton_tol=-1e-8), r"newton_tol = -1e-08 is out of range; allowed: 0 < newton_tol"),
        (dict(newton_tol=np.nan), r"newton_tol = nan is out of range"),
        (dict(rtol=-1e-10), r"rtol = -1e-10 is out of range; allowed: 0 < rtol < 1"),
        (dict(atol=1.0), r"atol = 1\.0 is out of range; allowed: 0 < atol < 1"),
        (dict(rtol="1e-9"), r"rtol = '1e-9' is out of range; allowed: 0 < rtol < 1"),
        (dict(max_steps=0), r"max_steps = 0 is out of range; allowed: integer >= 1"),
    ],
)
def test_find_periodic_orbit_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gj.find_periodic_orbit(MODEL, [0.5, 1.0], **kwargs)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(n_periods=2.5), r"n_periods = 2\.5 is out of range; allowed: integer >= 1"),
        (dict(n_periods=0), r"n_periods = 0 is out of range; allowed: integer >= 1"),
        (dict(n_transient=-1), r"n_transient = -1 is out of range; allowed: integer >= 0"),
        (dict(n_transient=1.5), r"n_transient = 1\.5 is out of range; allowed: integer >= 0"),
        (dict(atol=-1e-10), r"atol = -1e-10 is out of range; allowed: 0 < atol < 1"),
        (dict(max_steps=0), r"max_steps = 0 is out of range; allowed: integer >= 1"),
        (dict(max_segments=-1), r"max_segments = -1 is out of range; allowed: integer >= 1"),
        (dict(solver="dopri8"), r"solver = 'dopri8' is not a diffrax solver"),
    ],
)
def test_lyapunov_spectrum_bad_options(kwargs, match):
    call = dict(n_transient=0, n_periods=10)
    call.update(kwargs)
    with pytest.raises(ValueError, match=match):
        gj.lyapunov_spectrum(MODEL, Y0, call.pop("n_transient"), call.pop("n_periods"), **call)


def test_lyapunov_spectrum_vector_field_bad_options():
    def field(t, y, args):
        return -y

    with pytest.raises(ValueError, match=r"max_steps = 0 is out of range; allowed: integer"):
        gj.lyapunov_spectrum(field, jnp.ones(2), 0, 10, period=1.0, max_steps=0)
    with pytest.raises(ValueError, match=r"rtol = -1\.0 is out of range; allowed: 0 < rtol"):
        gj.lyapunov_spectrum(field, jnp.ones(2), 0, 10, period=1.0, rtol=-1.0)


def _record():
    ts = np.linspace(0.0, 4.0, 20)
    return ts, np.sin(ts)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(tol=-1e-8), r"tol = -1e-08 is out of range; allowed: tol > 0"),
        (dict(tol=0.0), r"tol = 0\.0 is out of range; allowed: tol > 0"),
        (dict(tol=np.nan), r"tol = nan is out of range; allowed: tol > 0"),
        (dict(max_steps=0), r"max_steps = 0 is out of range; allowed: integer >= 1"),
        (dict(max_steps=2.5), r"max_steps = 2\.5 is out of range; allowed: integer >= 1"),
        (dict(max_steps=True), r"max_steps = True is out of range; allowed: integer >= 1"),
        (dict(segments=1.5), r"segments = 1\.5 is out of range; allowed: integer >= 1"),
        (dict(segments=True), r"segments = True is out of range; allowed: integer >= 1"),
        (dict(continuity_weight=-1.0), r"continuity_weight = -1\.0 is out of range; allowed: "
                                       r"continuity_weight > 0"),
        (dict(rtol=-1e-9), r"rtol = -1e-09 is out of range; allowed: 0 < rtol < 1"),
        (dict(atol=2.0), r"atol = 2\.0 is out of range; allowed: 0 < atol < 1"),
        (dict(sigma=-0.1), r"sigma = -0\.1 is out of range; allowed: finite sigma > 0"),
        (dict(sigma=np.r_[np.ones(19), 0.0]), r"sigma\[19\] = 0\.0 is out of range; allowed: "
                                               r"finite sigma > 0"),
        (dict(sigma=np.ones(3)), r"sigma has shape \(3,\); allowed: a scalar or one value per "
                                 r"sample, shape \(20,\)"),
        (dict(bounds={"zeta": 0.5}), r"bounds for 'zeta' = 0\.5 must be a pair \(lower, upper\)"),
        (dict(bounds={"zeta": (0.0,)}), r"bounds for 'zeta' = \(0\.0,\) must be a pair"),
        (dict(bounds=[("zeta", 0.0, 1.0)]), r"bounds = \[\('zeta', 0\.0, 1\.0\)\] is not a "
                                            r"dict; allowed: None or \{name: \(lower, upper\)\}"),
    ],
)
def test_fit_bad_options(kwargs, match):
    ts, te = _record()
    model = gj.SatoModel(zeta=0.05, nu=1.5, B=3.5, B0=1.0, eta=2.0)
    with pytest.raises(ValueError, match=match):
        gj.fit(model, ts, te, ("zeta", "eta"), **kwargs)


# ---------------------------------------------------------------------------------------------
# the command line


@pytest.fixture
def cli(monkeypatch, capsys):
    """Run `gearjax._cli.main(argv)` in-process; return (exit code, stderr) of a failing run."""
    # _setup_jax would otherwise leave XLA_FLAGS set for the rest of the session.
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=1")

    def run(argv):
        capsys.readouterr()
        with pytest.raises(SystemExit) as info:
            _cli.main(argv)
        err = capsys.readouterr().err
        return info.value.code, err

    return run


def _assert_usage_error(code, err, *needles):
    assert code == 2, (code, err)
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("gearjax ") and ": error: " in lines[0], err
    for needle in needles:
        assert needle in lines[0], (needle, err)


SWEEP = ["sweep", "--transient", "1", "--record", "2"]


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["--solver", "rk4", "--param", "nu=1:2:3"],
         ["--solver 'rk4'", "allowed: kvaerno5, tsit5, dopri5, dopri8"]),
        (["--model", "gear", "--param", "nu=1:2:3"], ["--model 'gear'", "allowed: sato, muller"]),
        (["--param", "nu"], ["--param 'nu'", "name=start:stop:count"]),
        (["--param", "nu=1:2"], ["--param 'nu=1:2'", "name=start:stop:count"]),
        (["--param", "nu=1:2:x"], ["--param 'nu=1:2:x'"]),
        (["--param", "nu=1:2:2.5"], ["--param 'nu=1:2:2.5'"]),
        (["--param", "nu=1:2:0"], ["--param 'nu=1:2:0'", "count >= 1"]),
        (["--param", "nu=1:2:-3"], ["--param 'nu=1:2:-3'", "count >= 1"]),
        (["--param", "nu=a,b"], ["--param 'nu=a,b'"]),
        (["--param", "nu=1,,2"], ["--param 'nu=1,,2'"]),
        (["--param", "=1,2"], ["--param '=1,2'", "name"]),
        (["--param", "nu=1:2:3", "--param", "nu=3:4:2"], ["--param 'nu=3:4:2'", "twice"]),
        (["--param", "omega=1:2:3"], ["'omega'", "not a numeric field"]),
        (["--param", "nu=1:2:3", "--set", "zeta"], ["--set 'zeta'", "name=value"]),
        (["--param", "nu=1:2:3", "--set", "=0.1"], ["--set '=0.1'", "name=value"]),
        (["--param", "nu=1:2:3", "--set", "zeta=abc"], ["--set zeta=abc", "zeta"]),
        (["--param", "nu=1:2:3", "--set", "gamma=1"],
         ["--set gamma=1", "not a parameter of the sato model", "zeta"]),
        (["--param", "nu=1:2:3", "--set", "eta=-1"], ["eta = -1.0 is out of range"]),
    ],
)
def test_cli_sweep_user_errors(cli, tmp_path, argv, needles):
    code, err = cli([*SWEEP, *argv, "--out", str(tmp_path / "out")])
    _assert_usage_error(code, err, *needles)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["orbit", "--solver", "rk4", "--guess", "0.5,1"], ["--solver 'rk4'"]),
        (["orbit", "--model", "gear"], ["--model 'gear'"]),
        (["orbit", "--guess", "0.5"], ["--guess '0.5'", "x,v"]),
        (["orbit", "--guess", "a,b"], ["--guess 'a,b'", "x,v"]),
        (["orbit", "--set", "theta"], ["--set 'theta'"]),
        (["orbit", "--model", "muller", "--set", "gamma=1"],
         ["--set gamma=1", "not a parameter of the muller model"]),
        (["continue", "--param", "nu", "--bounds", "1.4", "--guess", "0.5,1"],
         ["--bounds '1.4'", "lo,hi"]),
        (["continue", "--param", "nu", "--bounds", "1.4,x", "--guess", "0.5,1"],
         ["--bounds '1.4,x'", "lo,hi"]),
        (["continue", "--param", "nu", "--bounds", "1.4,1.6", "--guess", "0.5,1",
          "--solver", "euler"], ["--solver 'euler'"]),
        (["lyapunov", "--solver", "rk4"], ["--solver 'rk4'"]),
        (["lyapunov", "--model", "gear"], ["--model 'gear'"]),
        (["lyapunov", "--set", "zeta=-1"], ["zeta = -1.0 is out of range"]),
        (["paper", "--solver", "rk4"], ["--solver 'rk4'"]),
    ],
)
def test_cli_other_commands_user_errors(cli, tmp_path, argv, needles):
    code, err = cli([*argv, "--out", str(tmp_path / "out")])
    _assert_usage_error(code, err, *needles)
    assert not (tmp_path / "out").exists()


def test_cli_fit_user_errors(cli, tmp_path):
    csv = tmp_path / "te.csv"
    t = np.linspace(0.0, 4.0, 20)
    csv.write_text("t,te\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, np.sin(t))))
    for argv, needles in [
        (["--solver", "rk4"], ["--solver 'rk4'"]),
        (["--model", "gear"], ["--model 'gear'"]),
        (["--set", "zeta"], ["--set 'zeta'"]),
        (["--params", "zeta,gamma"], ["'gamma'"]),
    ]:
        code, err = cli(["fit", str(csv), *argv, "--out", str(tmp_path / "out")])
        _assert_usage_error(code, err, *needles)
    assert not (tmp_path / "out").exists()


def test_cli_argparse_errors_are_exit_status_2(cli, tmp_path):
    # argparse's own checks (types, choices, required options): one line, status 2.
    code, err = cli(["sweep", "--record", "x", "--param", "nu=1:2:3"])
    _assert_usage_error(code, err, "--record 'x'", "integer")
    code, err = cli(["continue", "--param", "nu", "--bounds", "1,2", "--direction", "0"])
    _assert_usage_error(code, err, "--direction 0", "allowed: -1, 1")
