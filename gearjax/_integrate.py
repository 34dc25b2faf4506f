r"""Event-located, breakpoint-aware integration of gear models with diffrax.

The one primitive is the flow map $\varphi_{t_0 \to t_1}$ of `flow`. Everything else (trajectories,
Poincaré maps, sweeps, shooting, Lyapunov exponents, fitting) is built on it, through one seam:
a `FlowState` (time, state, contact mode, status, work) stepped by `advance`, with the options
of `gearjax.IntegrationOptions` (`gearjax/_options.py`).

**How the exact model is integrated.** Time is cut into *segments*. A segment never crosses a
time breakpoint of the mesh stiffness (it ends there) and stays in one contact mode (it ends at
a contact switch located by a `diffrax.Event` with a bisection root finder). Inside a segment
the vector field is smooth (the piece of $k$ and the region of $g$ are fixed by indices carried
in `args`), so the solver keeps its order; a `lax.while_loop` restarts `diffeqsolve` at the end
of each segment. Ending the solve at the breakpoints (rather than only clipping steps to them
with `ClipStepSizeController(jump_ts=...)`) makes the rectangular law's jumps exact and lets
forward-mode AD see breakpoints that move with $\nu$ and $\varepsilon$.

**Event polishing.** diffrax locates an event on the solver's dense-output interpolant and
returns the interpolated state. For the implicit ESDIRK solvers (Kvaerno) that interpolant is a
cubic Hermite polynomial, whose error at rtol 1e-10 is around 1e-7 and would limit the whole
integration. So, after an event is located at $t_e$, the segment is integrated once more from
its start to exactly $t_e$ without the event (`refine_events=True`, the default for solvers
whose dense output is not accurate enough: all but Tsit5 and Dopri5). Because the vector field
is continuous across every contact switch, an error $\delta t$ in the switching time changes the
solution only by $O(\delta t^2)$; what matters is the state at the switch, which polishing
makes as accurate as the solver's tolerance.

**No saltation.** The vector field is continuous in $x$ at $x = 0$ and $x = -\eta$ (only its
derivative jumps), and the stiffness jumps occur at fixed times: both give identity saltation
matrices, so differentiating through the event-located flow gives the correct monodromy matrix
with no correction term (tested against finite differences of an independent integrator).

**Differentiation.** The solves use `diffrax.ForwardMode()`, so `jax.jacfwd` / `jax.jvp` work
through the whole flow, events included (event times are differentiated implicitly by
optimistix). Reverse mode (`jax.grad`) through the outer `while_loop` is not supported by JAX;
use forward mode (the number of parameters of these models is small), or `gearjax.steady_state`,
whose quantities carry custom JVPs with dense forward-mode Jacobians, which reverse mode can
transpose. The segment end points are differentiated to second order, so that second
derivatives (the monodromy matrix's derivative where a contact switch moves) are right too.

Float64 is needed for the default tolerances (1e-9): call
`jax.config.update("jax_enable_x64", True)` first.
"""

import dataclasses
import warnings

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._custom_types import Array, Float, Int
from ._models._base import AbstractPiecewiseModel, checked_model
from ._models._base import period_and_piece as _period_and_piece
from ._options import IntegrationOptions, _Config, merge_options
from ._options import check_count as check_count  # re-exported: _sweep, _classify, _engine
from ._options import check_tolerance as check_tolerance
from ._provenance import provenance
from ._status import Status, raise_if_failed


class FlowStats(eqx.Module):
    """Work counters of a flow: accepted and rejected steps, segments, located events."""

    num_accepted_steps: Int[Array, ""]
    num_rejected_steps: Int[Array, ""]
    num_segments: Int[Array, ""]
    num_events: Int[Array, ""]

    @staticmethod
    def zeros():
        """All counters zero (the start of a sum over segments or periods)."""
        z = jnp.zeros((), jnp.int32)
        return FlowStats(z, z, z, z)

    def __add__(self, other):
        return jax.tree_util.tree_map(jnp.add, self, other)


def _result_status(result) -> Int[Array, ""]:
    ok = (result == diffrax.RESULTS.successful) | (result == diffrax.RESULTS.event_occurred)
    return jnp.where(
        ok,
        Status.SUCCESS,
        jnp.where(result == diffrax.RESULTS.max_steps_reached, Status.MAX_STEPS,
                  Status.SOLVER_FAILED),
    ).astype(jnp.int32)


def _solve(model, cfg, t0, t1, y0, args, with_event):
    term = diffrax.ODETerm(lambda t, y, a: model.segment_vector_field(t, y, *a))
    event = None
    if with_event and model.n_events > 0:
        # One scalar condition (Bisection needs a scalar): the smallest of the model's
        # conditions, all positive inside the current mode; which one crossed is read off
        # the state at the event. Taken as the element at the argmin, not `jnp.min`: the JVP of
        # `jnp.min` divides by the number of elements equal to the minimum, and XLA may round
        # the conditions differently in the fused min and in that comparison, so that none
        # compares equal and the event time's tangent becomes 0/0 = NaN (seen on the Müller
        # model, whose conditions are small differences; optimistix then raised on the NaN).
        def cond(t, y, args, **kwargs):
            conds = model.event_conditions(t, y, *args)
            return conds[jnp.argmin(conds)]

        # Bisection stops when the bracket is below atol + rtol*|t| AND |cond| < atol. The
        # second test must stay reachable in floating point late in long runs (at t ~ 2000 one
        # ulp of t times a contact speed of 10 is ~3e-12), so atol is 1e-9 (x units). A switch
        # located to 1e-9 costs only O(1e-18): the vector field is continuous there.
        event = diffrax.Event(
            cond,
            root_finder=optx.Bisection(rtol=1e-13, atol=1e-9, flip=True),
            direction=False,
        )
    controller = diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol, norm=optx.max_norm)
    # Differentiate through the segment's end points by hand: solve between non-differentiated
    # times and add the first-order terms, d y1 = Phi (d y0 - f(t0, y0) d t0) + f(t1, y1) d t1
    # (exact; the primal is unchanged since t - stop_gradient(t) = 0). Measured: diffrax's own
    # tangent with respect to t0 was off by 7e-5 once a ClipStepSizeController was involved.
    # To second order (the terms in d t^2 vanish with their first derivative, so the primal and
    # the first derivatives are unchanged): y(t0s) = y0 - f d + (Df f - f_t) d^2 / 2, d = t0 - t0s,
    # which makes second derivatives (of the monodromy matrix, in a parameter or the state that
    # moves a contact switch, i.e. a segment's start) right as well.
    t0s, t1s = jax.lax.stop_gradient(t0), jax.lax.stop_gradient(t1)
    d0 = t0 - t0s
    f0, back = _field_and_rate(model, t0s, y0, args, -1.0)
    y0 = y0 - f0 * d0 + 0.5 * back * d0**2
    sol = diffrax.diffeqsolve(
        term,
        cfg.solver,
        t0s,
        t1s,
        None,
        y0,
        args=args,
        saveat=diffrax.SaveAt(t1=True),
        # Max norm over (x, v): stricter than the default RMS norm; measured: Kvaerno5 at 1e-10
        # over 10 chaotic mesh periods, 1.2e-7 (RMS) against 9e-8 (max) global error.
        stepsize_controller=controller,
        event=event,
        max_steps=cfg.max_steps,
        adjoint=diffrax.ForwardMode(),
        throw=False,
    )
    # Without an event the solve ended at t1: add f(t1, y1) d t1. At an event diffrax already
    # differentiates the interpolated state through the (implicitly differentiated) event time.
    y_end = sol.ys[-1]
    dt1 = jnp.where(sol.result == diffrax.RESULTS.event_occurred, 0.0, t1 - t1s)
    f1, ahead = _field_and_rate(model, t1s, y_end, args, 1.0)
    y_end = y_end + f1 * dt1 + 0.5 * ahead * dt1**2
    return eqx.tree_at(lambda q: (q.ys,), sol, (y_end[None],))


def _field_and_rate(model, t, y, args, direction):
    """`f(t, y)` and its derivative along the flow run in time `direction` (+1 or -1),
    `direction f_t + Df f` (one JVP of the segment's vector field)."""
    def field(tt, yy):
        return model.segment_vector_field(tt, yy, *args)

    f, rate = jax.jvp(field, (t, y), (jnp.full_like(t, direction), field(t, y)))
    return f, rate


class _LoopState(eqx.Module):
    t: Float[Array, ""]
    y: Float[Array, " 2"]
    mode: Int[Array, "..."]
    m: Float[Array, ""]
    piece: Int[Array, ""]
    status: Int[Array, ""]
    stats: FlowStats


def _flow(model: AbstractPiecewiseModel, cfg: _Config, t0, t1, y0, mode0):
    """Flow from `t0` to `t1` starting in contact mode `mode0`.

    Returns `(y1, mode1, status, stats)`.
    """
    dtype = jnp.result_type(y0)
    t0 = jnp.asarray(t0, dtype)
    t1 = jnp.asarray(t1, dtype)
    period = model.period
    offsets = model.piece_offsets()
    n_pieces = offsets.shape[0] - 1
    tol = 64 * jnp.finfo(dtype).eps * jnp.maximum(jnp.maximum(jnp.abs(t0), jnp.abs(t1)), period)
    m0, piece0 = _period_and_piece(model, t0)
    init = _LoopState(t0, y0, mode0, m0, piece0, jnp.zeros((), jnp.int32), FlowStats.zeros())

    def cond(s):
        return (s.t < t1 - tol) & (s.status == Status.SUCCESS) & (
            s.stats.num_segments < cfg.max_segments
        )

    def body(s):
        t_period = s.m * period
        nominal_end = t_period + offsets[s.piece + 1]
        end = jnp.where(nominal_end >= t1 - tol, t1, nominal_end)
        args = (s.mode, s.piece, t_period)
        sol = _solve(model, cfg, s.t, end, s.y, args, with_event=True)
        status = _result_status(sol.result)
        if model.n_events > 0:
            hit = (sol.result == diffrax.RESULTS.event_occurred) & sol.event_mask
            conds = model.event_conditions(sol.ts[-1], sol.ys[-1], *args)
            mask = jnp.arange(model.n_events) == jnp.argmin(conds)
        else:
            mask = jnp.zeros((0,), bool)
            hit = jnp.zeros((), bool)
        t_new = jnp.where(hit, sol.ts[-1], end)
        y_new = sol.ys[-1]
        accepted = sol.stats["num_accepted_steps"]
        rejected = sol.stats["num_rejected_steps"]
        if cfg.refine_events and model.n_events > 0:
            # Re-integrate the segment up to exactly the located event time (see module doc).
            def polish():
                t_to = jnp.where(hit, t_new, s.t)
                ref = _solve(model, cfg, s.t, t_to, s.y, args, with_event=False)
                return (ref.ys[-1], _result_status(ref.result),
                        ref.stats["num_accepted_steps"], ref.stats["num_rejected_steps"])

            def skip():
                return y_new, status, jnp.zeros_like(accepted), jnp.zeros_like(rejected)

            y_ref, status_ref, acc_ref, rej_ref = jax.lax.cond(
                eqxi.unvmap_any(hit), polish, skip
            )
            y_new = jnp.where(hit, y_ref, y_new)
            status = jnp.where(hit & (status == Status.SUCCESS), status_ref, status)
            accepted = accepted + jnp.where(hit, acc_ref, 0)
            rejected = rejected + jnp.where(hit, rej_ref, 0)
        mode_new = jnp.where(hit, model.next_mode(s.mode, mask), s.mode) if model.n_events \
            else s.mode
        # A segment that ended on its piece boundary (also when snapped onto t1) advances.
        advance = ~hit & (nominal_end <= end + tol)
        piece_new = jnp.where(advance, s.piece + 1, s.piece)
        wrap = piece_new >= n_pieces
        m_new = jnp.where(wrap, s.m + 1, s.m)
        piece_new = jnp.where(wrap, 0, piece_new).astype(jnp.int32)
        entered = model.enter_piece(t_new, y_new, mode_new, piece_new, m_new * period)
        mode_new = jnp.where(advance, entered, mode_new)
        status = jnp.where(
            (status == Status.SUCCESS) & ~jnp.all(jnp.isfinite(y_new)), Status.NONFINITE, status
        ).astype(jnp.int32)
        stats = s.stats + FlowStats(
            accepted.astype(jnp.int32),
            rejected.astype(jnp.int32),
            jnp.ones((), jnp.int32),
            hit.astype(jnp.int32),
        )
        return _LoopState(t_new, y_new, mode_new.astype(jnp.int32), m_new, piece_new, status,
                          stats)

    final = jax.lax.while_loop(cond, body, init)
    status = jnp.where(
        (final.status == Status.SUCCESS) & (final.t < t1 - tol), Status.MAX_SEGMENTS,
        final.status,
    ).astype(jnp.int32)
    y1 = jnp.where(status == Status.SUCCESS, final.y, jnp.nan)
    return y1, final.mode, status, final.stats


def _is_concrete(*xs):
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def _span_periods(model, t0, t1) -> float:
    """Mesh periods spanned by [t0, t1] when known before tracing (sizes the segment budget)."""
    if not _is_concrete(t0, t1, model.nu):
        return 1.0
    nu = np.max(np.asarray(model.nu))
    return max(1.0, (float(np.max(np.asarray(t1))) - float(np.min(np.asarray(t0)))) * nu
               / (2 * np.pi))


def _check_state(y0, name="y0", *, n: int):
    """Refuse a state whose last axis is not the model's `n` states, or that is not finite."""
    arr = y0 if isinstance(y0, jax.core.Tracer) else np.asarray(y0, dtype=float)
    if arr.shape[-1:] != (n,):
        what = " = (x, v)" if n == 2 else " (the model's n_state)"
        raise ValueError(f"{name} must have shape ({n},){what}; got shape {arr.shape}")
    if not isinstance(arr, jax.core.Tracer) and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {arr.tolist()} is not finite; allowed: a finite state")


def _as_state(y0):
    y0 = jnp.asarray(y0)
    if not jnp.issubdtype(y0.dtype, jnp.floating):
        y0 = y0.astype(jax.dtypes.canonicalize_dtype(jnp.float64))
    return y0


def _warn_dtype(y0, rtol):
    if jnp.result_type(y0) == jnp.float32 and rtol < 1e-6:
        warnings.warn(
            f"integrating in float32 with rtol={rtol}: below ~1e-6 float32 fails silently; "
            "enable float64 with jax.config.update('jax_enable_x64', True)",
            stacklevel=3,
        )


# ---------------------------------------------------------------------------------------------
# The flow state and stepping


class FlowState(eqx.Module):
    """The state of a flow between calls: time, state, contact mode, status and work so far.

    Start one with `FlowState.start(model, t0, y0)` and step it with `gearjax.advance`; the
    contact mode (which flank is in contact, a model's internal index) is carried along, so a
    chain of `advance` calls integrates exactly like one flow over the whole span (with extra
    restarts at the intermediate times). A failed state stays failed: its `y` is NaN and later
    `advance` calls do no work on it. A pytree: `jit`, `vmap`, `jax.jacfwd` and `lax.scan` it.

    **Fields:**

    - `t`: the time of the state.
    - `y`: the state `(x, v)`, NaN after a failure.
    - `mode`: the contact mode at `t` (the model's `initial_mode`, then what the flow found).
    - `status`: `gearjax.Status` code, 0 while successful.
    - `stats`: the `FlowStats` summed over every `advance` since `start`.
    """

    t: Float[Array, ""]
    y: Float[Array, " 2"]
    mode: Int[Array, "..."]
    status: Int[Array, ""]
    stats: FlowStats

    @classmethod
    def start(cls, model: AbstractPiecewiseModel, t0, y0) -> "FlowState":
        """A fresh flow state: `y0` at `t0`, its contact mode from `model.initial_mode`.

        **Arguments:**

        - `model`: a gearjax model.
        - `t0`: the start time.
        - `y0`: the state, shape `(model.n_state,)` (`(x, v)` for the one-mesh models), finite.

        **Returns:** a `FlowState` with status 0 and zero work counters.

        The model's values are checked (`model.check()`), as at every entry point.
        """
        return _start(checked_model(model), t0, y0)

    @property
    def ok(self):
        """`status == Status.SUCCESS` (a boolean array shaped like `status`)."""
        return self.status == Status.SUCCESS


def _start(model, t0, y0) -> FlowState:
    """`FlowState.start` without the model's check (for gearjax's own loops, whose entry point
    checked the model: a continuation's corrector may step a parameter past its range)."""
    _check_state(y0, n=model.n_state)
    y0 = _as_state(y0)
    t0 = jnp.asarray(t0, y0.dtype)
    return FlowState(t0, y0, jnp.asarray(model.initial_mode(t0, y0), jnp.int32),
                     jnp.zeros((), jnp.int32), FlowStats.zeros())


def _advance(model, cfg: _Config, state: FlowState, t1) -> FlowState:
    """The masked flow of `state` to `t1` (no checks; jit/vmap/jacfwd-compatible).

    A failed state is not integrated (an empty span, from zeros instead of its NaNs: no work,
    an idle member under `vmap`); it stays failed with NaN states.
    """
    y = state.y
    t1 = jnp.asarray(t1, y.dtype)
    failed = state.status != Status.SUCCESS
    y_in = jnp.where(failed, jnp.zeros_like(y), y)
    t_to = jnp.where(failed, state.t, t1)
    y1, mode1, st, sta = _flow(model, cfg, state.t, t_to, y_in, state.mode)
    status1 = jnp.where(failed, state.status, st).astype(jnp.int32)
    y1 = jnp.where(status1 == Status.SUCCESS, y1, jnp.nan)
    return FlowState(t1, y1, mode1, status1, state.stats + sta)


_advance_jit = eqx.filter_jit(_advance)


def _resolve(options, span_periods) -> _Config:
    """`options` (IntegrationOptions or None) resolved for a call of `span_periods` periods;
    a `_Config` (already resolved, from inside gearjax) passes through."""
    if isinstance(options, _Config):
        return options
    return merge_options(options).config(span_periods)


def advance(model: AbstractPiecewiseModel, state: FlowState, t1,
            options: IntegrationOptions | None = None) -> FlowState:
    r"""Integrate a `FlowState` on to time `t1` (the flow map $\varphi_{t \to t_1}$ as a step).

    The contact mode is carried in the state, so stepping `start -> t_a -> t_b` equals one
    flow `start -> t_b` whenever `t_a` is a breakpoint of the stiffness (bit for bit, tested),
    and differs only by the extra restart at `t_a` otherwise. A failed state (status != 0) stays
    failed: NaN state, its status kept, no work done. Pure JAX: jit-, vmap-, `lax.scan`- and
    forward-mode-differentiable (`jax.jacfwd` in `state.y` or in the model's array fields).

    **Arguments:**

    - `model`: the gearjax model the state belongs to.
    - `state`: a `FlowState` (from `FlowState.start` or an earlier `advance`).
    - `t1`: the end time, `t1 >= state.t`.
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`). Its `max_segments`,
      when None, is sized by the span `t1 - state.t` if that is known before tracing, else
      for one mesh period: inside `jit` over long spans use `options.for_span(periods)`.

    **Returns:** the `FlowState` at `t1` (work counters summed).

    The model's values are checked (`model.check()`: a ValueError for concrete values, an
    `equinox.error_if` at run time for traced ones), as at every entry point.
    """
    return _advance_to(checked_model(model), state, t1, options)


def _advance_to(model, state, t1, options=None) -> FlowState:
    """`advance` without the model's check (see `_start`)."""
    if not isinstance(state, FlowState):
        raise ValueError(f"state = {state!r} is not a FlowState; allowed: "
                         "gearjax.FlowState.start(model, t0, y0) or the result of advance")
    if _is_concrete(t1, state.t):
        t1_ = np.asarray(t1, dtype=float)
        if not (np.all(np.isfinite(t1_)) and np.all(t1_ >= np.asarray(state.t, dtype=float))):
            raise ValueError(f"t1 = {t1!r} is out of range; allowed: finite t1 >= state.t = "
                             f"{np.asarray(state.t).tolist()!r}")
    cfg = _resolve(options, _span_periods(model, state.t, t1))
    return _advance_jit(model, cfg, state, t1)


def flow(model: AbstractPiecewiseModel, t0, t1, y0, *, options: IntegrationOptions | None = None,
         solver=None, rtol=None, atol=None, max_steps=None, max_segments=None,
         refine_events=None):
    r"""The flow map $\varphi_{t_0 \to t_1}(y_0)$ of a gear model (exact or smoothed).

    Pure JAX: jit-, vmap- and forward-mode-differentiable (`jax.jacfwd` in `y0` gives the
    state-transition matrix; in the model's array fields, parameter sensitivities).

    **Arguments:**

    - `model`: a gearjax model.
    - `t0`, `t1`: start and end times, `t1 >= t0`.
    - `y0`: initial state, shape `(model.n_state,)` (`(x, v)` for the one-mesh models).
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`: Tsit5 at
      rtol = atol = 1e-9, the one set of defaults of gearjax). Its fields: the solver, the
      tolerances of the PID step-size controller, `max_steps` (step budget of each segment),
      `max_segments` (budget of segments, breakpoints + contact switches, in this call) and
      `refine_events` (re-integrate to each located event; default: on except for Tsit5 and
      Dopri5, whose dense output is accurate enough).
    - `solver`, `rtol`, `atol`, `max_steps`, `max_segments`, `refine_events`: shorthands that
      override the fields of `options` of the same name (None: from `options`).

    **Returns:** `(y1, status, stats)`: the state at `t1` (NaN if the solve failed), the status
    (`gearjax.Status`, 0 on success) and a `FlowStats`.

    Needs float64 for tolerances below ~1e-6. The model's values are checked
    (`model.check()`): out-of-range concrete values raise a ValueError naming the parameter;
    traced ones (inside `jit`/`vmap`/`jax.jacfwd`) raise at run time through
    `equinox.error_if`.
    """
    model = checked_model(model)
    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                         max_segments=max_segments, refine_events=refine_events)
    _check_state(y0, n=model.n_state)
    y0 = jnp.asarray(y0)
    cfg = opts.config(_span_periods(model, t0, t1))
    t0 = jnp.asarray(t0, y0.dtype)
    t1 = jnp.asarray(t1, y0.dtype)
    return _flow_public(model, cfg, t0, t1, y0)


@eqx.filter_jit
def _flow_public(model, cfg, t0, t1, y0):
    # Jitted so that eager calls do not re-trace the while loop each time (~4 s a call).
    state = FlowState(t0, y0, jnp.asarray(model.initial_mode(t0, y0), jnp.int32),
                      jnp.zeros((), jnp.int32), FlowStats.zeros())
    out = _advance(model, cfg, state, t1)
    return out.y, out.status, out.stats


# ---------------------------------------------------------------------------------------------
# Trajectories


class Solution(eqx.Module):
    """A trajectory: states at requested times, with a status and work counters."""

    ts: Float[Array, " times"]
    ys: Float[Array, "times 2"]
    status: Int[Array, ""]
    stats: FlowStats

    @property
    def ok(self):
        """`status == Status.SUCCESS` (a boolean array shaped like `status`)."""
        return self.status == Status.SUCCESS


@eqx.filter_jit
def _simulate(model, cfg, y0, ts):
    def step(state, t_next):
        state = _advance(model, cfg, state, t_next)
        return state, state.y

    state0 = FlowState(ts[0], y0, jnp.asarray(model.initial_mode(ts[0], y0), jnp.int32),
                       jnp.zeros((), jnp.int32), FlowStats.zeros())
    final, ys = jax.lax.scan(step, state0, ts[1:])
    ys = jnp.concatenate([y0[None], ys], axis=0)
    return Solution(ts, ys, final.status, final.stats)


def _check_times(ts, t0, t1):
    """Output times: a non-empty, finite, non-decreasing 1-D array within [t0, t1]."""
    allowed = f"allowed: increasing times in [t0, t1] = [{t0!r}, {t1!r}]"
    if ts.ndim != 1 or ts.size < 1:
        raise ValueError(f"ts must be a non-empty 1-D array of times; got shape {ts.shape}")
    bad = np.flatnonzero(~np.isfinite(ts))
    if bad.size:
        raise ValueError(f"ts[{bad[0]}] = {float(ts[bad[0]])!r} is not finite; {allowed}")
    bad = np.flatnonzero(np.diff(ts) < 0)
    if bad.size:
        i = bad[0] + 1
        raise ValueError(f"ts[{i}] = {float(ts[i])!r} < ts[{i - 1}] = {float(ts[i - 1])!r}: ts "
                         f"is not increasing; {allowed}")
    bad = np.flatnonzero((ts < t0) | (ts > t1))
    if bad.size:
        raise ValueError(f"ts[{bad[0]}] = {float(ts[bad[0]])!r} is outside [t0, t1] = "
                         f"[{t0!r}, {t1!r}]; {allowed}")


def simulate(model: AbstractPiecewiseModel, y0, t1, ts=None, *, t0=0.0,
             options: IntegrationOptions | None = None, rtol=None, atol=None, solver=None,
             max_steps=None, max_segments=None, refine_events=None, throw=True) -> Solution:
    r"""Integrate a gear model from `t0` to `t1` and return the states at times `ts`.

    The exact model is integrated with every stiffness breakpoint stepped onto and every contact
    switch located and restarted at (see the module documentation); the smoothed model with the
    same solver, breakpoints only.

    **Arguments:**

    - `model`: a gearjax model.
    - `y0`: initial state `(x, v)` at `t0`.
    - `t1`: final time, `t1 > t0`.
    - `ts`: increasing output times in `[t0, t1]`; default `[t0, t1]`. The solver restarts at
      each output time (outputs are exact, not interpolated).
    - `t0`: initial time (default 0).
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`: Tsit5 at
      rtol = atol = 1e-9, the loosest tolerance of the paper, which used 1e-9 to 1e-12); see
      `flow`. An implicit solver such as `diffrax.Kvaerno5` (like the paper's Gear method)
      works too; the models are not stiff, so it is slower.
    - `rtol`, `atol`, `solver`, `max_steps`, `max_segments`, `refine_events`: shorthands that
      override the fields of `options` of the same name (None: from `options`).
    - `throw`: raise `SolveFailedError` if the solve fails (only outside `jit`/`vmap`); with
      `throw=False` failed states are NaN and `status` says why.

    **Returns:** a `Solution` with `ts`, `ys` (float64 with x64 enabled), `status`, `stats`.

    The model's values are checked first (`model.check()`), as at every entry point: a model
    changed with `eqx.tree_at` is refused like a bad constructor argument.
    """
    model = checked_model(model)
    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                         max_segments=max_segments, refine_events=refine_events)
    if _is_concrete(t0) and not np.isfinite(t0):
        raise ValueError(f"t0 = {t0!r} is not finite; allowed: a finite time t0 < t1")
    if not isinstance(t1, jax.core.Tracer) and not (np.isfinite(t1) and t1 > t0):
        raise ValueError(f"t1 = {t1!r} is out of range; allowed: t1 > t0 = {t0!r}")
    _check_state(y0, n=model.n_state)
    y0 = _as_state(y0)
    _warn_dtype(y0, opts.rtol)
    prepend = False
    if ts is None:
        ts = jnp.stack([jnp.asarray(t0, y0.dtype), jnp.asarray(t1, y0.dtype)])
    else:
        if not isinstance(ts, jax.core.Tracer) and _is_concrete(t0, t1):
            _check_times(np.asarray(ts, dtype=float), float(t0), float(t1))
        ts = jnp.asarray(ts, y0.dtype)
        prepend = float(ts[0]) != float(t0)
        if prepend:
            ts = jnp.concatenate([jnp.asarray([t0], y0.dtype), ts])
    span = _span_periods(model, t0, t1)
    per_call = span / max(int(ts.shape[0]) - 1, 1)
    sol = _simulate(model, opts.config(per_call), y0, ts)
    if prepend:
        sol = Solution(sol.ts[1:], sol.ys[1:], sol.status, sol.stats)
    if throw and _is_concrete(sol.status):
        raise_if_failed(sol.status, "simulate")
    return sol


# ---------------------------------------------------------------------------------------------
# Poincaré (stroboscopic) sections


class PoincareSection(eqx.Module):
    r"""Stroboscopic samples $y(t_0 + (n_{transient} + i)\,pT)$, $i = 0..n_{record}-1$.

    `provenance`: what made the section (`gearjax.poincare` sets it: the model's fields, the
    integration options, the call's settings, package versions, backend, date; see
    `gearjax._provenance`), a JSON-serialisable dict; None for sections built inside `jit`. A
    static field: it rides through `jit` and `vmap` unchanged.
    """

    ts: Float[Array, " record"]
    ys: Float[Array, "record 2"]
    status: Int[Array, ""]
    stats: FlowStats
    provenance: dict | None = eqx.field(default=None, static=True)

    @property
    def ok(self):
        """`status == Status.SUCCESS` (a boolean array shaped like `status`)."""
        return self.status == Status.SUCCESS


def poincare_points(model, cfg, y0, n_transient, n_record, every=1, t0=0.0):
    """Pure function behind `poincare` (no checks): returns `PoincareSection`; vmappable.

    `cfg`: an `IntegrationOptions` resolved for one section period (`options.for_span(every)`)
    or the private `_Config` of `IntegrationOptions.config`.
    """
    dtype = y0.dtype
    section = model.period * every
    t0 = jnp.asarray(t0, dtype)
    cfg = _resolve(cfg, every)

    def step(state, i):
        state = _advance(model, cfg, state, t0 + (i + 1) * section)
        return state, state.y

    state = FlowState(t0, y0, jnp.asarray(model.initial_mode(t0, y0), jnp.int32),
                      jnp.zeros((), jnp.int32), FlowStats.zeros())
    state = jax.lax.fori_loop(
        0, n_transient, lambda i, s: step(s, jnp.asarray(i).astype(dtype))[0], state
    )
    first = state.y
    idx = (n_transient + jnp.arange(n_record - 1)).astype(dtype)
    state, ys = jax.lax.scan(step, state, idx)
    ys = jnp.concatenate([first[None], ys], axis=0)
    ts = t0 + (n_transient + jnp.arange(n_record)).astype(dtype) * section
    return PoincareSection(ts, ys, state.status, state.stats)


_poincare_jit = eqx.filter_jit(poincare_points)


def poincare(model: AbstractPiecewiseModel, y0, n_transient: int, n_record: int, *, every: int = 1,
             t0: float = 0.0, options: IntegrationOptions | None = None, rtol=None, atol=None,
             solver=None, max_steps=None, max_segments=None, refine_events=None,
             throw=True, engine: str | None = None) -> PoincareSection:
    r"""Stroboscopic Poincaré section of a gear model, from one initial state or a batch.

    Returns the states at $t = t_0 + (n_{transient} + i)\,pT$, $i = 0, \dots, n_{record}-1$,
    with $T = 2\pi/\nu$ and $p$ = `every` (use `every = z` for a Müller model whose per-tooth
    errors repeat every $z$ mesh periods). Implemented as a scan of the one-period flow map (one
    solve chain per period, restarting exactly on the section), so the transient is never stored
    and the samples are exact, not interpolated.

    **Arguments:**

    - `model`, `y0`: the model and the initial state at `t0`, `(n_state,)`; or a batch of
      initial states `(batch, n_state)` (basins of attraction, coexisting orbits), integrated
      on the lane engine (`gearjax.sweep`'s; `engine="diffrax"`: the reference path,
      vmapped).
    - `n_transient`: section periods discarded first (>= 0).
    - `n_record`: section points returned (>= 1).
    - `every`: mesh periods per section period (>= 1).
    - `options`, `rtol`, `atol`, `solver`, `max_steps`, `max_segments`, `refine_events`: the
      integration options, as in `simulate`.
    - `throw`: raise `SolveFailedError` on failure (outside `jit`), as in `simulate`; for a
      batch, naming the failed members.
    - `engine`: for a batch, `"lanes"` (default) or `"diffrax"`; one state always runs on the
      diffrax path (the reference engine; differentiable with `jax.jacfwd`).

    **Returns:** a `PoincareSection` with `ts` `(n_record,)`, `ys` `(n_record, n_state)`, `status`,
    `stats`; for a batch every field gets a leading batch axis (on the lane engine
    `stats.num_segments` is 0: it has no segments). Failed solves give NaN points and a
    nonzero status. The model's values are checked first (`model.check()`).
    """
    model = checked_model(model)
    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                         max_segments=max_segments, refine_events=refine_events)
    for name, val, lo in (("n_transient", n_transient, 0), ("n_record", n_record, 1),
                          ("every", every, 1)):
        check_count(name, val, lo)
    _check_state(y0, n=model.n_state)
    if engine not in (None, "lanes", "diffrax"):
        raise ValueError(f"engine = {engine!r} is not an engine; allowed: None, 'lanes' or "
                         "'diffrax'")
    if np.ndim(y0) == 2:
        from ._sweep import batched_poincare

        sec = batched_poincare(model, y0, int(n_transient), int(n_record), int(every), t0,
                               opts, engine or "lanes")
        if throw:
            raise_if_failed(sec.status, "poincare")
        return dataclasses.replace(sec, provenance=provenance(
            model, opts, entry="poincare", n_transient=n_transient, n_record=n_record,
            every=every, t0=t0, engine=engine or "lanes", batch=int(np.shape(y0)[0])))
    if engine == "lanes":
        raise ValueError("engine = 'lanes' needs a batch of initial states y0 (batch, "
                         "n_state); one state runs on the diffrax path")
    y0 = _as_state(y0)
    _warn_dtype(y0, opts.rtol)
    # t0 and n_transient are traced (no recompilation when they change); n_record sets a shape.
    sec = _poincare_jit(model, opts.config(every), y0, jnp.asarray(n_transient), int(n_record),
                        int(every), jnp.asarray(t0, y0.dtype))
    if throw and _is_concrete(sec.status):
        raise_if_failed(sec.status, "poincare")
    return dataclasses.replace(sec, provenance=provenance(
        model, opts, entry="poincare", n_transient=n_transient, n_record=n_record, every=every,
        t0=t0, engine="diffrax", y0=y0))
