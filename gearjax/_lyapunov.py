r"""Lyapunov spectra by the tangent dynamics with QR re-orthonormalisation (Benettin et al. 1980).

For a flow $\varphi$ and a re-orthonormalisation interval $\tau$ (for a gear model the mesh
period $T = 2\pi/\nu$), let $J_k = D\varphi_{t_k \to t_k + \tau}(y_k)$ be the tangent map of one
interval along the trajectory, $t_k = t_0 + (n_{transient} + k)\tau$. Starting from $Q_0 = I$,

$$J_k Q_k = Q_{k+1} R_k \qquad (Q_{k+1} \text{ orthogonal}, R_k \text{ upper triangular})$$

and the exponents per unit time are

$$\lambda_i = \frac{1}{N\tau}\sum_{k=0}^{N-1} \ln |(R_k)_{ii}|.$$

Their sum is $\frac{1}{N\tau}\sum_k \ln|\det J_k|$, so for a gear model
$x'' + 2\zeta x' + F(t, x) = \dots$, whose Jacobian has trace $-2\zeta$ everywhere (Liouville),
$\sum_i \lambda_i = -2\zeta$ exactly; it is a check of the tangent maps, not of convergence.

**Tangent maps.** For gear models the one-period map is the event-located flow of
`gearjax.advance` (a `FlowState` carrying the contact mode from one period to the next) and
$J_k$ is `jax.jacfwd` of it (forward mode through the segments, events included). The exact
model's vector field is continuous across every contact switch and the rectangular stiffness
jumps at fixed times, so the saltation matrices are the identity and no correction is needed.
For a plain vector field $f(t, y, \text{args})$, each interval is one `diffeqsolve` and $J_k$
is `jax.jacfwd` of it; diffrax stops gradients through the step-size controller, so the
tangent is the same Runge-Kutta method applied to the variational equation on the primal's
steps.

**Convergence estimate.** The $N$ intervals are cut into `n_blocks` consecutive blocks of
$b = \lfloor N / n_{blocks} \rfloor$ intervals (a remainder is left out of the blocks only),
block $j$ giving $\lambda_i^{(j)} = \frac{1}{b\tau}\sum_{k \in j}\ln|(R_k)_{ii}|$. The returned
`spread` is the standard error of their mean,
$\mathrm{std}_j(\lambda_i^{(j)}) / \sqrt{n_{blocks}}$ (sample standard deviation, `ddof=1`),
which treats the blocks as independent; it is NaN with fewer than two blocks.

See `docs/lyapunov.md` for the maths and a worked example.
"""

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._custom_types import Array, Float, Int
from ._integrate import (
    FlowState,
    FlowStats,
    _advance_to,
    _as_state,
    _check_state,
    _is_concrete,
    _result_status,
    _start,
    _warn_dtype,
    check_count,
)
from ._models._base import AbstractPiecewiseModel, checked_model
from ._options import IntegrationOptions, merge_options
from ._provenance import provenance
from ._status import Status, raise_if_failed


class LyapunovResult(eqx.Module):
    r"""A Lyapunov spectrum with its convergence estimate.

    **Fields:**

    - `exponents`: $\lambda_1 \ge \dots \ge \lambda_n$ per unit time, shape `(n,)`.
    - `spread`: standard error of each exponent over the blocks (see the module doc), `(n,)`,
      in the same order.
    - `running`: the running estimate after $k = 1..N$ intervals, `(N, n)`, columns in the same
      order as `exponents`; the last row equals `exponents`.
    - `status`: `gearjax.Status` code (0 on success); on failure every value is NaN.
    - `sum`: $\sum_i \lambda_i$ (for a gear model $-2\zeta$ up to the integration error).
    - `provenance`: what made the result (set by `lyapunov_spectrum`: the model's fields or
      the vector field's name, the integration options, the call's settings, package
      versions, backend, date), a JSON-serialisable dict; None inside `jit`. A static field.
    """

    exponents: Float[Array, " n"]
    spread: Float[Array, " n"]
    running: Float[Array, "periods n"]
    status: Int[Array, ""]
    sum: Float[Array, ""]
    provenance: dict | None = eqx.field(default=None, static=True)

    @property
    def ok(self):
        """`status == Status.SUCCESS` (a boolean array shaped like `status`)."""
        return self.status == Status.SUCCESS


def _qr_logs(J, Q):
    Q1, R = jnp.linalg.qr(J @ Q)
    return Q1, jnp.log(jnp.abs(jnp.diagonal(R)))


def _finish(logs, status, tau, n_blocks) -> LyapunovResult:
    """Exponents, block spread and running estimate from per-interval logs `(N, n)`."""
    n_periods, n = logs.shape
    dtype = logs.dtype
    counts = jnp.arange(1, n_periods + 1).astype(dtype)
    running = jnp.cumsum(logs, axis=0) / (counts[:, None] * tau)
    exponents = running[-1]
    nb = min(n_blocks, n_periods)
    if nb >= 2:
        size = n_periods // nb
        blocks = logs[: nb * size].reshape(nb, size, n).sum(axis=1) / (size * tau)
        spread = jnp.std(blocks, axis=0, ddof=1) / np.sqrt(nb)
    else:
        spread = jnp.full((n,), jnp.nan, dtype)
    order = jnp.argsort(-exponents)
    exponents = exponents[order]
    spread = spread[order]
    running = running[:, order]
    total = jnp.sum(exponents)
    ok = status == Status.SUCCESS
    nan = jnp.asarray(jnp.nan, dtype)
    return LyapunovResult(
        jnp.where(ok, exponents, nan),
        jnp.where(ok, spread, nan),
        jnp.where(ok, running, nan),
        status.astype(jnp.int32),
        jnp.where(ok, total, nan),
    )


# ---------------------------------------------------------------------------------------------
# gear models


def _gear_transient(model, cfg, y0, mode0, n_transient, t0):
    """`n_transient` mesh periods without tangents; returns `(y, mode, status, stats)`. Period
    boundaries are `t0 + iT` as in `poincare_points` (the same floating-point times).

    (The `(y, mode, ...)` arguments and results are those `gearjax/_sweep.py` calls with;
    inside, the mode rides in a `FlowState`.)"""
    state0 = FlowState(jnp.asarray(t0, y0.dtype), y0, mode0, jnp.zeros((), jnp.int32),
                       FlowStats.zeros())
    state = _transient_periods(model, cfg, state0, 0, n_transient, t0)
    return state.y, state.mode, state.status, state.stats


def _transient_periods(model, cfg, state, lo, hi, t0):
    """Mesh periods `lo..hi-1` (counted from `t0`) of the flow of `state`, no tangents."""
    dtype = state.y.dtype
    period = model.period

    def body(i, state):
        i = jnp.asarray(i).astype(dtype)
        return _advance_to(model, state, t0 + (i + 1) * period, cfg)

    return jax.lax.fori_loop(lo, hi, body, state)


def _tangent_periods(model, cfg, carry, lo, hi, n_first, t0):
    """Periods `lo..hi-1` of a tangent stage starting at period index `n_first`.

    `carry = (state, Q, logs, ys)`: the `FlowState`, the orthonormal frame, and the buffers
    of the per-period logs `(N, n)` and section states `(N, n)`, filled at rows `lo..hi-1`. A
    stage run in several pieces equals one run over all its periods (the same loop body).
    """
    state, Q, logs, ys = carry
    dtype = state.y.dtype
    period = model.period
    n = state.y.shape[0]

    def body(k, carry):
        state, Q, logs, ys = carry
        i = jnp.asarray(n_first + k).astype(dtype)

        def one_period(z):
            out = _advance_to(model, eqx.tree_at(lambda s: s.y, state, z),
                              t0 + (i + 1) * period, cfg)
            return out.y, out

        J, new = jax.jacfwd(one_period, has_aux=True)(state.y)
        Q1, period_logs = _qr_logs(J, Q)
        Q1 = jnp.where(new.ok, Q1, jnp.eye(n, dtype=dtype))
        return new, Q1, logs.at[k].set(period_logs), ys.at[k].set(state.y)

    return jax.lax.fori_loop(lo, hi, body, (state, Q, logs, ys))


def _gear_tangent_stage(model, cfg, y, mode, status, stats, n_first, n_periods, t0):
    """`n_periods` periods with tangents from period index `n_first`; returns per-period logs,
    the section states at the start of each period, and the final carry
    `(y, mode, Q, status, stats)`."""
    dtype = y.dtype
    n = y.shape[0]
    t_first = jnp.asarray(t0, dtype) + jnp.asarray(n_first).astype(dtype) * model.period
    carry0 = (FlowState(t_first, y, mode, status, stats), jnp.eye(n, dtype=dtype),
              jnp.zeros((n_periods, n), dtype), jnp.zeros((n_periods, n), dtype))
    state, Q, logs, ys = _tangent_periods(model, cfg, carry0, 0, n_periods, n_first, t0)
    return logs, ys, (state.y, state.mode, Q, state.status, state.stats)


def _gear_run(model, cfg, y0, n_transient, n_periods, n_blocks, t0):
    """Lyapunov run of a gear model; returns `(LyapunovResult, section states (N, n), carry)`
    with `carry = (y, mode, Q, status, stats)` at the end."""
    dtype = y0.dtype
    t0 = jnp.asarray(t0, dtype)
    start = FlowState.start(model, t0, y0)
    y, mode, status, stats = _gear_transient(model, cfg, y0, start.mode, n_transient, t0)
    logs, ys, carry = _gear_tangent_stage(model, cfg, y, mode, status, stats, n_transient,
                                          n_periods, t0)
    return _finish(logs, carry[3], model.period, n_blocks), ys, carry


def lyapunov_points(model: AbstractPiecewiseModel, cfg, y0, n_transient: int, n_periods: int,
                    n_blocks: int = 10, t0=0.0) -> LyapunovResult:
    """Pure function behind `lyapunov_spectrum` for gear models (no checks); vmappable.

    `cfg` is an `IntegrationOptions` (from `merge_options`, outside `jit`); `n_periods` and
    `n_blocks` are static Python integers (they set shapes); `n_transient` and `t0` may be
    traced.
    """
    return _gear_run(model, cfg, y0, n_transient, n_periods, n_blocks, t0)[0]


# ---------------------------------------------------------------------------------------------
# plain vector fields


def _ode_solve(f, cfg, t0, t1, y0, args):
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(f),
        cfg.solver,
        t0,
        t1,
        None,
        y0,
        args=args,
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol),
        max_steps=cfg.max_steps,
        adjoint=diffrax.ForwardMode(),
        throw=False,
    )
    y1 = sol.ys[-1]
    status = _result_status(sol.result)
    status = jnp.where(
        (status == Status.SUCCESS) & ~jnp.all(jnp.isfinite(y1)), Status.NONFINITE, status
    ).astype(jnp.int32)
    return y1, status


def lyapunov_points_ode(f, cfg, y0, args, period, n_transient: int, n_periods: int,
                        n_blocks: int = 10, t0=0.0) -> LyapunovResult:
    """Pure function behind `lyapunov_spectrum` for a vector field `f(t, y, args)`; vmappable.

    `cfg` is an `IntegrationOptions` or its resolved `_Config` (only the solver, the tolerances
    and `max_steps` are used, the latter per interval); `period` is the re-orthonormalisation
    interval; `period`, `n_transient` and `t0` may be traced, `n_periods` and `n_blocks` are
    static.
    """
    dtype = y0.dtype
    n = y0.shape[0]
    t0 = jnp.asarray(t0, dtype)
    tau = jnp.asarray(period, dtype)

    def interval(t, y, status):
        failed = status != Status.SUCCESS
        y_in = jnp.where(failed, jnp.zeros_like(y), y)
        y1, st = _ode_solve(f, cfg, t, t + tau, y_in, args)
        status1 = jnp.where(failed, status, st)
        return y1, status1

    def transient(i, c):
        y, status = c
        y1, status1 = interval(t0 + jnp.asarray(i).astype(dtype) * tau, y, status)
        return jnp.where(status1 == Status.SUCCESS, y1, jnp.nan), status1

    y, status = jax.lax.fori_loop(0, n_transient, transient, (y0, jnp.zeros((), jnp.int32)))

    def body(carry, i):
        y, Q, status = carry
        t = t0 + i * tau
        failed = status != Status.SUCCESS
        y_in = jnp.where(failed, jnp.zeros_like(y), y)

        def one(z):
            y1, st = _ode_solve(f, cfg, t, t + tau, z, args)
            return y1, (y1, st)

        J, (y1, st) = jax.jacfwd(one, has_aux=True)(y_in)
        status1 = jnp.where(failed, status, st)
        good = status1 == Status.SUCCESS
        Q1, logs = _qr_logs(J, Q)
        Q1 = jnp.where(good, Q1, jnp.eye(n, dtype=dtype))
        return (jnp.where(good, y1, jnp.nan), Q1, status1), logs

    idx = (n_transient + jnp.arange(n_periods)).astype(dtype)
    (_, _, status), logs = jax.lax.scan(body, (y, jnp.eye(n, dtype=dtype), status), idx)
    return _finish(logs, status, tau, n_blocks)


_ode_jit = eqx.filter_jit(lyapunov_points_ode)
_start_jit = eqx.filter_jit(_start)
_transient_jit = eqx.filter_jit(_transient_periods)
_tangent_jit = eqx.filter_jit(_tangent_periods)
_finish_jit = eqx.filter_jit(_finish)


def _gear_spectrum(model, cfg, y0, n_transient: int, n_periods: int, n_blocks: int, t0,
                   progress: bool) -> LyapunovResult:
    """`lyapunov_points` as a host loop over pieces of periods, with a progress bar.

    The transient and the tangent stage run in pieces of one block of periods (of the
    convergence estimate) each, every piece one call of the same compiled loop (the bounds
    are traced: one compilation per stage); the results equal one `lyapunov_points` call bit
    for bit (tested). With traced inputs (inside `jit`) each stage is one piece.
    """
    from ._progress import progress_bar as tqdm

    dtype = y0.dtype
    t0 = jnp.asarray(t0, dtype)
    traced = not _is_concrete(y0, t0, *jax.tree_util.tree_leaves(model))
    piece = max(1, n_periods // min(n_blocks, n_periods))
    n = y0.shape[0]

    def pieces(total):
        step = max(total, 1) if traced else piece
        return [(lo, min(lo + step, total)) for lo in range(0, total, step)]

    bar = tqdm(total=n_transient + n_periods, desc="lyapunov_spectrum", unit="period",
               disable=not progress or traced)
    start = _start_jit(model, t0, y0)
    state = FlowState(t0, y0, start.mode, jnp.zeros((), jnp.int32), FlowStats.zeros())
    for lo, hi in pieces(n_transient):
        state = _transient_jit(model, cfg, state, jnp.asarray(lo), jnp.asarray(hi), t0)
        bar.update(hi - lo)
    n_first = jnp.asarray(n_transient)
    t_first = t0 + n_first.astype(dtype) * model.period
    carry = (FlowState(t_first, state.y, state.mode, state.status, state.stats),
             jnp.eye(n, dtype=dtype), jnp.zeros((n_periods, n), dtype),
             jnp.zeros((n_periods, n), dtype))
    for lo, hi in pieces(n_periods):
        carry = _tangent_jit(model, cfg, carry, jnp.asarray(lo), jnp.asarray(hi), n_first, t0)
        bar.update(hi - lo)
    bar.close()
    state, _, logs, _ = carry
    return _finish_jit(logs, state.status, model.period, n_blocks)


# ---------------------------------------------------------------------------------------------
# public entry point


def lyapunov_spectrum(system, y0, n_transient: int, n_periods: int, *, args=None, period=None,
                      t0: float = 0.0, options: IntegrationOptions | None = None, rtol=None,
                      atol=None, solver=None, n_blocks: int = 10, max_steps=None,
                      max_segments=None, refine_events=None, throw=True,
                      progress: bool = True) -> LyapunovResult:
    r"""The Lyapunov spectrum of a gear model or of any ODE, per unit time (Benettin's method).

    $$\lambda_i = \lim_{N\to\infty}\frac{1}{N\tau}\sum_{k<N}\ln|(R_k)_{ii}|,\qquad
    D\varphi_{t_k\to t_k+\tau}\,Q_k = Q_{k+1}R_k,$$

    with the tangent maps by forward-mode AD of the interval flow and QR re-orthonormalisation
    every interval $\tau$ (the mesh period $2\pi/\nu$ for a gear model). The transient is
    advanced without tangents. For a gear model, $\sum_i\lambda_i = -2\zeta$.

    **Arguments:**

    - `system`: a gearjax model (`AbstractPiecewiseModel`, exact or smoothed: its event-located
      one-period flow is used), or a vector field `f(t, y, args)` returning an array shaped
      like `y`.
    - `y0`: initial state, `(model.n_state,)` for a model, `(n,)` for a vector field.
    - `n_transient`: intervals discarded first (>= 0).
    - `n_periods`: intervals averaged over, $N \ge 1$.
    - `args`: passed to a vector field (must be None for a gear model).
    - `period`: the interval $\tau > 0$ for a vector field (required); must be None for a gear
      model (the mesh period is used).
    - `t0`: initial time.
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`: Tsit5 at
      rtol = atol = 1e-9, for gear models and vector fields alike). `max_steps` is the step
      budget per interval (per segment for a gear model); `max_segments` and `refine_events`
      apply to gear models only (see `gearjax.flow`). Event polishing (`refine_events=True`)
      makes the tangents of an explicit solver more accurate: without it Tsit5's err by ~2e-7
      per period (the event state is read off the interpolant), with it by ~5e-10.
    - `rtol`, `atol`, `solver`, `max_steps`, `max_segments`, `refine_events`: shorthands that
      override the fields of `options` of the same name (None: from `options`).
    - `n_blocks`: blocks of the convergence estimate (>= 1; capped at `n_periods`; with
      fewer than two blocks `spread` is NaN).
    - `throw`: raise `SolveFailedError` on failure (outside `jit`); with `throw=False` the
      result holds NaN and the status.
    - `progress`: show a tqdm progress bar (on stderr) of the mesh periods done, as
      `gearjax.sweep` does (default True; gear models only). The periods run in pieces of one
      block (`n_periods // n_blocks` periods) each; the result does not depend on it.

    **Returns:** a `LyapunovResult` (`exponents` sorted descending, `spread`, `running`,
    `status`, `sum`).
    """
    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                         max_segments=max_segments, refine_events=refine_events)
    n_transient = check_count("n_transient", n_transient, 0)
    n_periods = check_count("n_periods", n_periods)
    n_blocks = check_count("n_blocks", n_blocks)
    if isinstance(system, AbstractPiecewiseModel):
        if period is not None:
            raise ValueError(
                f"period = {period!r} is not allowed for a gear model; allowed: None (the "
                "mesh period 2*pi/nu is the re-orthonormalisation interval)"
            )
        if args is not None:
            raise ValueError(f"args = {args!r} is not allowed for a gear model; allowed: None")
        system = checked_model(system, "system")
        _check_state(y0, n=system.n_state)
        y0 = _as_state(y0)
        if y0.shape != (system.n_state,):
            raise ValueError(f"y0 must have shape ({system.n_state},) (the model's n_state); "
                             f"got shape {y0.shape}")
        _warn_dtype(y0, opts.rtol)
        # n_transient and t0 traced: no recompilation when they change.
        result = _gear_spectrum(system, opts.for_span(1), y0, n_transient, n_periods, n_blocks,
                                t0, progress)
    elif callable(system):
        if period is None:
            raise ValueError(
                "period = None: a vector field needs the re-orthonormalisation interval; "
                "allowed: period > 0 (finite)"
            )
        if _is_concrete(period) and not (np.ndim(period) == 0 and np.isfinite(period)
                                         and float(period) > 0):
            raise ValueError(f"period = {period!r} is out of range; allowed: period > 0 (finite)")
        if not isinstance(y0, jax.core.Tracer):
            arr = np.asarray(y0)
            if arr.ndim != 1 or arr.size < 1:
                raise ValueError(
                    f"y0 must be a 1-D state vector of shape (n,), n >= 1; got shape {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"y0 = {arr.tolist()} is not finite; allowed: finite values")
        y0 = _as_state(y0)
        try:
            out = jax.eval_shape(system, jnp.asarray(t0, y0.dtype), y0, args)
        except Exception as e:  # noqa: BLE001 - re-raised with the cause attached
            raise ValueError(f"system(t, y, args) failed on y0 of shape {y0.shape}: {e}") from e
        if getattr(out, "shape", None) != y0.shape:
            raise ValueError(
                f"system(t, y, args) must return an array shaped like y0 {y0.shape}; got "
                f"{getattr(out, 'shape', type(out))}"
            )
        _warn_dtype(y0, opts.rtol)
        result = _ode_jit(system, opts.config(), y0, args, jnp.asarray(period, y0.dtype),
                          jnp.asarray(n_transient), n_periods, n_blocks, jnp.asarray(t0, y0.dtype))
    else:
        raise ValueError(
            f"system = {system!r} is neither a gearjax model nor a callable f(t, y, args)"
        )
    if throw and _is_concrete(result.status):
        raise_if_failed(result.status, "lyapunov_spectrum")
    gear = isinstance(system, AbstractPiecewiseModel)
    return dataclasses.replace(result, provenance=provenance(
        system if gear else None, opts, entry="lyapunov_spectrum",
        system=type(system).__name__ if gear else getattr(system, "__qualname__", repr(system)),
        n_transient=n_transient, n_periods=n_periods, n_blocks=n_blocks, t0=t0, y0=y0,
        period=period))
