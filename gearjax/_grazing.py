r"""Grazing of periodic orbits: where an orbit touches a contact boundary tangentially.

A contact switch of the gear models happens where a *switching function* $h(t, y)$ changes
sign (`AbstractPiecewiseModel.switching_functions`, any number of them, named by
`switching_names`: for the single mesh $h_s = x$ for tooth separation and $h_b = x + \eta$ for
back-flank contact). A periodic orbit grazes the boundary $h = 0$
where the minimum of $h$ over its period passes through zero: the orbit touches the boundary
at one instant $t^*$ with zero normal speed,

$$h(t^*, y(t^*)) = 0, \qquad \dot h(t^*) = \partial_t h + \nabla_y h \cdot f(t^*, y(t^*)) = 0,$$

the onset of tooth separation (rattle) or of back-flank contact. Smooth bifurcation tools
cannot see it (the multipliers do not pass through the unit circle there), but the dynamics
change: on one side the orbit stays in one contact state, on the other it switches twice per
period.

Two evaluations live here, both on the shooting states $Y$ of an orbit (`_shooting.py`):

- `orbit_minimum`: the minimum over the period of $h$ and the time where it is attained, by
  sampling the orbit (`samples` points per shooting segment) and refining the smallest sample
  by a safeguarded Newton iteration on $\dot h(t) = 0$ along the exact flow (the flow is
  differentiated in its end time). The *grazing test* of a branch point is this minimum: it
  changes sign where the branch grazes.
- `grazing_residual`: the defining equations above with the phase $s^* = t^*/(pT)$ as an unknown,
  appended to the shooting residual. Its Jacobian comes from forward-mode AD through the flow
  (end time included). With one free parameter the system is square and a Newton solve locates
  a grazing point on a branch; with two it defines a grazing curve (`gearjax.bifurcation_curve`).

The exact vector field is continuous across the boundary (only its $x$-derivative jumps), so
the flow and the residual are $C^1$ through the grazing, which is all Newton's method needs.
"""

import equinox as eqx
import jax
import jax.numpy as jnp

from ._integrate import _advance_to, _start

__all__ = ["grazing_kinds", "grazing_which", "orbit_minimum", "grazing_residual",
           "grazing_state", "switching_names"]

GRAZING_PREFIX = "grazing_"


def switching_names(model) -> tuple[str, ...]:
    """The model's `switching_names`, checked against its `switching_functions`.

    Raises a ValueError when the names are not distinct non-empty strings, or when their number
    differs from the number of switching functions the model returns (one name per function:
    the grazing kinds `f"grazing_{name}"` of `gearjax.continuation` are made from them).
    """
    names = tuple(model.switching_names)
    if not all(isinstance(n, str) and n for n in names) \
            or len(set(names)) != len(names):
        raise ValueError(f"{type(model).__name__}.switching_names = {names!r}; allowed: "
                         "distinct non-empty strings, one per switching function (none for a "
                         "model without contact switches)")
    y = jax.ShapeDtypeStruct((model.n_state,), jnp.result_type(model.nu))
    t = jax.ShapeDtypeStruct((), jnp.result_type(model.nu))
    shape = jax.eval_shape(model.switching_functions, t, y).shape
    if shape != (len(names),):
        raise ValueError(f"{type(model).__name__}.switching_functions(t, y) has shape {shape} "
                         f"for one state; allowed: ({len(names)},), one value per name of "
                         f"switching_names = {names!r}")
    return names


def grazing_kinds(model) -> tuple[str, ...]:
    """The grazing bifurcation kinds of `model`: `f"grazing_{name}"` per switching function
    (`"grazing_separation"`, `"grazing_back_flank"` for the one-mesh gear models)."""
    return tuple(GRAZING_PREFIX + n for n in switching_names(model))


def grazing_which(model, kind: str) -> int | None:
    """The index of the switching function of grazing kind `kind`; None for another kind."""
    if not kind.startswith(GRAZING_PREFIX):
        return None
    name = kind[len(GRAZING_PREFIX):]
    names = tuple(model.switching_names)
    return names.index(name) if name in names else None


def switching_rate(model, which: int, t, y):
    r"""$h$ and $\dot h = \partial_t h + \nabla_y h\cdot f(t, y)$ of switching function `which`."""

    def h(tt, yy):
        return model.switching_functions(tt, yy)[which]

    f = model.vector_field(t, y)
    return jax.jvp(h, (t, y), (jnp.ones_like(t), f))


class OrbitMinimum(eqx.Module):
    """The minimum over one period of a switching function along an orbit."""

    value: jax.Array  # min h
    time: jax.Array  # t* in [0, pT)
    y: jax.Array  # y(t*)
    rate: jax.Array  # dh/dt at t* (0 where the minimum is a smooth one)
    resolved: jax.Array  # the Newton refinement bracketed and converged
    status: jax.Array  # worst flow status


def _sample(model, options, Y, periods: int, samples: int):
    m = Y.shape[0]
    dtype = Y.dtype
    span = periods * model.period
    dt = span / m

    def one(i, y):
        t0 = dt * i
        frac = jnp.arange(samples, dtype=dtype) / samples
        ts_next = t0 + dt * (jnp.arange(1, samples, dtype=dtype) / samples)

        def step(state, t1):
            s = _advance_to(model, state, t1, options)
            return s, (s.y, s.status)

        _, (ys, st) = jax.lax.scan(step, _start(model, t0, y), ts_next)
        return t0 + dt * frac, jnp.concatenate([y[None], ys]), jnp.max(st, initial=0)

    ts, ys, st = jax.vmap(one)(jnp.arange(m, dtype=dtype), Y)
    return ts.reshape(-1), ys.reshape(-1, Y.shape[1]), jnp.max(st), span


@eqx.filter_jit
def orbit_minimum(model, options, Y, periods: int, which: int, samples: int = 48,
                  iterations: int = 30) -> OrbitMinimum:
    """Minimum over the orbit's period of switching function `which` (see module doc).

    `Y`: the shooting states `(m, n_state)` at $t_i = i\\,pT/m$; `options` sized for one segment.
    """
    ts, ys, st, span = _sample(model, options, Y, periods, samples)
    h = model.switching_functions(ts, ys)[:, which]
    n = ts.shape[0]
    j = jnp.argmin(h)
    delta = span / n
    ja = jnp.mod(j - 1, n)
    ta, ya = ts[ja], ys[ja]

    def q_of(t):
        end = _advance_to(model, _start(model, ta, ya), t, options)
        hv, q = switching_rate(model, which, t, end.y)
        return q, (hv, end.y, end.status)

    lo0, hi0 = ta, ta + 2 * delta
    q_lo = switching_rate(model, which, ta, ya)[1]
    q_hi = q_of(hi0)[0]
    bracketed = (q_lo < 0) & (q_hi > 0)

    def body(_, c):
        t, lo, hi = c
        q, dq, _ = jax.jvp(q_of, (t,), (jnp.ones_like(t),), has_aux=True)
        lo = jnp.where(q < 0, t, lo)
        hi = jnp.where(q >= 0, t, hi)
        t_new = t - q / jnp.where(dq == 0, 1.0, dq)
        ok = (dq > 0) & (t_new > lo) & (t_new < hi) & jnp.isfinite(t_new)
        t_new = jnp.where(ok, t_new, 0.5 * (lo + hi))
        return t_new, lo, hi

    t0 = ta + delta  # the smallest sample, unwrapped (sample 0 lies at `span` after ta)
    t_ref, lo, hi = jax.lax.fori_loop(0, iterations, body, (t0, lo0, hi0))
    q, (h_ref, y_ref, st_ref) = q_of(t_ref)
    scale = 1.0 + jnp.max(jnp.abs(ys))
    resolved = bracketed & (jnp.abs(q) <= 1e-7 * scale) & (h_ref <= h[j] + 1e-12 * scale)
    value = jnp.where(resolved, h_ref, h[j])
    time = jnp.where(resolved, t_ref, ts[j])
    time = time - span * jnp.floor(time / span)
    y = jnp.where(resolved, y_ref, ys[j])
    rate = jnp.where(resolved, q, switching_rate(model, which, ts[j], ys[j])[1])
    return OrbitMinimum(value, time, y, rate, resolved, jnp.maximum(st, st_ref))


def grazing_state(model, options, Y, periods: int, s):
    """Time $t^* = s\\,pT$ ($s$ wrapped into [0, 1)) and the orbit's state there, integrated
    from the shooting state of the segment holding it; returns `(t, y, status)`."""
    m = Y.shape[0]
    span = periods * model.period
    s = s - jnp.floor(s)
    i = jnp.clip(jnp.floor(s * m), 0, m - 1)
    t_i = span * (i / m)
    y_i = Y[i.astype(jnp.int32)]
    t = s * span
    end = _advance_to(model, _start(model, t_i, y_i), t, options)
    return t, end.y, end.status


def grazing_residual(model, options, Y, periods: int, s, which: int):
    """The two grazing equations $(h, \\dot h)$ at phase `s` of the orbit with states `Y`;
    returns `(residual (2,), status)`."""
    t, y, status = grazing_state(model, options, Y, periods, s)
    h, q = switching_rate(model, which, t, y)
    return jnp.stack([h, q]), status


# ---------------------------------------------------------------------------------------------
# The grazing system of an orbit with free parameters (one: a point on a branch; two: a curve)


def replace_fields(model, names, values):
    """`model` with its scalar fields `names` set to `values` (no re-validation)."""
    for i, name in enumerate(names):
        model = eqx.tree_at(lambda mm, name=name: getattr(mm, name), model, values[i])
    return model


def shooting_residual(model, options, Y, periods: int):
    """The multiple-shooting residual $R(Y)$ alone (flattened) and the worst flow status."""
    m = Y.shape[0]
    span = periods * model.period

    def seg(i, y):
        end = _advance_to(model, _start(model, span * (i / m), y), span * ((i + 1) / m),
                          options)
        return end.y, end.status

    idx = jnp.arange(m, dtype=Y.dtype)
    if m == 1:
        phi, st = jax.tree_util.tree_map(lambda a: a[None], seg(idx[0], Y[0]))
    else:
        phi, st = jax.vmap(seg)(idx, Y)
    return (phi - jnp.roll(Y, -1, axis=0)).reshape(-1), jnp.max(st)


def grazing_system(model, options, w, names: tuple, periods: int, m: int, which: int):
    """$[R(Y; \\lambda);\\ h;\\ \\dot h]$ of the unknowns `w = (Y (n m), s, *values of names)`,
    `n` = `model.n_state`; returns `(residual (n m + 2,), status)`."""
    n = model.n_state * m
    Y = w[:n].reshape(m, model.n_state)
    mod = replace_fields(model, names, w[n + 1:])
    R, st1 = shooting_residual(mod, options, Y, periods)
    G, st2 = grazing_residual(mod, options, Y, periods, w[n], which)
    return jnp.concatenate([R, G]), jnp.maximum(st1, st2)


class GrazingSolve(eqx.Module):
    w: jax.Array
    residual: jax.Array
    converged: jax.Array
    n_iter: jax.Array
    status: jax.Array


@eqx.filter_jit
def locate_grazing(model, options, w0, name: str, periods: int, m: int, which: int, tol,
                   max_iter: int, root_finder) -> GrazingSolve:
    """Newton (`_newton.root_solve`, optimistix) on the square grazing system with the one free
    field `name`; `root_finder` None: the package default (`DampedNewton`)."""
    from ._newton import root_solve
    from ._shooting import default_root_finder

    n = w0.shape[0]
    if root_finder is None:
        root_finder = default_root_finder(tol, n)

    def fn(w, _):
        return grazing_system(model, options, w, (name,), periods, m, which)

    def accept(w, r):
        return jnp.linalg.norm(r) <= tol * (1 + jnp.max(jnp.abs(w[:model.n_state * m])))

    sol = root_solve(fn, w0, root_finder, max_steps=max_iter, accept=accept, has_aux=True)
    status = sol.aux
    return GrazingSolve(sol.value, jnp.linalg.norm(sol.residual),
                        sol.converged & (status == 0), sol.num_steps, status)
