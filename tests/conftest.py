import os

import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")


import pytest  # noqa: E402

_RELEASE_ABOVE_BYTES = 2.5 * 2**30


def _resident_bytes() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after a test module once the worker holds over 2.5 GB.

    A pytest-xdist worker lives for the whole run and JAX keeps every program it compiled;
    over the slow suite (35 min, hundreds of distinct flows) a worker grew past 3.8 GB here,
    and two workers crashed near the end of a CI run on a 24 GiB machine. Below the threshold
    nothing is dropped, so modules that share programs still share them in the default run.
    """
    yield
    if _resident_bytes() > _RELEASE_ABOVE_BYTES:
        jax.clear_caches()
