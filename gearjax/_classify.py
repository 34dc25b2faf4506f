r"""Classification of responses (periodic, quasi-periodic, chaotic) and 2-D regime maps.

`classify` labels each member of a batch of Poincaré sequences $y_0, \dots, y_{n-1}$, optionally
with the largest Lyapunov exponent $\lambda_1$ and its convergence estimate $s_1$ (the `spread`
of `lyapunov_spectrum`). The rules, applied in this order (first match wins):

1. **failed**: a non-finite point, a non-finite $\lambda_1$ (when exponents are given), or a
   nonzero `status`.
2. **period $p$**: the smallest $p \le p_{max}$ with
   $\max_{0 \le i < n-p}\lVert y_{i+p} - y_i\rVert_\infty < \mathrm{tol}\cdot\sigma$,
   $\sigma = \max(1, \max_i \lVert y_i\rVert_\infty)$. Needs $n \ge 2p_{max}$, so that every
   point of a cycle is compared at least once.
3. **transient** (non-stationary: the run changed its behaviour within the record): not
   periodic over the whole record, but its end is: from some point $i_0$ on, the rest of the
   record, at least $\max(\lfloor n/8 \rfloor, 2p)$ points, repeats with period $p$
   ($p \le p_{max}$, the same closure test and $\sigma$): the run *settles* on a period-$p$
   orbit after a chaotic or slowly decaying transient; `period` $= p$ (the smallest such),
   label "transient → period p". Or only its beginning is (a periodic head of as many
   points): the run *leaves* a periodic orbit; `period` $= 0$, label "periodic → aperiodic".
   Such a run is never called quasi-periodic or chaotic: its $\lambda_1$ averages two
   behaviours, and its block spread $s_1$ is large because the blocks disagree. Needs
   $n \ge 8$.
4. with exponents, the threshold is $\theta = \max(k\,s_1, \lambda_{floor})$ (or the given
   `chaos_threshold`):
   **chaotic** if $\lambda_1 > \theta$; **quasi-periodic** if $|\lambda_1| \le \theta$;
   otherwise ($\lambda_1 < -\theta$: an attracting orbit of period above $p_{max}$, or a
   transient that has not yet decayed to `tol`) **unresolved**.
5. without exponents: **quasi-periodic** if the points lie on a closed curve (the test below),
   else **unresolved** (aperiodic; chaos cannot be told from a long transient without
   exponents).

*Closed-curve test* (without exponents only; needs $n \ge 32$): centre the points on their mean,
scale each coordinate by its standard deviation, sort the points by polar angle and take the
cyclic total variation of their radius, $V = \sum_i |r_{i+1} - r_i|$. On a closed curve that is
star-shaped about its centroid, $V$ is bounded by the curve's geometry (about 0 for an ellipse);
for a cloud filling an area it grows like $0.4\,n\,\bar r$. The points are called a closed curve
when $V \le c\,\bar r$ ($c$ = `curve_factor`, default 4) and $\min_i r_i > 0.1\,\bar r$.
Curves that fold back on themselves about their centroid fail the test (unresolved). An orbit
of period above `max_period` also passes it: pass exponents to tell the two apart. Points of
more than two coordinates (a model with `n_state > 2`) are tested in the plane of their two
leading principal axes (after the scaling, coordinates constant to the closure tolerance
$\mathrm{tol}\cdot\sigma$ left out; for two coordinates that plane is the points' own, a
rotation that leaves $V$ unchanged), where the section of a 2-torus is still a closed curve;
one coordinate never passes.

The points may have any number of coordinates (`n_state`): the closure test of a period is the
maximum norm over all of them.
"""

import enum

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._custom_types import Array, Float, Int
from ._integrate import check_count
from ._lyapunov import LyapunovResult
from ._models._base import AbstractPiecewiseModel
from ._plot_curves import _as_curves, _plane, curve_legend_handles, plot_bifurcation_curves
from ._status import Status
from .plot import legend_outside, marker_size, symbol


class Regime(enum.IntEnum):
    """Codes returned by `classify`."""

    FAILED = 0
    PERIODIC = 1
    QUASIPERIODIC = 2
    CHAOTIC = 3
    UNRESOLVED = 4
    TRANSIENT = 5
    """Non-stationary: the late window is periodic (`period` > 0: the run settles on that
    orbit) or only the early window is (`period` = 0: the run leaves a periodic orbit)."""


class Classification(eqx.Module):
    """Per-member result of `classify`.

    **Fields:**

    - `code`: `Regime` code, `(batch,)` int32.
    - `period`: the period $p$ for `Regime.PERIODIC`, the late window's period for
      `Regime.TRANSIENT` (0 when only the early window is periodic), else 0; `(batch,)` int32.
    - `threshold`: the chaos threshold used, `(batch,)` (NaN without exponents).
    """

    code: Int[Array, " batch"]
    period: Int[Array, " batch"]
    threshold: Float[Array, " batch"]


def regime_label(code, period=0) -> str:
    """A short human-readable label: `"period 2"`, `"chaotic"`, `"transient → period 2"`,
    `"periodic → aperiodic"`, ..."""
    code = Regime(int(code))
    if code == Regime.PERIODIC:
        return f"period {int(period)}"
    if code == Regime.TRANSIENT:
        return f"transient → period {int(period)}" if int(period) > 0 \
            else "periodic → aperiodic"
    return {
        Regime.FAILED: "failed",
        Regime.QUASIPERIODIC: "quasi-periodic",
        Regime.CHAOTIC: "chaotic",
        Regime.UNRESOLVED: "unresolved",
    }[code]


def _closed_curve(ys, curve_factor, tol):
    n = ys.shape[1]
    if ys.shape[2] < 2 or n < 32:
        return jnp.zeros(ys.shape[0], bool)
    centred = ys - jnp.mean(ys, axis=1, keepdims=True)
    std = jnp.std(ys, axis=1, keepdims=True)
    z = centred / jnp.where(std > 0, std, jnp.ones_like(std))
    if ys.shape[2] > 2:
        # A coordinate constant to the closure tolerance (a decoupled part at rest on its
        # orbit) carries no curve: left out, not blown up to unit spread by its rounding noise.
        # Then the plane of the two leading principal axes of the scaled points.
        scale = jnp.maximum(1.0, jnp.max(jnp.abs(ys), axis=(1, 2), keepdims=True))
        z = jnp.where(std > tol * scale, z, jnp.zeros_like(z))
        _, _, vt = jnp.linalg.svd(z, full_matrices=False)
        z = jnp.einsum("bnk,bjk->bnj", z, vt[:, :2])
    angle = jnp.arctan2(z[..., 1], z[..., 0])
    r = jnp.hypot(z[..., 0], z[..., 1])
    r_sorted = jnp.take_along_axis(r, jnp.argsort(angle, axis=1), axis=1)
    variation = jnp.sum(jnp.abs(jnp.roll(r_sorted, -1, axis=1) - r_sorted), axis=1)
    r_mean = jnp.mean(r, axis=1)
    return (variation <= curve_factor * r_mean) & (jnp.min(r, axis=1) > 0.1 * r_mean)


def _leading(x, name, batch):
    """The largest exponent's column of `(batch,)` or `(batch, n)` input (sorted descending)."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jax.dtypes.canonicalize_dtype(jnp.float64))
    if x.ndim == 0:
        x = jnp.broadcast_to(x, (batch,))
    elif x.ndim == 2:
        x = x[:, 0]
    if x.shape != (batch,):
        raise ValueError(
            f"{name} must have shape (batch,) or (batch, n) with batch = {batch}; got shape "
            f"{x.shape}"
        )
    return x


def classify(ys, exponents=None, spread=None, *, status=None, max_period: int = 16,
             tol: float = 1e-6, chaos_threshold=None, n_sigma: float = 3.0,
             lambda_floor: float = 1e-3, curve_factor: float = 4.0) -> Classification:
    r"""Classify Poincaré sequences as periodic (with their period), quasi-periodic or chaotic.

    The rules and the closed-curve test are in the module documentation (and
    `docs/lyapunov.md`). Vectorised over the batch (plain `jnp`, jit-compatible).

    **Arguments:**

    - `ys`: Poincaré sequences, `(batch, n_record, n)` or one `(n_record, n)`, `n` the
      model's `n_state` (any number of coordinates).
    - `exponents`: the largest exponent $\lambda_1$ per member, `(batch,)`, or spectra sorted
      descending `(batch, n)` (the first column is used), or a (batched) `LyapunovResult`
      (its `exponents`, `spread` and `status` are used). None: classify by the points only.
    - `spread`: convergence estimate of $\lambda_1$, same shapes (default: from a
      `LyapunovResult`, else none: the threshold is then `lambda_floor`).
    - `status`: per-member integration status, `(batch,)`; nonzero means failed.
    - `max_period`: the largest period looked for, $1 \le p_{max} \le n_{record}/2$.
    - `tol`: relative closure tolerance of a period (scaled by $\max(1, \max|y|)$).
    - `chaos_threshold`: a fixed threshold on $\lambda_1$ (per unit time) instead of
      $\max(k\,s_1, \lambda_{floor})$.
    - `n_sigma`: $k$, spreads above which $\lambda_1$ counts as nonzero (default 3).
    - `lambda_floor`: the smallest threshold (default 1e-3 per unit time; a finite run of $N$
      periods biases $\lambda_1$ by $O(1/(NT))$).
    - `curve_factor`: $c$ of the closed-curve test (default 4).

    **Returns:** a `Classification` (`code`, `period`, `threshold`); a single sequence gives
    shapes `()` instead of `(batch,)`.
    """
    ys = jnp.asarray(ys)
    single = ys.ndim == 2
    if single:
        ys = ys[None]
    if ys.ndim != 3:
        raise ValueError(
            f"ys must have shape (batch, n_record, n) or (n_record, n); got shape {ys.shape}"
        )
    if not jnp.issubdtype(ys.dtype, jnp.floating):
        ys = ys.astype(jax.dtypes.canonicalize_dtype(jnp.float64))
    batch, n_record, _ = ys.shape
    if isinstance(max_period, bool) or not isinstance(max_period, (int, np.integer)) \
            or not 1 <= max_period <= n_record // 2:
        raise ValueError(
            f"max_period = {max_period!r} is out of range; allowed: integer with 1 <= "
            f"max_period <= n_record // 2 = {n_record // 2}"
        )
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol = {tol!r} is out of range; allowed: tol > 0")
    for name, val in (("n_sigma", n_sigma), ("lambda_floor", lambda_floor),
                      ("curve_factor", curve_factor)):
        if not (np.isfinite(val) and val >= 0):
            raise ValueError(f"{name} = {val!r} is out of range; allowed: {name} >= 0")
    if isinstance(exponents, LyapunovResult):
        result = exponents
        exponents = result.exponents
        if spread is None:
            spread = result.spread
        if status is None:
            status = result.status
        if result.exponents.ndim == 1:  # one unbatched spectrum
            exponents = exponents[None]
            spread = None if spread is None else jnp.asarray(spread).reshape(1, -1)
            status = jnp.asarray(status).reshape(1)
    elif single:
        # One sequence: a scalar or one spectrum (n,) belongs to it.
        exponents = None if exponents is None else jnp.asarray(exponents).reshape(1, -1)
        spread = None if spread is None else jnp.asarray(spread).reshape(1, -1)
    lam = None if exponents is None else _leading(exponents, "exponents", batch)
    s = None if spread is None else _leading(spread, "spread", batch)
    if status is not None:
        status = jnp.asarray(status)
        if status.ndim == 0:
            status = jnp.broadcast_to(status, (batch,))
        if status.shape != (batch,):
            raise ValueError(f"status must have shape (batch,) = ({batch},); got {status.shape}")
    out = _classify_core(ys, lam, s, status, chaos_threshold, int(max_period), float(tol),
                         float(n_sigma), float(lambda_floor), float(curve_factor))
    if single:
        out = jax.tree_util.tree_map(lambda a: a[0], out)
    return out


@eqx.filter_jit
def _classify_core(ys, lam, s, status, chaos_threshold, max_period, tol, n_sigma, lambda_floor,
                   curve_factor):
    batch = ys.shape[0]
    dtype = ys.dtype
    failed = ~jnp.all(jnp.isfinite(ys), axis=(1, 2))
    if status is not None:
        failed = failed | (status != Status.SUCCESS)
    finite = jnp.where(jnp.isfinite(ys), ys, jnp.zeros_like(ys))
    scale = jnp.maximum(1.0, jnp.max(jnp.abs(finite), axis=(1, 2)))

    n = ys.shape[1]
    # ok[p - 1][b, i]: y_{i+p} = y_i within tol for member b (i < n - p).
    ok = [jnp.max(jnp.abs(ys[:, p:] - ys[:, :-p]), axis=2) < tol * scale[:, None]
          for p in range(1, max_period + 1)]
    closes = jnp.stack([jnp.all(o, axis=1) for o in ok], axis=1)
    periodic = jnp.any(closes, axis=1)
    period = jnp.where(periodic, jnp.argmax(closes, axis=1) + 1, 0).astype(jnp.int32)

    # Transients: a periodic tail (the run settles) or head (it leaves), of at least n // 8
    # points and two cycles: points i0..n-1 repeat with period p when the comparisons
    # i0..n-p-1 all close, so a tail of k closing comparisons holds k + p points.
    min_window = max(n // 8, 1)
    if n >= 8:
        def window(o, p, tail):
            o = o.astype(jnp.int32)
            run = jnp.cumprod(o[:, ::-1] if tail else o, axis=1).sum(axis=1) + p
            return run >= max(min_window, 2 * p)

        tails = jnp.stack([window(o, p, True) for p, o in enumerate(ok, 1)], axis=1)
        heads = jnp.stack([window(o, p, False) for p, o in enumerate(ok, 1)], axis=1)
        settles, leaves = jnp.any(tails, axis=1), jnp.any(heads, axis=1)
        late_period = jnp.where(settles, jnp.argmax(tails, axis=1) + 1, 0).astype(jnp.int32)
    else:
        settles = leaves = jnp.zeros(batch, bool)
        late_period = jnp.zeros(batch, jnp.int32)
    transient = ~periodic & (settles | leaves)
    period = jnp.where(periodic, period, jnp.where(settles, late_period, 0)).astype(jnp.int32)

    if lam is not None:
        lam = lam.astype(dtype)
        failed = failed | ~jnp.isfinite(lam)
        floor = jnp.full((batch,), lambda_floor, dtype)
        if chaos_threshold is not None:
            threshold = jnp.broadcast_to(jnp.asarray(chaos_threshold).astype(dtype), (batch,))
        elif s is None:
            threshold = floor
        else:
            s = s.astype(dtype)
            threshold = jnp.where(jnp.isfinite(s), jnp.maximum(n_sigma * s, floor), floor)
        aperiodic = jnp.where(
            lam > threshold,
            Regime.CHAOTIC,
            jnp.where(jnp.abs(lam) <= threshold, Regime.QUASIPERIODIC, Regime.UNRESOLVED),
        )
    else:
        threshold = jnp.full((batch,), jnp.nan, dtype)
        aperiodic = jnp.where(_closed_curve(finite, curve_factor, tol), Regime.QUASIPERIODIC,
                              Regime.UNRESOLVED)
    code = jnp.where(failed, Regime.FAILED,
                     jnp.where(periodic, Regime.PERIODIC,
                               jnp.where(transient, Regime.TRANSIENT, aperiodic)))
    period = jnp.where(failed, 0, period).astype(jnp.int32)
    return Classification(code.astype(jnp.int32), period, threshold)


# ---------------------------------------------------------------------------------------------
# regime maps


class RegimeMap(eqx.Module):
    r"""A classified parameter grid (`regime_map`).

    **Fields:**

    - `params`: the grid, name → `(batch,)` values (flattened).
    - `names`: the grid's parameter names in the order given (first: the x axis of the plot).
    - `code`, `period`, `threshold`: the `Classification` of each member.
    - `exponents`, `spread`: Lyapunov spectra `(batch, n_state)` (NaN when not computed).
    - `status`: integration status per member.
    - `points`: the Poincaré points `(batch, n_record, n_state)`.
    """

    params: dict
    code: Int[Array, " batch"]
    period: Int[Array, " batch"]
    threshold: Float[Array, " batch"]
    exponents: Float[Array, "batch n_state"]
    spread: Float[Array, "batch n_state"]
    status: Int[Array, " batch"]
    points: Float[Array, "batch record n_state"]
    names: tuple = eqx.field(static=True)


def regime_map(model: AbstractPiecewiseModel, grid: dict, y0, n_transient: int, n_record: int,
               n_lyap_periods: int, *, t0: float = 0.0, options=None, rtol=None, atol=None,
               solver=None, n_blocks: int = 10, max_steps: int | None = None,
               chunk_size: int | None = None,
               devices=None, checkpoint=None, progress: bool = True, max_period: int = 16,
               tol: float = 1e-6, chaos_threshold=None, n_sigma: float = 3.0,
               lambda_floor: float = 1e-3) -> RegimeMap:
    r"""Classify the response over a grid of model parameters (Poincaré section + Lyapunov).

    A view over `gearjax.sweep` (lane engine): every member's transient of `n_transient` mesh
    periods runs without tangents, then the Poincaré points
    $y(t_0 + (n_{transient} + i)T)$, $i < n_{record}$, and, over `n_lyap_periods` periods from
    the first point, the Lyapunov spectrum (tangents in the lanes, Gram-Schmidt every period,
    as in `lyapunov_spectrum`) on the same trajectory; `classify` then names each member's
    regime. With `n_lyap_periods = 0` no exponents are computed and `classify` uses the points
    only. Failures are values (`status`, code `Regime.FAILED`), never exceptions.

    **Arguments:**

    - `model`: the base model, any `AbstractPiecewiseModel` (`SatoModel`, `MullerModel`, a
      model of your own, ...); the grid overrides some of its array fields.
    - `grid`: field name → 1-D array of values, all of equal length (e.g. `gearjax.grid`).
    - `y0`: initial state `(n_state,)`, or one per member `(batch, n_state)`.
    - `n_transient`, `n_record`, `n_lyap_periods`: periods (>= 0, >= 2·`max_period`, >= 0).
    - `options`, `solver`, `rtol`, `atol`, `max_steps`, `chunk_size`, `devices`,
      `checkpoint`, `progress`: as `gearjax.sweep` (default `IntegrationOptions()`: Tsit5 at
      1e-9).
    - `n_blocks`: blocks of the convergence estimate.
    - `max_period`, `tol`, `chaos_threshold`, `n_sigma`, `lambda_floor`: see `classify`.

    **Returns:** a `RegimeMap`.
    """
    from ._sweep import sweep

    if not isinstance(model, AbstractPiecewiseModel):
        raise ValueError(f"model = {model!r} is not a gearjax model (AbstractPiecewiseModel)")
    if not isinstance(grid, dict) or not grid:
        raise ValueError(f"grid must be a non-empty dict name -> 1-D array; got {grid!r}")
    for name, val, lo in (("n_record", n_record, 2), ("n_lyap_periods", n_lyap_periods, 0)):
        check_count(name, val, lo)
    if not (isinstance(max_period, (int, np.integer)) and 1 <= max_period <= n_record // 2):
        raise ValueError(
            f"max_period = {max_period!r} is out of range; allowed: 1 <= max_period <= "
            f"n_record // 2 = {n_record // 2}"
        )
    lyap = n_lyap_periods > 0
    res = sweep(model, grid, y0, n_transient, n_record, t0=t0, options=options, rtol=rtol,
                atol=atol,
                solver=solver, max_steps=max_steps, chunk_size=chunk_size, devices=devices,
                checkpoint=checkpoint, progress=progress, warn_failed=False, lyapunov=lyap,
                n_blocks=n_blocks, lyapunov_periods=n_lyap_periods if lyap else None)
    n = len(res)
    nans = np.full((n, model.n_state), np.nan)
    exps = res.exponents if lyap else nans
    spread = res.spread if lyap else nans
    cls = classify(res.ys, exps if lyap else None, spread if lyap else None,
                   status=res.status, max_period=max_period, tol=tol,
                   chaos_threshold=chaos_threshold, n_sigma=n_sigma, lambda_floor=lambda_floor)
    return RegimeMap({k: jnp.asarray(v) for k, v in res.params.items()}, cls.code, cls.period,
                     cls.threshold, jnp.asarray(exps), jnp.asarray(spread),
                     jnp.asarray(res.status), jnp.asarray(res.ys), tuple(res.params))


# Periods in order of appearance (1, 2, 3, ...): distinct hues, none of them the red of chaos,
# the green of quasi-periodicity, or the grey/black of unresolved/failed.
_PERIOD_COLOURS = ("#aec7e8", "#1f77b4", "#ff7f0e", "#9467bd", "#ffbb78", "#17becf", "#8c564b",
                   "#e377c2", "#c5b0d5", "#bcbd22", "#f7b6d2", "#393b79")


# Hatching of transient members (over the colour of the period they settle on).
_HATCH_COLOUR = "#333333"


def _grid_axes(x, y):
    """(xs, ys, index) if the points form a full product grid, else None."""
    xs, xi = np.unique(x, return_inverse=True)
    ys, yi = np.unique(y, return_inverse=True)
    if xs.size * ys.size != x.size:
        return None
    index = np.full((ys.size, xs.size), -1)
    index[yi, xi] = np.arange(x.size)
    if np.any(index < 0):
        return None
    return xs, ys, index


def _edges(c):
    if c.size == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def plot_regime_map(result: RegimeMap, ax=None, *, x=None, y=None, title=None, legend=True,
                    curves=None):
    r"""Plot a `RegimeMap` as a categorical image (one colour per period and regime).

    **Arguments:**

    - `result`: a `RegimeMap` of a 2-D grid (two parameter names) or a 1-D one (plotted over
      its parameter on a single row).
    - `ax`: matplotlib axes (default: a new figure).
    - `x`, `y`: parameter names for the axes (default: `result.names` in order).
    - `title`: axes title.
    - `legend`: draw a legend of the categories present.
    - `curves`: optional `BifurcationCurve`s (one or a list) drawn over the map in the map's
      parameters, with the styles of `plot_bifurcation_curves` (a curve whose parameters are
      the other way round is drawn swapped); the map's limits are kept (the curves are clipped
      to it), and the legend lists the map's categories, then the curves' kinds and special
      points. Needs a 2-D map.

    Axis labels are the paper's symbols ($\nu$, $B$, $\zeta$, $\eta$, ...). A full product
    grid is drawn with `pcolormesh`, any other set of points as a scatter plot (markers sized
    by their number, `gearjax.plot.marker_size`). Each period has its colour; a transient
    member ("transient → period p") has the colour of the period it settles on, hatched
    ("periodic → aperiodic": grey, hatched); quasi-periodic is green, chaotic red, unresolved
    grey; failed members are drawn black, never hidden. The legend sits right of the axes.

    **Returns:** the axes.
    """
    import matplotlib.collections as mcollections
    import matplotlib.colors as mcolors
    import matplotlib.patches as mpatches
    import matplotlib.pyplot as plt

    names = result.names
    x = names[0] if x is None else x
    if y is None:
        y = names[1] if len(names) > 1 else None
    for n in (x, y):
        if n is not None and n not in result.params:
            raise ValueError(f"{n!r} is not a parameter of the map; allowed: {names}")
    if curves is not None:
        if y is None:
            raise ValueError(f"curves: a 1-D map (over {x!r} only) has no plane to draw "
                             "bifurcation curves in; they need a 2-D map")
        curves = _as_curves(curves)
        _plane(curves, x, y)
    code = np.asarray(result.code)
    period = np.asarray(result.period)
    # Categories: one per period present, then the transients (by the period they settle on),
    # then the other regimes.
    order = {Regime.PERIODIC: 0, Regime.TRANSIENT: 1, Regime.QUASIPERIODIC: 2,
             Regime.CHAOTIC: 3, Regime.UNRESOLVED: 4, Regime.FAILED: 5}
    keys = sorted({(int(c), int(p)) for c, p in zip(code, period)},
                  key=lambda k: (order[Regime(k[0])], k[1] == 0 and k[0] == Regime.TRANSIENT,
                                 k[1]))
    cat = {k: i for i, k in enumerate(keys)}
    fixed = {Regime.QUASIPERIODIC: "#2ca02c", Regime.CHAOTIC: "#d62728",
             Regime.UNRESOLVED: "#bbbbbb", Regime.FAILED: "#000000"}
    # One colour per period, periodic or settled on: a transient has its period's colour.
    periods = sorted({k[1] for k in keys if k[0] in (Regime.PERIODIC, Regime.TRANSIENT)
                      and k[1] > 0})
    period_colour = {p: _PERIOD_COLOURS[j % len(_PERIOD_COLOURS)] for j, p in enumerate(periods)}
    colours = []
    for k in keys:
        if k[0] in (Regime.PERIODIC, Regime.TRANSIENT):
            colours.append(period_colour.get(k[1], fixed[Regime.UNRESOLVED]))
        else:
            colours.append(fixed[Regime(k[0])])
    hatched = [k[0] == Regime.TRANSIENT for k in keys]
    cmap = mcolors.ListedColormap(colours)
    norm = mcolors.BoundaryNorm(np.arange(len(keys) + 1) - 0.5, len(keys))
    c = np.array([cat[(int(a), int(b))] for a, b in zip(code, period)])
    transient = code == Regime.TRANSIENT

    if ax is None:
        # Constrained layout keeps the legend (outside the axes, on the right) in the figure.
        _, ax = plt.subplots(layout="constrained")
    px = np.asarray(result.params[x])
    py = np.asarray(result.params[y]) if y is not None else np.zeros_like(px)
    axes = _grid_axes(px, py)
    hatch = dict(hatch="////", edgecolor=_HATCH_COLOUR, linewidth=0.0)
    if axes is not None:
        xs, ys, index = axes
        ex, ey = _edges(xs), _edges(ys)
        ax.pcolormesh(ex, ey, c[index], cmap=cmap, norm=norm)
        rows, cols = np.nonzero(transient[index])
        if rows.size:
            # Transient cells: hatched over their period's colour.
            verts = [[(ex[j], ey[i]), (ex[j + 1], ey[i]), (ex[j + 1], ey[i + 1]),
                      (ex[j], ey[i + 1])] for i, j in zip(rows, cols)]
            ax.add_collection(mcollections.PolyCollection(verts, facecolors="none", **hatch))
    else:
        size = marker_size(px.size) * 2
        ax.scatter(px, py, c=c, cmap=cmap, norm=norm, s=size, marker="s", linewidths=0)
        if transient.any():
            ax.scatter(px[transient], py[transient], s=size, marker="s", facecolors="none",
                       **hatch)
    ax.set_xlabel(symbol(x))
    if y is not None:
        ax.set_ylabel(symbol(y))
    else:
        ax.set_yticks([])
    if title is not None:
        ax.set_title(title)
    if curves is not None:
        limits = ax.get_xlim(), ax.get_ylim()
        plot_bifurcation_curves(curves, ax, x=x, y=y, legend=False)
        ax.set_xlim(limits[0])
        ax.set_ylim(limits[1])
    if legend:
        handles = [mpatches.Patch(facecolor=colours[i], label=regime_label(*k),
                                  **(hatch if hatched[i] else {}))
                   for i, k in enumerate(keys)]
        legend_outside(ax, handles=handles + curve_legend_handles(ax))
    return ax
