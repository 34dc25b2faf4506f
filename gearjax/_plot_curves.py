r"""Two-parameter bifurcation diagrams: `BifurcationCurve`s drawn in the plane of their parameters.

Each kind of curve has one line style, the same wherever it is drawn (alone, over a regime map
or over a λ₁ map): black, told apart by the dash pattern (so that the kinds stay distinct in
greyscale and over the categorical colours of `plot_regime_map`), with a thin white halo so that
they read on any background. `plot_regime_map(..., curves=)` and `plot_map(..., curves=)` use
this module.
"""

import zlib

import numpy as np

from ._curves import (
    CROSSING,
    CURVE_KINDS,
    CUSP,
    FOLD,
    FOLD_FLIP,
    GRAZING_BACK_FLANK,
    GRAZING_SEPARATION,
    PERIOD_DOUBLING,
    BifurcationCurve,
    is_curve_kind,
)
from .plot import legend_outside, symbol

__all__ = ["plot_bifurcation_curves", "CURVE_STYLES"]

# The same abbreviations as `plot_branch`'s bifurcation labels.
ABBREVIATIONS = {FOLD: "LP", PERIOD_DOUBLING: "PD", GRAZING_SEPARATION: "GS",
                 GRAZING_BACK_FLANK: "GB"}
_KIND_NAMES = {FOLD: "fold", PERIOD_DOUBLING: "period doubling",
               GRAZING_SEPARATION: "grazing, tooth separation",
               GRAZING_BACK_FLANK: "grazing, back flank"}

CURVE_STYLES = {
    FOLD: "-",
    PERIOD_DOUBLING: "--",
    GRAZING_SEPARATION: ":",
    GRAZING_BACK_FLANK: "-.",
}
"""The line style of each kind of curve: fold solid, period doubling dashed, grazing with tooth
separation dotted, grazing with the back flank dash-dotted (matplotlib's dash patterns, which
scale with the line width). The grazing of another switching function `name` of a model (kind
`f"grazing_{name}"`) gets one of `OTHER_GRAZING_STYLES`, picked by a hash of `name` (so it
keeps its style wherever it is drawn), and the abbreviation `G:name`."""
OTHER_GRAZING_STYLES = ((0, (3, 1, 1, 1, 1, 1)), (0, (1, 1)), (0, (5, 1)),
                        (0, (3, 1, 3, 1, 1, 1)), (0, (6, 2, 1, 2, 1, 2)))


def _style(kind):
    if kind in CURVE_STYLES:
        return CURVE_STYLES[kind]
    name = kind[len("grazing_"):]
    return OTHER_GRAZING_STYLES[zlib.crc32(name.encode()) % len(OTHER_GRAZING_STYLES)]


def _abbreviation(kind):
    if kind in ABBREVIATIONS:
        return ABBREVIATIONS[kind]
    if isinstance(kind, str) and kind.startswith("grazing_"):
        return f"G:{kind[len('grazing_'):]}"
    return str(kind)


def _kind_name(kind):
    if kind in _KIND_NAMES:
        return _KIND_NAMES[kind]
    return f"grazing, {kind[len('grazing_'):]}"

_COLOUR = "k"
_UNSTABLE_COLOUR = "0.45"
_UNSTABLE_WIDTH = 0.55  # fraction of the stable line's width
_HALO = "white"
_SPECIAL = {  # marker, face colour, legend label
    CUSP: ("^", "k", "CP: cusp"),
    FOLD_FLIP: ("D", "k", "LPPD: fold–flip"),
    CROSSING: ("o", "white", "crossing"),
}
_SPECIAL_SHORT = {CUSP: "CP", FOLD_FLIP: "LPPD"}
_UNSTABLE = ("light", "same", "hide")
# Two crossings of the same pair of kinds this close (relative, in both parameters) are one.
_SAME = 1e-6
# gids of the artists drawn here; the legend is rebuilt from them on every call, so that several
# calls on one axes share one legend.
_GID = "gearjax.plot_bifurcation_curves"


def _halo(linewidth):
    import matplotlib.patheffects as patheffects

    return [patheffects.Stroke(linewidth=linewidth + 1.2, foreground=_HALO),
            patheffects.Normal()]


def _as_curves(curves, name="curves"):
    items = [curves] if isinstance(curves, BifurcationCurve) else curves
    if not isinstance(items, (list, tuple)) or not items:
        raise ValueError(f"{name} = {curves!r:.80}: expected a BifurcationCurve or a non-empty "
                         "list of them")
    for i, c in enumerate(items):
        if not isinstance(c, BifurcationCurve):
            raise ValueError(f"{name}[{i}] is a {type(c).__name__}, not a BifurcationCurve")
        if not is_curve_kind(c.kind):
            raise ValueError(f"{name}[{i}].kind = {c.kind!r}; allowed: {CURVE_KINDS[:2]} or a "
                             "grazing kind 'grazing_<name>' of the model's switching functions")
    return list(items)


def _plane(curves, x, y, name="curves"):
    """The two axes' parameter names, checked against every curve."""
    first = tuple(curves[0].params)
    if x is None and y is None:
        x, y = first
    elif x is None:
        x = first[0] if first[0] != y else first[1]
    elif y is None:
        y = first[1] if first[1] != x else first[0]
    if x == y:
        raise ValueError(f"x = y = {x!r}: the two axes need two different parameters")
    for i, c in enumerate(curves):
        for axis, p in (("x", x), ("y", y)):
            if p not in c.params or p not in c.values:
                raise ValueError(f"{name}[{i}] (a {c.kind} curve in {tuple(c.params)}) has no "
                                 f"parameter {p!r} (the {axis} axis)")
        n = np.asarray(c.stable).shape[0]
        for p in (x, y):
            if np.shape(c.values[p]) != (n,):
                raise ValueError(f"{name}[{i}].values[{p!r}] has shape "
                                 f"{np.shape(c.values[p])}; expected ({n},), as `stable`")
    return x, y


def _special_label(curve, point):
    if point.kind == CROSSING:
        text = f"{_abbreviation(curve.kind)}×{_abbreviation(point.crossed)}"
    else:
        text = _SPECIAL_SHORT.get(point.kind, point.kind)
    return text if point.located else text + "?"


def curve_legend_handles(ax):
    """Legend handles for what `plot_bifurcation_curves` drew on `ax`: one per kind of curve
    present (in `CURVE_KINDS` order, then other grazing kinds by name), "orbit unstable" if a
    light part was drawn, then one per kind of special point present."""
    from matplotlib.lines import Line2D

    gids = {str(line.get_gid()) for line in ax.get_lines()}
    handles = []
    for kind in _kinds_drawn(gids):
        handles.append(Line2D([], [], color=_COLOUR, linestyle=_style(kind),
                              linewidth=1.6, path_effects=_halo(1.6),
                              label=f"{_abbreviation(kind)}: {_kind_name(kind)}"))
    if any(g.startswith(f"{_GID}:curve:") and g.endswith(":light") for g in gids):
        handles.append(Line2D([], [], color=_UNSTABLE_COLOUR, linewidth=1.6 * _UNSTABLE_WIDTH,
                              label="orbit unstable"))
    for kind, (marker, face, label) in _SPECIAL.items():
        if any(g == f"{_GID}:special:{kind}" or g.startswith(f"{_GID}:special:{kind}:")
               for g in gids):
            handles.append(Line2D([], [], marker=marker, linestyle="none", color=_COLOUR,
                                  markerfacecolor=face, markeredgecolor=_COLOUR, markersize=6,
                                  label=label))
    return handles


def _kinds_drawn(gids):
    """The kinds of curve drawn (by their artists' gids): `CURVE_KINDS` order, then the
    others by name."""
    prefix = f"{_GID}:curve:"
    drawn = {g[len(prefix):].rsplit(":", 1)[0] for g in gids if g.startswith(prefix)}
    return [k for k in CURVE_KINDS if k in drawn] + sorted(drawn - set(CURVE_KINDS))


def _legend_labels(ax):
    """Every label `curve_legend_handles` can give on `ax` (to tell its entries from a
    map's)."""
    gids = {str(line.get_gid()) for line in ax.get_lines()}
    kinds = set(CURVE_KINDS) | set(_kinds_drawn(gids))
    return ({f"{_abbreviation(k)}: {_kind_name(k)}" for k in kinds} | {"orbit unstable"}
            | {label for _, _, label in _SPECIAL.values()})


def _curves_legend(ax, **kwargs):
    """One legend outside the axes: the entries of a legend already there (e.g. a regime map's
    categories) that are not ours, then the curves'."""
    old = ax.get_legend()
    ours = _legend_labels(ax)
    handles = []
    if old is not None:
        for handle, text in zip(old.legend_handles, old.get_texts()):
            if text.get_text() not in ours:
                handle.set_label(text.get_text())
                handles.append(handle)
    handles += curve_legend_handles(ax)
    return legend_outside(ax, handles=handles, **kwargs)


def plot_bifurcation_curves(curves, ax=None, *, x=None, y=None, legend=True, annotate=True,
                            unstable="light", linewidth=1.6, zorder=3.0):
    r"""Draw `BifurcationCurve`s in the plane of their two parameters.

    Each kind has its own line style, always black, told apart by the dash pattern
    (`CURVE_STYLES`): fold (LP) solid, period doubling (PD) dashed, grazing with tooth
    separation (GS) dotted, grazing with the back flank (GB) dash-dotted; a thin white halo
    keeps them readable over a regime map's or a λ₁ map's colours. Where the orbit on the curve
    is unstable (`curve.stable` False: a multiplier outside the unit circle besides the critical
    one, so that the bifurcation is not seen in a forward sweep) the line keeps its dash pattern
    but is drawn thinner and grey (`unstable="light"`, default).

    Special points are marked in black: a cusp (CP) by a filled triangle, a fold–flip point
    (LPPD) by a filled diamond, a crossing with a curve of another kind by an open circle,
    labelled (`annotate=True`) by both kinds' abbreviations, this curve's first (e.g. "PD×GS").
    A crossing found on both curves (the same pair of kinds, within a relative $10^{-6}$ in
    both parameters) is marked once. A point whose root
    solve did not converge (`located` False) is marked at its estimate, its label followed by
    "?".

    A legend outside the axes (on the right) lists each kind of curve present once, "orbit
    unstable" if a light part was drawn, then the kinds of special points present; it keeps
    the entries of a legend already on the axes (a regime map's categories) before them, and a
    second call on the same axes updates it.

    **Arguments:**

    - `curves`: a `BifurcationCurve` or a list of them.
    - `ax`: a matplotlib `Axes` (default: a new figure's).
    - `x`, `y`: the parameters on the horizontal and vertical axes (default: the first curve's
      `params`, in order; given one, the other is the first curve's other parameter). A curve
      whose `params` are the other way round is drawn swapped, i.e. by name.
    - `legend`: draw (update) the legend.
    - `annotate`: label the special points.
    - `unstable`: how the parts where the orbit is unstable are drawn: `"light"` (thinner,
      grey), `"same"` (as the stable parts) or `"hide"` (not at all).
    - `linewidth`: the stable lines' width (points).
    - `zorder`: of the lines (the markers and labels go just above).

    **Returns:** the `Axes`.

    **Raises:** `ValueError` if `curves` holds something else than `BifurcationCurve`s, if a
    curve lacks the parameter of an axis (naming it), or for an unknown `unstable`.
    """
    import matplotlib.patheffects as patheffects
    import matplotlib.pyplot as plt

    curves = _as_curves(curves)
    if unstable not in _UNSTABLE:
        raise ValueError(f"unstable = {unstable!r}; allowed: {_UNSTABLE}")
    x, y = _plane(curves, x, y)
    if ax is None:
        # Constrained layout keeps the legend (outside the axes) inside the figure.
        _, ax = plt.subplots(layout="constrained")
    # Crossings already marked on these axes (by this call or an earlier one): (pair, x, y).
    marked = [(str(line.get_gid()), *line.get_xydata()[0]) for line in ax.get_lines()
              if str(line.get_gid()).startswith(f"{_GID}:special:{CROSSING}")]
    for curve in curves:
        xs = np.asarray(curve.values[x], float)
        ys = np.asarray(curve.values[y], float)
        stable = np.asarray(curve.stable, bool)
        style = _style(curve.kind)
        # Contiguous runs of equal stability; each run shares its end point with the next one.
        breaks = np.flatnonzero(stable[1:] != stable[:-1]) + 1
        starts = np.concatenate([[0], breaks]).astype(int)
        ends = np.concatenate([breaks, [len(stable) - 1]]).astype(int)
        for a, b in zip(starts, ends):
            light = not stable[a] and unstable == "light"
            if not stable[a] and unstable == "hide":
                continue
            lw = linewidth * _UNSTABLE_WIDTH if light else linewidth
            sl = slice(a, max(b, a) + 1)
            ax.plot(xs[sl], ys[sl], color=_UNSTABLE_COLOUR if light else _COLOUR,
                    linestyle=style, linewidth=lw, path_effects=_halo(lw), zorder=zorder,
                    gid=f"{_GID}:curve:{curve.kind}:{'light' if light else 'full'}")
        for point in curve.special_points:
            px, py = float(point.values[x]), float(point.values[y])
            marker, face, _ = _SPECIAL.get(point.kind, ("x", _COLOUR, point.kind))
            gid = f"{_GID}:special:{point.kind}"
            if point.kind == CROSSING:
                gid += ":" + "|".join(sorted((curve.kind, str(point.crossed))))
                if any(g == gid and np.isclose(mx, px, rtol=_SAME, atol=0.0)
                       and np.isclose(my, py, rtol=_SAME, atol=0.0) for g, mx, my in marked):
                    continue
                marked.append((gid, px, py))
            ax.plot([px], [py], marker=marker, linestyle="none", color=_COLOUR,
                    markerfacecolor=face, markeredgecolor=_COLOUR, markersize=6,
                    zorder=zorder + 0.1, gid=gid)
            if annotate:
                ax.annotate(_special_label(curve, point), (px, py), textcoords="offset points",
                            xytext=(4, 4), fontsize=7, zorder=zorder + 0.2,
                            path_effects=[patheffects.withStroke(linewidth=2, foreground=_HALO)],
                            gid=f"{_GID}:label")
    ax.set_xlabel(symbol(x))
    ax.set_ylabel(symbol(y))
    if legend:
        _curves_legend(ax)
    return ax
