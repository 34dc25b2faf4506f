"""`import gearjax` asks JAX for one CPU device per core (`gearjax/_devices.py`), keeps a count
the user chose, and warns when JAX's backends were initialised too early to change it.

Each case runs in a fresh Python (the device count is fixed once JAX's backends start)."""

import os
import subprocess
import sys
import textwrap

import jax
import pytest

from gearjax._devices import use_all_cores

_SETTINGS = ("XLA_FLAGS", "GEARJAX_CPU_DEVICES", "JAX_NUM_CPU_DEVICES")
_CORES = os.cpu_count() or 1
_needs_cores = pytest.mark.skipif(_CORES < 2, reason="one core: one CPU device either way")
_WARN = "import gearjax before running any JAX computation"


def _python(code, **env):
    """Run `code` in a fresh interpreter, with none of the device settings but `env`."""
    clean = {k: v for k, v in os.environ.items() if k not in _SETTINGS}
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=clean | env,
                         capture_output=True, text=True, timeout=120)
    return out


def _count(code, **env):
    out = _python(code + "\nprint('COUNT', len(jax.devices('cpu')))", **env)
    assert out.returncode == 0, out.stderr[-3000:]
    return int(out.stdout.split("COUNT")[1])


@_needs_cores
def test_plain_import_uses_every_core():
    assert _count("import gearjax\nimport jax") == _CORES


def test_env_variable_one_keeps_jax_default():
    assert _count("import gearjax\nimport jax", GEARJAX_CPU_DEVICES="1") == 1


@pytest.mark.parametrize("how", ["XLA_FLAGS", "jax.config"])
def test_a_count_the_user_chose_is_kept(how):
    if how == "XLA_FLAGS":
        env = dict(XLA_FLAGS="--xla_force_host_platform_device_count=3")
        code = "import gearjax\nimport jax"
    else:
        env = {}
        code = "import jax\njax.config.update('jax_num_cpu_devices', 3)\nimport gearjax"
    # GEARJAX_CPU_DEVICES only replaces the number of cores; JAX's own settings win.
    assert _count(code, GEARJAX_CPU_DEVICES="2", **env) == 3


def test_cli_setup_takes_its_devices_argument():
    # `python -m gearjax` imports gearjax (one device per core), then `_setup_jax(devices)` may
    # still change the count: the backends have not started.
    code = ("from gearjax._cli import _setup_jax\n"
            "jax = _setup_jax(3)\n"
            "assert jax.config.jax_enable_x64")
    assert _count(code) == 3


@_needs_cores
def test_initialised_backends_warn_once_naming_the_fix():
    out = _python("""
        import warnings
        import jax
        jax.devices()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            import gearjax
        for w in caught:
            print("WARNING", w.category.__name__, str(w.message).replace("\\n", " "))
        print("COUNT", len(jax.devices("cpu")))
    """, JAX_PLATFORMS="cpu")  # (with a GPU as the default backend there is nothing to warn of)
    assert out.returncode == 0, out.stderr[-3000:]
    warned = [line for line in out.stdout.splitlines() if line.startswith("WARNING")]
    assert len(warned) == 1, out.stdout
    assert warned[0].startswith("WARNING UserWarning "), warned
    assert _WARN in warned[0], warned
    assert f"XLA_FLAGS=--xla_force_host_platform_device_count={_CORES}" in warned[0], warned
    assert "GEARJAX_CPU_DEVICES=1" in warned[0], warned
    assert int(out.stdout.split("COUNT")[1]) == 1  # too late to change: JAX's default stays


@_needs_cores
def test_config_updates_before_import_do_not_warn():
    # As tests/conftest.py does: config updates do not initialise the backends.
    code = """
        import jax
        jax.config.update("jax_enable_x64", True)
        jax.config.update("jax_numpy_dtype_promotion", "strict")
        import warnings
        warnings.simplefilter("error")
        import gearjax
    """
    assert _count(textwrap.dedent(code)) == _CORES


@pytest.mark.parametrize("value", ["0", "abc"])
def test_bad_env_variable_raises_naming_it(value):
    out = _python("import gearjax", GEARJAX_CPU_DEVICES=value)
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("ValueError: "), out.stderr[-3000:]
    assert f"GEARJAX_CPU_DEVICES = {value!r}" in last and "integer >= 1" in last, last


@pytest.mark.parametrize("n", [0, -2, 1.5, True, "4"])
def test_bad_count_argument_raises(n):
    with pytest.raises(ValueError, match=r"n = .* allowed: an integer >= 1"):
        use_all_cores(n)


def test_this_session_and_a_late_call():
    # The test session imported gearjax (after conftest's config updates) before any
    # computation, so unless the user set a count it has one CPU device per core; a later
    # call finds the backends initialised, with enough devices: no warning, nothing changed.
    if not any(k in os.environ for k in _SETTINGS):
        assert len(jax.devices("cpu")) == _CORES
    jax.devices()
    assert use_all_cores() is None


def test_enable_compilation_cache_sets_the_directory(tmp_path):
    import jax

    import gearjax as gj

    old = jax.config.jax_compilation_cache_dir
    try:
        assert gj.enable_compilation_cache(tmp_path / "c") == str(tmp_path / "c")
        assert jax.config.jax_compilation_cache_dir == str(tmp_path / "c")
        assert (tmp_path / "c").is_dir()
        with pytest.raises(ValueError, match="directory = 3 is not a path"):
            gj.enable_compilation_cache(3)
    finally:
        jax.config.update("jax_compilation_cache_dir", old)
