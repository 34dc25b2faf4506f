"""The figures: zero-centred diverging maps, marker sizes that follow the number of points, the
paper's symbols (ν, ζ, η, ẋ) in every label, a stable/unstable legend on branch plots, and
legends off the data.

The results drawn here are small stand-ins with the attributes the plotting functions read
(no integration): the figures, not the physics, are under test. Set `GEARJAX_FIGURE_DIR` to
keep the PNGs for a look.
"""

import functools
import os
import re
import types

import matplotlib
import matplotlib.colors as mcolors
import numpy as np
import pytest

import gearjax as gj
import gearjax.plot
from gearjax._classify import Regime, RegimeMap, plot_regime_map
from gearjax._curves import BifurcationCurve, SpecialPoint
from gearjax._fit import _fit_figure
from gearjax._paper import SATO_CASES, _plot_case

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# Parameter names written out, and the old velocity label: none may appear in a figure.
_FORBIDDEN = re.compile(r"\b(nu|zeta|eta|theta|B0)\b|dx/dt|\bv =")


def _save(fig, name):
    out = os.environ.get("GEARJAX_FIGURE_DIR")
    if out:
        os.makedirs(out, exist_ok=True)
        fig.savefig(os.path.join(out, f"{name}.png"), dpi=100)


def _texts(fig):
    """Every text of a figure: titles, axis labels, legend entries, annotations."""
    out = [t.get_text() for t in fig.texts]
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
        out += [t.get_text() for t in ax.texts]
        if ax.get_legend() is not None:
            out += [t.get_text() for t in ax.get_legend().get_texts()]
    return [t for t in out if t]


def _check_symbols(fig):
    texts = _texts(fig)
    bad = [t for t in texts if _FORBIDDEN.search(t)]
    assert not bad, bad
    return texts


def _sweep_stand_in(params, ys, status=None):
    n = len(next(iter(params.values())))
    status = np.zeros(n, np.int32) if status is None else np.asarray(status)
    return types.SimpleNamespace(params={k: np.asarray(v) for k, v in params.items()},
                                 ys=np.asarray(ys), ok=status == 0, status=status)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# -- λ1 maps -------------------------------------------------------------------------------


def _lambda_map():
    g = gj.grid(nu=np.linspace(1.0, 3.0, 6), B=np.linspace(0.5, 4.0, 5))
    n = g["nu"].size
    # Mostly negative exponents and a few positive ones, as in a regime map: an uncentred
    # colour scale would put its white at (min + max) / 2 = +0.04.
    lam = np.linspace(-0.02, 0.1, n)
    return _sweep_stand_in(g, np.zeros((n, 1, 2))), lam


def test_lambda1_map_is_centred_on_zero():
    res, lam = _lambda_map()
    ax = gj.plot_map(res, lam, ax=plt.subplots(layout="constrained")[1],
                     label=f"largest Lyapunov exponent {gearjax.plot.symbol('lambda1')}",
                     cmap="coolwarm")
    _save(ax.figure, "lambda1_map")
    norm = ax.collections[0].norm
    assert isinstance(norm, (mcolors.CenteredNorm, mcolors.TwoSlopeNorm))
    assert norm.vcenter == 0.0
    assert float(norm(0.0)) == pytest.approx(0.5)  # λ1 = 0 is the middle (white) colour
    # Symmetric: the largest |λ1| reaches an end of the scale.
    assert float(norm(0.1)) == pytest.approx(1.0) and float(norm(-0.1)) == pytest.approx(0.0)
    _check_symbols(ax.figure)
    # With vmin/vmax (asymmetric): a TwoSlopeNorm, still centred on zero.
    _, ax2 = plt.subplots()
    gj.plot_map(res, lam, ax=ax2, cmap="RdBu_r", vmin=-0.05, vmax=0.2)
    norm2 = ax2.collections[0].norm
    assert isinstance(norm2, mcolors.TwoSlopeNorm) and norm2.vcenter == 0.0
    assert float(norm2(0.0)) == pytest.approx(0.5)
    # A sequential map is not centred (a count, a period) unless asked; center=None switches
    # centring off, center=c puts c in the middle.
    _, ax3 = plt.subplots()
    gj.plot_map(res, lam, ax=ax3)
    norm3 = ax3.collections[0].norm
    assert not hasattr(norm3, "vcenter") and norm3.vmin == pytest.approx(-0.02)
    _, ax4 = plt.subplots()
    gj.plot_map(res, lam, ax=ax4, cmap="coolwarm", center=None)
    assert float(ax4.collections[0].norm(0.0)) == pytest.approx(1 / 6)  # the old, uncentred
    _, ax5 = plt.subplots()
    gj.plot_map(res, lam, ax=ax5, cmap="viridis", center=0.05)
    assert ax5.collections[0].norm.vcenter == 0.05
    with pytest.raises(ValueError, match=r"center = 0.0 must lie between vmin = 0.01"):
        gj.plot_map(res, lam, ax=ax5, cmap="coolwarm", vmin=0.01, vmax=0.2)


# -- marker sizes --------------------------------------------------------------------------


@pytest.mark.parametrize("members, records", [(5, 2), (100, 100)])
def test_bifurcation_marker_size_follows_the_number_of_points(members, records):
    rng = np.random.default_rng(0)
    res = _sweep_stand_in({"nu": np.linspace(1.0, 3.0, members)},
                          rng.normal(size=(members, records, 2)))
    ax = gj.plot_bifurcation(res)
    _save(ax.figure, f"bifurcation_{members * records}")
    (points,) = ax.collections
    n = members * records
    assert points.get_offsets().shape[0] == n
    size, alpha = float(points.get_sizes()[0]), points.get_alpha()
    assert size == gearjax.plot.marker_size(n) == pytest.approx(np.clip(4500 / n, 1, 25))
    assert alpha == gearjax.plot.marker_alpha(n)
    if n == 10:
        assert size == 25.0 and alpha == 1.0  # a 5-point dot: visible, not a pixel
    else:
        assert size == 1.0 and alpha == 0.35  # the floor: one point across, still visible
    # An explicit size and opacity win.
    ax2 = gj.plot_bifurcation(res, s=0.3, alpha=0.2)
    assert float(ax2.collections[0].get_sizes()[0]) == 0.3
    assert ax2.collections[0].get_alpha() == 0.2


def test_bifurcation_labels_and_failed_legend_off_the_data():
    status = np.zeros(20, np.int32)
    status[[3, 7]] = int(gj.Status.MAX_STEPS)
    rng = np.random.default_rng(1)
    res = _sweep_stand_in({"zeta": np.linspace(0.01, 0.1, 20)}, rng.normal(size=(20, 8, 2)),
                          status)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), layout="constrained")
    for comp, ax in enumerate(axes):
        gj.plot_bifurcation(res, component=comp, ax=ax)
    _save(fig, "bifurcation_failed")
    assert axes[0].get_xlabel() == "ζ" and axes[0].get_ylabel().startswith("x ")
    assert axes[1].get_ylabel().startswith("ẋ ")
    _check_symbols(fig)
    fig.canvas.draw()
    for ax in axes:
        box = ax.get_legend().get_window_extent()
        assert box.x0 >= ax.get_window_extent().x1  # right of the axes
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["failed (2)"]


# -- branch plots --------------------------------------------------------------------------


def _branch_stand_in(param="zeta", periods=1, n=40, flip=25, kinds=("fold",)):
    s = np.linspace(0.0, 1.0, n)
    params = 0.05 + 0.04 * np.sin(2.5 * s)
    states = np.stack([1.0 + s, -0.5 + s ** 2], axis=1)
    bifs = [types.SimpleNamespace(kind=k, param_value=float(params[flip]),
                                  segment_states=states[flip][None], arclength=float(s[flip]))
            for k in kinds]
    return types.SimpleNamespace(param=param, params=params, stable=np.arange(n) < flip,
                                 segment_states=states[:, None, :], arclength=s,
                                 bifurcations=bifs, periods=periods, segments=periods)


def test_branch_overlay_takes_a_sweeps_points():
    # A sweep's ys (k, n_record, n_state): every point of every member is drawn, at its
    # member's parameter value, in the chosen component.
    ys = np.arange(4 * 3 * 2, dtype=float).reshape(4, 3, 2)
    pv = np.array([0.05, 0.06, 0.07, 0.08])
    fig, ax = plt.subplots()
    gj.plot_branch(_branch_stand_in(), ax=ax, component=1, overlay=(pv, ys))
    (dots,) = [c for c in ax.collections if c.get_label() == "Poincaré points (sweep)"]
    xy = np.asarray(dots.get_offsets())
    np.testing.assert_array_equal(xy[:, 0], np.repeat(pv, 3))
    np.testing.assert_array_equal(xy[:, 1], ys[..., 1].reshape(-1))
    with pytest.raises(ValueError, match=r"a sweep's ys \(k, n_record, n_state\)"):
        gj.plot_branch(_branch_stand_in(), overlay=(pv, np.zeros((4, 3, 5))))
    plt.close(fig)


def test_branch_plot_has_a_stable_unstable_legend_off_the_data():
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    gj.plot_branch(_branch_stand_in(), ax=ax, label="period 1",
                   overlay=(np.full(5, 0.06), np.linspace(1.0, 2.0, 5)))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["period 1", "Poincaré points (sweep)", "stable", "unstable", "LP: fold"]
    styles = dict(zip(labels, (h.get_linestyle() for h in ax.get_legend().legend_handles
                               if hasattr(h, "get_linestyle"))))
    assert styles["stable"] == "-" and styles["unstable"] == "--"
    assert ax.get_xlabel() == "ζ" and ax.get_ylabel() == "x at t = nT"
    # A second branch on the same axes: one legend with both, the styles listed once.
    gj.plot_branch(_branch_stand_in(kinds=("period_doubling",)), ax=ax, component=1,
                   label="period 2")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["period 1", "Poincaré points (sweep)", "period 2", "stable", "unstable",
                      "LP: fold", "PD: period doubling"]
    assert ax.get_ylabel() == "ẋ at t = nT"
    _save(fig, "branch")
    _check_symbols(fig)
    fig.canvas.draw()
    assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1
    # A branch that is stable throughout lists no "unstable" style.
    _, ax2 = plt.subplots()
    gj.plot_branch(_branch_stand_in(param="nu", flip=40, kinds=()), ax=ax2)
    assert [t.get_text() for t in ax2.get_legend().get_texts()] == ["stable"]
    assert ax2.get_xlabel() == "ν"


# -- the fit report's figure ---------------------------------------------------------------


def test_fit_plot_legend_does_not_cover_the_data():
    ts = np.linspace(0.0, 25.0, 161)
    te = 1.0 + 0.8 * np.sin(1.5 * ts) + 0.3 * np.sin(3.0 * ts)
    rng = np.random.default_rng(2)
    result = types.SimpleNamespace(
        ts=ts, te_fit=te, residuals=0.02 * rng.standard_normal(ts.size),
        params={"zeta": 0.0801, "eta": 2.003, "B": 3.49, "B0": 1.01},
        stderr={"zeta": 4e-4, "eta": 0.01, "B": 0.02, "B0": 0.01},
        names=("zeta", "eta", "B", "B0"), segment_states=np.zeros((4, 2)))
    fig = _fit_figure(result, ts, te + 0.02 * rng.standard_normal(ts.size))
    _save(fig, "fit")
    texts = _check_symbols(fig)
    assert any(t.startswith("ζ = 0.0801 ± 0.0004, η = 2.003") for t in texts)
    fig.draw_without_rendering()  # a standalone Figure: runs its constrained layout
    for ax in fig.axes:
        legend = ax.get_legend().get_window_extent()
        # No data point (in display coordinates) lies in the legend's box ...
        for line in ax.get_lines():
            xy = ax.transData.transform(np.asarray(line.get_xydata()))
            inside = ((xy[:, 0] >= legend.x0) & (xy[:, 0] <= legend.x1)
                      & (xy[:, 1] >= legend.y0) & (xy[:, 1] <= legend.y1))
            assert not inside.any(), line.get_label()
        # ... because the legend is outside the axes, and inside the figure.
        assert legend.x0 >= ax.get_window_extent().x1
        assert legend.x1 <= fig.bbox.x1 + 0.5


# -- the paper's figures and the regime map -------------------------------------------------


def test_paper_figure_labels(tmp_path):
    case = SATO_CASES[0]
    model = case.model()
    T = float(model.period)
    ts = np.linspace(0.0, 4 * T, 257)
    ys = np.stack([np.sin(1.5 * ts), 1.5 * np.cos(1.5 * ts)], axis=1)
    sections = {1: np.tile([[0.3, 0.1], [0.5, -0.2]], (50, 1))}  # period 2: two points
    fig = _plot_case(case, model, sections, ts, ys, 1.0 + ys[:, 0], tmp_path / "fig1.png")
    _save(fig, "paper_fig1")
    texts = _check_symbols(fig)
    assert [ax.get_ylabel() for ax in fig.axes[:2]] == ["ẋ", "ẋ"]
    assert any("ν=1.5, ζ=0.08, B=3.5, B₀=1, η=7" in t for t in texts)
    # Two distinct points: drawn as large dots, not pixels.
    assert float(fig.axes[0].collections[0].get_sizes()[0]) == 25.0


def _map_stand_in(code, period):
    g = gj.grid(nu=np.array([1.0, 2.0, 3.0]), B=np.array([0.5, 1.5]))
    n = g["nu"].size
    return RegimeMap({k: np.asarray(v) for k, v in g.items()}, np.asarray(code, np.int32),
                     np.asarray(period, np.int32), np.zeros(n), np.zeros((n, 2)),
                     np.zeros((n, 2)), np.zeros(n, np.int32), np.zeros((n, 4, 2)), ("nu", "B"))


def test_regime_map_draws_transients_hatched_in_their_period_colour():
    code = [Regime.PERIODIC, Regime.TRANSIENT, Regime.CHAOTIC, Regime.TRANSIENT,
            Regime.PERIODIC, Regime.QUASIPERIODIC]
    period = [1, 2, 0, 0, 2, 0]
    ax = plot_regime_map(_map_stand_in(code, period), title="ζ = 0.08, η = 7")
    _save(ax.figure, "regime_map_transient")
    legend = ax.get_legend()
    labels = [t.get_text() for t in legend.get_texts()]
    assert labels == ["period 1", "period 2", "transient → period 2", "periodic → aperiodic",
                      "quasi-periodic", "chaotic"]
    faces = [mcolors.to_hex(h.get_facecolor()) for h in legend.legend_handles]
    hatches = [h.get_hatch() for h in legend.legend_handles]
    assert faces[2] == faces[1]  # settles on period 2: period 2's colour ...
    assert hatches[2] == "////" and hatches[1] is None  # ... hatched
    assert hatches[3] == "////"
    # The hatched cells are the two transient members.
    mesh, hatch = ax.collections
    assert len(hatch.get_paths()) == 2 and hatch.get_hatch() == "////"
    _check_symbols(ax.figure)


# -- two-parameter bifurcation curves --------------------------------------------------------

_CURVE_LABELS = ["LP: fold", "PD: period doubling", "GS: grazing, tooth separation",
                 "GB: grazing, back flank"]


@functools.cache
def _model():
    return gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)


def _special(kind, values, crossed=None, located=True):
    return SpecialPoint(kind, crossed, values, np.zeros(2), np.zeros((1, 2)),
                                   np.zeros(2, complex), 0.0, 3, 0.0, located)


def _curve(kind, params, first, second, stable=None, special=()):
    n = len(first)
    stable = np.ones(n, bool) if stable is None else np.asarray(stable)
    return BifurcationCurve(
        kind, params, {params[0]: np.asarray(first, float), params[1]: np.asarray(second, float)},
        np.zeros((n, 2)), np.zeros((n, 1, 2)), np.zeros((n, 2), complex), stable, None,
        np.linspace(0.0, 1.0, n), list(special), "bounds", _model(), 1, 1, {})


def _curves():
    """A fold curve (unstable past its 7th point, with a cusp), a period-doubling curve
    continued in (B, ν), i.e. the other way round (a fold-flip point, a crossing with the
    grazing curve), a tooth-separation grazing curve (the same crossing) and a back-flank one."""
    t = np.linspace(0.0, 1.0, 10)
    nu = 1.0 + 2.0 * t
    fold = _curve("fold", ("nu", "B"), nu, 0.5 + 3.0 * (t - 0.5) ** 2, t < 0.7,
                  [_special("cusp", {"nu": 2.0, "B": 0.5})])
    pd = _curve("period_doubling", ("B", "nu"), 0.5 + 3.5 * t, 1.2 + 1.5 * t, None,
                [_special("fold_flip", {"B": 1.9, "nu": 1.8}),
                 _special("crossing", {"B": 3.0, "nu": 2.5}, crossed="grazing_separation")])
    gs = _curve("grazing_separation", ("nu", "B"), nu, 5.5 - nu,
                special=[_special("crossing", {"nu": 2.5, "B": 3.0},
                                  crossed="period_doubling", located=False)])
    gb = _curve("grazing_back_flank", ("nu", "B"), nu, np.full(10, 3.8))
    return fold, pd, gs, gb


def _curve_lines(ax, kind):
    return [line for line in ax.get_lines()
            if str(line.get_gid()).startswith(f"gearjax.plot_bifurcation_curves:curve:{kind}:")]


def _legend_labels(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_bifurcation_curves_one_style_and_one_legend_entry_per_kind():
    fold, pd, gs, gb = _curves()
    second_fold = _curve("fold", ("nu", "B"), [1.0, 2.0, 3.0], [2.0, 2.2, 2.1])
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    gj.plot_bifurcation_curves([fold, pd, gs, gb, second_fold], ax=ax)
    _save(fig, "bifurcation_curves")
    assert ax.get_xlabel() == "ν" and ax.get_ylabel() == "B"
    _check_symbols(fig)
    styles = {}
    for kind in ("fold", "period_doubling", "grazing_separation", "grazing_back_flank"):
        full = [line for line in _curve_lines(ax, kind) if line.get_gid().endswith(":full")]
        assert full, kind
        assert {line.get_linestyle() for line in full} == {full[0].get_linestyle()}
        assert all(mcolors.to_hex(line.get_color()) == "#000000" for line in full)
        # A white halo under each line.
        assert all(any(getattr(e, "_gc", {}).get("foreground") == "white"
                       for e in line.get_path_effects()) for line in full)
        styles[kind] = full[0].get_linestyle()
    assert styles == {"fold": "-", "period_doubling": "--", "grazing_separation": ":",
                      "grazing_back_flank": "-."}
    # One entry per kind (two fold curves, one "LP" entry), in the same style as the lines.
    labels = _legend_labels(ax)
    assert labels == _CURVE_LABELS + ["orbit unstable", "CP: cusp", "LPPD: fold–flip",
                                      "crossing"]
    handles = dict(zip(labels, ax.get_legend().legend_handles))
    for label, kind in zip(_CURVE_LABELS, styles):
        assert handles[label].get_linestyle() == styles[kind]
    fig.canvas.draw()
    assert ax.get_legend().get_window_extent().x0 >= ax.get_window_extent().x1
    # A second call on the same axes: still one entry per kind.
    gj.plot_bifurcation_curves(_curve("period_doubling", ("nu", "B"), [1.0, 3.0], [1.0, 1.5]),
                               ax=ax)
    assert _legend_labels(ax) == labels


def test_bifurcation_curves_unstable_parts_are_thinner_and_grey():
    fold = _curves()[0]  # stable on points 0..6, unstable on 7..9
    ax = gj.plot_bifurcation_curves(fold)
    full, light = (sorted((line for line in _curve_lines(ax, "fold")
                           if line.get_gid().endswith(end)), key=lambda line: line.get_xdata()[0])
                   for end in (":full", ":light"))
    assert len(full) == 1 and len(light) == 1
    # The runs share their end point: the line is unbroken.
    np.testing.assert_array_equal(full[0].get_xdata(), fold.values["nu"][:8])
    np.testing.assert_array_equal(light[0].get_xdata(), fold.values["nu"][7:])
    assert light[0].get_linewidth() < full[0].get_linewidth()
    assert light[0].get_linestyle() == "-"
    assert mcolors.to_hex(light[0].get_color()) != "#000000"
    assert "orbit unstable" in _legend_labels(ax)
    _, ax2 = plt.subplots()
    gj.plot_bifurcation_curves(fold, ax=ax2, unstable="hide")
    (only,) = _curve_lines(ax2, "fold")
    np.testing.assert_array_equal(only.get_xdata(), fold.values["nu"][:8])
    _, ax3 = plt.subplots()
    gj.plot_bifurcation_curves(fold, ax=ax3, unstable="same")
    assert {line.get_linewidth() for line in _curve_lines(ax3, "fold")} == {1.6}
    assert "orbit unstable" not in _legend_labels(ax3)


def test_bifurcation_curves_with_swapped_params_are_drawn_swapped():
    fold, pd, _, _ = _curves()
    ax = gj.plot_bifurcation_curves([fold, pd])  # the axes: fold's (ν, B)
    (line,) = _curve_lines(ax, "period_doubling")
    np.testing.assert_array_equal(line.get_xdata(), pd.values["nu"])
    np.testing.assert_array_equal(line.get_ydata(), pd.values["B"])
    # Asked for (B, ν): the fold curve is swapped, the period-doubling curve is not.
    _, ax2 = plt.subplots()
    gj.plot_bifurcation_curves([fold, pd], ax=ax2, x="B")
    assert ax2.get_xlabel() == "B" and ax2.get_ylabel() == "ν"
    (line,) = _curve_lines(ax2, "period_doubling")
    np.testing.assert_array_equal(line.get_xdata(), pd.values["B"])
    lines = _curve_lines(ax2, "fold")
    np.testing.assert_array_equal(np.concatenate([ln.get_xdata() for ln in lines]),
                                  np.concatenate([fold.values["B"][:8], fold.values["B"][7:]]))
    marks = {line.get_gid().split(":")[2]: tuple(line.get_xydata()[0]) for line in ax2.get_lines()
             if ":special:" in str(line.get_gid())}
    assert marks["cusp"] == (0.5, 2.0) and marks["fold_flip"] == (1.9, 1.8)


def test_bifurcation_curves_mark_and_label_special_points():
    ax = gj.plot_bifurcation_curves(list(_curves()))
    _save(ax.figure, "bifurcation_curves_special")
    special = [line for line in ax.get_lines() if ":special:" in str(line.get_gid())]
    kinds = [line.get_gid().split(":")[2] for line in special]
    # The crossing found on the period-doubling and on the grazing curve is marked once.
    assert sorted(kinds) == ["crossing", "cusp", "fold_flip"]
    by_kind = dict(zip(kinds, special))
    assert len({line.get_marker() for line in special}) == 3
    assert tuple(by_kind["crossing"].get_xydata()[0]) == (2.5, 3.0)
    assert tuple(by_kind["cusp"].get_xydata()[0]) == (2.0, 0.5)
    texts = {t.get_text(): t.xy for t in ax.texts}
    assert texts == {"CP": (2.0, 0.5), "LPPD": (1.8, 1.9), "PD×GS": (2.5, 3.0)}
    # The crossing seen from the grazing curve, whose root solve did not converge: "?".
    _, ax2 = plt.subplots()
    gj.plot_bifurcation_curves(_curves()[2], ax=ax2)
    assert [t.get_text() for t in ax2.texts] == ["GS×PD?"]
    _, ax3 = plt.subplots()
    gj.plot_bifurcation_curves(list(_curves()), ax=ax3, annotate=False)
    assert not ax3.texts and len([ln for ln in ax3.get_lines()
                                  if ":special:" in str(ln.get_gid())]) == 3


def test_bifurcation_curves_bad_input_names_the_argument():
    fold, pd, _, _ = _curves()
    with pytest.raises(ValueError, match=r"curves = 'fold'"):
        gj.plot_bifurcation_curves("fold")
    with pytest.raises(ValueError, match=r"curves = \[\]"):
        gj.plot_bifurcation_curves([])
    with pytest.raises(ValueError, match=r"curves\[1\] is a dict, not a BifurcationCurve"):
        gj.plot_bifurcation_curves([fold, {"kind": "fold"}])
    with pytest.raises(ValueError, match=r"curves\[0\] \(a fold curve in \('nu', 'B'\)\) has no "
                                         r"parameter 'zeta' \(the y axis\)"):
        gj.plot_bifurcation_curves([fold, pd], y="zeta")
    with pytest.raises(ValueError, match=r"unstable = 'dim'"):
        gj.plot_bifurcation_curves(fold, unstable="dim")
    res, lam = _lambda_map()
    with pytest.raises(ValueError, match=r"curves\[0\] \(a fold curve .* no parameter 'zeta'"):
        gj.plot_map(types.SimpleNamespace(params={"nu": res.params["nu"],
                                                  "zeta": res.params["B"]}, ok=res.ok),
                    lam, curves=fold)
    with pytest.raises(ValueError, match=r"curves = 3"):
        gj.plot_map(res, lam, curves=3)
    code = [Regime.PERIODIC] * 6
    with pytest.raises(ValueError, match=r"curves\[0\] .* no parameter 'B'"):
        plot_regime_map(_map_stand_in(code, [1] * 6),
                        curves=_curve("fold", ("nu", "zeta"), [1.0, 2.0], [0.1, 0.2]))
    g = gj.grid(nu=np.array([1.0, 2.0, 3.0]))
    one_d = RegimeMap({"nu": np.asarray(g["nu"])}, np.ones(3, np.int32), np.ones(3, np.int32),
                      np.zeros(3), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros(3, np.int32),
                      np.zeros((3, 4, 2)), ("nu",))
    with pytest.raises(ValueError, match=r"curves: a 1-D map"):
        plot_regime_map(one_d, curves=fold)


def test_regime_map_with_curves_keeps_its_legend_and_limits():
    code = [Regime.PERIODIC, Regime.TRANSIENT, Regime.CHAOTIC, Regime.TRANSIENT,
            Regime.PERIODIC, Regime.QUASIPERIODIC]
    period = [1, 2, 0, 0, 2, 0]
    plain = plot_regime_map(_map_stand_in(code, period))
    fold, pd, gs, _ = _curves()
    ax = plot_regime_map(_map_stand_in(code, period), curves=[fold, pd, gs])
    _save(ax.figure, "regime_map_curves")
    map_labels = _legend_labels(plain)
    assert _legend_labels(ax) == map_labels + _CURVE_LABELS[:3] + [
        "orbit unstable", "CP: cusp", "LPPD: fold–flip", "crossing"]
    # The map's entries are still its patches, hatching included.
    handles = ax.get_legend().legend_handles
    assert [h.get_hatch() for h in handles[:6]] == [h.get_hatch() for h in
                                                     plain.get_legend().legend_handles]
    assert [mcolors.to_hex(h.get_facecolor()) for h in handles[:6]] == \
        [mcolors.to_hex(h.get_facecolor()) for h in plain.get_legend().legend_handles]
    assert ax.get_xlim() == plain.get_xlim() and ax.get_ylim() == plain.get_ylim()
    assert len(ax.collections) == len(plain.collections)  # the map's mesh and hatching
    assert _curve_lines(ax, "fold") and _curve_lines(ax, "period_doubling")
    assert all(line.get_zorder() > ax.collections[0].get_zorder() for line in ax.get_lines())
    _check_symbols(ax.figure)
    # Curves drawn later on the map: the same single legend.
    ax2 = plot_regime_map(_map_stand_in(code, period))
    gj.plot_bifurcation_curves([fold, pd, gs], ax=ax2)
    assert _legend_labels(ax2) == _legend_labels(ax)
    again = ax2.get_legend().legend_handles
    assert [h.get_hatch() for h in again[:6]] == [h.get_hatch() for h in handles[:6]]
    assert [mcolors.to_hex(h.get_facecolor()) for h in again[:6]] == \
        [mcolors.to_hex(h.get_facecolor()) for h in handles[:6]]


def test_lambda1_map_with_curves_keeps_its_colour_bar_and_limits():
    res, lam = _lambda_map()
    _, plain = plt.subplots(figsize=(8, 5), layout="constrained")
    gj.plot_map(res, lam, ax=plain, cmap="coolwarm")
    fig, ax = plt.subplots(figsize=(8, 5), layout="constrained")
    gj.plot_map(res, lam, ax=ax, cmap="coolwarm", label="λ₁", curves=list(_curves()))
    _save(fig, "lambda1_map_curves")
    assert len(fig.axes) == 2 and fig.axes[1].get_ylabel() == "λ₁"  # the colour bar
    assert ax.collections[0].norm.vcenter == 0.0
    assert ax.get_xlim() == plain.get_xlim() and ax.get_ylim() == plain.get_ylim()
    assert _legend_labels(ax) == _CURVE_LABELS + ["orbit unstable", "CP: cusp",
                                                  "LPPD: fold–flip", "crossing"]
    fig.canvas.draw()
    # The legend is below the axes (the colour bar stays beside the map), inside the figure.
    box, axes_box = ax.get_legend().get_window_extent(), ax.get_window_extent()
    assert box.y1 <= axes_box.y0 and box.y0 >= fig.bbox.y0 - 0.5
    _check_symbols(fig)


def test_branch_plot_marks_grazing():
    branch = _branch_stand_in(kinds=())
    flip = 25
    for kind, k in (("grazing_separation", 10), ("grazing_back_flank", flip)):
        branch.bifurcations.append(gj.BifurcationPoint(
            kind=kind, param="zeta", param_value=float(branch.params[k]),
            y=branch.segment_states[k, 0], segment_states=branch.segment_states[k],
            multipliers=np.array([0.5, 0.2], complex), test_value=0.0, index=k,
            eigenvector=np.zeros(2), tangent=np.zeros(3), periods=1, located=True,
            iterations=3, arclength=float(branch.arclength[k])))
    ax = gj.plot_branch(branch, label="period 1")
    _save(ax.figure, "branch_grazing")
    assert _legend_labels(ax) == ["period 1", "stable", "unstable",
                                  "GS: grazing, tooth separation", "GB: grazing, back flank"]
    marks = {line.get_gid().rsplit(":", 1)[1]: line for line in ax.get_lines()
             if ":bif:" in str(line.get_gid())}
    assert set(marks) == {"grazing_separation", "grazing_back_flank"}
    assert marks["grazing_separation"].get_marker() != marks["grazing_back_flank"].get_marker()
    assert tuple(marks["grazing_separation"].get_xydata()[0]) == (
        branch.params[10], branch.segment_states[10, 0, 0])
    texts = sorted(t.get_text() for t in ax.texts)
    assert texts == sorted([f"GS {branch.params[10]:.6g}", f"GB {branch.params[flip]:.6g}"])
    _check_symbols(ax.figure)
