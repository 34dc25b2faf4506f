r"""Load measures of a response: peak, RMS, minimum and mean dynamic load, transmission error.

The dynamic mesh load is $P(t) = F(t, y(t))$, the model's `mesh_force` (Sato: $k(t)\,g(x,\eta)$;
Müller: the palisade force $\sum_j F_j$; the gear-bearing model: $k(t)\,g(\delta, \eta)$ of the
mesh deflection), and the static load is $P_{st} = B_0$ (the dimensionless static force: in
static equilibrium $k x = B_0$). Loads are reported as ratios $P/P_{st}$; the peak ratio is the
dynamic factor $K_v$ of the gear standards.

**Sampling.** The window of `n_periods` mesh periods is integrated with gearjax's own flow
(`_advance_to`: every stiffness breakpoint stepped onto, every contact switch located), and in
each mesh period every smooth piece $[o_p, o_{p+1}]$ of the excitation (`model.piece_offsets`)
is sampled at `samples` equispaced points including both ends. The load at a sample is
`model.mesh_force_in_piece(t, y, p, t_period)`, the force with piece $p$'s own formula; at a
piece end that is the piece's one-sided limit, exactly (no $t \pm$ small offset): the
rectangular law's jumps are seen from both sides, so a peak just after a jump is the right
limit at the start of the next piece.

**Extrema.** In each piece the largest sample is refined to the local maximum of the load along
the flow: Newton's method on $\dot P = 0$ with $\dot P = \partial_t F + \partial_y F\, f$ and
$\ddot P$ from nested `jax.jvp` of the load along the piece's vector field
`segment_vector_field` (started at the vertex of the parabola through the three samples around
the largest, kept inside the bracket of its neighbours, each iterate reached by the flow from
the left neighbour). A refined point replaces the sample only if it lies strictly inside the
bracket and its load is not smaller; otherwise (the maximum is at a piece end, or the load has
a kink there) the sample stands. The same is done for the minimum of $P$ and for the maximum
and minimum of $x$ (transmission error). The extremum over the window is the largest of the
pieces' ones.

**Derivatives** (forward mode, and reverse mode through `gearjax.steady_state`). The refined
time $t^*$ enters through `lax.stop_gradient`: at an interior maximum $\dot P(t^*) = 0$, so by
Danskin's theorem the derivative of the peak $P(t^*(\theta), \theta)$ is the partial
derivative at fixed $t^*$, $\partial_\theta F + \partial_y F\,\partial_\theta y(t^*)$, which is
what differentiating the flow from the bracket's left sample to the fixed $t^*$ gives. At a
piece end the time of the extremum is the breakpoint $m T + o_p$, which depends on the model
($\nu$, `contact_ratio`): it is differentiated through the model, like the other samples. The
extremum's location moves with $\theta$; the derivative is that of the value (valid while the
same local maximum stays the largest: where two maxima exchange, the peak has a kink).

**Quadrature.** Mean and RMS are $\frac1L\int P\,dt$ and $(\frac1L\int P^2\,dt)^{1/2}$ over
the window of length $L = n T$, by composite Simpson per piece (the 1/3 rule, with the 3/8
rule on the last three panels when the panel count `samples - 1` is odd). Its error is
$O(h^4)$ where the integrand is smooth; a contact switch inside a panel is a kink of $P$
(slope jump, $O(h^2)$ there for the mean) and, for the single mesh where $P = 0$ at the switch,
a jump of the second derivative of $P^2$ ($O(h^3)$ for the RMS). The RMS transmission error is
the standard deviation of $x$ over the window, by the same rule; its peak-to-peak value is
the difference of the refined extrema of $x$.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._custom_types import Array, Float
from ._integrate import FlowState, FlowStats, _advance, _is_concrete, _resolve, check_count
from ._models._base import checked_model
from ._options import IntegrationOptions
from ._status import Status

__all__ = ["LoadMeasures", "load_measures"]

_NEWTON_STEPS = 8


class LoadMeasures(eqx.Module):
    r"""Measures of the dynamic load and the transmission error over a window of mesh periods.

    **Fields** (scalars; loads as ratios $P/P_{st}$, $P_{st} = B_0$):

    - `peak`: $\max P / P_{st}$ (the dynamic factor; refined, see `gearjax.load_measures`).
    - `rms`: $\left(\frac1L\int P^2 dt\right)^{1/2} / P_{st}$.
    - `minimum`: $\min P / P_{st}$ (0 while the teeth separate, negative on the back flank).
    - `mean`: $\frac1L\int P\,dt / P_{st}$.
    - `te_rms`: the standard deviation of $x$ (the state's first component, the transmission
      error) over the window, $\left(\frac1L\int (x - \bar x)^2 dt\right)^{1/2}$.
    - `te_peak_to_peak`: $\max x - \min x$ over the window (refined extrema).
    - `t_peak`: the time of the peak.
    """

    peak: Float[Array, ""]
    rms: Float[Array, ""]
    minimum: Float[Array, ""]
    mean: Float[Array, ""]
    te_rms: Float[Array, ""]
    te_peak_to_peak: Float[Array, ""]
    t_peak: Float[Array, ""]


def simpson_weights(samples: int) -> np.ndarray:
    """Composite Simpson weights for `samples` equispaced points on $[0, 1]$ (sum 1).

    The 1/3 rule on an even number of panels; for an odd number (`samples` even) the 3/8 rule
    on the last three panels. `samples >= 3`.
    """
    n = samples - 1  # panels
    h = 1.0 / n
    w = np.zeros(samples)
    n13 = n if n % 2 == 0 else n - 3
    if n13 > 0:
        w[:n13 + 1:2] += 2.0
        w[1:n13:2] += 4.0
        w[0] -= 1.0
        w[n13] -= 1.0
        w[:n13 + 1] *= h / 3.0
    if n % 2 == 1:
        w[n13:] += np.array([1.0, 3.0, 3.0, 1.0]) * 3.0 * h / 8.0
    return w


def _stop(tree):
    return jax.tree_util.tree_map(
        lambda a: jax.lax.stop_gradient(a) if eqx.is_inexact_array(a) else a, tree)


def _measure(model, cfg, state: FlowState, n_periods: int, samples: int):
    """The pure function behind `load_measures` (no checks)."""
    y0 = state.y
    dtype = y0.dtype
    T = model.period
    offsets = model.piece_offsets()
    n_pieces = offsets.shape[0] - 1
    n_win = n_periods * n_pieces
    m0 = jnp.round(state.t / T)
    frac = jnp.linspace(0.0, 1.0, samples, dtype=dtype)

    def piece_of(k):
        m = m0 + (k // n_pieces).astype(dtype)
        p = (k % n_pieces).astype(jnp.int32)
        t_period = m * T
        a, b = offsets[p], offsets[p + 1]
        # The ends exactly as the flow computes its segment ends (t_period + offset).
        ts = (t_period + a + (b - a) * frac).at[0].set(t_period + a).at[-1].set(t_period + b)
        return p, t_period, ts

    def sample(st, k):
        p, t_period, ts = piece_of(k)

        def step(s, t):
            s = _advance(model, cfg, s, t)
            return s, (s.y, s.mode)

        end, (ys, modes) = jax.lax.scan(step, st, ts[1:])
        ys = jnp.concatenate([st.y[None], ys])
        modes = jnp.concatenate([st.mode[None], modes])
        return end, (ts, ys, modes)

    final, (ts, ys, modes) = jax.lax.scan(sample, state, jnp.arange(n_win))
    pieces, t_periods, _ = jax.vmap(piece_of)(jnp.arange(n_win))

    def load(t, y, p, t_period):
        return model.mesh_force_in_piece(t, y, p, t_period)

    loads = jax.vmap(jax.vmap(load, in_axes=(0, 0, None, None)))(ts, ys, pieces, t_periods)
    xs = ys[..., 0]

    # Quadrature: composite Simpson per piece.
    lengths = ts[:, -1] - ts[:, 0]
    w = jnp.asarray(simpson_weights(samples), dtype)[None, :] * lengths[:, None]
    span = jnp.sum(lengths)
    mean = jnp.sum(w * loads) / span
    rms = jnp.sqrt(jnp.sum(w * loads**2) / span)
    x_mean = jnp.sum(w * xs) / span
    te_rms = jnp.sqrt(jnp.sum(w * (xs - x_mean) ** 2) / span)

    # Extrema: (quantity, sign) = (P, +), (P, -), (x, +), (x, -), refined per piece.
    is_load = jnp.asarray([True, True, False, False])
    sign = jnp.asarray([1.0, -1.0, 1.0, -1.0], dtype)
    values = jnp.where(is_load[:, None, None], loads[None], xs[None]) * sign[:, None, None]
    best, t_best = jax.vmap(
        lambda q, s, v: jax.vmap(
            lambda p, tp, tk, yk, mk, vk: _refine(model, cfg, q, s, p, tp, tk, yk, mk, vk)
        )(pieces, t_periods, ts, ys, modes, v)
    )(is_load, sign, values)
    idx = jnp.argmax(best, axis=1)
    top = jnp.take_along_axis(best, idx[:, None], axis=1)[:, 0]
    P_st = model.B0
    measures = LoadMeasures(
        peak=top[0] / P_st,
        rms=rms / jnp.abs(P_st),
        minimum=-top[1] / P_st,
        mean=mean / P_st,
        te_rms=te_rms,
        te_peak_to_peak=top[2] + top[3],
        t_peak=t_best[0, idx[0]],
    )
    return measures, final


def _refine(model, cfg, is_load, sign, piece, t_period, ts, ys, modes, values):
    """The largest of `values` (samples of `sign * q` over one piece) refined along the flow.

    Returns `(value, time)`; see the module documentation (Newton on dq/dt = 0 inside the
    bracket of the neighbours, t* stop-gradiented: Danskin's theorem).
    """
    samples = values.shape[0]
    j = jnp.argmax(values)
    lo = jnp.maximum(j - 1, 0)
    hi = jnp.minimum(j + 1, samples - 1)
    t_lo, t_hi, t_j = ts[lo], ts[hi], ts[j]

    def q(mod, t, y):
        f = mod.mesh_force_in_piece(t, y, piece, t_period)
        return sign * jnp.where(is_load, f, y[0])

    def rates(mod, t, y, mode):
        def field(tt, yy):
            return mod.segment_vector_field(tt, yy, mode, piece, t_period)

        def dq(tt, yy):
            return jax.jvp(lambda a, b: q(mod, a, b), (tt, yy),
                           (jnp.ones_like(tt), field(tt, yy)))[1]

        d1, d2 = jax.jvp(dq, (t, y), (jnp.ones_like(t), field(t, y)))
        return d1, d2

    def start_state(mod, t, y, mode):
        return FlowState(t, y, mode, jnp.zeros((), jnp.int32), FlowStats.zeros())

    # Newton (no derivatives): from the parabola's vertex through the three samples.
    m_sg, ts_sg, ys_sg, v_sg = _stop((model, ts, ys, values))
    v_lo, v_j, v_hi = v_sg[lo], v_sg[j], v_sg[hi]
    interior = (j > 0) & (j < samples - 1)
    curv = v_lo - 2 * v_j + v_hi
    safe = jnp.where(interior & (curv < 0), curv, -1.0)
    h = 0.5 * (ts_sg[hi] - ts_sg[lo])
    t_init = jnp.where(interior & (curv < 0), ts_sg[j] + 0.5 * h * (v_lo - v_hi) / safe, ts_sg[j])
    a_sg, b_sg = ts_sg[lo], ts_sg[hi]
    s_lo = start_state(m_sg, a_sg, ys_sg[lo], modes[lo])

    def newton(_, t):
        s = _advance(m_sg, cfg, s_lo, t)
        d1, d2 = rates(m_sg, t, s.y, s.mode)
        ok = (d2 < 0) & jnp.isfinite(d1) & jnp.isfinite(d2)
        t_new = jnp.where(ok, t - d1 / jnp.where(ok, d2, -1.0), t)
        return jnp.clip(t_new, a_sg, b_sg)

    t_star = jax.lax.stop_gradient(jax.lax.fori_loop(0, _NEWTON_STEPS, newton,
                                                     jnp.clip(t_init, a_sg, b_sg)))
    # The value at the fixed t*, differentiable (flow from the left neighbour).
    s_star = _advance(model, cfg, start_state(model, t_lo, ys[lo], modes[lo]), t_star)
    v_star = q(model, t_star, s_star.y)
    valid = ((t_star > a_sg) & (t_star < b_sg) & (s_star.status == Status.SUCCESS)
             & jnp.isfinite(v_star) & (jax.lax.stop_gradient(v_star) >= v_j))
    value = jnp.where(valid, v_star, values[j])
    time = jnp.where(valid, t_star, t_j)
    del t_hi
    return value, time


def load_measures(model, state: FlowState, n_periods: int,
                  options: IntegrationOptions | None = None, *,
                  samples: int = 32) -> tuple[LoadMeasures, FlowState]:
    r"""Peak, RMS, minimum and mean dynamic load and the transmission error over `n_periods`.

    Integrates `n_periods` mesh periods on from `state` (gearjax's flow: breakpoints stepped
    onto, contact switches located) and measures the dynamic load $P(t)$ = `mesh_force` over
    that window, as ratios to the static load $P_{st} = B_0$. Each smooth piece of each mesh
    period is sampled at `samples` points including both ends, the load at a piece end being
    the piece's own one-sided limit (`mesh_force_in_piece`: exact at the jumps of the
    rectangular law); the extrema are refined along the flow (Newton on $\dot P = 0$) and
    differentiated by Danskin's theorem (the derivative at the fixed refined time; at a piece
    end, through the breakpoint's dependence on the model); mean and RMS by composite
    Simpson per piece ($O(h^4)$ on smooth stretches, $O(h^2)$ in a panel with a contact
    switch). See the module documentation `gearjax._loads` and `docs/sensitivity.md`.

    Pure JAX: `jit`, `vmap` and forward-mode differentiable in `state.y` and in the model's
    array fields (reverse mode: through `gearjax.steady_state`, whose measures carry a
    dense-Jacobian custom JVP).

    **Arguments:**

    - `model`: a model with `mesh_force_in_piece` and a static load `B0` (`SatoModel`,
      `MullerModel`, `GearBearingModel`).
    - `state`: a `FlowState` on a period start ($t \equiv 0 \pmod T$, e.g. an orbit's
      `FlowState.start(model, 0.0, orbit.y0)` or the end of an earlier window); the window is
      $[t, t + nT]$.
    - `n_periods`: $n \ge 1$, the window's length in mesh periods (an orbit of period $p$:
      $n = p$, or a multiple).
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`).
    - `samples`: points per piece, ends included, `>= 3` (default 32).

    **Returns:** `(measures, end)`: a `LoadMeasures` and the `FlowState` at $t + nT$ (failed
    integration: NaN measures and the failure in `end.status`).
    """
    model = checked_model(model)
    if not isinstance(state, FlowState):
        raise ValueError(f"state = {state!r} is not a FlowState; allowed: "
                         "gearjax.FlowState.start(model, t0, y0) or the result of advance")
    if not hasattr(model, "mesh_force_in_piece") or not hasattr(model, "B0"):
        raise ValueError(f"model = {type(model).__name__} has no mesh_force_in_piece and B0; "
                         "allowed: a model with a mesh force and a static load (SatoModel, "
                         "MullerModel, GearBearingModel)")
    check_count("n_periods", n_periods)
    check_count("samples", samples, 3)
    if _is_concrete(model.B0) and np.any(np.asarray(model.B0) == 0):
        raise ValueError("model.B0 = 0: the loads are ratios to the static load B0; allowed: "
                         "B0 != 0")
    if _is_concrete(state.t, model.nu):
        T = float(2 * np.pi / np.asarray(model.nu))
        t = float(np.asarray(state.t))
        if abs(t / T - round(t / T)) > 1e-9:
            raise ValueError(f"state.t = {t!r} is not on a period start (t = m T, T = {T!r}); "
                             "allowed: a state at a multiple of the mesh period")
    cfg = _resolve(options, 1.0)
    return _measure_jit(model, cfg, state, int(n_periods), int(samples))


_measure_jit = eqx.filter_jit(_measure)
