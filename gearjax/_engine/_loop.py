r"""The lean batched Poincaré engine: one flat `lax.while_loop` over lanes.

See `docs/engine.md` for the design and the measurements behind it. In short:

- `lanes` members are integrated at once; each lane holds one member's whole state (time,
  state, stiffness piece, contact mode, period index, step size, status, work counters) and is
  advanced by one fused Runge-Kutta step per iteration of the inner `while_loop` (vmapped over
  lanes, no `lax.cond` inside). When a lane's member is done the inner loop exits and an outer
  loop writes that member's results and refills the lane from the queue.
- Steps are clipped onto the model's time breakpoints (`piece_offsets`), so every mesh period
  and every section time is stepped onto exactly.
- A contact switch is a downward zero crossing of one of the model's `event_conditions` across
  an accepted step, or (a grazing contact) a condition that is positive at both ends of the step
  but negative at the minimum of its dense output on the step (found from the cubic Hermite fit
  of the condition and two Newton iterations on the dense output's derivative). The switching
  time is located by a fixed number of always-executed, safeguarded (bracketed) Newton
  iterations on the dense output; the tangent of the located time is the implicit-function one.
  Methods whose dense output is only the cubic Hermite polynomial step onto the located time
  again (`Method.redo_events`).
- The step-size controller is diffrax's PID controller in its default I form (safety 0.9,
  factors within [0.2, 10]) on the max norm; its proposals are under `stop_gradient`, so
  `jax.jvp`/`jax.jacfwd` through the engine give the derivatives of the section points.
- Every operation is per lane: a member's result does not depend on the lane count or on its
  batch neighbours (tested bit for bit).
"""

import functools
import threading

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .._custom_types import Array, Float, Int
from .._integrate import check_count, check_tolerance
from .._models._base import period_and_piece as _period_and_piece
from .._status import Status
from . import _method
from ._trig import with_fast_trig

_NEWTON_EVENT_ITERATIONS = 4
_GRAZE_ITERATIONS = 1
# A located switch is accepted when its condition is below this (in the condition's units, x
# for the gear models): a switch placed 1e-9 off the boundary changes the state by O(1e-18),
# the vector field being continuous there.
_EVENT_TOL = 1e-9

_FACTOR_MIN, _FACTOR_MAX, _SAFETY = 0.2, 10.0, 0.9
# Section points are kept in this many slots per lane and written to the output by the outer
# loop when a lane's slots are full: a scatter inside the step loop cost ~200 ns per
# lane-iteration (XLA on CPU expands it into a loop over the lanes), 40% of the step.
_BUF_SLOTS = 8


class Sections(eqx.Module):
    """Output of `run_sections`: section points and per-member status and work counters."""

    ys: Float[Array, "batch record state"]
    status: Int[Array, " batch"]
    num_accepted_steps: Int[Array, " batch"]
    num_rejected_steps: Int[Array, " batch"]
    num_events: Int[Array, " batch"]
    # Lyapunov exponents (descending) and their block spread, `(batch, n)`; None unless
    # `lyapunov=True`.
    exponents: Float[Array, "batch state"] | None = None
    spread: Float[Array, "batch state"] | None = None

    @property
    def num_steps(self):
        return self.num_accepted_steps + self.num_rejected_steps

    @property
    def ok(self):
        return self.status == Status.SUCCESS


class _Lanes(eqx.Module):
    member: Int[Array, " lanes"]
    t: Float[Array, " lanes"]
    y: Float[Array, "lanes state"]
    # Mesh period of the stiffness piece, and section periods completed since t0 (the same
    # when t0 = 0).
    m: Int[Array, " lanes"]
    j: Int[Array, " lanes"]
    piece: Int[Array, " lanes"]
    mode: Int[Array, "lanes ..."]
    h: Float[Array, " lanes"]
    h_save: Float[Array, " lanes"]
    pending: Int[Array, " lanes"]
    status: Int[Array, " lanes"]
    n_acc: Int[Array, " lanes"]
    n_rej: Int[Array, " lanes"]
    n_ev: Int[Array, " lanes"]
    done: Array
    # Section points not yet written out: a few slots per lane, flushed by the outer loop.
    buf: Float[Array, "lanes slots state"]
    buf_idx: Int[Array, "lanes slots"]
    n_buf: Int[Array, " lanes"]
    # Tangent mode only (None otherwise): the tangents of y along the n basis vectors of the
    # tangent space (columns of `dy`), re-orthonormalised every mesh period, the accumulated
    # logs of the growth factors (`lsum`) and the running statistics of their block sums
    # (`lstat`, see `_block_stats`); for methods that re-step onto a located switch also the
    # tangents of t and h (`dt`, `dh`; None otherwise).
    dt: Float[Array, "lanes state"] | None = None
    dy: Float[Array, "lanes state state"] | None = None
    dh: Float[Array, "lanes state"] | None = None
    lsum: Float[Array, "lanes state"] | None = None
    lstat: Float[Array, "lanes 4 state"] | None = None


# The per-member state kept between two runs of the engine (`_run_core(start=...)`).
_KEEP = ("t", "y", "m", "j", "piece", "mode", "h", "h_save", "pending", "status", "n_acc", "n_rej",
         "n_ev")


class _Config(eqx.Module):
    method: _method.Method = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    n_record: int = eqx.field(static=True)
    every: int = eqx.field(static=True)
    lanes: int = eqx.field(static=True)
    fast_trig: bool = eqx.field(static=True)
    # Tangent mode: Lyapunov exponents over `window` mesh periods from period `lyap_start`
    # (traced), in `n_blocks` blocks of `block_size` periods; n_blocks = 0: no tangents.
    window: int = eqx.field(static=True, default=0)
    n_blocks: int = eqx.field(static=True, default=0)
    block_size: int = eqx.field(static=True, default=0)


def _model_fns(model_static, cfg):
    """The model's segment functions with the lane's array leaves as explicit arguments."""

    def vf(leaves, t, y, mode, piece, tp):
        return eqx.combine(leaves, model_static).segment_vector_field(t, y, mode, piece, tp)

    def conds(leaves, t, y, mode, piece, tp):
        return eqx.combine(leaves, model_static).event_conditions(t, y, mode, piece, tp)

    if cfg.fast_trig:
        vf, conds = with_fast_trig(vf), with_fast_trig(conds)
    return vf, conds


def _scale(cfg, y0, y1):
    return cfg.atol + cfg.rtol * jnp.maximum(jnp.abs(y0), jnp.abs(y1))


def _initial_step(cfg, f, t0, y0):
    """diffrax's `_select_initial_step` (Hairer, Norsett, Wanner II.4) on the max norm."""
    f0 = f(t0, y0)
    scale = cfg.atol + jnp.abs(y0) * cfg.rtol
    d0 = jnp.max(jnp.abs(y0 / scale))
    d1 = jnp.max(jnp.abs(f0 / scale))
    small = (d0 < 1e-5) | (d1 < 1e-5)
    h0 = jnp.where(small, 1e-6, 0.01 * d0 / jnp.where(small, 1.0, d1))
    f1 = f(t0 + h0, y0 + h0 * f0)
    d2 = jnp.max(jnp.abs((f1 - f0) / scale)) / h0
    max_d = jnp.maximum(d1, d2)
    h1 = jnp.where(max_d <= 1e-15, jnp.maximum(1e-6, h0 * 1e-3),
                   (0.01 / jnp.where(max_d <= 1e-15, 1.0, max_d)) ** (1 / cfg.method.error_order))
    return lax.stop_gradient(jnp.minimum(100 * h0, h1))


def _materialize(tree):
    """Values computed once and stored, not recomputed by every fusion that reads them.

    XLA on CPU fuses cheap elementwise producers into each of their consumers, recomputing them
    there; the lane step has one consumer fusion per output field, so its decision chain was
    computed ~15 times over (measured: 4x the multiplies of the jaxpr, ~1.7 us per
    lane-iteration). `lax.optimization_barrier` does not stop this on CPU; a reduction does
    (it ends a fusion): the maximum of each value and the smallest element of its dtype is the
    value itself, bit for bit (NaN included), with the tangent passed through.

    All leaves of one shape go through ONE variadic reduction, so XLA emits them as one
    multi-output fusion that computes their shared producers once: with one reduction per
    leaf, every leaf's fusion recomputed the chain the leaves had in common (measured: six
    copies of a 130-op chain for the located condition's bracket, 20% of the step's
    operations).
    """
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    leaves = [jnp.asarray(x) for x in leaves]
    groups = {}
    for i, x in enumerate(leaves):
        groups.setdefault(x.shape, []).append(i)
    out = list(leaves)
    for idx in groups.values():
        res = _reduce_identity(tuple(leaves[i] for i in idx))
        for i, r in zip(idx, res):
            out[i] = r
    return jax.tree_util.tree_unflatten(treedef, out)


def _low(dtype):
    if dtype == jnp.bool_:
        return False
    if jnp.issubdtype(dtype, jnp.floating):
        return -np.inf
    return np.iinfo(dtype).min


@jax.custom_jvp
def _reduce_identity(xs):
    """`xs` (a tuple of same-shape arrays) through one variadic max-reduction over a stacked
    axis of length two (`[x, lowest]`): the values unchanged, bit for bit."""
    dtypes = [x.dtype for x in xs]
    ops = tuple(jnp.stack([x, jnp.full_like(x, _low(x.dtype))]) for x in xs)
    inits = tuple(jnp.asarray(_low(d), d) for d in dtypes)

    def comb(a, b):
        return tuple(jnp.logical_or(p, q) if d == jnp.bool_ else jnp.maximum(p, q)
                     for p, q, d in zip(a, b, dtypes))

    return tuple(lax.reduce(ops, inits, comb, (0,)))


@_reduce_identity.defjvp
def _reduce_identity_jvp(primals, tangents):
    (xs,), (ts,) = primals, tangents
    return _reduce_identity(xs), ts


def _select(index, values):
    """`values[index]` for a short static list, as a chain of selects (no gather)."""
    out = values[-1]
    for k in range(len(values) - 2, -1, -1):
        out = jnp.where(index == k, values[k], out)
    return out


def _locate(g_dg, a0, ga, b0, gb, n_iter):
    """First downward zero of a scalar `g` on the bracket `[a0, b0]` (`g(a0) = ga > 0 >= gb =
    g(b0)`) by safeguarded Newton: a regula-falsi start, then `n_iter` always-executed Newton
    steps, each replaced by the regula-falsi point of the current bracket when it leaves the
    bracket (bisection when that stalls). `g_dg(th) -> (g, g')`. Returns the last iterate
    (under `stop_gradient`; the caller adds the implicit-function tangent) and the final
    bracket width."""
    sg = lax.stop_gradient

    def falsi(a, b, ga, gb):
        denom = ga - gb
        frac = jnp.where(denom > 0, ga / jnp.where(denom > 0, denom, 1.0), 0.5)
        # Keep away from the ends (regula falsi stalls on one side of a curved function).
        return a + jnp.clip(frac, 0.01, 0.99) * (b - a)

    a, b = a0, b0
    th = sg(falsi(a, b, ga, gb))
    for _ in range(n_iter):
        gt, dgt = g_dg(th)
        gt, dgt = sg(gt), sg(dgt)
        pos = gt > 0
        a = jnp.where(pos, th, a)
        ga = jnp.where(pos, gt, ga)
        b = jnp.where(pos, b, th)
        gb = jnp.where(pos, gb, gt)
        th_n = th - gt / dgt
        bad = ~((th_n >= a) & (th_n <= b))
        # An exact zero stays put (a Newton step from it would be flagged as leaving).
        th = jnp.where(gt == 0, th, jnp.where(bad, falsi(a, b, ga, gb), th_n))
        th, a, b, ga, gb = _materialize((th, a, b, ga, gb))
    return th, b - a


def _lane_step(cfg, model_static, t0, n_transient, stop, max_steps, leaves, s: _Lanes,
               with_aux=False):
    """One fused step of one lane; returns the new lane state (a section point reached is put
    in the lane's next free slot). With `with_aux`, also the step's record that
    `_y_tangent_step` needs: `(new, aux)`.

    Written without reductions or gathers over the small static axes (state components, event
    conditions, pieces): under vmap each of those ends an XLA fusion, and the loop's cost is
    the number of fusions (measured: 83 fusions per iteration cost ~2 us per lane-iteration).
    """
    meth = cfg.method
    sg = lax.stop_gradient
    model = eqx.combine(leaves, model_static)
    vf, conds = _model_fns(model_static, cfg)
    dtype = s.y.dtype
    period = model.period
    offsets = model.piece_offsets()
    n_pieces = offsets.shape[0] - 1
    mf = s.m.astype(dtype)
    tp = mf * period
    ends = [tp + offsets[k + 1] for k in range(n_pieces - 1)] + [(mf + 1) * period]
    t_piece = _select(s.piece, ends)
    # The next section time t0 + (j + 1) T: with t0 = 0 bit-identical to the period end
    # (m + 1) T, so both are landed on at once.
    t_sec = t0 + (s.j + 1).astype(dtype) * period
    t_end = jnp.minimum(t_piece, t_sec)
    remaining = t_end - s.t
    pending = s.pending >= 0
    h_free = jnp.where(pending, s.h, sg(s.h))
    clip = h_free >= remaining
    h = jnp.where(clip, remaining, h_free)

    def f(t, y):
        return vf(leaves, t, y, s.mode, s.piece, tp)

    def scale_fn(z):
        return cfg.atol + cfg.rtol * jnp.abs(z)

    f0 = f(s.t, s.y)
    y1, err, fs, newton_ok, zs = _method.rk_step(meth, f, s.t, s.y, h, f0, scale_fn)
    f1 = fs[-1] if meth.last_stage_is_solution else f(s.t + h, y1)
    # Materialise the step once: otherwise XLA duplicates the (cheap, elementwise) stage chain
    # into every fusion that reads it (measured: 4x the multiplies of the jaxpr, 2 us per
    # lane-iteration). The stage points too, which the tangent step (`_y_tangent_step`)
    # reads: it reads only stored values of the primal.
    y1, err, fs, f1, newton_ok, zs = _materialize((y1, err, fs, f1, newton_ok, zs[1:]))
    zs = [s.y] + list(zs)
    scaled = _method.max_over(jnp.abs(err) / _scale(cfg, s.y, y1))
    finite = _method.all_finite(y1) & jnp.isfinite(scaled)
    scaled = jnp.where(finite & newton_ok, scaled, jnp.inf)
    accept = scaled < 1.0
    safe = jnp.where((scaled > 0) & jnp.isfinite(scaled), scaled, 1.0)
    raw = _SAFETY * safe ** (-1.0 / meth.error_order)
    raw = jnp.where(scaled == 0, _FACTOR_MAX, jnp.where(jnp.isfinite(scaled), raw, 0.0))
    factor = sg(jnp.clip(raw, jnp.where(accept, 1.0, _FACTOR_MIN),
                         jnp.where(accept, _FACTOR_MAX, _SAFETY)))

    coeffs = _materialize(_method.dense_coeffs(meth, s.y, y1, h, fs, f1))

    def y_at(th):
        return _method.dense_eval(s.y, coeffs, th)

    def g_all(th):
        return conds(leaves, s.t + th * h, y_at(th), s.mode, s.piece, tp)

    n_ev = model.n_events
    event = jnp.zeros((), bool)
    event_ok = jnp.ones((), bool)
    theta_e = jnp.ones((), dtype)
    j_star = jnp.zeros((), jnp.int32)
    if n_ev > 0:
        one = jnp.ones((), dtype)
        g0 = conds(leaves, s.t, s.y, s.mode, s.piece, tp)
        g1 = conds(leaves, s.t + h, y1, s.mode, s.piece, tp)
        _, dg0 = jax.jvp(g_all, (jnp.zeros((), dtype),), (one,))
        _, dg1 = jax.jvp(g_all, (one,), (one,))
        g0, g1, dg0, dg1 = _materialize((g0, g1, dg0, dg1))
        # Per condition: is there a downward crossing on the step, on which bracket [a, b],
        # and a first estimate of where (regula falsi). Only the earliest candidate is then
        # located by Newton (locating every condition costs E times as much).
        key_best = jnp.full((), 2.0, dtype)
        j_star = jnp.zeros((), jnp.int32)
        a_star, b_star, ga_star, gb_star = 0 * one, one, one, -one
        at_start_star = jnp.zeros((), bool)
        any_flag = jnp.zeros((), bool)
        for j in range(n_ev):
            a0, b0, c0, d1_ = g0[j], g1[j], dg0[j], dg1[j]
            # The stationary point of the condition's cubic Hermite fit on the step (its
            # minimum when the condition starts decreasing, its maximum when it starts
            # increasing), refined by one Newton step on the dense output's derivative, and
            # the condition there.
            ca = 2 * a0 + c0 - 2 * b0 + d1_
            cb = -3 * a0 - 2 * c0 + 3 * b0 - d1_
            disc = cb * cb - 3 * ca * c0
            sq = jnp.sqrt(jnp.maximum(disc, 0.0))

            def safe_div(n, d):
                return n / jnp.where(d == 0, 1.0, d)

            pos = cb >= 0
            r_min = jnp.where(pos, -safe_div(c0, cb + sq), safe_div(sq - cb, 3 * ca))
            r_max = jnp.where(pos, -safe_div(cb + sq, 3 * ca), safe_div(c0, sq - cb))
            den_ok = jnp.where(pos, jnp.where(c0 < 0, cb + sq, ca) != 0,
                               jnp.where(c0 < 0, ca, sq - cb) != 0)
            decreasing = c0 < 0
            th_s = jnp.where(decreasing, r_min, r_max)
            valid = (disc > 0) & den_ok & (th_s > 0) & (th_s < 1)
            th_s = sg(jnp.clip(jnp.where(valid, th_s, 0.5), 0.0, 1.0))

            def dg_j(th, j=j):
                return jax.jvp(g_all, (th,), (one,))[1][j]

            for _ in range(_GRAZE_ITERATIONS):
                d1, d2 = jax.jvp(dg_j, (th_s,), (one,))
                curv_ok = jnp.where(decreasing, d2 > 0, d2 < 0)
                th_s = sg(jnp.clip(jnp.where(curv_ok, th_s - safe_div(d1, d2), th_s), 0, 1))
            th_s = _materialize(th_s)
            g_s = sg(g_all(th_s)[j])
            inside = (th_s > 0) & (th_s < 1) & valid
            # Started inside: a crossing at the end, or (grazing) a dip below zero inside the
            # step, whose first crossing lies before the minimum.
            dip = inside & decreasing & (g_s < 0)
            # Started on the boundary (just after a switch, within rounding of it) moving in:
            # a crossing at the end lies after the condition's maximum; with no positive
            # maximum the trajectory never entered and switches back at once.
            peak = inside & ~decreasing & (g_s > 0)
            started_in = a0 > 0
            cross = jnp.where(started_in, (b0 < 0) | dip, b0 < 0)
            flag = accept & cross & (s.pending != j)
            at_start = ~started_in & ~((c0 > 0) & peak)
            a = jnp.where(started_in, 0 * one, th_s)
            ga = jnp.where(started_in, a0, g_s)
            b = jnp.where(started_in & dip, th_s, one)
            gb = jnp.where(started_in & dip, g_s, b0)
            denom = ga - gb
            est = jnp.where(at_start, 0.0, a + jnp.where(denom > 0, safe_div(ga, denom), 0.5)
                            * (b - a))
            key = jnp.where(flag, sg(est), 2.0)
            take = key < key_best
            key_best = jnp.where(take, key, key_best)
            j_star = jnp.where(take, j, j_star).astype(jnp.int32)
            a_star = jnp.where(take, a, a_star)
            b_star = jnp.where(take, b, b_star)
            ga_star = jnp.where(take, ga, ga_star)
            gb_star = jnp.where(take, gb, gb_star)
            at_start_star = jnp.where(take, at_start, at_start_star)
            any_flag = any_flag | flag
            key_best, j_star, a_star, b_star, ga_star, gb_star, at_start_star, any_flag = (
                _materialize((key_best, j_star, a_star, b_star, ga_star, gb_star,
                              at_start_star, any_flag)))

        def g_dg(th):
            g, dg = jax.jvp(g_all, (th,), (one,))
            return _select(j_star, [g[k] for k in range(n_ev)]), _select(
                j_star, [dg[k] for k in range(n_ev)])

        at_start = at_start_star
        th, width = _locate(g_dg, sg(a_star), ga_star, sg(b_star), gb_star,
                            _NEWTON_EVENT_ITERATIONS)
        g_fin = g_all(th)
        _, dg_fin = jax.jvp(g_all, (sg(th),), (one,))
        g_fin, dg_fin = _materialize((g_fin, dg_fin))
        gt = _select(j_star, [g_fin[k] for k in range(n_ev)])
        dgt = _select(j_star, [dg_fin[k] for k in range(n_ev)])
        converged = (jnp.abs(sg(gt)) <= _EVENT_TOL) | (width * jnp.abs(h) <= 1e-14 * (
            jnp.abs(s.t) + period))
        # The located time's tangent is the implicit-function one, -dg/g' (primal unchanged).
        th = th - (gt - sg(gt)) / sg(jnp.where(dgt == 0, 1.0, dgt))
        th = jnp.where(at_start, 0.0, th)
        converged = converged | at_start
        # Another condition already below zero at the located time crossed first (two
        # switches in one step): not located here; the step is shortened instead (below).
        others_ok = jnp.ones((), bool)
        for k in range(n_ev):
            others_ok = others_ok & ((k == j_star) | (sg(g_fin[k]) >= 0) | (g0[k] <= 0))
        event, theta_e, event_ok = any_flag, th, converged
        ev_aux = dict(at_start=at_start, dgt=sg(dgt), j_star=j_star)
        # A location that did not converge is retried on a step half as long (the dense
        # output is then closer to linear); only on a vanishing step is it a failure.
        retry = any_flag & ~converged & (jnp.abs(h) > 1e-9 * period)
        shorten = (any_flag & ~others_ok) | retry
        theta_e = jnp.where(retry, 1.0, theta_e)
        event_ok = converged | retry
    else:
        shorten = jnp.zeros((), bool)

    # Materialise the step's decisions once: each output field of the lane is its own fusion,
    # and XLA would otherwise recompute the whole decision chain in every one of them
    # (measured: ~15 copies, 1.7 us per lane-iteration instead of ~0.2).
    accept, event, shorten, theta_e, j_star, event_ok, factor, clip, h, t_end, t_piece, t_sec = (
        _materialize((accept, event, shorten, theta_e, j_star, event_ok, factor,
                      clip, h, t_end, t_piece, t_sec)))
    # A step whose located switch is preceded by another condition's is redone shorter.
    accept = accept & ~shorten
    event = event & ~shorten
    landed = accept & clip & ~event
    switch_pending = accept & pending & ~event
    if meth.redo_events:
        t_acc = jnp.where(clip, t_end, s.t + h)
        y_acc = y1
        move = accept & ~event
    else:
        t_acc = jnp.where(event, s.t + theta_e * h, jnp.where(clip, t_end, s.t + h))
        y_acc = jnp.where(event, y_at(theta_e), y1)
        move = accept
    t_new = jnp.where(move, t_acc, s.t)
    y_new = jnp.where(move, y_acc, s.y)
    # Read by several output fields (state, section slots, status): computed once (measured:
    # without, ~200 ns more per lane-iteration).
    t_new, y_new = _materialize((t_new, y_new))
    mode = s.mode
    if n_ev > 0:
        if meth.redo_events:
            mask_p = jnp.stack([s.pending == k for k in range(n_ev)])
            mode = jnp.where(switch_pending, model.next_mode(mode, mask_p), mode)
        else:
            mask_e = jnp.stack([j_star == k for k in range(n_ev)])
            mode = jnp.where(accept & event, model.next_mode(mode, mask_e), mode)
    # Breakpoints, periods, sections.
    hit_piece = landed & (t_piece <= t_sec)
    hit_sec = landed & (t_sec <= t_piece)
    piece_n = s.piece + 1
    wrap = piece_n >= n_pieces
    m_n = jnp.where(wrap, s.m + 1, s.m)
    piece_n = jnp.where(wrap, 0, piece_n).astype(jnp.int32)
    if n_ev > 0:
        entered = model.enter_piece(t_new, y_new, mode, piece_n, m_n.astype(dtype) * period)
        mode = jnp.where(hit_piece, entered, mode)
    mode = mode.astype(s.mode.dtype)
    piece_new = jnp.where(hit_piece, piece_n, s.piece)
    m_new = jnp.where(hit_piece, m_n, s.m)
    j_n = s.j + 1
    j_new = jnp.where(hit_sec, j_n, s.j)
    on_section = hit_sec & (j_n % cfg.every == 0)
    rec = j_n // cfg.every - n_transient
    record = on_section & (rec >= 0) & (rec < cfg.n_record)
    # The member is done on landing at the end of mesh period `stop` (the last section point,
    # or the end of the Lyapunov window, or the end of a first stage).
    finished = hit_sec & (j_n == stop)
    # Step sizes (proposals carry no tangent; a re-step onto a located switch does).
    h_plain = factor * sg(h)
    h_plain = jnp.where(landed, jnp.maximum(h_plain, sg(h_free)), h_plain)
    h_plain = jnp.where(shorten, 0.5 * sg(theta_e * h), h_plain)
    if meth.redo_events:
        redo = accept & event
        h_next = jnp.where(redo, theta_e * h, jnp.where(switch_pending, s.h_save, h_plain))
        h_save = jnp.where(redo, h_plain, s.h_save)
        pending_new = jnp.where(redo, j_star, -1).astype(jnp.int32)
        n_acc = s.n_acc + (accept & ~redo).astype(jnp.int32)
        n_rej = s.n_rej + (~accept | redo).astype(jnp.int32)
        n_evt = s.n_ev + switch_pending.astype(jnp.int32)
    else:
        h_next = h_plain
        h_save = s.h_save
        pending_new = jnp.full_like(s.pending, -1)
        n_acc = s.n_acc + accept.astype(jnp.int32)
        n_rej = s.n_rej + (~accept).astype(jnp.int32)
        n_evt = s.n_ev + (accept & event).astype(jnp.int32)
    status = s.status
    status = jnp.where(accept & event & ~event_ok, Status.SOLVER_FAILED, status)
    status = jnp.where((status == Status.SUCCESS) & ~_method.all_finite(y_new),
                       Status.NONFINITE, status)
    status = jnp.where((status == Status.SUCCESS) & ~finished & (n_acc + n_rej >= max_steps),
                       Status.MAX_STEPS, status)
    done = finished | (status != Status.SUCCESS)
    slot = (jnp.arange(_BUF_SLOTS, dtype=jnp.int32) == s.n_buf) & record
    buf = jnp.where(slot[:, None], y_new[None, :], s.buf)
    buf_idx = jnp.where(slot, rec, s.buf_idx).astype(jnp.int32)
    n_buf = s.n_buf + record.astype(jnp.int32)
    new = _Lanes(s.member, t_new, y_new, m_new.astype(jnp.int32), j_new.astype(jnp.int32),
                 piece_new.astype(jnp.int32),
                 mode, h_next, h_save, pending_new, status.astype(jnp.int32), n_acc, n_rej,
                 n_evt, done, buf, buf_idx, n_buf, s.dt, s.dy, s.dh, s.lsum, s.lstat)
    # Lanes that are done keep their state.
    new = jax.tree_util.tree_map(lambda old, nw: jnp.where(s.done, old, nw), s, new)
    if not with_aux:
        return new
    aux = dict(h=sg(h), zs=zs, coeffs=coeffs, tp=tp, move=move, event=event,
               theta=sg(theta_e))
    if n_ev > 0:
        aux.update(ev_aux)
    return new, aux


def _y_tangent_step(cfg, model_static, leaves, s: _Lanes, new: _Lanes, aux):
    """The tangents of y (columns of `s.dy`) through one step of a method that continues from
    its dense output at a located switch (`not redo_events`), synchronised to the fixed time
    `new.t`: the step's variational equation written out.

    In y-only tangent mode the step's start time and size carry no tangent (the proposals are
    under `stop_gradient`; a clipped step ends on a fixed breakpoint). Then, with `dK_i` the
    tangents of the stage derivatives, `dK_i = J(t_i, Y_i) (dy0 + h sum_j a_ij dK_j)`:

    - a rejected step (or a lane that is done) keeps `dy0`;
    - an accepted step without a switch gives `dy0 + h sum_i b_i dK_i`;
    - a step ending on a located switch at `theta` gives the dense output's tangent there plus
      the located time's: `d theta = -(grad g . dy(theta)) / g'(theta)` (the implicit-function
      tangent, zero for a switch at the step's start), `t_new = t + theta h`, and the state at
      the fixed time `t_new` is perturbed by `dy(theta) + d theta (y_theta(theta) - h f_new)`.

    These are the tangents `jax.linearize` of `_lane_step` gave (the same formulas, tested
    against it and against `lyapunov_spectrum`), at a fraction of the cost.
    """
    meth = cfg.method
    model = eqx.combine(leaves, model_static)
    vf, conds = _model_fns(model_static, cfg)
    h, tp = aux["h"], aux["tp"]
    n_ev = model.n_events
    ys = aux["zs"]
    theta = aux["theta"]
    if n_ev > 0:
        # The located switch's time and state are the new ones where a switch was taken
        # (elsewhere unused): read from the primal, not recomputed.
        t_e, y_e = new.t, new.y
        # d/dtheta of the dense output at theta.
        _, y_th = jax.jvp(lambda th: _method.dense_eval(s.y, aux["coeffs"], th), (theta,),
                          (jnp.ones_like(theta),))
        f_new = vf(leaves, new.t, new.y, new.mode, new.piece,
                   new.m.astype(s.y.dtype) * model.period)
        slope = y_th - h * f_new
        j_star, dgt = aux["j_star"], aux["dgt"]
        dgt = jnp.where(dgt == 0, 1.0, dgt)

    def column(dy0):
        dks = []
        for i in range(meth.stages):
            inc = _method._comb(meth.a[i][:i], dks)
            dyi = dy0 if inc is None else dy0 + h * inc
            ti = s.t + meth.c[i] * h
            dks.append(jax.jvp(lambda y, ti=ti: vf(leaves, ti, y, s.mode, s.piece, tp),
                               (ys[i],), (dyi,))[1])
        dy1 = dy0 + h * _method._comb(meth.b, dks)
        if n_ev > 0:
            # The dense output is linear in (y0, stages): its coefficients from the stage
            # tangents are the tangents of its coefficients.
            dye = _method.dense_eval(dy0, _method.dense_coeffs(meth, dy0, None, h, dks, None),
                                     theta)
            dg = jax.jvp(lambda y: conds(leaves, t_e, y, s.mode, s.piece, tp), (y_e,),
                         (dye,))[1]
            dth = jnp.where(aux["at_start"], 0.0,
                            -_select(j_star, [dg[k] for k in range(n_ev)]) / dgt)
            dy1 = jnp.where(aux["event"], dye + dth * slope, dy1)
        return jnp.where(aux["move"] & ~s.done, dy1, dy0)

    return jax.vmap(column, in_axes=1, out_axes=1)(s.dy)


def _orthonormalize(dy):
    """Modified Gram-Schmidt on the columns of a small `(n, n)` matrix, unrolled: the
    orthonormal columns and the logs of the diagonal of R."""
    n = dy.shape[-1]
    cols = [dy[:, c] for c in range(n)]
    qs, logs = [], []
    for c in range(n):
        v = cols[c]
        for q in qs:
            v = v - _method.sum_over(q * v) * q
        r = jnp.sqrt(_method.sum_over(v * v))
        qs.append(v / jnp.where(r > 0, r, 1.0))
        logs.append(jnp.log(r))
    return jnp.stack(qs, axis=-1), jnp.stack(logs)


def _lane_step_tangent(cfg, model_static, t0, n_transient, stop, max_steps, lyap_start, leaves,
                       s: _Lanes):
    """`_lane_step` with the tangents along the lane's n basis vectors carried through
    (forward mode, the same primal operations), re-orthonormalised at the end of every mesh
    period of the Lyapunov window, whose growth logs are accumulated."""

    if not cfg.method.redo_events:
        # Tangents of y only, synchronised after the step: a perturbation (dt, dy) of the
        # state at time t_new (dt from a located switch time) equals, to first order, the
        # perturbation dy - f(t_new, y_new) dt at the fixed time t_new (the vector field is
        # continuous across a contact switch; at a stiffness breakpoint dt = 0). So no
        # tangent of t or h is carried, and the stages need no t-derivatives of the forcing
        # and the stiffness (measured: 1650 -> 1000-1200 ns CPU per member-step of the
        # tangent stage, 256 members, one device, Tsit5; exponents equal to 1e-8).
        # The tangent of the step is written out (`_y_tangent_step`) rather than obtained
        # by `jax.linearize` of the whole lane step, whose linearised decision machinery
        # (graze detection, bracketing, selects) cost ~4x a plain step.
        new_full, aux = _lane_step(cfg, model_static, t0, n_transient, stop, max_steps,
                                   leaves, s, with_aux=True)
        dy = _y_tangent_step(cfg, model_static, leaves, s, new_full, aux)
        dt, dh = s.dt, s.dh
    else:
        # A re-step onto a located switch carries the switch time in its step size: the
        # tangents of (t, y, h) are carried through.
        def prim(t, y, h):
            q = eqx.tree_at(lambda z: (z.t, z.y, z.h), s, (t, y, h))
            out = _lane_step(cfg, model_static, t0, n_transient, stop, max_steps, leaves, q)
            return (out.t, out.y, out.h), out

        _, lin, new_full = jax.linearize(prim, s.t, s.y, s.h, has_aux=True)
        dt, dy, dh = jax.vmap(lin, in_axes=(0, 1, 0), out_axes=(0, 1, 0))(s.dt, s.dy, s.dh)
    # A completed mesh period (the period counter moved on): inside the window, Gram-Schmidt
    # and the logs of the growth factors.
    k = s.j - lyap_start
    qr_now = (new_full.j != s.j) & (k >= 0) & (k < cfg.window) & ~s.done
    q, logs = _orthonormalize(dy)
    dy = jnp.where(qr_now, q, dy)
    lsum = jnp.where(qr_now, s.lsum + logs, s.lsum)
    lstat = _block_stats(cfg, s.lstat, logs, qr_now, k)
    return eqx.tree_at(lambda z: (z.dt, z.dy, z.dh, z.lsum, z.lstat), new_full,
                       (dt, dy, dh, lsum, lstat), is_leaf=lambda x: x is None)


def _block_stats(cfg, lstat, logs, qr_now, k):
    """The block statistics after window period `k` (when `qr_now`) with growth logs `logs`.

    `lstat = (current block's sum, shift K, sum of (X_b - K), sum of (X_b - K)^2)` over the
    completed blocks' sums `X_b`, with `K = X_0` (the shift keeps the variance free of
    cancellation). Four per-lane values per exponent instead of one per block: updating an
    `(n_blocks, n)` array by a select chain every step cost ~25 ns per member-step (10 blocks
    against 1, measured), a tenth of a tangent step.
    """
    cur, shift, s1, s2 = lstat[0], lstat[1], lstat[2], lstat[3]
    in_blk = qr_now & (k // cfg.block_size < cfg.n_blocks)
    cur = jnp.where(in_blk, cur + logs, cur)
    end = in_blk & ((k + 1) % cfg.block_size == 0)
    shift = jnp.where(end & (k + 1 == cfg.block_size), cur, shift)
    d = cur - shift
    s1 = jnp.where(end, s1 + d, s1)
    s2 = jnp.where(end, s2 + d * d, s2)
    cur = jnp.where(end, 0.0, cur)
    return jnp.stack([cur, shift, s1, s2])


def _lane_init(cfg, model_static, t0, leaves, member, y0):
    model = eqx.combine(leaves, model_static)
    vf, _ = _model_fns(model_static, cfg)
    dtype = y0.dtype
    t0 = jnp.asarray(t0, dtype)
    mode0 = model.initial_mode(t0, y0)
    m0, piece0 = _period_and_piece(model, t0)
    tp = m0 * model.period

    def f(t, y):
        return vf(leaves, t, y, mode0, piece0, tp)

    h0 = _initial_step(cfg, f, t0, y0)
    z = jnp.zeros((), jnp.int32)
    return _Lanes(member, t0, y0, m0.astype(jnp.int32), z, piece0,
                  jnp.asarray(mode0, jnp.int32), h0, h0,
                  jnp.full((), -1, jnp.int32), z, z, z, z, jnp.zeros((), bool),
                  jnp.zeros((_BUF_SLOTS,) + y0.shape, dtype),
                  jnp.full((_BUF_SLOTS,), cfg.n_record, jnp.int32), z)


def _where_lanes(mask, a, b):
    def sel(x, y):
        return jnp.where(jnp.reshape(mask, mask.shape + (1,) * (x.ndim - 1)), x, y)

    return jax.tree_util.tree_map(sel, a, b)


def _tangent_init(cfg, n_state, dtype):
    """The tangent fields of a fresh lane: the identity basis, zero logs (`dt`, `dh` only for
    methods that re-step onto a located switch)."""
    if cfg.n_blocks == 0:
        return dict(dt=None, dy=None, dh=None, lsum=None, lstat=None)
    z = jnp.zeros((n_state,), dtype)
    th = z if cfg.method.redo_events else None
    return dict(dt=th, dy=jnp.eye(n_state, dtype=dtype), dh=th, lsum=z,
                lstat=jnp.zeros((4, n_state), dtype))


def _run_core(cfg: _Config, model_static, batched_leaves, y0, n_valid, t0, n_transient, stop,
              max_steps, lyap_start, start=None):
    """The engine on one device. `stop` (traced): the section period (mesh periods counted
    from `t0`) at whose end a member is done; `lyap_start` (traced): the first section period
    of the Lyapunov window (tangent mode); `start`: optional per-member lane state (`_KEEP`
    fields, `(batch, ...)`) to continue from instead of starting at `t0` (a second stage).
    Returns `(Sections, final)` with `final` the per-member `_KEEP` state at the end. Only
    the first `n_valid` (traced) members are run; the rest of the batch is padding (so that
    batch sizes within one power of two share one compiled program)."""
    n_batch, n_state = y0.shape
    n_lanes = cfg.lanes
    dtype = y0.dtype
    R = cfg.n_record
    tangent = cfg.n_blocks > 0

    def gather(tree, member):
        idx = jnp.minimum(member, n_batch - 1)
        return jax.tree_util.tree_map(lambda a: a[idx], tree)

    def fresh_lanes(lane_leaves, member):
        if start is None:
            lanes = jax.vmap(functools.partial(_lane_init, cfg, model_static, t0))(
                lane_leaves, member, gather(y0, member))
        else:
            kept = gather(start, member)
            zeros = jnp.zeros((n_lanes,), jnp.int32)
            lanes = _Lanes(member=member, done=jnp.zeros((n_lanes,), bool),
                           buf=jnp.zeros((n_lanes, _BUF_SLOTS, n_state), dtype),
                           buf_idx=jnp.full((n_lanes, _BUF_SLOTS), R, jnp.int32), n_buf=zeros,
                           **kept)
        tan = jax.vmap(lambda _: _tangent_init(cfg, n_state, dtype))(member)
        return eqx.tree_at(lambda q: (q.dt, q.dy, q.dh, q.lsum, q.lstat), lanes,
                           (tan["dt"], tan["dy"], tan["dh"], tan["lsum"], tan["lstat"]),
                           is_leaf=lambda x: x is None)

    init_member = jnp.full((n_lanes,), n_batch, jnp.int32)
    lane_leaves = gather(batched_leaves, init_member)
    lanes = fresh_lanes(lane_leaves, init_member)
    lanes = eqx.tree_at(lambda q: q.done, lanes, jnp.ones((n_lanes,), bool))
    pts = jnp.full((n_batch, R, n_state), jnp.nan, dtype)
    keep = {k: jnp.zeros((n_batch,) + getattr(lanes, k).shape[1:], getattr(lanes, k).dtype)
            for k in _KEEP}
    if tangent:
        keep["lsum"] = jnp.zeros((n_batch, n_state), dtype)
        keep["lstat"] = jnp.zeros((n_batch, 4, n_state), dtype)

    def write_out(lanes, keep):
        idx = jnp.where(lanes.done, lanes.member, n_batch)
        return {k: v.at[idx].set(getattr(lanes, k), mode="drop") for k, v in keep.items()}

    if tangent:
        step = jax.vmap(functools.partial(_lane_step_tangent, cfg, model_static, t0,
                                          n_transient, stop, max_steps, lyap_start))
    else:
        step = jax.vmap(functools.partial(_lane_step, cfg, model_static, t0, n_transient,
                                          stop, max_steps))

    def flush(lanes, pts):
        idx = jnp.where(lanes.buf_idx < R, lanes.member[:, None], n_batch)
        pts = pts.at[idx, lanes.buf_idx].set(lanes.buf, mode="drop")
        lanes = eqx.tree_at(lambda q: (q.buf_idx, q.n_buf), lanes,
                            (jnp.full_like(lanes.buf_idx, R), jnp.zeros_like(lanes.n_buf)))
        return lanes, pts

    def inner_cond(carry):
        lanes, _, pts, ptr = carry
        waiting = jnp.any(lanes.done) & (ptr < n_valid)
        full = jnp.any(lanes.n_buf >= _BUF_SLOTS)
        return jnp.any(~lanes.done) & ~waiting & ~full

    def inner_body(carry):
        lanes, lane_leaves, pts, ptr = carry
        return step(lane_leaves, lanes), lane_leaves, pts, ptr

    def outer_cond(carry):
        lanes, _, _, ptr, _ = carry
        return jnp.any(~lanes.done) | (ptr < n_valid)

    def outer_body(carry):
        lanes, lane_leaves, pts, ptr, keep = carry
        lanes, pts = flush(lanes, pts)
        keep = write_out(lanes, keep)
        free = lanes.done
        cand = ptr + jnp.cumsum(free.astype(jnp.int32), dtype=jnp.int32) - 1
        refill = free & (cand < n_valid)
        member = jnp.where(refill, cand, lanes.member).astype(jnp.int32)
        ptr = ptr + jnp.sum(refill.astype(jnp.int32), dtype=jnp.int32)
        new_leaves = gather(batched_leaves, member)
        lane_leaves = _where_lanes(refill, new_leaves, lane_leaves)
        lanes = _where_lanes(refill, fresh_lanes(lane_leaves, member), lanes)
        if start is None:
            # With no transient the first point is the initial state.
            idx = jnp.where(refill & (n_transient == 0), member, n_batch)
            pts = pts.at[idx, 0].set(lanes.y, mode="drop")
        # A member already at its last period (no transient, one point) is done at once.
        # (Or one that failed in a first stage.)
        already = refill & ((lanes.j == stop) | (lanes.status != Status.SUCCESS))
        lanes = eqx.tree_at(lambda q: q.done, lanes, lanes.done | already)
        lanes, lane_leaves, pts, ptr = lax.while_loop(
            inner_cond, inner_body, (lanes, lane_leaves, pts, ptr))
        return lanes, lane_leaves, pts, ptr, keep

    carry = (lanes, lane_leaves, pts, jnp.zeros((), jnp.int32), keep)
    lanes, lane_leaves, pts, ptr, keep = lax.while_loop(outer_cond, outer_body, carry)
    lanes, pts = flush(lanes, pts)
    keep = write_out(lanes, keep)
    status = keep["status"]
    pts = jnp.where((status == Status.SUCCESS)[:, None, None], pts, jnp.nan)
    return Sections(pts, status, keep["n_acc"], keep["n_rej"], keep["n_ev"]), keep


_run = jax.jit(_run_core, static_argnums=(0, 1))


@functools.lru_cache(maxsize=16)
def _sharded_runner(cfg, model_static, devices):
    """`_run_core` on every device of `devices` (one engine per device), compiled once."""
    from jax.sharding import PartitionSpec as P

    mesh = jax.make_mesh((len(devices),), ("b",), axis_types=(jax.sharding.AxisType.Auto,),
                         devices=devices)

    @jax.jit
    def run(leaves, y0, n_valid, t0, n_transient, stop, max_steps, lyap_start, start):
        def local(lv, y, nv, st):
            return _run_core(cfg, model_static, lv, y, nv[0], t0, n_transient, stop, max_steps,
                             lyap_start, st)

        return jax.shard_map(local, mesh=mesh, in_specs=(P("b"), P("b"), P("b"), P("b")),
                             out_specs=P("b"), check_vma=False)(leaves, y0, n_valid, start)

    return run


def _is_traced(*trees):
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(trees))


def _execute(cfg, static, leaves, y0, scalars, start, devices, period):
    """Queue the members (longest simulated time first, interleaved across devices), run one
    stage of the engine, and return `(Sections, final)` in the members' original order."""
    n_batch = y0.shape[0]
    n_dev = len(devices)
    # The queue runs longest-expected first (the longest simulated time, n periods of T), so
    # that the last members to finish are short ones and the lanes stay busy; members are then
    # interleaved across devices (queue position q on device q mod D). Each device's block is
    # padded to `_bucket` members (the padding is never run), so that batch sizes within one
    # power of two share one compiled program. The order changes no member's result (each lane
    # is independent).
    if isinstance(period, jax.core.Tracer):
        queue = np.arange(n_batch)
    else:
        queue = np.argsort(-np.asarray(period, float).reshape(n_batch), kind="stable")
    per = _bucket(-(-n_batch // n_dev))
    take = np.zeros(n_dev * per, int)
    inverse = np.empty(n_batch, int)
    n_valid = np.zeros(n_dev, np.int32)
    for d in range(n_dev):
        q = np.arange(d, n_batch, n_dev)
        n_valid[d] = q.size
        take[d * per: d * per + q.size] = queue[q]
        inverse[queue[q]] = d * per + np.arange(q.size)

    def permute(tree):
        return jax.tree_util.tree_map(lambda a: a[take], tree)

    def unpermute(out):
        return jax.tree_util.tree_map(lambda a: jnp.asarray(a[inverse]), out)

    leaves_q, y0_q, start_q = permute(leaves), y0[take], permute(start)
    if n_dev == 1:
        return unpermute(_run(cfg, static, leaves_q, y0_q, jnp.int32(n_valid[0]), *scalars,
                              start_q))
    if _is_traced(y0, leaves, start):
        # Under a transformation (jit, jvp): one sharded program.
        return unpermute(_sharded_runner(cfg, static, devices)(
            leaves_q, y0_q, jnp.asarray(n_valid), *scalars, start_q))
    # Concrete inputs: one call per device, each dispatched and waited for by its own host
    # thread. (Measured on a 2-core CPU: asynchronous calls on two host devices issued from
    # one thread ran one after the other, 0.97 s against 0.48 s for one device's share; from
    # two threads they ran side by side, 0.54 s. A shard_map over the two devices ran them
    # one after the other too.) Each device's program is also compiled in its own thread.
    outs = [None] * n_dev

    def one(d):
        dev = devices[d]
        part = slice(d * per, (d + 1) * per)

        def put(tree):
            return jax.device_put(jax.tree_util.tree_map(lambda a: a[part], tree), dev)

        try:
            res = _run(cfg, static, put(leaves_q), put(y0_q),
                       jax.device_put(jnp.int32(n_valid[d]), dev),
                       *jax.device_put(scalars, dev), put(start_q))
            outs[d] = (True, jax.tree_util.tree_map(np.asarray, res))
        except BaseException as e:  # re-raised in the calling thread
            outs[d] = (False, e)

    # Daemon threads, joined with a timeout: an interrupt (Ctrl-C) reaches the caller at once
    # (a sweep then keeps its finished chunks) instead of after the devices' runs end.
    threads = [threading.Thread(target=one, args=(d,), daemon=True) for d in range(n_dev)]
    for th in threads:
        th.start()
    for th in threads:
        while th.is_alive():
            th.join(0.05)
    for ok, res in outs:
        if not ok:
            raise res
    out = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *(res for _, res in outs))
    return unpermute(out)


def _bucket(k):
    """Members per device padded to a power of two (at least 2)."""
    return 1 << max(int(k) - 1, 1).bit_length()


def _exponents(final, cfg, period, status):
    """Exponents (descending) and block spread from the accumulated logs, as
    `gearjax.lyapunov_spectrum` computes them from its per-period logs."""
    tau = jnp.reshape(period, (-1, 1))
    exps = final["lsum"] / (cfg.window * tau)
    nb = cfg.n_blocks
    if nb >= 2:
        # The standard deviation of the block means (ddof 1) from the shifted sums.
        s1, s2 = final["lstat"][:, 2], final["lstat"][:, 3]
        var = jnp.maximum(s2 - s1 * s1 / nb, 0.0) / (nb - 1)
        spread = jnp.sqrt(var) / (cfg.block_size * tau) / np.sqrt(nb)
    else:
        spread = jnp.full_like(exps, jnp.nan)
    order = jnp.argsort(-exps, axis=1)
    exps = jnp.take_along_axis(exps, order, axis=1)
    spread = jnp.take_along_axis(spread, order, axis=1)
    ok = (status == Status.SUCCESS)[:, None]
    return jnp.where(ok, exps, jnp.nan), jnp.where(ok, spread, jnp.nan)


def _default_max_steps(n_transient, n_record, every):
    return 4096 * every * (n_transient + n_record) + 4096


def run_sections(models, y0, n_transient: int, n_record: int, *, every: int = 1, solver=None,
                 rtol: float = 1e-9, atol: float = 1e-9, max_steps: int | None = None,
                 lanes: int = 128, fast_trig: bool = True, newton_iterations: int = 2,
                 devices=None, t0=0.0, lyapunov: bool = False, n_blocks: int = 10,
                 lyapunov_periods: int | None = None) -> Sections:
    r"""Stroboscopic Poincaré sections of a batch of models by the lean lane engine.

    **Arguments:**

    - `models`: a gearjax model whose array fields all carry a leading batch axis (as
      `gearjax.sweep` builds them with `eqx.tree_at`; see `batch_models`).
    - `y0`: initial states at $t = t_0$, `(batch, n)`.
    - `n_transient`, `n_record`, `every`: as `gearjax.poincare`: the points are the states at
      $t = t_0 + (n_{transient} + i)\,p\,T$, $i = 0..n_{record} - 1$, $p$ = `every`.
    - `t0`: the initial time, the same for all members (a section time that is not a
      stiffness breakpoint is stepped onto as one more breakpoint).
    - `solver`: a diffrax Runge-Kutta solver whose tableau is used (default `diffrax.Tsit5()`).
    - `rtol`, `atol`: tolerances of the step-size controller (max norm).
    - `max_steps`: step budget per member (accepted + rejected); default
      `4096 * every * (n_transient + n_record) + 4096`.
    - `lanes`: members integrated at once per device (128 was best on a 2-core CPU, measured
      against 64-256; at least 2 are used, and no more than the members per device rounded up
      to a power of two).
    - `fast_trig`: evaluate the model's float64 `cos`/`sin` by the vectorisable polynomials.
    - `newton_iterations`: Newton iterations per implicit stage (ESDIRK solvers).
    - `devices`: devices to run on, one engine (with `lanes` lanes) per device, members
      interleaved across them; default: the default device only. (On CPU, several host
      devices need `--xla_force_host_platform_device_count` before JAX starts.)
    - `lyapunov`: also the Lyapunov spectrum over the `n_record * every` mesh periods from the
      first point, with the block spread over `n_blocks` blocks (as `gearjax.sweep`): the
      transient runs without tangents, then a second stage continues every member from its
      exact state (time, step size, contact mode) with the tangents of the step (forward
      mode, events included) in the lanes and Gram-Schmidt every mesh period. The points are
      those of the plain run. `lyapunov_periods`: the window's length in mesh periods
      instead (it may end before or after the last point).

    **Returns:** `Sections` with `ys` `(batch, n_record, n)` (NaN for failed members),
    `status` (`gearjax.Status`), and the counters `num_accepted_steps`, `num_rejected_steps`
    (a switch re-stepped onto counts one rejected step), `num_events`; with `lyapunov`,
    `exponents` and `spread` `(batch, n)` (NaN for failed members).
    """
    import diffrax

    if solver is None:
        solver = diffrax.Tsit5()
    method = _method.method_of(solver, newton_iterations)
    for name, val, lo in (("n_transient", n_transient, 0), ("n_record", n_record, 1),
                          ("every", every, 1), ("lanes", lanes, 1),
                          ("newton_iterations", newton_iterations, 1)):
        check_count(name, val, lo)
    check_tolerance("rtol", rtol)
    check_tolerance("atol", atol)
    if max_steps is None:
        max_steps = _default_max_steps(n_transient, n_record, every)
    check_count("max_steps", max_steps)
    y0 = jnp.asarray(y0)
    if y0.ndim != 2:
        raise ValueError(f"y0 must have shape (batch, state); got shape {y0.shape}")
    if not jnp.issubdtype(y0.dtype, jnp.floating):
        y0 = y0.astype(jax.dtypes.canonicalize_dtype(jnp.float64))
    n_batch = y0.shape[0]
    leaves, static = eqx.partition(models, eqx.is_array)
    for path, leaf in jax.tree_util.tree_leaves_with_path(leaves):
        if leaf.ndim == 0 or leaf.shape[0] != n_batch:
            raise ValueError(
                f"models field {jax.tree_util.keystr(path)} has shape {leaf.shape}; allowed: a "
                f"leading batch axis of length {n_batch} (y0's batch); use batch_models"
            )
    # At least two lanes: with one, XLA simplifies the size-1 lane axis away and compiles a
    # different (scalar) program whose rounding differs in the last bits (measured: 5e-14 on
    # one member); from two lanes up every lane count gives bit-identical members.
    devices = tuple(devices) if devices is not None else (None,)
    n_dev = len(devices)
    # No more lanes than members per device, rounded up to a power of two: idle lanes still
    # cost every iteration (64 members on 2 devices: 0.37 s at 128 lanes, 0.14 s at 32), and
    # the rounding bounds the number of compiled lane counts (results do not depend on it).
    lanes = min(int(lanes), _bucket(-(-n_batch // n_dev)))
    cfg = _Config(method, float(rtol), float(atol), int(n_record), int(every),
                  max(lanes, 2), bool(fast_trig))
    # n_transient, the stop periods and max_steps are traced: changing them does not
    # recompile.
    n_tr = jnp.asarray(n_transient, jnp.int32)
    budget = jnp.asarray(max_steps, jnp.int32)
    period = models.period
    z = jnp.zeros((), jnp.int32)
    t0 = jnp.asarray(t0, y0.dtype)
    if not lyapunov:
        stop = jnp.asarray((n_transient + n_record - 1) * every, jnp.int32)
        sec, _ = _execute(cfg, static, leaves, y0, (t0, n_tr, stop, budget, z), None, devices,
                          period)
        return sec
    check_count("n_blocks", n_blocks)
    window = int(n_record) * int(every)
    if lyapunov_periods is not None:
        window = check_count("lyapunov_periods", lyapunov_periods)
    nb = min(int(n_blocks), window)
    # The first stage is the plain program (same configuration) stopped at the first point:
    # one compilation serves plain sweeps and Lyapunov transients.
    cfg1 = cfg
    first, kept = _execute(cfg1, static, leaves, y0, (
        t0, n_tr, jnp.asarray(n_transient * every, jnp.int32), budget, z), None, devices, period)
    cfg2 = _Config(method, float(rtol), float(atol), int(n_record), int(every), cfg.lanes,
                   bool(fast_trig), window, nb, window // nb)
    stop = jnp.asarray(max((n_transient + n_record - 1) * every, n_transient * every + window),
                       jnp.int32)
    start = {k: kept[k] for k in _KEEP}
    sec, final = _execute(cfg2, static, leaves, y0, (
        t0, n_tr, stop, budget, jnp.asarray(n_transient * every, jnp.int32)), start, devices,
        period)
    ys = sec.ys.at[:, 0].set(first.ys[:, 0])
    ys = jnp.where((sec.status == Status.SUCCESS)[:, None, None], ys, jnp.nan)
    exps, spread = _exponents(final, cfg2, period, sec.status)
    return Sections(ys, sec.status, sec.num_accepted_steps, sec.num_rejected_steps,
                    sec.num_events, exps, spread)


def batch_models(model, params: dict, n: int | None = None):
    """`model` with the fields named in `params` set to the given `(batch, ...)` arrays and every
    other array field broadcast along a new leading batch axis."""
    arrays = {k: jnp.asarray(v) for k, v in params.items()}
    if n is None:
        n = next(iter(arrays.values())).shape[0]
    leaves, static = eqx.partition(model, eqx.is_array)
    leaves = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (n,) + a.shape), leaves)
    model_b = eqx.combine(leaves, static)
    names = tuple(arrays)
    return eqx.tree_at(lambda m: tuple(getattr(m, k) for k in names), model_b,
                       tuple(arrays[k].astype(getattr(model, k).dtype) for k in names))
