r"""Periodic orbits by (multiple) shooting, their monodromy matrix and Floquet multipliers.

A period-$p$ orbit of a model forced with mesh period $T = 2\pi/\nu$ is a fixed point of the
$p$-fold stroboscopic map, $\varphi_{0 \to pT}(y) = y$. With $m$ shooting segments the unknowns
are the states $Y_i$ at $t_i = i\,pT/m$, $i = 0..m-1$, and the residual is the continuity
mismatch

$$R_i(Y) = \varphi_{t_i \to t_{i+1}}(Y_i) - Y_{(i+1) \bmod m}, \qquad i = 0, \dots, m-1.$$

Newton's method on $R(Y) = 0$ uses the Jacobian $\partial R/\partial Y$, whose blocks are the
segment state-transition matrices $J_i = \partial\varphi_{t_i \to t_{i+1}}/\partial y$ (obtained
by forward-mode AD, `jax.jacfwd`, through the event-located flow of `gearjax.flow`) on the block
diagonal and $-I$ on the cyclic super-diagonal. The monodromy matrix is
$M = J_{m-1} \cdots J_1 J_0$ and its eigenvalues are the Floquet multipliers.

**No saltation correction.** Differentiating a flow across a switching surface
$h(y) = 0$ generally needs the saltation matrix
$S = I + (f^+ - f^-)\,n^\top / (n^\top f^-)$, $n = \nabla h$, where $f^\mp$ are the vector fields
just before and after the switch. For the exact gear models:

- the contact switches are at $x = 0$ and $x = -\eta$, where the backlash $g(x, \eta)$ is
  continuous (only its slope jumps), so $f^+ = f^-$ at the switching point and $S = I$;
- the jumps of the rectangular stiffness law occur at *fixed* times $nT$, $nT + t_{II}$; a jump of
  the vector field at a state-independent time does not move the state and does not depend on it,
  so the transition map across it is the identity ($S = I$ again; the switching "surface"
  $t - t_s = 0$ has no state component). When the jump time moves with a parameter
  ($\nu$, $\varepsilon$), the flow integrates each piece up to its own breakpoint and
  forward-mode AD sees the moving endpoint, which gives the parameter derivative.

So AD through the segment-by-segment integration gives the true monodromy matrix with no
correction term; `tests/test_shooting.py` checks it against central finite differences of an
independent scipy integration for orbits that cross the contact switches. (Smoothed models are
$C^\infty$ and need no discussion.)

The Newton tolerance must be looser than the ODE tolerance (a residual below the integration
error cannot be reached; see the field notes): the default is `newton_tol = 1e-8` on the
default `rtol = atol = 1e-9` of `IntegrationOptions`.
"""

import dataclasses
import functools
import math
import re
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np

from ._custom_types import Array, Bool, Float, Int
from ._integrate import _advance_to, _start, check_count
from ._models._base import AbstractPiecewiseModel, checked_model
from ._newton import DampedNewton, check_root_finder, root_solve
from ._options import IntegrationOptions, merge_options
from ._provenance import provenance
from ._status import Status, raise_if_failed

__all__ = ["ConvergenceError", "PeriodicOrbit", "find_periodic_orbit", "floquet_multipliers"]


class ConvergenceError(RuntimeError):
    """Raised on the host when a Newton (shooting or continuation) solve does not converge."""


# ---------------------------------------------------------------------------------------------
# Linear algebra helpers


def _complex_dtype(dtype):
    return jnp.complex128 if jnp.dtype(dtype) == jnp.float64 else jnp.complex64


def floquet_multipliers(monodromy: Float[Array, "n n"]):
    r"""Eigenvalues of a monodromy matrix, as complex numbers sorted by decreasing modulus.

    For the two-state gear models a closed form is used,
    $\mu_{1,2} = \tfrac12\operatorname{tr}M \pm \sqrt{\tfrac14(\operatorname{tr}M)^2 - \det M}$,
    with the smaller real root taken as $\det M/\mu_1$ to avoid cancellation. It works under
    `jit`/`vmap` on any backend (JAX's general `eig` is CPU-only) and is differentiable away from
    a double root. Larger matrices fall back to `jnp.linalg.eigvals`.
    """
    monodromy = jnp.asarray(monodromy)
    n = monodromy.shape[-1]
    cdt = _complex_dtype(monodromy.dtype)
    if n != 2:
        mu = jnp.linalg.eigvals(monodromy).astype(cdt)
        order = jnp.argsort(-jnp.abs(mu), axis=-1)
        return jnp.take_along_axis(mu, order, axis=-1)
    tr = monodromy[..., 0, 0] + monodromy[..., 1, 1]
    det = monodromy[..., 0, 0] * monodromy[..., 1, 1] - monodromy[..., 0, 1] * monodromy[..., 1, 0]
    half = 0.5 * tr
    disc = half * half - det
    sq = jnp.sqrt(jnp.abs(disc))
    sign = jnp.where(half >= 0, jnp.ones_like(half), -jnp.ones_like(half))
    big = half + sign * sq
    safe_big = jnp.where(big == 0, jnp.ones_like(big), big)
    small = jnp.where(big == 0, jnp.zeros_like(big), det / safe_big)
    real_pair = jnp.stack([big, small], axis=-1).astype(cdt)
    im = jax.lax.complex(jnp.zeros_like(sq), sq)
    complex_pair = jnp.stack([half.astype(cdt) + im, half.astype(cdt) - im], axis=-1)
    mu = jnp.where((disc >= 0)[..., None], real_pair, complex_pair)
    swap = (jnp.abs(mu[..., 1]) > jnp.abs(mu[..., 0]))[..., None]
    return jnp.where(swap, mu[..., ::-1], mu)


# ---------------------------------------------------------------------------------------------
# The shooting residual and its linearisation (shared with `_continuation.py`)


def with_parameter(model, param: str, value):
    """`model` with its array field `param` replaced by `value` (no re-validation)."""
    return eqx.tree_at(lambda m: getattr(m, param), model, value)


class _Linearisation(eqx.Module):
    residual: Float[Array, " n"]  # flattened R(Y), n = 2m
    jac_y: Float[Array, "n n"]  # dR/dY
    jac_p: Float[Array, " n"]  # dR/d(param); zeros when no parameter
    blocks: Float[Array, "m n n"]  # segment transition matrices J_i
    status: Int[Array, ""]


def linearise(model, options, Y, periods: int, param=None, value=None, with_param=False):
    """Residual of multiple shooting, its Jacobian in `Y` and (optionally) in the parameter.

    `Y` has shape `(m, n)`: the states at $t_i = i\\,pT/m$. Forward-mode AD through
    `gearjax.advance`; `options` is an `IntegrationOptions` sized for one segment
    (`options.for_span(periods / m)`, before tracing).
    """
    m = Y.shape[0]
    dtype = Y.dtype
    n_state = Y.shape[1]

    def seg(i, w):
        y = w[:n_state]
        mod = model if param is None else with_parameter(model, param, w[n_state])
        span = periods * mod.period
        t0 = span * (i / m)
        t1 = span * ((i + 1) / m)
        end = _advance_to(mod, _start(mod, t0, y), t1, options)
        return end.y, (end.y, end.status)

    if param is None:
        value = jnp.zeros((), dtype)
    w = jnp.concatenate([Y, jnp.broadcast_to(jnp.asarray(value, dtype), (m, 1))], axis=1)
    idx = jnp.arange(m).astype(dtype)

    def seg_jac(i, wi):
        if with_param:
            jac, aux = jax.jacfwd(lambda ww: seg(i, ww), has_aux=True)(wi)
            return jac[:, :n_state], jac[:, n_state], aux
        jac, aux = jax.jacfwd(lambda yy: seg(i, jnp.concatenate([yy, wi[n_state:]])),
                              has_aux=True)(wi[:n_state])
        return jac, jnp.zeros((n_state,), dtype), aux

    if m == 1:
        # No vmap for single shooting: batching the flow's while loops costs compile time.
        out = seg_jac(idx[0], w[0])
        blocks, dparam, (phi, status) = jax.tree_util.tree_map(lambda a: a[None], out)
    else:
        blocks, dparam, (phi, status) = jax.vmap(seg_jac)(idx, w)
    residual = (phi - jnp.roll(Y, -1, axis=0)).reshape(-1)
    shift = jnp.roll(jnp.eye(m, dtype=dtype), 1, axis=1)
    jac_y = jsl.block_diag(*[blocks[i] for i in range(m)]) - jnp.kron(
        shift, jnp.eye(n_state, dtype=dtype))
    return _Linearisation(residual, jac_y, dparam.reshape(-1), blocks,
                          jnp.max(status).astype(jnp.int32))


def shooting_residual(model, options, Y, periods: int):
    """The multiple-shooting residual $R(Y)$ alone, flattened (no Jacobian): the function
    whose derivative in the model's fields the implicit adjoint of `_shoot` takes."""
    m = Y.shape[0]
    idx = jnp.arange(m).astype(Y.dtype)

    def seg(i, y):
        span = periods * model.period
        return _advance_to(model, _start(model, span * (i / m), y), span * ((i + 1) / m),
                           options).y

    phi = seg(idx[0], Y[0])[None] if m == 1 else jax.vmap(seg)(idx, Y)
    return (phi - jnp.roll(Y, -1, axis=0)).reshape(-1)


def monodromy_from_blocks(blocks):
    """$M = J_{m-1} \\cdots J_1 J_0$."""
    M = blocks[0]
    for i in range(1, blocks.shape[0]):
        M = blocks[i] @ M
    return M


def scaled_tol(tol, Y):
    """Newton acceptance threshold: `tol * (1 + max |Y|)`."""
    return tol * (1 + jnp.max(jnp.abs(Y)))


# ---------------------------------------------------------------------------------------------
# The result


class PeriodicOrbit(eqx.Module):
    r"""A periodic orbit of a gear model found by shooting, with its Floquet stability.

    **Fields:**

    - `model`: the model (parameters) the orbit belongs to.
    - `y0`: the state on the section $t \equiv 0 \pmod{pT}$, shape `(n_state,)`.
    - `segment_states`: the shooting states at $t_i = i\,pT/m$, shape `(m, n_state)` (`y0`
      first).
    - `monodromy`: the monodromy matrix $M = \partial\varphi_{0\to pT}/\partial y$ at `y0`.
    - `multipliers`: Floquet multipliers (complex eigenvalues of $M$), decreasing modulus.
    - `stable`: all $|\mu| < 1$ (asymptotically stable as a fixed point of the $pT$-map).
    - `residual`: 2-norm of the shooting residual at the returned states.
    - `n_iter`: the root finder's step count (optimistix's `num_steps`: every evaluation of
      the residual with its Jacobian, the one at the guess and rejected line-search trials
      included).
    - `converged`: the root finder reports success within `max_iter` steps *and* the
      residual is below `newton_tol * (1 + max|Y|)`.
    - `status`: integration status (`gearjax.Status`) of the last flow evaluation.
    - `periods`: $p$, the orbit's period in mesh periods (static).
    - `segments`: $m$, the number of shooting segments (static).
    - `provenance`: what made the orbit (set by `find_periodic_orbit`: the model's fields, the
      integration options, the call's settings, package versions, backend, date), a
      JSON-serialisable dict; None inside `jit` (static).
    """

    model: AbstractPiecewiseModel
    y0: Float[Array, " 2"]
    segment_states: Float[Array, "segments 2"]
    monodromy: Float[Array, "2 2"]
    multipliers: Array
    stable: Bool[Array, ""]
    residual: Float[Array, ""]
    n_iter: Int[Array, ""]
    converged: Bool[Array, ""]
    status: Int[Array, ""]
    periods: int = eqx.field(static=True)
    segments: int = eqx.field(static=True)
    provenance: dict | None = eqx.field(default=None, static=True)

    @property
    def period(self):
        """The orbit's period $pT = 2\\pi p/\\nu$."""
        return self.periods * self.model.period


# ---------------------------------------------------------------------------------------------
# Newton (through `gearjax._newton.root_solve`)


def default_root_finder(tol, n: int):
    """The package's default Newton for a system of `n` unknowns at tolerance `tol`.

    `DampedNewton(rtol=tol, atol=tol / sqrt(n))`: optimistix's own test (max-norm of the
    residual below `atol`) then implies the 2-norm acceptance test `scaled_tol`. `tol` may be
    a traced array (one compilation for every `newton_tol`).
    """
    return DampedNewton(rtol=tol, atol=tol / math.sqrt(n))


def failed_to_inf(lin: _Linearisation) -> _Linearisation:
    """An integration failure is an infinite residual: a rejected trial for a line search."""
    ok = lin.status == Status.SUCCESS
    return dataclasses.replace(lin, residual=jnp.where(ok, lin.residual, jnp.inf))


@eqx.filter_jit
def _shoot(model, options, Y0, tol, periods: int, max_iter: int, root_finder):
    m = Y0.shape[0]
    if root_finder is None:
        root_finder = default_root_finder(tol, Y0.size)

    def jac(y, args):
        mod, opts = args
        lin = failed_to_inf(linearise(mod, opts, y.reshape(m, -1), periods))
        return lin.residual, lin.jac_y, (lin.blocks, lin.status)

    def fn(y, args):
        value, _, aux = jac(y, args)
        return value, aux

    def value_fn(y, args):
        mod, opts = args
        return shooting_residual(mod, opts, y.reshape(m, -1), periods)

    sol = root_solve(fn, Y0.reshape(-1), root_finder, max_steps=max_iter,
                     accept=lambda y, r: jnp.linalg.norm(r) <= scaled_tol(tol, y),
                     args=(model, options), has_aux=True, jac=jac, value_fn=value_fn)
    Y = sol.value.reshape(m, -1)
    blocks, status = sol.aux
    M = monodromy_from_blocks(blocks)
    mu = floquet_multipliers(M)
    return PeriodicOrbit(
        model=model,
        y0=Y[0],
        segment_states=Y,
        monodromy=M,
        multipliers=mu,
        stable=jnp.all(jnp.abs(mu) < 1),
        residual=sol.residual_norm,
        n_iter=sol.num_steps,
        converged=sol.converged & (status == Status.SUCCESS),
        status=status,
        periods=periods,
        segments=m,
    )


@eqx.filter_jit
def _initial_segments(model, options, y0, periods: int, segments: int):
    """States at $t_i = i\\,pT/m$ obtained by integrating the guess `y0` forward."""
    span = periods * model.period
    dtype = y0.dtype

    def step(state, i):
        return _advance_to(model, state, span * ((i + 1) / segments), options), state.y

    idx = jnp.arange(segments).astype(dtype)
    final, ys = jax.lax.scan(step, _start(model, jnp.zeros((), dtype), y0), idx)
    return ys, final.status


def check_shooting_options(periods, segments, newton_tol, max_iter,
                           options: IntegrationOptions):
    """Validate the options shared by shooting and continuation (before tracing)."""
    for name, val in (("periods", periods), ("segments", segments), ("max_iter", max_iter)):
        check_count(name, val)
    rtol, atol = options.rtol, options.atol
    if not (isinstance(newton_tol, (int, float)) and np.isfinite(newton_tol)
            and 0 < newton_tol < 1):
        raise ValueError(
            f"newton_tol = {newton_tol!r} is out of range; allowed: 0 < newton_tol < 1")
    if newton_tol < max(rtol, atol):
        warnings.warn(
            f"newton_tol = {newton_tol} is below the integration tolerances (rtol={rtol}, "
            f"atol={atol}): the residual cannot go below the integration error and Newton will "
            "likely stall; use newton_tol >= 100 * max(rtol, atol)",
            stacklevel=3,
        )


def _as_guess(y0_guess, segments, n_state):
    arr = np.asarray(y0_guess, dtype=float)
    if arr.shape == (n_state,):
        return arr, False
    if arr.shape == (segments, n_state):
        return arr, True
    raise ValueError(
        f"y0_guess must have shape ({n_state},) or (segments, {n_state}) = ({segments}, "
        f"{n_state}) (the model's n_state); got {arr.shape}"
    )


def find_periodic_orbit(model: AbstractPiecewiseModel, y0_guess, periods: int = 1, *,
                        segments: int = 1, options: IntegrationOptions | None = None,
                        rtol=None, atol=None, solver=None, newton_tol: float = 1e-8,
                        max_iter: int = 50, root_finder=None, max_steps=None,
                        max_segments=None, refine_events=None,
                        throw: bool = True) -> PeriodicOrbit:
    r"""Find a period-`periods` orbit by (multiple) shooting with Newton's method.

    Solves $\varphi_{0 \to pT}(y) = y$, $T = 2\pi/\nu$, for the state $y$ on the stroboscopic
    section $t \equiv 0 \pmod T$. With `segments = m > 1` the unknowns are the $m$ states at
    $t_i = i\,pT/m$ and the residual is the continuity mismatch
    $R_i = \varphi_{t_i \to t_{i+1}}(Y_i) - Y_{i+1 \bmod m}$; the $2m \times 2m$ block system is
    solved densely. Use several segments for strongly unstable orbits (multipliers of modulus
    $\gg 1$), whose single-shooting Jacobian $M - I$ is ill-conditioned.

    The Jacobian is exact: forward-mode AD (`jax.jacfwd`) through the event-located flow. No
    saltation correction is needed: the vector field is continuous across the contact switches
    $x = 0$ and $x = -\eta$ (only its Jacobian jumps, so $f^+ = f^-$ there and the saltation
    matrix $I + (f^+ - f^-)n^\top/(n^\top f^-)$ is the identity), and the jumps of the
    rectangular stiffness happen at fixed times, where the transition map is the identity. See
    the module documentation and `docs/shooting.md`.

    The root solve is `optx.root_find` (through `gearjax._newton.root_solve`) with
    `root_finder`, by default `gearjax.DampedNewton` (Newton with a backtracking Armijo line
    search; a failed integration is a rejected trial) at `rtol = newton_tol`,
    `atol = newton_tol / sqrt(2m)`. It stops on optimistix's Cauchy test (a small last step
    and a small residual, so the last accepted point is one Newton step past the first point
    that meets the tolerance), and the orbit is `converged` when optimistix reports success
    and $\|R\|_2 \le$ `newton_tol` $\cdot (1 + \max|Y|)$ at the returned states. Every
    solver sees the Jacobian above (forward mode) through a custom JVP, so any optimistix
    root finder, least-squares solver or minimiser may be passed.

    **Arguments:**

    - `model`: a gearjax model (exact or smoothed).
    - `y0_guess`: initial guess, the state at $t = 0$, shape `(n_state,)` (the other segment states
      are then obtained by integrating it), or all segment states, shape `(segments, n_state)`.
    - `periods`: $p$, the period of the orbit in mesh periods.
    - `segments`: $m$, the number of shooting segments.
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`: Tsit5 at
      rtol = atol = 1e-9); see `gearjax.flow`. `max_segments`, when None, is sized for one
      segment of $pT/m$.
    - `rtol`, `atol`, `solver`, `max_steps`, `max_segments`, `refine_events`: shorthands that
      override the fields of `options` of the same name (None: from `options`).
    - `newton_tol`: Newton tolerance; keep it well above the integration tolerances.
    - `max_iter`: the root finder's step budget (optimistix's `max_steps`: every evaluation
      of the residual and its Jacobian counts, line-search trials included; one compilation
      per value).
    - `root_finder`: an optimistix solver object (`optx.AbstractRootFinder`, e.g.
      `optx.Newton(rtol, atol)`; `optx.AbstractLeastSquaresSolver`, e.g.
      `optx.LevenbergMarquardt(rtol, atol)`, `optx.Dogleg`; or `optx.AbstractMinimiser`);
      None: `gearjax.DampedNewton` built from `newton_tol`. Its own `rtol`/`atol` decide when
      it stops; `newton_tol` still decides `converged`.
    - `throw`: raise `ConvergenceError` (Newton did not converge) or `SolveFailedError` (an
      integration failed) on the host; with `throw=False` read `converged` and `status`.

    **Returns:** a `PeriodicOrbit` (state, monodromy matrix, Floquet multipliers, stability,
    residual, root-finder step count, convergence flag, status).
    """
    model = checked_model(model)
    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                         max_segments=max_segments, refine_events=refine_events)
    check_shooting_options(periods, segments, newton_tol, max_iter, opts)
    if root_finder is not None:
        check_root_finder(root_finder)
    guess, full = _as_guess(y0_guess, segments, model.n_state)
    if not np.all(np.isfinite(guess)):
        raise ValueError(f"y0_guess = {guess.tolist()} is not finite; allowed: finite states")
    dtype = jnp.result_type(model.nu)
    opts = opts.for_span(periods / segments)
    if full:
        Y0 = jnp.asarray(guess, dtype)
    elif segments == 1:
        Y0 = jnp.asarray(guess, dtype)[None]
    else:
        Y0, st = _initial_segments(model, opts, jnp.asarray(guess, dtype), int(periods),
                                   int(segments))
        if int(st) != Status.SUCCESS and throw:
            raise_if_failed(st, "find_periodic_orbit (integrating the initial guess)")
    orbit = _shoot(model, opts, Y0, jnp.asarray(newton_tol, dtype), int(periods),
                   int(max_iter), root_finder)
    if throw:
        if int(orbit.status) != Status.SUCCESS:
            raise_if_failed(orbit.status, "find_periodic_orbit")
        if not bool(orbit.converged):
            raise ConvergenceError(
                f"find_periodic_orbit: Newton did not converge in {int(orbit.n_iter)} "
                f"steps of max_iter = {max_iter} (periods={periods}, segments={segments}, "
                f"root_finder={solver_name(root_finder, newton_tol, 2 * segments)}): residual "
                f"{float(orbit.residual):.3e} against newton_tol * (1 + max|Y|) = "
                f"{newton_tol * (1 + float(jnp.max(jnp.abs(orbit.segment_states)))):.3e}. "
                "Try a better "
                "guess (e.g. a Poincare point of a simulation), more segments for an unstable "
                "orbit, or a looser newton_tol. Use throw=False to get the unconverged result."
            )
    return dataclasses.replace(orbit, provenance=provenance(
        model, opts, entry="find_periodic_orbit", y0_guess=guess, periods=periods,
        segments=segments, newton_tol=newton_tol, max_iter=max_iter,
        root_finder=solver_name(root_finder, newton_tol, 2 * segments)))


def solver_name(root_finder, newton_tol: float, n: int) -> str:
    """The root finder as provenance records it: its `repr` (for None, the default's)."""
    if root_finder is None:
        return _default_repr(float(newton_tol), int(n))
    try:
        return _solver_repr(root_finder)
    except TypeError:  # unhashable (array fields): not cached
        return _solver_repr.__wrapped__(root_finder)


@functools.lru_cache(maxsize=64)
def _default_repr(newton_tol: float, n: int) -> str:
    return _solver_repr.__wrapped__(default_root_finder(newton_tol, n))


@functools.lru_cache(maxsize=64)
def _solver_repr(root_finder) -> str:
    # Cached: equinox's pretty-printer takes ~9 ms, as long as a whole shooting solve.
    text = " ".join(repr(root_finder).split())
    return re.sub(r"\(\s+", "(", re.sub(r",?\s+\)", ")", text))
