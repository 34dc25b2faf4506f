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
# The command line's model defaults (gearjax/_cli.py: the paper's common values, zeta = 0.02,
# eta = 7, the trapezoidal law), written out as literals.
CLI_DEFAULTS = dict(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal")


def _cli(*args, timeout=600):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, "-m", "gearjax", *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_paper_command_writes_every_figure(tmp_path):
    out = _cli("paper", "--out", str(tmp_path), "--transient", "3", "--record", "6")
    assert out.returncode == 0, out.stderr[-3000:]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary) == {"fig1", "fig2", "fig3", "fig4", "sato6c", "constant_load",
                            "fig5", "fig6", "fig7", "fig8", "random_pitch"}
    for name in summary:
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
        with np.load(tmp_path / f"{name}.npz") as z:
            # random_pitch: round(6 / 4) points every z = 17 periods.
            n = 2 if name == "random_pitch" else 6
            assert z["poincare"].shape == (n, 2) and np.all(np.isfinite(z["poincare"]))
            assert z["load"].shape == z["t"].shape
    # Figs. 2 and 8: the paper reports back-flank contact (negative dynamic load).
    assert summary["fig2"]["min_load"] < 0 and summary["fig8"]["min_load"] < 0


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


def test_sweep_command_values_match_reference_for_a_list(cli, tmp_path):
    assert cli(["sweep", "--param", "nu=1.3,1.5,1.8", "--set", "zeta=0.08", "--transient", "2",
                "--record", "3", "--rtol", "1e-10", "--atol", "1e-10",
                "--out", str(tmp_path)]) == 0
    values = _check_against_reference(tmp_path / "sweep.npz", dict(zeta=0.08), ["nu"], 2, 3)
    np.testing.assert_array_equal(values["nu"], [1.3, 1.5, 1.8])
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["n"] == 3 and summary["failed"] == 0 and summary["params"] == ["nu"]


def test_sweep_command_values_match_reference_on_a_grid(cli, tmp_path):
    # Two parameters with --grid: the outer product, each member at its own values; a string
    # --set (the stiffness law) reaches the model too.
    assert cli(["sweep", "--param", "nu=1.4,1.7", "--param", "eta=2:7:2", "--grid",
                "--set", "zeta=0.05", "--set", "stiffness=rectangular", "--transient", "1",
                "--record", "3", "--rtol", "1e-10", "--atol", "1e-10",
                "--out", str(tmp_path)]) == 0
    settings = dict(zeta=0.05, stiffness="rectangular")
    values = _check_against_reference(tmp_path / "sweep.npz", settings, ["nu", "eta"], 1, 3)
    np.testing.assert_array_equal(values["nu"], [1.4, 1.4, 1.7, 1.7])
    np.testing.assert_array_equal(values["eta"], [2.0, 7.0, 2.0, 7.0])
    assert (tmp_path / "sweep.png").stat().st_size > 10_000  # the two-parameter map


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


@pytest.mark.slow
def test_lyapunov_command(tmp_path):
    out = _cli("lyapunov", "--set", "zeta=0.2", "--transient", "300", "--periods", "300",
               "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr[-3000:]
    info = json.loads((tmp_path / "lyapunov.json").read_text())
    assert abs(info["sum"] + 0.4) < 1e-6           # trace identity: sum = -2 zeta
    assert info["regime"] == "PERIODIC" and info["period"] == 1
    assert info["exponents"][0] < 0
