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

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .._custom_types import Array, Float, Int
from .._status import Status
from . import _method
from ._trig import with_fast_trig

_NEWTON_EVENT_ITERATIONS = 4
_GRAZE_ITERATIONS = 2
# A located switch is accepted when its condition is below this (in the condition's units, x
# for the gear models): a switch placed 1e-9 off the boundary changes the state by O(1e-18),
# the vector field being continuous there.
_EVENT_TOL = 1e-9

_FACTOR_MIN, _FACTOR_MAX, _SAFETY = 0.2, 10.0, 0.9


class Sections(eqx.Module):
    """Output of `run_sections`: section points and per-member status and work counters."""

    ys: Float[Array, "batch record state"]
    status: Int[Array, " batch"]
    num_accepted_steps: Int[Array, " batch"]
    num_rejected_steps: Int[Array, " batch"]
    num_events: Int[Array, " batch"]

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
    m: Int[Array, " lanes"]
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


class _Config(eqx.Module):
    method: _method.Method = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    n_transient: int = eqx.field(static=True)
    n_record: int = eqx.field(static=True)
    every: int = eqx.field(static=True)
    lanes: int = eqx.field(static=True)
    fast_trig: bool = eqx.field(static=True)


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


def _lane_step(cfg, model_static, leaves, s: _Lanes):
    """One fused step of one lane. Returns the new lane state and `(record index, point)`."""
    meth = cfg.method
    model = eqx.combine(leaves, model_static)
    vf, conds = _model_fns(model_static, cfg)
    dtype = s.y.dtype
    period = model.period
    offsets = model.piece_offsets()
    n_pieces = offsets.shape[0] - 1
    mf = s.m.astype(dtype)
    tp = mf * period
    last_piece = s.piece >= n_pieces - 1
    t_end = jnp.where(last_piece, (mf + 1) * period,
                      tp + offsets[jnp.minimum(s.piece + 1, n_pieces)])
    remaining = t_end - s.t
    pending = s.pending >= 0
    h_free = jnp.where(pending, s.h, lax.stop_gradient(s.h))
    clip = h_free >= remaining
    h = jnp.where(clip, remaining, h_free)

    def f(t, y):
        return vf(leaves, t, y, s.mode, s.piece, tp)

    def scale_fn(z):
        return cfg.atol + cfg.rtol * jnp.abs(z)

    f0 = f(s.t, s.y)
    y1, err, fs, newton_ok = _method.rk_step(meth, f, s.t, s.y, h, f0, scale_fn)
    if meth.last_stage_is_solution:
        f1 = fs[-1]
    else:
        f1 = f(s.t + h, y1)
    scaled = jnp.max(jnp.abs(err) / _scale(cfg, s.y, y1))
    finite = jnp.all(jnp.isfinite(y1)) & jnp.isfinite(scaled)
    scaled = jnp.where(finite & newton_ok, scaled, jnp.inf)
    accept = scaled < 1.0
    safe = jnp.where((scaled > 0) & jnp.isfinite(scaled), scaled, 1.0)
    raw = _SAFETY * safe ** (-1.0 / meth.error_order)
    raw = jnp.where(scaled == 0, _FACTOR_MAX, jnp.where(jnp.isfinite(scaled), raw, 0.0))
    factor = jnp.clip(raw, jnp.where(accept, 1.0, _FACTOR_MIN),
                      jnp.where(accept, _FACTOR_MAX, _SAFETY))
    factor = lax.stop_gradient(factor)

    def y_at(th):
        return _method.dense(meth, s.y, y1, h, fs, f1, th)

    n_ev = model.n_events
    event = jnp.zeros((), bool)
    event_ok = jnp.ones((), bool)
    theta_e = jnp.ones((), dtype)
    j_star = jnp.zeros((), jnp.int32)
    if n_ev > 0:
        idx = jnp.arange(n_ev)

        def g_one(th, j):
            return conds(leaves, s.t + th * h, y_at(th), s.mode, s.piece, tp)[j]

        def g_vec(th):
            return jax.vmap(g_one)(th, idx)

        def dg_vec(th):
            return jax.jvp(g_vec, (th,), (jnp.ones_like(th),))

        zeros = jnp.zeros((n_ev,), dtype)
        ones = jnp.ones((n_ev,), dtype)
        g0 = conds(leaves, s.t, s.y, s.mode, s.piece, tp)
        g1 = conds(leaves, s.t + h, y1, s.mode, s.piece, tp)
        _, dg0 = dg_vec(zeros)
        _, dg1 = dg_vec(ones)
        # Grazing: the minimum of the condition's cubic Hermite fit on the step, refined by
        # Newton on the dense output's derivative, then the condition evaluated there.
        ca = 2 * g0 + dg0 - 2 * g1 + dg1
        cb = -3 * g0 - 2 * dg0 + 3 * g1 - dg1
        cc = dg0
        disc = cb * cb - 3 * ca * cc
        sq = jnp.sqrt(jnp.maximum(disc, 0.0))
        den1 = cb + sq
        den2 = 3 * ca
        th_m = jnp.where(cb >= 0, -cc / jnp.where(den1 == 0, 1.0, den1),
                         (sq - cb) / jnp.where(den2 == 0, 1.0, den2))
        has_min = (disc > 0) & jnp.where(cb >= 0, den1 != 0, den2 != 0)
        th_m = lax.stop_gradient(jnp.clip(jnp.where(has_min, th_m, 0.5), 0.0, 1.0))
        for _ in range(_GRAZE_ITERATIONS):
            d1, d2 = jax.jvp(lambda th: dg_vec(th)[1], (th_m,), (ones,))
            step_ = d1 / jnp.where(d2 > 0, d2, 1.0)
            th_m = lax.stop_gradient(jnp.clip(jnp.where(d2 > 0, th_m - step_, th_m), 0.0, 1.0))
        g_m = g_vec(th_m)
        interior = has_min & (th_m > 0) & (th_m < 1)
        dip = interior & (g_m < 0)
        cross = g1 < 0
        graze = (g0 >= 0) & (g1 >= 0) & dip
        flag = accept & (cross | graze) & (idx != s.pending)
        # Bracket [0, b] of the first downward crossing: b is the dense output's minimum when it
        # dips below zero (the first of possibly several crossings), else the step's end.
        b = lax.stop_gradient(jnp.where(dip, th_m, ones))
        gb = jnp.where(dip, g_m, g1)
        a = zeros
        ga = g0
        at_start = g0 <= 0
        denom = ga - gb
        th = jnp.where(denom > 0, ga / jnp.where(denom > 0, denom, 1.0), 0.5) * b
        th = lax.stop_gradient(jnp.clip(th, 0.0, 1.0))
        th_best = b
        g_best = jnp.abs(gb)
        for _ in range(_NEWTON_EVENT_ITERATIONS):
            gt, dgt = dg_vec(th)
            better = jnp.abs(gt) < g_best
            th_best = jnp.where(better, th, th_best)
            g_best = jnp.where(better, jnp.abs(gt), g_best)
            a = jnp.where(gt > 0, th, a)
            b = jnp.where(gt > 0, b, th)
            th_n = th - gt / dgt
            # Safeguard: a Newton step leaving the bracket (or not finite) is a bisection.
            bad = ~((th_n >= a) & (th_n <= b))
            th = lax.stop_gradient(jnp.where(gt == 0, th, jnp.where(bad, 0.5 * (a + b), th_n)))
        gt, dgt = dg_vec(th)
        better = jnp.abs(gt) < g_best
        th = lax.stop_gradient(jnp.where(better, th, th_best))
        gt, dgt = dg_vec(th)
        converged = (jnp.abs(gt) <= _EVENT_TOL) | ((b - a) * jnp.abs(h) <= 1e-14 * (
            jnp.abs(s.t) + period))
        # The located time's tangent is the implicit-function one, -dg/g' (primal unchanged).
        gt_sg = lax.stop_gradient(gt)
        th = th - (gt - gt_sg) / lax.stop_gradient(jnp.where(dgt == 0, 1.0, dgt))
        th = jnp.where(at_start, 0.0, th)
        converged = converged | at_start
        th_sel = jnp.where(flag, lax.stop_gradient(th), 2.0)
        j_star = jnp.argmin(th_sel).astype(jnp.int32)
        event = jnp.any(flag)
        theta_e = th[j_star]
        event_ok = converged[j_star]

    landed = accept & clip & ~event
    switch_pending = accept & pending & ~event
    # New time and state.
    if meth.redo_events:
        t_acc = jnp.where(clip, t_end, s.t + h)
        y_acc = y1
        move = accept & ~event
    else:
        t_ev = s.t + theta_e * h
        y_ev = y_at(theta_e)
        t_acc = jnp.where(event, t_ev, jnp.where(clip, t_end, s.t + h))
        y_acc = jnp.where(event, y_ev, y1)
        move = accept
    t_new = jnp.where(move, t_acc, s.t)
    y_new = jnp.where(move, y_acc, s.y)
    # Contact mode.
    mode = s.mode
    if n_ev > 0:
        mask_e = jnp.arange(n_ev) == j_star
        mask_p = jnp.arange(n_ev) == s.pending
        switched_e = model.next_mode(mode, mask_e)
        switched_p = model.next_mode(mode, mask_p)
        if meth.redo_events:
            mode = jnp.where(switch_pending, switched_p, mode)
        else:
            mode = jnp.where(accept & event, switched_e, mode)
    # Breakpoints, periods, sections.
    piece_n = s.piece + 1
    wrap = piece_n >= n_pieces
    m_n = jnp.where(wrap, s.m + 1, s.m)
    piece_n = jnp.where(wrap, 0, piece_n).astype(jnp.int32)
    entered = model.enter_piece(t_new, y_new, mode, piece_n, m_n.astype(dtype) * period)
    mode = jnp.where(landed, entered, mode).astype(s.mode.dtype)
    piece_new = jnp.where(landed, piece_n, s.piece)
    m_new = jnp.where(landed, m_n, s.m)
    on_section = landed & wrap & (m_n % cfg.every == 0)
    rec = m_n // cfg.every - cfg.n_transient
    record = on_section & (rec >= 0) & (rec < cfg.n_record)
    finished = record & (rec == cfg.n_record - 1)
    # Step sizes.
    h_plain = factor * lax.stop_gradient(h)
    h_plain = jnp.where(landed, jnp.maximum(h_plain, lax.stop_gradient(h_free)), h_plain)
    if meth.redo_events:
        redo = accept & event
        h_next = jnp.where(redo, theta_e * h, jnp.where(switch_pending, s.h_save, h_plain))
        h_save = jnp.where(redo, h_plain, s.h_save)
        pending_new = jnp.where(redo, j_star, -1).astype(jnp.int32)
    else:
        h_next = h_plain
        h_save = s.h_save
        pending_new = jnp.full_like(s.pending, -1)
    # Status.
    status = s.status
    status = jnp.where(accept & event & ~event_ok, Status.SOLVER_FAILED, status)
    status = jnp.where((status == Status.SUCCESS) & ~jnp.all(jnp.isfinite(y_new)),
                       Status.NONFINITE, status)
    n_acc = s.n_acc + (accept & ~(meth.redo_events & event)).astype(jnp.int32)
    n_rej = s.n_rej + (~accept | (meth.redo_events & event)).astype(jnp.int32)
    n_evt = s.n_ev + ((event & accept & (not meth.redo_events)) | switch_pending & (
        meth.redo_events)).astype(jnp.int32)
    status = jnp.where((status == Status.SUCCESS) & ~finished & (n_acc + n_rej >= cfg.max_steps),
                       Status.MAX_STEPS, status)
    done = finished | (status != Status.SUCCESS)
    new = _Lanes(s.member, t_new, y_new, m_new.astype(jnp.int32), piece_new.astype(jnp.int32),
                 mode, h_next, h_save, pending_new, status.astype(jnp.int32), n_acc, n_rej,
                 n_evt, done)
    # Inactive lanes keep their state.
    new = jax.tree_util.tree_map(lambda a_, b_: jnp.where(
        jnp.reshape(s.done, (1,) * 0) if a_.ndim == 0 else jnp.reshape(
            s.done, (1,) * (a_.ndim)), a_, b_), s, new)
    rec_idx = jnp.where(record & ~s.done, rec, cfg.n_record).astype(jnp.int32)
    return new, rec_idx, y_new


def _lane_init(cfg, model_static, leaves, member, y0):
    model = eqx.combine(leaves, model_static)
    vf, _ = _model_fns(model_static, cfg)
    dtype = y0.dtype
    t0 = jnp.zeros((), dtype)
    mode0 = model.initial_mode(t0, y0)
    piece0 = jnp.zeros((), jnp.int32)

    def f(t, y):
        return vf(leaves, t, y, mode0, piece0, t0)

    h0 = _initial_step(cfg, f, t0, y0)
    z = jnp.zeros((), jnp.int32)
    return _Lanes(member, t0, y0, z, piece0, jnp.asarray(mode0, jnp.int32), h0, h0,
                  jnp.full((), -1, jnp.int32), z, z, z, z, jnp.zeros((), bool))


def _where_lanes(mask, a, b):
    def sel(x, y):
        return jnp.where(jnp.reshape(mask, mask.shape + (1,) * (x.ndim - 1)), x, y)

    return jax.tree_util.tree_map(sel, a, b)


@functools.partial(jax.jit, static_argnums=(0, 1))
def _run(cfg: _Config, model_static, batched_leaves, y0):
    n_batch, n_state = y0.shape
    n_lanes = cfg.lanes
    dtype = y0.dtype
    R = cfg.n_record

    def gather(member):
        idx = jnp.minimum(member, n_batch - 1)
        return jax.tree_util.tree_map(lambda a: a[idx], batched_leaves)

    init_member = jnp.full((n_lanes,), n_batch, jnp.int32)
    lane_leaves = gather(init_member)
    lanes = jax.vmap(functools.partial(_lane_init, cfg, model_static))(
        lane_leaves, init_member, y0[jnp.minimum(init_member, n_batch - 1)])
    lanes = eqx.tree_at(lambda q: q.done, lanes, jnp.ones((n_lanes,), bool))
    pts = jnp.full((n_batch, R, n_state), jnp.nan, dtype)
    zeros_b = jnp.zeros((n_batch,), jnp.int32)
    out = (zeros_b, zeros_b, zeros_b, zeros_b)  # status, accepted, rejected, events

    def write_out(lanes, out):
        status, acc, rej, ev = out
        idx = jnp.where(lanes.done, lanes.member, n_batch)
        return (status.at[idx].set(lanes.status, mode="drop"),
                acc.at[idx].set(lanes.n_acc, mode="drop"),
                rej.at[idx].set(lanes.n_rej, mode="drop"),
                ev.at[idx].set(lanes.n_ev, mode="drop"))

    step = jax.vmap(functools.partial(_lane_step, cfg, model_static))

    def inner_cond(carry):
        lanes, _, pts, ptr = carry
        waiting = jnp.any(lanes.done) & (ptr < n_batch)
        return jnp.any(~lanes.done) & ~waiting

    def inner_body(carry):
        lanes, lane_leaves, pts, ptr = carry
        lanes, rec_idx, y_rec = step(lane_leaves, lanes)
        member = jnp.where(rec_idx < R, lanes.member, n_batch)
        pts = pts.at[member, rec_idx].set(y_rec, mode="drop")
        return lanes, lane_leaves, pts, ptr

    def outer_cond(carry):
        lanes, _, _, ptr, _ = carry
        return jnp.any(~lanes.done) | (ptr < n_batch)

    def outer_body(carry):
        lanes, lane_leaves, pts, ptr, out = carry
        out = write_out(lanes, out)
        free = lanes.done
        cand = ptr + jnp.cumsum(free.astype(jnp.int32)) - 1
        refill = free & (cand < n_batch)
        member = jnp.where(refill, cand, lanes.member).astype(jnp.int32)
        ptr = (ptr + jnp.sum(refill.astype(jnp.int32))).astype(jnp.int32)
        new_leaves = gather(member)
        lane_leaves = _where_lanes(refill, new_leaves, lane_leaves)
        fresh = jax.vmap(functools.partial(_lane_init, cfg, model_static))(
            lane_leaves, member, y0[jnp.minimum(member, n_batch - 1)])
        lanes = _where_lanes(refill, fresh, lanes)
        if cfg.n_transient == 0:
            idx = jnp.where(refill, member, n_batch)
            pts = pts.at[idx, 0].set(lanes.y, mode="drop")
            if R == 1:
                lanes = eqx.tree_at(lambda q: q.done, lanes, lanes.done | refill)
        lanes, lane_leaves, pts, ptr = lax.while_loop(
            inner_cond, inner_body, (lanes, lane_leaves, pts, ptr))
        return lanes, lane_leaves, pts, ptr, out

    carry = (lanes, lane_leaves, pts, jnp.zeros((), jnp.int32), out)
    lanes, lane_leaves, pts, ptr, out = lax.while_loop(outer_cond, outer_body, carry)
    status, acc, rej, ev = write_out(lanes, out)
    pts = jnp.where((status == Status.SUCCESS)[:, None, None], pts, jnp.nan)
    return Sections(pts, status, acc, rej, ev)


def _default_max_steps(n_transient, n_record, every):
    return 4096 * every * (n_transient + n_record) + 4096


def run_sections(models, y0, n_transient: int, n_record: int, *, every: int = 1, solver=None,
                 rtol: float = 1e-9, atol: float = 1e-9, max_steps: int | None = None,
                 lanes: int = 64, fast_trig: bool = True,
                 newton_iterations: int = 2) -> Sections:
    r"""Stroboscopic Poincaré sections of a batch of models by the lean lane engine.

    **Arguments:**

    - `models`: a gearjax model whose array fields all carry a leading batch axis (as
      `gearjax.sweep` builds them with `eqx.tree_at`; see `batch_models`).
    - `y0`: initial states at $t = 0$, `(batch, n)`.
    - `n_transient`, `n_record`, `every`: as `gearjax.poincare`: the points are the states at
      $t = (n_{transient} + i)\,p\,T$, $i = 0..n_{record} - 1$, $p$ = `every`.
    - `solver`: a diffrax Runge-Kutta solver whose tableau is used (default `diffrax.Tsit5()`).
    - `rtol`, `atol`: tolerances of the step-size controller (max norm).
    - `max_steps`: step budget per member (accepted + rejected); default
      `4096 * every * (n_transient + n_record) + 4096`.
    - `lanes`: members integrated at once (~64 was best on a 2-core CPU).
    - `fast_trig`: evaluate the model's float64 `cos`/`sin` by the vectorisable polynomials.
    - `newton_iterations`: Newton iterations per implicit stage (ESDIRK solvers).

    **Returns:** `Sections` with `ys` `(batch, n_record, n)` (NaN for failed members),
    `status` (`gearjax.Status`), and the counters `num_accepted_steps`, `num_rejected_steps`
    (a switch re-stepped onto counts one rejected step), `num_events`.
    """
    import diffrax

    if solver is None:
        solver = diffrax.Tsit5()
    method = _method.method_of(solver, newton_iterations)
    for name, val, lo in (("n_transient", n_transient, 0), ("n_record", n_record, 1),
                          ("every", every, 1), ("lanes", lanes, 1),
                          ("newton_iterations", newton_iterations, 1)):
        if not (isinstance(val, (int, np.integer)) and not isinstance(val, bool) and val >= lo):
            raise ValueError(f"{name} = {val!r} is out of range; allowed: integer >= {lo}")
    for name, tol in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(tol, (int, float)) and np.isfinite(tol) and 0 < tol < 1):
            raise ValueError(f"{name} = {tol!r} is out of range; allowed: 0 < {name} < 1")
    if max_steps is None:
        max_steps = _default_max_steps(n_transient, n_record, every)
    if not (isinstance(max_steps, (int, np.integer)) and max_steps >= 1):
        raise ValueError(f"max_steps = {max_steps!r} is out of range; allowed: integer >= 1")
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
    cfg = _Config(method, float(rtol), float(atol), int(max_steps), int(n_transient),
                  int(n_record), int(every), int(lanes), bool(fast_trig))
    return _run(cfg, static, leaves, y0)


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
