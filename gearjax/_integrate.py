r"""Event-located, breakpoint-aware integration of gear models with diffrax.

The one primitive is the flow map $\varphi_{t_0 \to t_1}$ of `flow`. Everything else (trajectories,
Poincaré maps, sweeps, shooting, Lyapunov exponents, fitting) is built on it.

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
use forward mode (the number of parameters of these models is small).

Float64 is needed for the default tolerances (1e-10): call
`jax.config.update("jax_enable_x64", True)` first.
"""

import warnings

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._custom_types import Array, Float, Int
from ._models._base import AbstractGearModel
from ._status import Status, raise_if_failed


def default_solver() -> diffrax.AbstractSolver:
    """The default solver: `Kvaerno5` (L-stable ESDIRK, order 5) with a Newton root finder.

    Measured on this model (benchmarks/bench_solvers.py): the Newton root finder is several times
    faster than diffrax's default chord iteration, which freezes the Jacobian for a whole step
    and breaks down at the kinks.
    """
    return diffrax.Kvaerno5(root_finder=diffrax.with_stepsize_controller_tols(optx.Newton)())


def _needs_refinement(solver) -> bool:
    """Whether located events should be re-integrated to (see the module documentation).

    Measured on the Sato model at tol 1e-10 over 10 chaotic periods (error against the scipy
    reference): Kvaerno5 (cubic Hermite dense output) 1.5e-5 without, 1.2e-7 with; Dopri8
    1.6e-6 without, 1.6e-8 with; Tsit5 and Dopri5, whose dense output is accurate to the
    method's order, 3e-9 and 6e-9 without, no better with.
    """
    return not isinstance(solver, (diffrax.Tsit5, diffrax.Dopri5))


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


class _Config(eqx.Module):
    solver: diffrax.AbstractSolver
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    max_segments: int = eqx.field(static=True)
    refine_events: bool = eqx.field(static=True)


def check_count(name, value, low=1):
    """Raise a ValueError unless `value` is an integer >= `low` (bools are not counts)."""
    if isinstance(value, (bool, np.bool_)) or not (isinstance(value, (int, np.integer))
                                                   and value >= low):
        raise ValueError(f"{name} = {value!r} is out of range; allowed: integer >= {low}")
    return int(value)


def check_tolerance(name, value):
    """Raise a ValueError unless `value` is a number in (0, 1) (an rtol or atol)."""
    if not (isinstance(value, (int, float)) and not isinstance(value, bool)
            and np.isfinite(value) and 0 < value < 1):
        raise ValueError(f"{name} = {value!r} is out of range; allowed: 0 < {name} < 1")


def make_config(solver=None, rtol=1e-10, atol=1e-10, max_steps=100_000, max_segments=None,
                refine_events=None, *, span_periods=1.0):
    """Validate integration options (before tracing) and bundle them."""
    if solver is None:
        solver = default_solver()
    if not isinstance(solver, diffrax.AbstractSolver):
        raise ValueError(f"solver = {solver!r} is not a diffrax solver; allowed: an instance of "
                         "diffrax.AbstractSolver, e.g. diffrax.Tsit5()")
    check_tolerance("rtol", rtol)
    check_tolerance("atol", atol)
    check_count("max_steps", max_steps)
    if max_segments is None:
        # Enough for every breakpoint plus ~40 contact switches per period.
        max_segments = int(64 * max(1.0, float(span_periods)) + 64)
    check_count("max_segments", max_segments)
    if refine_events is not None and not isinstance(refine_events, (bool, np.bool_)):
        raise ValueError(f"refine_events = {refine_events!r}; allowed: None, True or False")
    if refine_events is None:
        refine_events = _needs_refinement(solver)
    return _Config(solver, float(rtol), float(atol), int(max_steps), int(max_segments),
                   bool(refine_events))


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
    t0s, t1s = jax.lax.stop_gradient(t0), jax.lax.stop_gradient(t1)
    y0 = y0 - model.segment_vector_field(t0s, y0, *args) * (t0 - t0s)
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
    y_end = y_end + model.segment_vector_field(t1s, y_end, *args) * dt1
    return eqx.tree_at(lambda q: (q.ys,), sol, (y_end[None],))


def _period_and_piece(model, t):
    """Index of the mesh period containing `t` and the piece of that period, robust at edges."""
    period = model.period
    offsets = model.piece_offsets()
    tol = 64 * jnp.finfo(t.dtype).eps * jnp.maximum(jnp.abs(t), period)
    m = jnp.floor(t / period)
    # Snap onto a period start when within rounding of it.
    m = jnp.where(t - m * period >= period - tol, m + 1, m)
    m = jnp.where(t - m * period < -tol, m - 1, m)
    c = t - m * period
    piece = jnp.sum((c + tol) >= offsets[1:-1]).astype(jnp.int32)
    return m, piece


class _LoopState(eqx.Module):
    t: Float[Array, ""]
    y: Float[Array, " 2"]
    mode: Int[Array, "..."]
    m: Float[Array, ""]
    piece: Int[Array, ""]
    status: Int[Array, ""]
    stats: FlowStats


def _flow(model: AbstractGearModel, cfg: _Config, t0, t1, y0, mode0):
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


def flow(model: AbstractGearModel, t0, t1, y0, *, solver=None, rtol=1e-10, atol=1e-10,
         max_steps=100_000, max_segments=None, refine_events=None):
    r"""The flow map $\varphi_{t_0 \to t_1}(y_0)$ of a gear model (exact or smoothed).

    Pure JAX: jit-, vmap- and forward-mode-differentiable (`jax.jacfwd` in `y0` gives the
    state-transition matrix; in the model's array fields, parameter sensitivities).

    **Arguments:**

    - `model`: a gearjax model.
    - `t0`, `t1`: start and end times, `t1 >= t0`.
    - `y0`: initial state `(x, v)`, shape `(2,)`.
    - `solver`: a diffrax solver; default `default_solver()` (Kvaerno5 + Newton).
    - `rtol`, `atol`: tolerances of the PID step-size controller.
    - `max_steps`: step budget of each segment.
    - `max_segments`: budget of segments (breakpoints + contact switches) in this call.
    - `refine_events`: re-integrate to each located event (default: True except for Tsit5 and
      Dopri5, whose dense output is accurate enough).

    **Returns:** `(y1, status, stats)`: the state at `t1` (NaN if the solve failed), the status
    (`gearjax.Status`, 0 on success) and a `FlowStats`.

    Needs float64 for tolerances below ~1e-6.
    """
    y0 = jnp.asarray(y0)
    span = _span_periods(model, t0, t1)
    cfg = make_config(solver, rtol, atol, max_steps, max_segments, refine_events,
                      span_periods=span)
    t0 = jnp.asarray(t0, y0.dtype)
    t1 = jnp.asarray(t1, y0.dtype)
    return _flow_public(model, cfg, t0, t1, y0)


@eqx.filter_jit
def _flow_public(model, cfg, t0, t1, y0):
    # Jitted so that eager calls do not re-trace the while loop each time (~4 s a call).
    mode0 = model.initial_mode(jnp.asarray(t0, y0.dtype), y0)
    y1, _, status, stats = _flow(model, cfg, t0, t1, y0, mode0)
    return y1, status, stats


def _is_concrete(*xs):
    return not any(isinstance(x, jax.core.Tracer) for x in xs)


def _span_periods(model, t0, t1) -> float:
    """Mesh periods spanned by [t0, t1] when known before tracing (sizes the segment budget)."""
    if not _is_concrete(t0, t1, model.nu):
        return 1.0
    nu = np.max(np.asarray(model.nu))
    return max(1.0, (float(np.max(np.asarray(t1))) - float(np.min(np.asarray(t0)))) * nu
               / (2 * np.pi))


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


def _check_state(y0, name="y0"):
    arr = y0 if isinstance(y0, jax.core.Tracer) else np.asarray(y0, dtype=float)
    if arr.shape[-1:] != (2,):
        raise ValueError(f"{name} must have shape (2,) = (x, v); got shape {arr.shape}")
    if not isinstance(arr, jax.core.Tracer) and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {arr.tolist()} is not finite; allowed: finite (x, v)")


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


def _masked_flow(model, cfg, t, t_next, y, mode, status, stats):
    """One step of a chain of flows that stops integrating (NaN states) after a failure.

    A failed member's input is replaced by zeros so that no work is spent on NaNs.
    """
    failed = status != Status.SUCCESS
    y_in = jnp.where(failed, jnp.zeros_like(y), y)
    y1, mode1, st, sta = _flow(model, cfg, t, t_next, y_in, mode)
    status1 = jnp.where(failed, status, st)
    y1 = jnp.where(status1 == Status.SUCCESS, y1, jnp.nan)
    return y1, mode1, status1, stats + sta


@eqx.filter_jit
def _simulate(model, cfg, y0, ts):
    mode0 = model.initial_mode(ts[0], y0)

    def step(carry, t_next):
        t, y, mode, status, stats = carry
        y1, mode1, status1, stats1 = _masked_flow(model, cfg, t, t_next, y, mode, status, stats)
        return (t_next, y1, mode1, status1, stats1), y1

    carry0 = (ts[0], y0, mode0, jnp.zeros((), jnp.int32), FlowStats.zeros())
    (_, _, _, status, stats), ys = jax.lax.scan(step, carry0, ts[1:])
    ys = jnp.concatenate([y0[None], ys], axis=0)
    return Solution(ts, ys, status, stats)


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


def simulate(model: AbstractGearModel, y0, t1, ts=None, *, t0=0.0, rtol=1e-10, atol=1e-10,
             solver=None, max_steps=100_000, max_segments=None, refine_events=None,
             throw=True) -> Solution:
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
    - `rtol`, `atol`: tolerances (default 1e-10, the paper used 1e-9 to 1e-12).
    - `solver`: any diffrax solver; default Kvaerno5 with a Newton root finder (implicit, like
      the Gear method of the paper). `diffrax.Tsit5()` or `diffrax.Dopri8()` are faster here.
    - `max_steps`, `max_segments`, `refine_events`: see `flow`.
    - `throw`: raise `SolveFailedError` if the solve fails (only outside `jit`/`vmap`); with
      `throw=False` failed states are NaN and `status` says why.

    **Returns:** a `Solution` with `ts`, `ys` (float64 with x64 enabled), `status`, `stats`.
    """
    if _is_concrete(t0) and not np.isfinite(t0):
        raise ValueError(f"t0 = {t0!r} is not finite; allowed: a finite time t0 < t1")
    if not isinstance(t1, jax.core.Tracer) and not (np.isfinite(t1) and t1 > t0):
        raise ValueError(f"t1 = {t1!r} is out of range; allowed: t1 > t0 = {t0!r}")
    _check_state(y0)
    y0 = _as_state(y0)
    _warn_dtype(y0, rtol)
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
    cfg = make_config(solver, rtol, atol, max_steps, max_segments, refine_events,
                      span_periods=per_call)
    sol = _simulate(model, cfg, y0, ts)
    if prepend:
        sol = Solution(sol.ts[1:], sol.ys[1:], sol.status, sol.stats)
    if throw and _is_concrete(sol.status):
        raise_if_failed(sol.status, "simulate")
    return sol


# ---------------------------------------------------------------------------------------------
# Poincaré (stroboscopic) sections


class PoincareSection(eqx.Module):
    r"""Stroboscopic samples $y(t_0 + (n_{transient} + i)\,pT)$, $i = 0..n_{record}-1$."""

    ts: Float[Array, " record"]
    ys: Float[Array, "record 2"]
    status: Int[Array, ""]
    stats: FlowStats

    @property
    def ok(self):
        """`status == Status.SUCCESS` (a boolean array shaped like `status`)."""
        return self.status == Status.SUCCESS


def poincare_points(model, cfg, y0, n_transient, n_record, every=1, t0=0.0):
    """Pure function behind `poincare` (no checks): returns `PoincareSection`; vmappable."""
    dtype = y0.dtype
    section = model.period * every
    mode0 = model.initial_mode(jnp.asarray(t0, dtype), y0)

    def advance(carry, i):
        y1, mode1, status1, stats1 = _masked_flow(model, cfg, t0 + i * section,
                                                  t0 + (i + 1) * section, *carry)
        return (y1, mode1, status1, stats1), y1

    carry = (y0, mode0, jnp.zeros((), jnp.int32), FlowStats.zeros())
    carry = jax.lax.fori_loop(
        0, n_transient, lambda i, c: advance(c, jnp.asarray(i).astype(dtype))[0], carry
    )
    first = carry[0]
    idx = (n_transient + jnp.arange(n_record - 1)).astype(dtype)
    carry, ys = jax.lax.scan(advance, carry, idx)
    ys = jnp.concatenate([first[None], ys], axis=0)
    ts = t0 + (n_transient + jnp.arange(n_record)).astype(dtype) * section
    _, _, status, stats = carry
    return PoincareSection(ts, ys, status, stats)


_poincare_jit = eqx.filter_jit(poincare_points)


def poincare(model: AbstractGearModel, y0, n_transient: int, n_record: int, *, every: int = 1,
             t0: float = 0.0, rtol=1e-10, atol=1e-10, solver=None, max_steps=100_000,
             max_segments=None, refine_events=None, throw=True) -> PoincareSection:
    r"""Stroboscopic Poincaré section of a gear model.

    Returns the states at $t = t_0 + (n_{transient} + i)\,pT$, $i = 0, \dots, n_{record}-1$,
    with $T = 2\pi/\nu$ and $p$ = `every` (use `every = z` for a Müller model whose per-tooth
    errors repeat every $z$ mesh periods). Implemented as a scan of the one-period flow map (one
    solve chain per period, restarting exactly on the section), so the transient is never stored
    and the samples are exact, not interpolated.

    **Arguments:**

    - `model`, `y0`: the model and the initial state at `t0`.
    - `n_transient`: section periods discarded first (>= 0).
    - `n_record`: section points returned (>= 1).
    - `every`: mesh periods per section period (>= 1).
    - the integration options of `simulate`.

    **Returns:** a `PoincareSection` with `ts` `(n_record,)`, `ys` `(n_record, 2)`, `status`,
    `stats`. Failed solves give NaN points and a nonzero status.
    """
    for name, val, lo in (("n_transient", n_transient, 0), ("n_record", n_record, 1),
                          ("every", every, 1)):
        check_count(name, val, lo)
    _check_state(y0)
    y0 = _as_state(y0)
    _warn_dtype(y0, rtol)
    cfg = make_config(solver, rtol, atol, max_steps, max_segments, refine_events,
                      span_periods=every)
    # t0 and n_transient are traced (no recompilation when they change); n_record sets a shape.
    sec = _poincare_jit(model, cfg, y0, jnp.asarray(n_transient), int(n_record), int(every),
                        jnp.asarray(t0, y0.dtype))
    if throw and _is_concrete(sec.status):
        raise_if_failed(sec.status, "poincare")
    return sec
