import jax

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module.

    A pytest-xdist worker lives for the whole run and JAX keeps every program it compiled;
    over the slow suite (35 min, hundreds of distinct flows) a worker grew past 3 GB here, and
    two workers crashed near the end of a CI run on a 24 GiB machine. Modules rarely share
    programs (their shapes and settings differ), so releasing them costs little compilation.
    """
    yield
    jax.clear_caches()
