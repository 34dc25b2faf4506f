"""Bifurcation diagrams of continued branches (matplotlib)."""

import zlib

import numpy as np

from .plot import check_component, legend_outside, marker_size, state_symbol, symbol

__all__ = ["plot_branch"]

_MARKERS = {"fold": ("o", "LP"), "period_doubling": ("s", "PD"), "branch_point": ("^", "BP"),
            "grazing_separation": ("v", "GS"), "grazing_back_flank": ("D", "GB")}
_KIND_NAMES = {"fold": "fold", "period_doubling": "period doubling",
               "branch_point": "branch point", "grazing_separation": "grazing, tooth separation",
               "grazing_back_flank": "grazing, back flank"}
# Markers of the grazing kinds of other switching functions (`f"grazing_{name}"`), picked by a
# hash of the name so that a kind keeps its marker wherever it is drawn.
_OTHER_GRAZING_MARKERS = (">", "<", "P", "X", "*", "h")


def _marker(kind):
    """`(marker, abbreviation, name)` of a bifurcation kind."""
    if kind in _MARKERS:
        return (*_MARKERS[kind], _KIND_NAMES[kind])
    if kind.startswith("grazing_"):
        name = kind[len("grazing_"):]
        marker = _OTHER_GRAZING_MARKERS[zlib.crc32(name.encode()) % len(_OTHER_GRAZING_MARKERS)]
        return marker, f"G:{name}", f"grazing, {name}"
    return "x", kind, kind

# gids of the artists `plot_branch` draws; the legend is rebuilt from them on every call, so a
# second branch on the same axes adds its entries to one legend.
_GID = "gearjax.plot_branch"


def _section_indices(periods: int, segments: int):
    """Indices of the shooting states lying on the section t = jT, j = 0..p-1 (if all do)."""
    if segments % periods == 0:
        return list(range(0, segments, segments // periods))
    return [0]


def plot_branch(branch, ax=None, component=0, overlay=None, *, color=None, label=None,
                annotate: bool = True, all_section_points: bool = True, overlay_kwargs=None,
                **line_kwargs):
    r"""Draw a `Branch`: stable parts solid, unstable parts dashed, bifurcations marked.

    A legend outside the axes (on the right) explains the line styles (stable, unstable), the
    bifurcation markers present and the overlay, with one entry per labelled branch; drawing a
    second branch on the same axes updates it.

    **Arguments:**

    - `branch`: a `Branch` from `continuation` or `switch_branch`.
    - `ax`: a matplotlib `Axes` (default: a new figure's).
    - `component`: which state coordinate of the stroboscopic section points to draw,
      `0..n_state - 1` (default 0; for a two-state model `0` is $x$, `1` is $\dot x$; a
      ValueError names any other value), or a callable `f(branch) -> array (n,)` (e.g. a
      response amplitude); bifurcation points are then placed by linear interpolation in
      arclength.
    - `overlay`: optional `(param_values, points)` from a brute-force sweep (e.g. Poincaré
      points of `gearjax.poincare` after the transient), drawn as dots sized by their number
      (`gearjax.plot.marker_size`); `points` of shape `(k,)`, `(k, n_state)` or a sweep's
      `ys` `(k, n_record, n_state)` (then `component` is taken; all `n_record` points of each
      of the `k` members are drawn), `param_values` of shape `(k,)`.
    - `color`, `label`: of the branch (one legend entry per branch, on a stable part if any).
    - `annotate`: label the bifurcation points (`LP` fold, `PD` period doubling, `BP` branch
      point, `GS` grazing with tooth separation, `GB` grazing with the back flank: the orbit
      touches a contact boundary tangentially; `G:name` the grazing of another switching
      function `name` of the model) with their parameter values. Markers: LP an open circle,
      PD a square, BP a triangle, GS a downward triangle, GB a diamond (filled).
    - `all_section_points`: for a period-$p$ branch draw all $p$ section points
      $y(jT)$, $j = 0..p-1$ (available when the number of segments is a multiple of $p$, as for
      branches from `switch_branch`), as a brute-force diagram shows them; else only $y(0)$.
    - `overlay_kwargs`: extra arguments of the overlay's `ax.scatter`.
    - `**line_kwargs`: extra arguments of `ax.plot` for the branch.

    **Returns:** the `Axes`.
    """
    import matplotlib.pyplot as plt

    params = np.asarray(branch.params, float)
    n_state = int(np.shape(branch.segment_states)[-1])
    if callable(component):
        curves = [np.asarray(component(branch), float)]
        if curves[0].shape != params.shape:
            raise ValueError(f"component(branch) has shape {curves[0].shape}; expected "
                             f"{params.shape}")
        comp_name = getattr(component, "__name__", "value")
        comp = None
        idx = [0]
    else:
        try:
            comp = check_component(component, n_state)
        except ValueError:
            raise ValueError(f"component = {component!r} is out of range; allowed: an integer "
                             f"0..{n_state - 1} (the state has n_state = {n_state} "
                             "coordinates) or a callable f(branch)") from None
        idx = (_section_indices(branch.periods, branch.segments) if all_section_points
               else [0])
        curves = [np.asarray(branch.segment_states[:, i, comp], float) for i in idx]
        sym = state_symbol(comp, n_state)
        comp_name = f"{sym} at t = nT" if len(idx) == branch.periods else \
            f"{sym} at t = n·{branch.periods}T"
    if ax is None:
        # Constrained layout keeps the legend (outside the axes) inside the figure.
        _, ax = plt.subplots(layout="constrained")
    stable = np.asarray(branch.stable, bool)
    if color is None:
        color = ax._get_lines.get_next_color()
    # Contiguous runs of equal stability; each run shares its end point with the next one.
    breaks = np.flatnonzero(stable[1:] != stable[:-1]) + 1
    starts = np.concatenate([[0], breaks])
    ends = np.concatenate([breaks, [len(params) - 1]])
    label_run = next((k for k, a in enumerate(starts) if stable[a]), 0)
    for values in curves:
        for k, (a, b) in enumerate(zip(starts, ends)):
            sl = slice(a, max(b, a) + 1)
            ax.plot(params[sl], values[sl], linestyle="-" if stable[a] else "--", color=color,
                    label=label if (k == label_run and values is curves[0]) else None,
                    gid=f"{_GID}:{'stable' if stable[a] else 'unstable'}", **line_kwargs)
    s_branch = np.asarray(branch.arclength, float)
    for bp in branch.bifurcations:
        marker, short, _ = _marker(bp.kind)
        if comp is None:
            ys = [float(np.interp(bp.arclength, s_branch, curves[0]))]
        else:
            ys = [bp.segment_states[i, comp] for i in idx
                  if i < bp.segment_states.shape[0]]
        for j, y in enumerate(ys):
            ax.plot([bp.param_value], [y], marker=marker, linestyle="none", color="k",
                    markerfacecolor="none" if bp.kind == "fold" else "k", markersize=6,
                    gid=f"{_GID}:bif:{bp.kind}")
            if annotate and j == 0:
                ax.annotate(f"{short} {bp.param_value:.6g}", (bp.param_value, y),
                            textcoords="offset points", xytext=(4, 4), fontsize=7)
    if overlay is not None:
        pv, pts = overlay
        pv = np.asarray(pv, float).reshape(-1)
        pts = np.asarray(pts, float)
        if pts.ndim in (2, 3):
            if comp is None:
                raise ValueError(f"overlay points of shape {pts.shape} need an integer "
                                 f"component 0..{n_state - 1}, not a callable")
            if pts.shape[-1] != n_state:
                raise ValueError(f"overlay points have shape {pts.shape}; allowed: (k,), "
                                 f"(k, n_state) = (k, {n_state}) or a sweep's ys (k, n_record, "
                                 f"n_state) = (k, r, {n_state})")
            pts = pts[..., comp]
            if pts.ndim == 2:  # a sweep's points: each parameter value has r of them
                pv = np.broadcast_to(pv[:, None], pts.shape).reshape(-1)
                pts = pts.reshape(-1)
        if pts.shape != pv.shape:
            raise ValueError(
                f"overlay: param_values {pv.shape} and points {pts.shape} do not match")
        kw = dict(s=marker_size(pv.size), color="0.4", alpha=0.7, linewidths=0, zorder=0,
                  label="Poincaré points (sweep)")
        kw.update(overlay_kwargs or {})
        ax.scatter(pv, pts, **kw)
    ax.set_xlabel(symbol(branch.param))
    ax.set_ylabel(comp_name)
    _branch_legend(ax)
    return ax


def _branch_legend(ax):
    """One legend for everything `plot_branch` drew on `ax`: the labelled branches and the
    overlay, then the line styles and bifurcation kinds present."""
    from matplotlib.lines import Line2D

    handles, _ = ax.get_legend_handles_labels()
    gids = {str(line.get_gid()) for line in ax.get_lines()}
    for style, name in (("-", "stable"), ("--", "unstable")):
        if f"{_GID}:{name}" in gids:
            handles.append(Line2D([], [], color="0.25", linestyle=style, label=name))
    prefix = f"{_GID}:bif:"
    others = sorted(g[len(prefix):] for g in gids
                    if g.startswith(prefix) and g[len(prefix):] not in _MARKERS)
    for kind in (*_MARKERS, *others):
        if f"{prefix}{kind}" in gids:
            marker, short, name = _marker(kind)
            handles.append(Line2D([], [], color="k", marker=marker, linestyle="none",
                                  markerfacecolor="none" if kind == "fold" else "k",
                                  markersize=6, label=f"{short}: {name}"))
    legend_outside(ax, handles=handles, fontsize=8)
