r"""A vectorisable float64 cosine and sine, and a way to use them inside a model's functions.

XLA on CPU does not vectorise float64 `cos`/`sin` (a libm call per element, 13-19 ns measured in
`../shared/PERF-NOTES.md`) and duplicates the call into several fusions. These versions are plain
arithmetic (Cody-Waite range reduction by $\pi/2$ in three parts, then the fdlibm kernel
polynomials on $[-\pi/4, \pi/4]$), so XLA vectorises them across lanes. Accurate to a few ulp
for $|x| \lesssim 10^5$ (the reduction is exact for $|x| < 2^{19}\pi/2$; tested against numpy).

`with_fast_trig(fn)` re-evaluates `fn`'s jaxpr with every `cos`/`sin` primitive replaced, so the
engine can integrate an unmodified model (whose `forcing` calls `jnp.cos`) at the polynomial's
speed. Other primitives are bound unchanged, so autodiff and vmap see ordinary JAX operations.
"""

import jax
import jax.extend as jex
import jax.numpy as jnp
import numpy as np
from jax import lax

# pi/2 split into three parts of 33 significant bits (fdlibm's pio2_1, pio2_2, pio2_3): k * part
# is exact for |k| < 2^20.
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_3 = 2.02226624871116645580e-21
_TWO_OVER_PI = 6.36619772367581382433e-01

# fdlibm __kernel_sin / __kernel_cos coefficients on |r| <= pi/4.
_S = (-1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04,
      2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C = (4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05,
      -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11)


def _reduce(x):
    k = jnp.round(x * _TWO_OVER_PI)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    # k mod 4 without `rem` (a libm call on CPU): exact for these integer-valued floats.
    quadrant = k - 4.0 * jnp.floor(k * 0.25)
    return r, quadrant


def _kernels(r):
    z = r * r
    s = _S[5]
    for c in _S[4::-1]:
        s = c + z * s
    sin_r = r + (r * z) * s
    c_ = _C[5]
    for c in _C[4::-1]:
        c_ = c + z * c_
    hz = 0.5 * z
    w = 1.0 - hz
    # fdlibm's compensated form of 1 - z/2 + z^2 * poly.
    cos_r = w + (((1.0 - w) - hz) + z * z * c_)
    return sin_r, cos_r


def fast_cos(x):
    """$\\cos x$ in float64 by range reduction and polynomials (vectorisable)."""
    x = jnp.asarray(x)
    if x.dtype != jnp.float64:
        return jnp.cos(x)
    r, q = _reduce(x)
    s, c = _kernels(r)
    return jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))


def fast_sin(x):
    """$\\sin x$ in float64 by range reduction and polynomials (vectorisable)."""
    x = jnp.asarray(x)
    if x.dtype != jnp.float64:
        return jnp.sin(x)
    r, q = _reduce(x)
    s, c = _kernels(r)
    return jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))


_SUBSTITUTE = {lax.cos_p: fast_cos, lax.sin_p: fast_sin}


def _eval_jaxpr(jaxpr, consts, *args):
    """`jax.core.eval_jaxpr` with `cos`/`sin` replaced, recursing into `jit` sub-jaxprs."""
    env = {}

    def read(v):
        return v.val if isinstance(v, jex.core.Literal) else env[v]

    for v, val in zip(jaxpr.constvars, consts):
        env[v] = val
    for v, val in zip(jaxpr.invars, args):
        env[v] = val
    for eqn in jaxpr.eqns:
        invals = [read(v) for v in eqn.invars]
        prim = eqn.primitive
        if prim in _SUBSTITUTE and invals[0].dtype == np.float64:
            outvals = [_SUBSTITUTE[prim](invals[0])]
        elif prim.name in ("jit", "pjit", "closed_call") and "jaxpr" in eqn.params:
            sub = eqn.params["jaxpr"]
            outvals = _eval_jaxpr(sub.jaxpr, sub.consts, *invals)
        else:
            with eqn.ctx.manager:
                out = prim.bind(*invals, **prim.get_bind_params(eqn.params))
            outvals = out if prim.multiple_results else [out]
        for v, val in zip(eqn.outvars, outvals):
            env[v] = val
    return [read(v) for v in jaxpr.outvars]


def with_fast_trig(fn):
    """`fn` with every float64 `cos`/`sin` in its trace replaced by `fast_cos`/`fast_sin`.

    All inputs of `fn` must be passed as arguments (pytrees of arrays), not closed over, so that
    its jaxpr has no captured tracers.
    """

    def wrapped(*args):
        flat, treedef = jax.tree_util.tree_flatten(args)

        def flat_fn(*leaves):
            return fn(*jax.tree_util.tree_unflatten(treedef, leaves))

        closed, out_shape = jax.make_jaxpr(flat_fn, return_shape=True)(*flat)
        out = _eval_jaxpr(closed.jaxpr, closed.consts, *flat)
        return jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(out_shape), out)

    return wrapped
