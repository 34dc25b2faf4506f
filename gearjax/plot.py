r"""Matplotlib helpers for gearjax results (public module: `import gearjax.plot`).

Failed members of a sweep (nonzero status) are never drawn as data: `plot_bifurcation` marks
their parameter values with red crosses along the bottom axis (or leaves them out with
`show_failed=False`), and `plot_map` leaves their cells blank.

Conventions of every gearjax figure: parameters are labelled with the paper's symbols
(`SYMBOLS`: ν, ζ, η, ...), the state of a two-state model as $x$ and $\dot x$, component $i$ of
a larger state as $y_i$ (every function that draws a state coordinate takes `component=`, the
index of the coordinate drawn, 0 by default); a diverging colour map (a λ₁ map in
`coolwarm`) is centred on zero, so that zero is its middle (white) colour; marker sizes follow
the number of points drawn (`marker_size`); legends sit outside the axes, never on the data.
"""

import numpy as np

SYMBOLS = {"nu": "ν", "zeta": "ζ", "B": "B", "B0": "B₀", "eta": "η", "theta": "θ",
           "contact_ratio": "ε", "k0": "k₀", "smoothing": "δ", "a": "a", "b": "b",
           "lambda1": "λ₁", "x": "x", "v": "ẋ"}
r"""The paper's symbol of each parameter (and of the state components `x`, `v`: $x$, $\dot x$)."""
STATE_LABELS = ("x (Poincaré section)", "ẋ (Poincaré section)")
_SUBSCRIPTS = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


def check_component(component, n_state: int) -> int:
    """`component` as an int, checked to index a state of `n_state` coordinates.

    Raises a ValueError naming `component`, its value and the allowed range
    `0..n_state - 1`.
    """
    if isinstance(component, bool) or not isinstance(component, (int, np.integer)) \
            or not 0 <= int(component) < n_state:
        raise ValueError(f"component = {component!r} is out of range; allowed: an integer "
                         f"0..{n_state - 1} (the state has n_state = {n_state} coordinates)")
    return int(component)


def state_symbol(component: int, n_state: int) -> str:
    r"""The symbol of state coordinate `component`: $x$, $\dot x$ for a two-state model,
    $y_i$ otherwise."""
    if n_state == 2:
        return ("x", "ẋ")[component]
    return "y" + str(component).translate(_SUBSCRIPTS)

# Matplotlib's diverging colour maps: their middle colour means "zero", so `plot_map` centres
# them on 0 unless told otherwise.
DIVERGING_CMAPS = frozenset(
    name + suffix
    for name in ("PiYG", "PRGn", "BrBG", "PuOr", "RdGy", "RdBu", "RdYlBu", "RdYlGn",
                 "Spectral", "coolwarm", "bwr", "seismic", "berlin", "managua", "vanimo")
    for suffix in ("", "_r"))


def symbol(name: str) -> str:
    """The paper's symbol for a parameter name (the name itself when it has none)."""
    return SYMBOLS.get(name, name)


def marker_size(n: int) -> float:
    r"""Scatter marker area (points²) for `n` points: $4500/n$, clipped to [1, 25].

    Constant ink: the points together cover about the same area whatever their number. Up to
    180 points get 25 (a 5-point dot), 2000 get 2.25 (the paper's Poincaré maps), 4500 and
    more get 1 (never below a point, so a large sweep's points stay visible).
    """
    return float(np.clip(4500.0 / max(int(n), 1), 1.0, 25.0))


def marker_alpha(n: int) -> float:
    r"""Scatter opacity for `n` points: 1 up to 1000, then $\sqrt{1000/n}$, at least 0.35."""
    return float(np.clip(np.sqrt(1000.0 / max(int(n), 1)), 0.35, 1.0))


def legend_outside(ax, handles=None, **kwargs):
    """A legend to the right of the axes, off the data (top-aligned, no frame)."""
    kw = dict(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, frameon=False)
    kw.update(kwargs)
    return ax.legend(handles=handles, **kw) if handles is not None else ax.legend(**kw)


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        # Constrained layout keeps a legend outside the axes inside the figure.
        _, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    return ax


def plot_bifurcation(result, param=None, *, component=0, ax=None, s=None, alpha=None,
                     color="k", show_failed=True, **scatter_kw):
    r"""Bifurcation diagram: the Poincaré points of each member against the swept parameter.

    **Arguments:**

    - `result`: a `gearjax.SweepResult`.
    - `param`: the parameter on the horizontal axis (default: the first swept one).
    - `component`: the state coordinate drawn, `0..n_state - 1` (default 0; for a two-state
      model 0 is $x$, 1 is $\dot x$); a ValueError names any other value.
    - `ax`: matplotlib axes (default: a new figure).
    - `s`, `alpha`, `color`: marker area (points²), opacity and colour of the points (default:
      `marker_size` and `marker_alpha` of the number of points drawn).
    - `show_failed`: mark failed members with red crosses on the bottom axis (with a legend
      entry outside the axes).

    **Returns:** the axes.
    """
    ys = np.asarray(result.ys)
    n_state = ys.shape[-1]
    component = check_component(component, n_state)
    ax = _axes(ax)
    param = param or next(iter(result.params))
    p = np.asarray(result.params[param])
    ok = np.asarray(result.ok)
    pts = ys[ok, :, component]
    xs = np.repeat(p[ok], pts.shape[1])
    n = xs.size
    ax.scatter(xs, pts.reshape(-1), s=marker_size(n) if s is None else s,
               alpha=marker_alpha(n) if alpha is None else alpha, color=color, linewidths=0,
               rasterized=True, **scatter_kw)
    if show_failed and (~ok).any():
        ax.plot(p[~ok], np.zeros((~ok).sum()), "x", color="red", ms=5,
                transform=ax.get_xaxis_transform(), clip_on=False,
                label=f"failed ({(~ok).sum()})")
        legend_outside(ax, fontsize=8)
    ax.set_xlabel(symbol(param))
    ax.set_ylabel(STATE_LABELS[component] if n_state == 2 else
                  f"{state_symbol(component, n_state)} (Poincaré section)")
    return ax


def plot_map(result, values, x=None, y=None, *, ax=None, label=None, cmap="viridis",
             center="auto", curves=None, **pcolor_kw):
    """2-D map of a per-member scalar over a `gearjax.grid` sweep.

    **Arguments:**

    - `result`: a `SweepResult` whose params came from `gearjax.grid` (two parameters).
    - `values`: `(batch,)` numbers to show (e.g. the largest Lyapunov exponent, or a period).
    - `x`, `y`: parameter names on the axes (default: the first two swept ones).
    - `label`: colour-bar label.
    - `cmap`: colour map (name or `Colormap`).
    - `center`: the value drawn in the colour map's middle colour, with a norm symmetric about
      it (`matplotlib.colors.CenteredNorm`, or `TwoSlopeNorm` when `vmin`/`vmax` are given);
      `"auto"` (default): 0 for a diverging colour map (`DIVERGING_CMAPS`, e.g. `coolwarm`
      for λ₁, so that λ₁ = 0 is white), none for the others; `None`: a linear norm from the
      smallest to the largest value.
    - `curves`: optional `BifurcationCurve`s (one or a list) drawn over the map in its
      parameters `x`, `y`, with the styles of `gearjax.plot_bifurcation_curves` (a curve whose
      parameters are the other way round is drawn swapped); the map's limits are kept (the
      curves are clipped to it), and a legend of the curves' kinds and special points sits
      below the axes (not on the right, so that the colour bar stays beside the map).
    - `**pcolor_kw`: passed to `pcolormesh` (`vmin`, `vmax`, `norm`, ...).

    **Returns:** the axes. Failed members are left blank.
    """
    import matplotlib.colors as mcolors

    names = list(result.params)
    x = x or names[0]
    y = y or names[1]
    if curves is not None:
        from ._plot_curves import _as_curves, _plane

        curves = _as_curves(curves)
        _plane(curves, x, y)
    ax = _axes(ax)
    px, py = np.asarray(result.params[x]), np.asarray(result.params[y])
    ux, uy = np.unique(px), np.unique(py)
    grid = np.full((uy.size, ux.size), np.nan)
    vals = np.where(np.asarray(result.ok), np.asarray(values, dtype=float), np.nan)
    grid[np.searchsorted(uy, py), np.searchsorted(ux, px)] = vals
    if isinstance(center, str) and center == "auto":
        name = cmap if isinstance(cmap, str) else getattr(cmap, "name", "")
        center = 0.0 if name in DIVERGING_CMAPS else None
    if center is not None and "norm" not in pcolor_kw:
        center = float(center)
        vmin, vmax = pcolor_kw.pop("vmin", None), pcolor_kw.pop("vmax", None)
        if vmin is None and vmax is None:
            pcolor_kw["norm"] = mcolors.CenteredNorm(vcenter=center)
        else:
            finite = vals[np.isfinite(vals)]
            vmin = float(np.min(finite, initial=center)) if vmin is None else float(vmin)
            vmax = float(np.max(finite, initial=center)) if vmax is None else float(vmax)
            if not vmin < center < vmax:
                raise ValueError(f"center = {center!r} must lie between vmin = {vmin!r} and "
                                 f"vmax = {vmax!r}")
            pcolor_kw["norm"] = mcolors.TwoSlopeNorm(vcenter=center, vmin=vmin, vmax=vmax)
    mesh = ax.pcolormesh(ux, uy, np.ma.masked_invalid(grid), cmap=cmap, shading="nearest",
                         **pcolor_kw)
    ax.figure.colorbar(mesh, ax=ax, label=label)
    ax.set_xlabel(symbol(x))
    ax.set_ylabel(symbol(y))
    if curves is not None:
        from ._plot_curves import _curves_legend, plot_bifurcation_curves

        limits = ax.get_xlim(), ax.get_ylim()
        plot_bifurcation_curves(curves, ax, x=x, y=y, legend=False)
        ax.set_xlim(limits[0])
        ax.set_ylim(limits[1])
        # Below the axes, so that the colour bar stays beside the map it explains.
        inches = ax.get_position().width * ax.figure.get_figwidth()
        _curves_legend(ax, loc="upper center", bbox_to_anchor=(0.5, -0.1),
                       ncol=int(np.clip(inches // 2.2, 1, 4)), fontsize=8)
    return ax
