"""One JAX CPU device per core, set when gearjax is imported.

On CPU, XLA gives a process a single device unless told otherwise, and `gearjax.sweep` shards its
members over the devices it sees, so a plain `import gearjax` asks JAX for `os.cpu_count()` CPU
devices (`gearjax/__init__.py` calls `use_all_cores` before anything else). This only works while
JAX's backends are not yet initialised, i.e. before the first JAX computation or `jax.devices()`;
config updates such as `jax.config.update("jax_enable_x64", True)` do not initialise them.

A choice the user already made is kept: `--xla_force_host_platform_device_count` in `XLA_FLAGS`,
or a set `jax_num_cpu_devices` (`jax.config.update` or the `JAX_NUM_CPU_DEVICES` environment
variable). The environment variable `GEARJAX_CPU_DEVICES` (an integer >= 1) replaces the number
of cores; `GEARJAX_CPU_DEVICES=1` keeps JAX's default single CPU device.
"""

import os
import warnings

_ENV = "GEARJAX_CPU_DEVICES"
_XLA_FLAG = "xla_force_host_platform_device_count"
_CONFIG = "jax_num_cpu_devices"
_ours = None  # the `jax_num_cpu_devices` value this module set last (a later call may change it)


def _check_count(name, value):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} = {value!r} is not a valid number of CPU devices; allowed: an "
                         "integer >= 1 (1 = JAX's default single CPU device)")
    return value


def _env_count():
    text = os.environ.get(_ENV)
    if text is None:
        return None
    try:
        value = int(text.strip())
    except ValueError:
        value = None
    if value is None or value < 1:
        raise ValueError(f"environment variable {_ENV} = {text!r} is not a valid number of CPU "
                         "devices; allowed: an integer >= 1 (1 = JAX's default single CPU "
                         "device), or leave it unset for one device per core")
    return value


def _backends_initialised():
    """True/False, or None where the installed jax lacks the (private) query."""
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except Exception:  # a private API: its absence must not break `import gearjax`
        return None


def _cpu_device_count():
    """The CPU devices of initialised backends, or None where they do not matter: the default
    backend is not the CPU (a GPU runs the sweeps), or there is no CPU backend."""
    import jax

    try:
        if jax.default_backend() != "cpu":
            return None
        return len(jax.local_devices(backend="cpu"))
    except Exception:  # no CPU backend (e.g. JAX_PLATFORMS=cuda): nothing to compare
        return None


def _warn_too_late(have, want):
    warnings.warn(
        f"JAX's backends were initialised with {have} CPU device(s) before gearjax could ask for "
        f"{want} (one per core), so sharded sweeps on CPU use {have}. Fix: import gearjax before "
        "running any JAX computation (or calling jax.devices()), or set "
        f"XLA_FLAGS=--{_XLA_FLAG}={want} before starting Python; setting {_ENV}=1 before "
        "starting Python keeps one device and silences this warning.",
        UserWarning,
        stacklevel=3,
    )


def use_all_cores(n: int | None = None) -> int | None:
    """Ask JAX for one CPU device per core (or `n` of them), unless the user already chose.

    Does nothing when `XLA_FLAGS` holds `--xla_force_host_platform_device_count` or
    `jax_num_cpu_devices` is set (other than by an earlier call of this function). Otherwise the
    count is `n`, else the environment variable `GEARJAX_CPU_DEVICES`, else `os.cpu_count()`; it
    is set through JAX's `jax_num_cpu_devices` option where the installed jax has it, else by
    appending the flag to `XLA_FLAGS`. If JAX's backends are already initialised with fewer CPU
    devices than that, nothing can change any more: one `UserWarning` names the fix (only where
    the CPU is JAX's default backend; on a machine with a GPU the CPU count changes nothing for
    the GPU devices and is set all the same).

    **Arguments:**

    - `n`: the number of CPU devices (an integer >= 1), or `None` for `GEARJAX_CPU_DEVICES` or
        the number of cores.

    **Returns:**

    The number of CPU devices JAX will create, or `None` where this call left the count as it
    was (the user's own setting, or backends already initialised).

    **Raises:**

    `ValueError` for an `n` or a `GEARJAX_CPU_DEVICES` that is not an integer >= 1.
    """
    global _ours
    if n is not None:
        _check_count("n", n)
    env = _env_count()  # checked even where a JAX setting wins: a bad value is an error anyway
    if _XLA_FLAG in os.environ.get("XLA_FLAGS", ""):
        return None
    import jax

    has_config = hasattr(jax.config, _CONFIG)
    if has_config and getattr(jax.config, _CONFIG) not in (-1, _ours):
        return None
    want = n if n is not None else env if env is not None else (os.cpu_count() or 1)
    initialised = _backends_initialised()
    if initialised:
        have = _cpu_device_count()
        if have is not None and have < want:
            _warn_too_late(have, want)
        return None
    if not has_config:
        flags = os.environ.get("XLA_FLAGS", "")
        os.environ["XLA_FLAGS"] = f"{flags} --{_XLA_FLAG}={want}".strip()
        return want
    try:
        jax.config.update(_CONFIG, want)
    except RuntimeError:  # jax's own check: backends initialised (the query above was missing)
        have = _cpu_device_count()
        if have is not None and have < want:
            _warn_too_late(have, want)
        return None
    _ours = want
    return want


def enable_compilation_cache(directory=None) -> str:
    """Turn on JAX's persistent compilation cache, so that a second process (a notebook
    restarted, the next command-line run) loads the compiled engines instead of compiling them.

    **Arguments:**

    - `directory`: where the compiled programs are kept; default the environment variable
      `GEARJAX_CACHE_DIR`, else `~/.cache/gearjax/jax`.

    **Returns:** the directory used. Programs that compiled in under 0.5 s are not cached.
    The command line (`python -m gearjax ...`) turns the cache on unless given
    `--no-compile-cache`.
    """
    import jax

    if directory is None:
        directory = os.environ.get("GEARJAX_CACHE_DIR") or os.path.join(
            os.path.expanduser("~"), ".cache", "gearjax", "jax")
    if not isinstance(directory, (str, os.PathLike)) or not str(directory):
        raise ValueError(f"directory = {directory!r} is not a path; allowed: a directory name "
                         "(str or os.PathLike) or None")
    directory = os.fspath(directory)
    os.makedirs(directory, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", directory)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return directory
