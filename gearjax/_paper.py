r"""The paper's figures: Dyk, Krupa, Osiński (1994), Figs. 1-4 (Sato model) and 5-8 (Müller model).

Each parameter set (`docs/models.md`: the table of §1 for `SATO_CASES`, §2.5 for `MULLER_CASES`)
gets one PNG with the paper's three panels, (a) the stroboscopic Poincaré map, (b) the phase plane,
(c) the dynamic load $P = F(t, x)$ (for the Sato model $k(t)g(x, \eta)$), and the numbers behind
it as `.npz`. The last Müller case adds random base-pitch errors $f_{pi} = \pm 2$ ($z = 17$ teeth,
a fixed `jax.random` key) to the Fig. 8 set: its excitation repeats every $zT$, so it gets two
section panels, $t = n\,zT$ (the excitation's period) and $t = nT$. `python -m gearjax paper` and
`experiments/paper_sato.py`, `experiments/paper_muller.py` all call `paper_figures`.
"""

import dataclasses
import math
import os
import time

import jax
import numpy as np

from ._integrate import poincare, simulate
from ._models._base import dynamic_load
from ._models.muller import MullerModel
from ._models.sato import SatoModel
from ._options import IntegrationOptions, merge_options
from .plot import marker_alpha, marker_size

_COMMON = dict(nu=1.5, B=3.5, B0=1.0, theta=0.0)

# Teeth of the wheel with random pitch errors in the last Müller case (MODELS.md §3).
_Z = 17


@dataclasses.dataclass(frozen=True)
class PaperCase:
    """One parameter set of the paper, with what the paper says it shows.

    **Fields:**

    - `name`: file stem and CLI name (`--cases`).
    - `title`: figure title.
    - `params`: model parameters on top of ν = 1.5, B = 3.5, B0 = 1, θ = 0 (`seed` becomes
      the model's `key=jax.random.key(seed)`).
    - `paper_says`: what the paper states about this figure (a claim to compare with, not a
      result).
    - `model_class`: `SatoModel` or `MullerModel`.
    - `sections`: the section intervals in mesh periods, one panel (a) each; the first is the
      `poincare` array of the NPZ.
    - `record_fraction`: the coarsest section gets `max(1, round(record_fraction * n_record))`
      points; the finer ones every point of the same span.
    """

    name: str
    title: str
    params: dict
    paper_says: str
    model_class: type = SatoModel
    sections: tuple[int, ...] = (1,)
    record_fraction: float = 1.0

    def model(self, **overrides):
        """The case's model (`model_class`) with the paper's common values, the case's
        parameters, then `overrides` (a `seed` becomes the `jax.random.key` of pitch errors)."""
        params = {**_COMMON, **self.params, **overrides}
        if "seed" in params:
            params["key"] = jax.random.key(params.pop("seed"))
        return self.model_class(**params)


SATO_CASES = (
    PaperCase("fig1", "Fig. 1", dict(zeta=0.08, eta=7.0, stiffness="trapezoidal"),
              "tooth separation; response shown as Poincare map, phase plane, dynamic load"),
    PaperCase("fig2", "Fig. 2", dict(zeta=0.02, eta=14.0, stiffness="trapezoidal"),
              "separation and back-flank contact (negative dynamic load) despite the big "
              "backlash"),
    PaperCase("fig3", "Fig. 3", dict(zeta=0.02, eta=7.0, stiffness="rectangular"),
              "chaos arises from separation, independently of the stiffness law (2.5)"),
    PaperCase("fig4", "Fig. 4", dict(zeta=0.08, eta=7.0, stiffness="sinusoidal"),
              "as Fig. 3 with the sinusoidal stiffness (2.6)"),
    PaperCase("sato6c", "Sato et al. Fig. 6c", dict(zeta=0.02, eta=7.0, stiffness="trapezoidal"),
              "a complicated trajectory as a stroboscopic portrait (chaos)"),
    PaperCase("constant_load", "Constant load (B = 0)",
              dict(zeta=0.02, eta=1.0, stiffness="trapezoidal", B=0.0),
              "the steady-state response is periodic"),
)
r"""The Sato-model parameter sets of the paper's Figs. 1-4 and two more (Sato et al.'s Fig. 6c, a
constant load), in the order `paper_figures` draws them. Each is a `PaperCase` with `name` (the
output file stem), `title`, `params` (overriding $\nu = 1.5$, $B = 3.5$, $B_0 = 1$,
$\theta = 0$), `paper_says` (what the paper reads off the figure), and `model(**overrides)`
giving its `SatoModel`."""

_FIG8 = dict(zeta=0.02, eta=7.0, a=20.0, b=2.0)

MULLER_CASES = (
    PaperCase("fig5", "Fig. 5 (Müller model)", dict(zeta=0.02, eta=100.0, a=0.0, b=0.0),
              "chaos: with Fig. 6, 'the characteristic features of chaos remain'; eta = 100 "
              "allows separation but no back-flank contact, and the small damping gives "
              "unrealistically large dynamic loads", MullerModel),
    PaperCase("fig6", "Fig. 6 (Müller model)", dict(zeta=0.08, eta=100.0, a=0.0, b=0.0),
              "greater damping changes the extreme values and the Poincare map greatly, but the "
              "characteristic features of chaos remain unchanged", MullerModel),
    PaperCase("fig7", "Fig. 7 (Müller model)", dict(zeta=0.02, eta=100.0, a=20.0, b=2.0),
              "the parabola a (premature or delayed entry) does not change the Poincare map "
              "significantly; the positive profile error moderates the dynamic load",
              MullerModel),
    PaperCase("fig8", "Fig. 8 (Müller model)", _FIG8,
              "with eta = 7 the dynamic load becomes negative (meshing on the second line of "
              "action; vanishes for higher damping); a, b moderate the dynamic load",
              MullerModel),
    PaperCase("random_pitch", f"Fig. 8 set with random pitch errors ±2, z = {_Z}",
              dict(_FIG8, f_pi=2.0, z=_Z, seed=0),
              "all errors plus random base-pitch errors f_pi = ±2: graphs similar to Figs. 5 and "
              "8; unclear whether the random look is chaos or the random kinematic excitation",
              MullerModel, sections=(_Z, 1), record_fraction=0.25),
)
r"""The Müller-model parameter sets of the paper's Figs. 5-8 ($\nu = 1.5$, $B = 3.5$,
$B_0 = 1$), and the Fig. 8 set with random base-pitch errors $f_{pi} = \pm 2$ on $z = 17$ teeth
(`jax.random.key(0)`), whose Poincaré sections are taken every $zT$ (the excitation's period)
and every $T$. Each is a `PaperCase` like those of `SATO_CASES`; `model(**overrides)` gives its
`MullerModel`."""

PAPER_CASES = SATO_CASES + MULLER_CASES


def select_cases(cases):
    """Cases by name (`"fig1,fig5"`, a list of names) or as `PaperCase`s; ValueError if unknown."""
    if isinstance(cases, str):
        cases = [c.strip() for c in cases.split(",") if c.strip()]
    known = {c.name: c for c in PAPER_CASES}
    out = []
    for c in cases:
        if isinstance(c, PaperCase):
            out.append(c)
        elif c in known:
            out.append(known[c])
        else:
            raise ValueError(f"cases has {c!r}, which is not a paper case; allowed: "
                             f"{', '.join(known)}")
    if not out:
        raise ValueError("cases is empty; allowed: one or more of " + ", ".join(known))
    return tuple(out)


def distinct_points(points, tol=1e-5) -> int:
    """Number of distinct section points: a point within `tol * (1 + max|points|)` (max norm)
    of one already counted is not counted again (a period-p response has p; NaN points are
    left out). Greedy clustering rather than rounding: two points that straddle a rounding
    boundary would count twice."""
    points = np.asarray(points, dtype=float)
    # Points of any state dimension (the last axis; a flat array is taken as (x, v) pairs).
    pts = points.reshape(-1, points.shape[-1] if points.ndim > 1 else 2)
    pts = pts[np.all(np.isfinite(pts), axis=-1)]
    if pts.size == 0:
        return 0
    scale = tol * (1 + np.max(np.abs(pts)))
    reps = np.empty_like(pts)
    n = 0
    for p in pts:
        if n == 0 or np.min(np.max(np.abs(reps[:n] - p), axis=1)) > scale:
            reps[n] = p
            n += 1
    return n


def _describe(case, model):
    parts = [f"{sym}={float(getattr(model, k)):g}" for k, sym in
             (("nu", "ν"), ("zeta", "ζ"), ("B", "B"), ("B0", "B₀"), ("eta", "η"))]
    if isinstance(model, SatoModel):
        parts.append(f"k: {model.stiffness}")
    else:
        parts += [f"a={float(model.a):g}", f"b={float(model.b):g}",
                  f"ε={float(model.contact_ratio):g}"]
        if "f_pi" in case.params:
            parts.append(f"pitch errors $f_{{pi}}$ ~ U(±{case.params['f_pi']:g}), z={model.z}, "
                         f"key {case.params.get('seed')}")
    return ", ".join(parts)


def _section_label(p):
    return "t = nT" if p == 1 else f"t = n·{p}T"


def _plot_case(case, model, sections, traj_ts, traj_ys, load, path):
    """The paper's panels: one (a) per section, (b) phase plane, (c) dynamic load; saved to
    `path`. Returns the `Figure`."""
    # A standalone Figure (no pyplot, no backend switch): plt.show() in a notebook that calls
    # paper_figures keeps working.
    from matplotlib.figure import Figure

    n_sec = len(sections)
    fig = Figure(figsize=(5 * (n_sec + 2), 4.6))
    axes = fig.subplots(1, n_sec + 2)
    for i, (p, pts) in enumerate(sections.items()):
        ax = axes[i]
        tag = "(a)" if n_sec == 1 else f"(a{i + 1})"
        # Sized by the distinct points: a periodic response's few points are big enough to see.
        n = distinct_points(pts)
        ax.scatter(pts[:, 0], pts[:, 1], s=marker_size(n), color="k", alpha=marker_alpha(n),
                   linewidths=0, rasterized=True)
        ax.set(xlabel="x", ylabel="ẋ",
               title=f"{tag} Poincaré map, {_section_label(p)} ({len(pts)} points)")
    ax = axes[n_sec]
    ax.plot(traj_ys[:, 0], traj_ys[:, 1], lw=0.5, color="C0")
    x_lo = traj_ys[:, 0].min() - 0.2 * np.ptp(traj_ys[:, 0])
    for xb in (0.0, -float(model.eta)):
        if xb >= x_lo:  # a far-away back flank (η = 100) would squash the plot
            ax.axvline(xb, color="0.6", lw=0.8, ls="--")
    periods = (traj_ts[-1] - traj_ts[0]) / float(model.period)
    ax.set(xlabel="x", ylabel="ẋ", title=f"(b) phase plane, {periods:.0f} periods")
    ax = axes[n_sec + 1]
    ax.plot(traj_ts / float(model.period), load, lw=0.6, color="C3")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set(xlabel="t / T", ylabel="P = F(t, x)", title="(c) dynamic load")
    fig.suptitle(f"{case.title}: {_describe(case, model)}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return fig


def _model_fields(model):
    """The model's parameters for the NPZ: array fields, and static numbers or names."""
    out = {}
    for f in dataclasses.fields(model):
        value = getattr(model, f.name)
        if isinstance(value, (jax.Array, str, int, float)):
            out[f.name] = np.asarray(value)
    return out


def paper_figures(out_dir, *, n_transient=300, n_record=2000, n_phase=40, samples_per_period=64,
                  options: IntegrationOptions | None = None, rtol=None, atol=None, solver=None,
                  cases=PAPER_CASES, progress=True, chunk=250):
    """Compute and write the paper's Figs. 1-8 (and the other sets of MODELS.md §1 and §3).

    **Arguments:**

    - `out_dir`: directory to write `<case>.png` and `<case>.npz` into (created).
    - `n_transient`: mesh periods discarded before recording (rounded up to a multiple of the
      case's section intervals, e.g. of z = 17 for the random pitch errors).
    - `n_record`: Poincaré points per case (per coarsest section: times `record_fraction`).
    - `n_phase`: mesh periods of trajectory shown in the phase plane and load panels.
    - `samples_per_period`: trajectory samples per mesh period.
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`: Tsit5 at
      rtol = atol = 1e-9, the loosest tolerance of the paper, which used 1e-9 to 1e-12).
    - `rtol`, `atol`, `solver`: shorthands that override the fields of `options` (None: from
      `options`).
    - `cases`: `PaperCase`s or their names (default all: `SATO_CASES + MULLER_CASES`).
    - `progress`: show a tqdm progress bar.
    - `chunk`: section points per compiled call (the progress bar's step).

    **Returns:** a dict case name -> dict of summary numbers (for reports): `title`,
    `paper_says`, `seconds`, `min_load`, `max_load`, `separation` (total loss of contact,
    `P = 0`, seen on the trajectory), `back_contact` (`P < 0`), `distinct_section_points`
    (of the first section; `distinct_section_points_every` per section interval when there
    are several), `n_section_points`.

    Needs float64 (`jax.config.update("jax_enable_x64", True)`).
    """
    from ._progress import progress_bar as tqdm

    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol)
    cases = select_cases(cases)
    for name, val, lo in (("n_transient", n_transient, 0), ("n_record", n_record, 1),
                          ("n_phase", n_phase, 1), ("samples_per_period", samples_per_period, 1),
                          ("chunk", chunk, 1)):
        if isinstance(val, bool) or not (isinstance(val, (int, np.integer)) and val >= lo):
            raise ValueError(f"{name} = {val!r} is out of range; allowed: integer >= {lo}")
    os.makedirs(out_dir, exist_ok=True)
    kw = dict(options=opts)
    plans = []
    for case in cases:
        coarse = max(case.sections)
        n_points = max(1, round(case.record_fraction * n_record)) * coarse
        plans.append((case, n_points, [(i, min(chunk, n_points - i))
                                       for i in range(0, n_points, chunk)]))
    total = sum(1 + len(chunks) + 1 for _, _, chunks in plans)
    bar = tqdm(total=total, desc="paper figures", disable=not progress, unit="step")
    summary = {}
    for case, n_points, chunks in plans:
        model = case.model()
        T = float(model.period)
        t_start = time.perf_counter()
        step = math.lcm(*case.sections)
        n_trans = -(-n_transient // step) * step  # section times t = n p T, p | n_trans
        bar.set_postfix_str(f"{case.name}: transient")
        first = poincare(model, np.zeros(2), n_trans, 1, **kw)
        bar.update(1)
        y, points = np.asarray(first.ys[0]), []
        t_sec = n_trans * T
        for _, n in chunks:
            bar.set_postfix_str(f"{case.name}: Poincaré")
            sec = poincare(model, y, 0, n + 1, t0=t_sec, **kw)
            ys = np.asarray(sec.ys)
            points.append(ys[:-1])
            y, t_sec = ys[-1], t_sec + n * T
            bar.update(1)
        points = np.concatenate(points)[:n_points]
        sections = {p: points[::p] for p in case.sections}
        bar.set_postfix_str(f"{case.name}: trajectory")
        t0 = n_trans * T
        ts = t0 + np.arange(n_phase * samples_per_period + 1) * (T / samples_per_period)
        traj = simulate(model, points[0], float(ts[-1]), ts=ts, t0=float(t0), **kw)
        ys = np.asarray(traj.ys)
        load = np.asarray(dynamic_load(model, traj.ts, traj.ys))
        bar.update(1)
        extra = {f"poincare_every_{p}": pts for p, pts in sections.items()} \
            if len(sections) > 1 else {}
        np.savez(
            os.path.join(out_dir, f"{case.name}.npz"),
            poincare=sections[case.sections[0]], t=np.asarray(traj.ts), y=ys, load=load,
            **extra, **_model_fields(model), model=type(model).__name__,
            sections=np.asarray(case.sections), rtol=opts.rtol, atol=opts.atol,
            solver=type(opts.solver).__name__, n_transient=n_trans,
        )
        _plot_case(case, model, sections, np.asarray(traj.ts), ys, load,
                   os.path.join(out_dir, f"{case.name}.png"))
        first_sec = sections[case.sections[0]]
        entry = dict(
            title=case.title, paper_says=case.paper_says,
            seconds=time.perf_counter() - t_start,
            min_load=float(load.min()), max_load=float(load.max()),
            separation=bool(np.any(load == 0)), back_contact=bool(np.any(load < 0)),
            distinct_section_points=distinct_points(first_sec),
            n_section_points=int(len(first_sec)),
        )
        if len(sections) > 1:
            entry["distinct_section_points_every"] = {
                str(p): distinct_points(pts) for p, pts in sections.items()}
        if isinstance(model, MullerModel) and model.z > 1:
            entry["pitch_errors"] = np.asarray(model.pitch_errors).round(6).tolist()
        summary[case.name] = entry
    bar.close()
    return summary
