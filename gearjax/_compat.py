"""Narrow compatibility shims for the pinned dependency versions.

`lineax` 0.1.1 (the version diffrax 0.7.2 installs) compares a linear operator's output
structure with the right-hand side *including sharding* (`lineax._misc.structure_equal`).
Inside `jax.shard_map` the operator structure, computed by `eval_shape`, carries the manual
mesh's sharding while the traced right-hand side does not, so every implicit diffrax solver
(Kvaerno, KenCarp: a Newton step with an LU solve) raises "pytree does not match out_structure"
under `shard_map` and `pmap`. Explicit solvers are unaffected. Measured on jax 0.10.2.

`equinox` 0.13.8 makes the same comparison when a closure-converted function is called
(`equinox._ad._check_closure_convert_input`): forward-mode derivatives of the event root find
(optimistix's implicit JVP, used by `sweep(..., lyapunov=True)`) raise "Closure-converted
function called with different dynamic arguments" under `shard_map` for the same reason.

`shard_map_compatible()` relaxes these comparisons to shapes and dtypes, only while a sweep
traces its sharded function; nothing else in lineax or equinox changes.
"""

import contextlib

import equinox as eqx
import jax
import jax.tree_util as jtu


def _structure_equal_ignoring_sharding(x, y) -> bool:
    def strip(tree):
        return jtu.tree_map(
            lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype)
            if isinstance(s, jax.ShapeDtypeStruct) else s,
            tree,
        )

    x = strip(jax.eval_shape(lambda: x))
    y = strip(jax.eval_shape(lambda: y))
    return eqx.tree_equal(x, y) is True


def _strip_weak_dtype_and_sharding(tree):
    return jtu.tree_map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), tree)


@contextlib.contextmanager
def shard_map_compatible():
    """Within this context, lineax's and equinox's structure checks ignore sharding (see the
    module doc)."""
    patches = []  # (module, attribute name, replacement)
    try:
        import lineax._misc as lx_misc
        import lineax._solver.misc as lx_solver_misc
    except ImportError:  # a lineax layout we do not know: nothing to patch
        pass
    else:
        patches += [(m, "structure_equal", _structure_equal_ignoring_sharding)
                    for m in (lx_misc, lx_solver_misc) if hasattr(m, "structure_equal")]
    try:
        import equinox._ad as eqx_ad
    except ImportError:
        pass
    else:
        if hasattr(eqx_ad, "_strip_weak_dtype"):
            patches.append((eqx_ad, "_strip_weak_dtype", _strip_weak_dtype_and_sharding))
    saved = [getattr(m, name) for m, name, _ in patches]
    try:
        for m, name, f in patches:
            setattr(m, name, f)
        yield
    finally:
        for (m, name, _), f in zip(patches, saved):
            setattr(m, name, f)
