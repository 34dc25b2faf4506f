"""The command line and the paper-figure pipeline, at a small size."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from paper_params import sato_ref, section_times

from gearjax._cli import main as cli_main

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The command line's default Sato model (gearjax/_cli.py: the paper's Fig. 1 set, the README's
# model), written out as literals.
CLI_DEFAULTS = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal")


def _cli(*args, timeout=600):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, "-m", "gearjax", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_paper_command_writes_every_figure(tmp_path):
    out = _cli("paper", "--out", str(tmp_path), "--transient", "3", "--record", "6")
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) - {"provenance"} == {"fig1", "fig2", "fig3", "fig4", "sato6c",
                                             "constant_load", "fig5", "fig6", "fig7", "fig8",
                                             "random_pitch"}
    for name in set(summary) - {"provenance"}:
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
        with np.load(tmp_path / f"{name}.npz") as z:
            # random_pitch: round(6 / 4) points every z = 17 periods.
            n = 2 if name == "random_pitch" else 6
            assert z["poincare"].shape == (n, 2) and np.all(np.isfinite(z["poincare"]))
            assert z["load"].shape == z["t"].shape
    # Figs. 2 and 8: the paper reports back-flank contact (negative dynamic load).
    assert summary["fig2"]["min_load"] < 0 and summary["fig8"]["min_load"] < 0
    prov = summary.pop("provenance")
    assert prov["command"] == "paper" and prov["models"]["fig2"]["eta"] == 14.0
    with np.load(tmp_path / "fig2.npz") as z:
        assert json.loads(str(z["provenance"]))["model"]["eta"] == 14.0


# Slow: ~25 s; the default run keeps test_sweep_command_values_match_reference_for_a_list
@pytest.mark.slow
def test_sweep_command(tmp_path):
    out = _cli("sweep", "--param", "nu=1.2:1.8:3", "--set", "zeta=0.08", "--transient", "2",
               "--record", "4", "--lyapunov", "--classify", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr[-3000:]
    with np.load(tmp_path / "sweep.npz") as z:
        assert z["ys"].shape == (3, 4, 2)
        np.testing.assert_allclose(z["param_nu"], [1.2, 1.5, 1.8])
        assert z["exponents"].shape == (3, 2)
        # Liouville: each spectrum sums to -2 zeta
        np.testing.assert_allclose(z["exponents"].sum(axis=1), -0.16, atol=1e-6)
        assert z["regime"].shape == (3,)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert sum(summary["regimes"].values()) == 3
    assert summary["max_lambda1"] == pytest.approx(float(np.max(np.load(
        tmp_path / "sweep.npz")["exponents"][:, 0])))
    assert (tmp_path / "sweep.png").stat().st_size > 10_000
    assert (tmp_path / "regime_map.png").stat().st_size > 10_000
    assert (tmp_path / "sweep.nc").stat().st_size > 0
    with np.load(tmp_path / "sweep.npz") as z:
        prov = json.loads(str(z["provenance"]))
    assert prov["model"]["zeta"] == 0.08 and prov["command"] == "sweep"
    assert prov["argv"][-2:] == ["--out", str(tmp_path)]
    assert summary["provenance"]["options"]["solver"] == "Tsit5"


@pytest.fixture
def cli(monkeypatch):
    """`gearjax._cli.main` in-process (`_setup_jax` would otherwise leave XLA_FLAGS set)."""
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=1")
    # In-process: no persistent compilation cache in the test process (tested below).
    return lambda argv: cli_main(["--no-compile-cache", *argv])


def _check_against_reference(path, settings, names, n_transient, n_record):
    """Every member of the sweep.npz at `path` against the scipy reference at its values."""
    with np.load(path) as z:
        ys, ts, status = z["ys"], z["ts"], z["status"]
        values = {name: z[f"param_{name}"] for name in names}
    assert np.all(status == 0) and ys.shape == (len(status), n_record, 2)
    for i in range(len(status)):
        d = CLI_DEFAULTS | settings | {name: float(v[i]) for name, v in values.items()}
        times = section_times(d, n_transient + n_record - 1)[n_transient:]
        np.testing.assert_allclose(ts[i], times, rtol=1e-14)
        expected = sato_ref(d, (0.0, 0.0), times)
        assert np.max(np.abs(ys[i] - expected)) < 1e-7, (d, ys[i] - expected)
    return values


def _png_provenance(path):
    """The provenance JSON of a PNG written by the command line (its Description text)."""
    from PIL import Image

    with Image.open(path) as im:
        return json.loads(im.text["Description"])


def test_sweep_command_values_match_reference_for_a_list(cli, tmp_path):
    # The default model (the paper's Fig. 1 set) with --classify: a regime strip over nu.
    assert cli(["sweep", "--param", "nu=1.3,1.5,1.8", "--transient", "2", "--record", "3",
                "--rtol", "1e-10", "--atol", "1e-10", "--classify",
                "--out", str(tmp_path)]) == 0
    values = _check_against_reference(tmp_path / "sweep.npz", {}, ["nu"], 2, 3)
    np.testing.assert_array_equal(values["nu"], [1.3, 1.5, 1.8])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n"] == 3 and summary["failed"] == 0 and summary["params"] == ["nu"]
    assert sum(summary["regimes"].values()) == 3
    assert (tmp_path / "regime_map.png").stat().st_size > 5_000
    # The default checkpoint (<out>/checkpoint) is gone once the sweep has finished.
    assert not (tmp_path / "checkpoint").exists()
    prov = _png_provenance(tmp_path / "regime_map.png")
    assert prov["options"]["rtol"] == 1e-10 and prov["options"]["atol"] == 1e-10


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_sweep_command_values_match_reference_on_a_grid(cli, tmp_path):
    # Two parameters with --grid: the outer product, each member at its own values; a string
    # --set (the stiffness law) reaches the model too.
    assert cli(["sweep", "--param", "nu=1.4,1.7", "--param", "eta=2:7:2", "--grid",
                "--set", "zeta=0.05", "--set", "stiffness=rectangular", "--transient", "1",
                "--record", "3", "--rtol", "1e-10", "--atol", "1e-10", "--classify",
                "--out", str(tmp_path)]) == 0
    settings = dict(zeta=0.05, stiffness="rectangular")
    values = _check_against_reference(tmp_path / "sweep.npz", settings, ["nu", "eta"], 1, 3)
    np.testing.assert_array_equal(values["nu"], [1.4, 1.4, 1.7, 1.7])
    np.testing.assert_array_equal(values["eta"], [2.0, 7.0, 2.0, 7.0])
    assert (tmp_path / "sweep.png").stat().st_size > 10_000  # the two-parameter map
    assert (tmp_path / "regime_map.png").stat().st_size > 10_000  # the 2-D regime map
    prov = _png_provenance(tmp_path / "sweep.png")
    assert prov["model"]["zeta"] == 0.05 and prov["model"]["stiffness"] == "rectangular"
    with np.load(tmp_path / "sweep.npz") as z:
        assert json.loads(str(z["provenance"]))["model"] == prov["model"]
        assert z["regime"].shape == (4,)


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_command_line_keeps_compiled_programs_on_disk(tmp_path):
    # On by default (GEARJAX_CACHE_DIR or ~/.cache/gearjax/jax); --no-compile-cache: nothing.
    args = ["sweep", "--param", "nu=1.3,1.5", "--transient", "1", "--record", "2"]
    env = dict(GEARJAX_CACHE_DIR=str(tmp_path / "cache"))
    out = subprocess.run([sys.executable, "-m", "gearjax", *args, "--out", str(tmp_path / "a")],
                         env=dict(os.environ, PYTHONPATH=ROOT, **env), capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert any((tmp_path / "cache").iterdir())
    env = dict(GEARJAX_CACHE_DIR=str(tmp_path / "none"))
    out = subprocess.run([sys.executable, "-m", "gearjax", "--no-compile-cache", *args, "--out",
                          str(tmp_path / "b")], env=dict(os.environ, PYTHONPATH=ROOT, **env),
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert not (tmp_path / "none").exists()


def test_sweep_command_reports_bad_input():
    out = _cli("sweep", "--param", "eta=-1:1:3", "--out", "/tmp/unused_gearjax_out")
    assert out.returncode != 0
    assert "eta" in out.stderr


@pytest.mark.slow
def test_orbit_and_continue_commands(tmp_path):
    out = _cli("orbit", "--set", "zeta=0.2", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr[-3000:]
    info = json.loads((tmp_path / "orbit.json").read_text())
    assert info["converged"] and info["stable"]
    assert info["provenance"]["model"]["zeta"] == 0.2
    # Liouville: the multipliers' product is exp(-2 zeta T).
    prod = np.prod(info["abs_multipliers"])
    assert abs(prod - np.exp(-2 * 0.2 * 2 * np.pi / 1.5)) < 1e-8
    out = _cli("continue", "--set", "zeta=0.2", "--param", "zeta", "--bounds", "0.15,0.2",
               "--direction", "-1", "--step", "0.01", "--max-steps", "30",
               "--out", str(tmp_path / "c"))
    assert out.returncode == 0, out.stderr[-3000:]
    bifs = json.loads((tmp_path / "c" / "bifurcations.json").read_text())["bifurcations"]
    assert [b["kind"] for b in bifs] == ["period_doubling"]
    # 0.1674147 is where the scipy reference's FD monodromy has det(M + I) = 0 (its root, found
    # by tests/test_continuation.py::test_period_doubling_located from the reference's own
    # orbit, agrees with the package to ~1e-9): a reference value, not the package's output.
    assert abs(bifs[0]["value"] - 0.1674147) < 1e-4
    assert (tmp_path / "c" / "branch.png").exists()
    with np.load(tmp_path / "c" / "branch.npz") as z:
        assert json.loads(str(z["provenance"]))["command"] == "continue"


@pytest.mark.slow
def test_fit_command(tmp_path):
    import jax

    jax.config.update("jax_enable_x64", True)
    import gearjax as gj
    from gearjax._fit import synthetic_transmission_error

    m = gj.SatoModel(0.08, 1.5, 3.5, 1.0, 7.0)
    d = synthetic_transmission_error(m, np.zeros(2), 4 * float(m.period), n_samples=200,
                                     noise=0.01, key=jax.random.key(0))
    csv = tmp_path / "te.csv"
    csv.write_text("t,te\n" + "".join(f"{float(t)!r},{float(e)!r}\n" for t, e in zip(d.t, d.te)))
    out = _cli("fit", str(csv), "--set", "zeta=0.1", "--set", "B=3.0", "--params", "zeta,B",
               "--out", str(tmp_path / "fit"))
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads((tmp_path / "fit" / "fit.json").read_text())
    assert abs(report["params"]["zeta"] - 0.08) < 0.004
    assert abs(report["params"]["B"] - 3.5) < 0.07
    assert "loss" in out.stderr  # the progress display
    assert (tmp_path / "fit" / "fit.png").exists()
    assert report["provenance"]["command"] == "fit"
    assert report["provenance"]["data"] == str(csv)
    assert report["optimizer"].startswith("LevenbergMarquardt(")
    # --optimizer maps onto a solver object, recorded in the report.
    out = _cli("fit", str(csv), "--set", "zeta=0.1", "--set", "B=3.0", "--params", "zeta,B",
               "--optimizer", "dogleg", "--out", str(tmp_path / "fit_dogleg"))
    assert out.returncode == 0, out.stderr[-3000:]
    dogleg = json.loads((tmp_path / "fit_dogleg" / "fit.json").read_text())
    assert dogleg["optimizer"].startswith("Dogleg(")
    for name in ("zeta", "B"):
        assert abs(dogleg["params"][name] - report["params"][name]) < 0.1 * report["stderr"][name]


@pytest.mark.slow
def test_lyapunov_command(tmp_path):
    out = _cli("lyapunov", "--set", "zeta=0.2", "--transient", "300", "--periods", "300",
               "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr[-3000:]
    info = json.loads((tmp_path / "lyapunov.json").read_text())
    assert abs(info["sum"] + 0.4) < 1e-6           # trace identity: sum = -2 zeta
    assert info["regime"] == "PERIODIC" and info["period"] == 1
    assert info["exponents"][0] < 0
    assert info["provenance"]["model"]["zeta"] == 0.2


# ---------------------------------------------------------------------------------------------
# no surprises: user errors, help, defaults, Ctrl-C


@pytest.fixture
def cli_error(monkeypatch, capsys):
    """Run the command line in-process on an argv that must fail; return (code, stderr)."""
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=1")

    def run(argv):
        capsys.readouterr()
        with pytest.raises(SystemExit) as info:
            cli_main(["--no-compile-cache", *argv])
        return info.value.code, capsys.readouterr().err

    return run


SMALL = ["--transient", "1", "--record", "2"]


# The cases of issue 14 (each a traceback, a silent acceptance or an unnamed option before) and
# the other malformed values of the same options.
@pytest.mark.parametrize("argv, needles", [
    (["sweep", "--param", "nu=1.4:1.5:2", "--set", "damping=0.1", *SMALL],
     ["--set damping=0.1", "allowed: zeta, nu, B, B0, eta"]),
    (["continue", "--param", "nu", "--bounds", "0.1"], ["--bounds '0.1'", "lo,hi"]),
    (["fit", "{tmp}/nope.csv"], ["data file", "nope.csv", "No such file"]),
    (["fit", "{tmp}/binary.csv"], ["binary.csv"]),
    (["orbit", "--guess", "abc"], ["--guess 'abc'", "x,v"]),
    (["sweep", "--param", "nu=1.4:1.5:2", "--param", "nu=1.2:1.3:2", *SMALL],
     ["--param 'nu=1.2:1.3:2'", "twice"]),
    (["sweep", "--param", "nu=1.4:1.5:2", "--grid", *SMALL], ["--grid", "exactly two --param"]),
    (["sweep", "--param", "nu=1.4:1.5:2", "--set", "zeta=-1", *SMALL],
     ["--set", "zeta = -1.0 is out of range", "zeta >= 0"]),
    (["orbit", "--set", "zeta=-1"], ["zeta = -1.0 is out of range"]),
    (["orbit", "--solver", "rk4"], ["--solver 'rk4'", "allowed: kvaerno5, tsit5"]),
    (["orbit", "--rtol", "abc"], ["--rtol 'abc'", "0 < value < 1"]),
    (["sweep", "--param", "nu=1,2", "--rtol", "-1"], ["--rtol '-1'", "0 < value < 1"]),
    (["lyapunov", "--atol", "2"], ["--atol '2'", "0 < value < 1"]),
    (["sweep", "--param", "nu=1,2", "--model", "gear"], ["--model 'gear'", "sato, muller"]),
    (["sweep", "--param", "nu=1,2", "--chunk-size", "0"], ["--chunk-size '0'", ">= 1"]),
    (["sweep", "--param", "nu=1,2", "--set", "zeta=0.1", "--set", "zeta=0.2"],
     ["--set 'zeta=0.2'", "twice"]),
    (["sweep", "--param", "nu=1,2", "--param", "B=1,2,3"], ["--param", "nu (2 values)"]),
    (["sweep", "--param", "nu=1,2", "--checkpoint", "{tmp}/ck", "--no-checkpoint"],
     ["--no-checkpoint", "--checkpoint"]),
    (["fit", "{tmp}/binary.csv", "--params", ","], ["--params ','"]),
    (["fit", "{tmp}/binary.csv", "--optimizer", "adam"],
     ["--optimizer", "'adam'", "levenberg-marquardt", "gauss-newton"]),
    (["paper", "--record", "0"], ["--record '0'", ">= 1"]),
    (["sweep", "--param", "nu=1,2", "--record", "1", "--classify"], ["--record 1", "--classify"]),
    (["continue", "--param", "nu", "--bounds", "1,2", "--step", "-0.1"], ["--step '-0.1'"]),
])
def test_user_errors_are_one_line_and_exit_2(cli_error, tmp_path, argv, needles):
    (tmp_path / "binary.csv").write_bytes(bytes(range(256)) * 4)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if "--out" not in argv and argv[0] != "orbit" and argv[0] != "lyapunov":
        argv += ["--out", str(tmp_path / "out")]
    code, err = cli_error(argv)
    assert code == 2, (code, err)
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"gearjax {argv[0]}: error: "), err
    for needle in needles:
        assert needle in lines[0], (needle, err)
    assert not (tmp_path / "out").exists()


_INTEGRATING = ("paper", "sweep", "orbit", "continue", "fit", "lyapunov")


def _subparsers():
    from gearjax._cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.dest == "command"]
    return parser, sub.choices


def test_every_option_has_help_with_its_default():
    parser, commands = _subparsers()
    assert set(commands) == set(_INTEGRATING)
    for name, p in [("gearjax", parser), *commands.items()]:
        formatter = p._get_formatter()
        for action in p._actions:
            if action.dest in ("help", "command") or not action.option_strings:
                continue
            text = formatter._get_help_string(action)
            assert action.help and "default" in text, (name, action.option_strings, text)
    for name in _INTEGRATING:
        options = {o for a in commands[name]._actions for o in a.option_strings}
        assert {"--solver", "--rtol", "--atol"} <= options, name
        model = [a for a in commands[name]._actions if "--model" in a.option_strings]
        assert name == "paper" or tuple(model[0].choices) == ("sato", "muller", "bearing")
    assert "--chunk-size" in {o for a in commands["sweep"]._actions for o in a.option_strings}
    # The help states the default model with its numbers.
    help_text = " ".join(commands["sweep"].format_help().split())
    assert "Fig. 1 set (zeta=0.08, nu=1.5, B=3.5, B0=1, eta=7" in help_text
    assert "stiffness=trapezoidal" in help_text
    assert "bearing (gearjax.GearBearingModel, 6 states): the paper's Fig. 1 mesh" in help_text
    assert "kappa_p=5" in help_text and "bearing: zeta, nu, B, B0, eta" in help_text


@pytest.mark.parametrize("command", _INTEGRATING)
def test_defaults_are_those_of_the_python_api(command):
    import gearjax as gj
    from gearjax._cli import _build_model, _integration, build_parser

    required = dict(sweep=["--param", "nu=1,2"], continue_=["--param", "nu", "--bounds", "1,2"],
                    fit=["te.csv"])
    extra = required.get(command, required.get(command + "_", []))
    args = build_parser().parse_args([command, *extra])
    opts, api = _integration(args), gj.IntegrationOptions()
    assert type(opts.solver) is type(api.solver)
    assert (opts.rtol, opts.atol) == (api.rtol, api.atol)
    # --atol and --rtol reach the options, each on its own.
    args = build_parser().parse_args([command, *extra, "--atol", "1e-7"])
    assert (_integration(args).rtol, _integration(args).atol) == (api.rtol, 1e-7)
    args = build_parser().parse_args([command, *extra, "--rtol", "1e-8", "--solver", "dopri8"])
    opts = _integration(args)
    assert (opts.rtol, opts.atol) == (1e-8, api.atol)
    assert type(opts.solver).__name__ == "Dopri8"
    if command != "paper":
        # The paper's Fig. 1 set (README), written out; and Fig. 8 for the Müller model.
        sato = _build_model("sato", {})
        expected = dict(CLI_DEFAULTS, theta=0.0, contact_ratio=1.5)
        assert {k: getattr(sato, k) for k in expected} == expected
        assert isinstance(sato, gj.SatoModel) and sato.smoothing is None
        muller = _build_model("muller", {})
        expected = dict(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0, a=20.0, b=2.0)
        assert {k: float(getattr(muller, k)) for k in expected} == expected
        assert isinstance(muller, gj.MullerModel) and not np.any(muller.pitch_errors)


def test_ctrl_c_keeps_finished_chunks_and_prints_the_resume_command(cli_error, monkeypatch,
                                                                    tmp_path, capsys):
    import shlex

    import gearjax._sweep as sweep_module

    real, calls = sweep_module._lanes_chunk, []

    def interrupted_after_one_chunk(*a, **k):
        calls.append(1)
        if len(calls) == 2 and interrupt:
            raise KeyboardInterrupt
        return real(*a, **k)

    interrupt = True

    monkeypatch.setattr(sweep_module, "_lanes_chunk", interrupted_after_one_chunk)
    out = tmp_path / "out"
    argv = ["sweep", "--param", "nu=1.3:1.6:4", *SMALL, "--chunk-size", "2", "--out", str(out)]
    code, err = cli_error(argv)
    assert code == 130, err
    assert "Traceback" not in err
    # The progress bar (tqdm, on stderr), then one line on a line of its own.
    assert err.endswith("\n") and "\n" in err.rstrip("\n")
    line = err.rstrip("\n").rsplit("\n", 1)[1]
    assert line.startswith("gearjax sweep: error: interrupted; ")
    assert "interrupted; 1 finished chunk(s) kept in " + str(out / "checkpoint") in line
    assert sorted(f for f in os.listdir(out / "checkpoint") if f.startswith("chunk_")) == [
        "chunk_000000.npz"]
    command = shlex.split(line.split("resume with: ")[1])
    assert command[:3] == [sys.executable, "-m", "gearjax"]
    assert command[3:] == ["--no-compile-cache", *argv]
    # The printed command resumes: one chunk left to compute, the same numbers as a run
    # without interruption.
    calls.clear()
    interrupt = False
    assert cli_main(command[3:]) == 0
    assert len(calls) == 1
    assert not (out / "checkpoint").exists()
    assert cli_main(["--no-compile-cache", *argv[:-1], str(tmp_path / "fresh"),
                     "--no-checkpoint"]) == 0
    with np.load(out / "sweep.npz") as a, np.load(tmp_path / "fresh" / "sweep.npz") as b:
        np.testing.assert_array_equal(a["ys"], b["ys"])
        np.testing.assert_allclose(a["param_nu"], [1.3, 1.4, 1.5, 1.6], rtol=1e-15)


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_lyapunov_command_is_the_public_calls(cli, tmp_path, capsys):
    # The command's numbers are those of gearjax.lyapunov_spectrum and gearjax.classify with the
    # same options (here --atol apart from --rtol), and its file carries the provenance.
    import gearjax as gj

    assert cli(["lyapunov", "--set", "zeta=0.2", "--transient", "20", "--periods", "20",
                "--record", "8", "--rtol", "1e-10", "--atol", "1e-11",
                "--out", str(tmp_path)]) == 0
    info = json.loads((tmp_path / "lyapunov.json").read_text())
    model = gj.SatoModel(zeta=0.2, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    opts = gj.IntegrationOptions(rtol=1e-10, atol=1e-11)
    ref = gj.lyapunov_spectrum(model, np.zeros(2), 20, 20, options=opts)
    assert info["exponents"] == np.asarray(ref.exponents).tolist()
    assert info["spread"] == np.asarray(ref.spread).tolist()
    assert abs(info["sum"] + 0.4) < 1e-6  # trace identity: sum = -2 zeta
    sec = gj.poincare(model, np.zeros(2), 20, 8, options=opts)
    cls = gj.classify(np.asarray(sec.ys)[None], np.asarray(ref.exponents)[None],
                      np.asarray(ref.spread)[None], max_period=4)
    assert info["regime"] == gj.Regime(int(cls.code[0])).name
    assert info["period"] == int(cls.period[0])
    prov = info["provenance"]
    assert prov["model"]["zeta"] == 0.2 and prov["model"]["eta"] == 7.0
    assert (prov["options"]["rtol"], prov["options"]["atol"]) == (1e-10, 1e-11)
    assert prov["argv"][1] == "lyapunov" and prov["command"] == "lyapunov"
    # Printed too, without the provenance.
    printed = json.loads(capsys.readouterr().out)
    assert printed == {k: v for k, v in info.items() if k != "provenance"}


# ---------------------------------------------------------------------------------------------
# --model bearing: the gear pair on flexible bearings (gearjax.GearBearingModel, 6 states)


# Slow: ~23 s; test_bearing keeps the bearing model's Lyapunov sum in the default run
@pytest.mark.slow
def test_lyapunov_command_on_the_bearing_model(cli, tmp_path):
    assert cli(["lyapunov", "--model", "bearing", "--set", "kappa_p=20", "--set", "eta_g=0.1",
                "--set", "zeta_g=0.2", "--transient", "5", "--periods", "10", "--record", "4",
                "--rtol", "1e-11", "--atol", "1e-11", "--out", str(tmp_path)]) == 0
    info = json.loads((tmp_path / "lyapunov.json").read_text())
    assert len(info["exponents"]) == 6
    # The Fig. 1 mesh (zeta = 0.08) on the default bearings (mu = 1, zeta_p = 0.05) with
    # zeta_g = 0.2: trace -2 zeta - 2 (zeta_p + zeta)/mu_p - 2 (zeta_g + zeta)/mu_g.
    trace = -2 * 0.08 - 2 * (0.05 + 0.08) - 2 * (0.2 + 0.08)
    assert abs(info["damping_trace"] - trace) < 1e-14
    assert abs(info["sum"] - trace) < 1e-6
    model = info["provenance"]["model"]
    assert model["kappa_p"] == 20.0 and model["eta_g"] == 0.1 and model["eta"] == 7.0
    assert model["kappa_g"] == 5.0 and model["nu"] == 1.5


def test_bearing_model_errors_name_the_parameter(cli_error):
    code, err = cli_error(["orbit", "--model", "bearing", "--set", "kappa_g=-1"])
    assert code == 2 and "kappa_g = -1.0 is out of range" in err and "kappa_g > 0" in err
    code, err = cli_error(["orbit", "--model", "bearing", "--guess", "1,0"])
    assert code == 2 and "--guess '1,0'" in err and "6 numbers" in err
    code, err = cli_error(["orbit", "--model", "bearing", "--set", "kappa=3"])
    assert code == 2 and "kappa_p" in err and "eta_g" in err


@pytest.mark.slow  # the lane engine's compilation for 6 states, ~1 min
def test_sweep_command_on_the_bearing_model_against_the_reference(cli, tmp_path):
    from reference_bearing import bearing_reference

    assert cli(["sweep", "--model", "bearing", "--param", "nu=0.8,1.1", "--set", "eta_p=0.3",
                "--set", "eta_g=0.2", "--set", "eta=2", "--transient", "1", "--record", "3",
                "--rtol", "1e-12", "--atol", "1e-12", "--out", str(tmp_path)]) == 0
    with np.load(tmp_path / "sweep.npz") as z:
        ys, status, nus = z["ys"], z["status"], z["param_nu"]
    assert np.all(status == 0) and ys.shape == (2, 3, 6)
    for i, nu in enumerate(nus):
        p = dict(CLI_DEFAULTS, eta=2.0, nu=float(nu), mu_p=1.0, mu_g=1.0, kappa_p=5.0,
                 kappa_g=5.0, zeta_p=0.05, zeta_g=0.05, eta_p=0.3, eta_g=0.2)
        ref = bearing_reference(p, np.zeros(6), 3 * 2 * np.pi / nu)  # sections 0, T, 2T, 3T
        assert np.max(np.abs(ys[i] - ref.section_states[1:])) < 1e-7
