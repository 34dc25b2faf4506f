r"""The paper's figures: Dyk, Krupa, Osiński (1994), Figs. 1-4 (Sato model).

Each parameter set of `docs/models.md` (table of §1) gets one PNG with the paper's three panels
(a) the stroboscopic Poincaré map, (b) the phase plane, (c) the dynamic load $P = k(t)g(x, \eta)$,
and the numbers behind it as `.npz`. `python -m gearjax paper --out DIR` and
`experiments/paper_sato.py` both call `paper_figures`.
"""

import dataclasses
import os
import time

import numpy as np

from ._integrate import poincare, simulate
from ._models._base import dynamic_load
from ._models.sato import SatoModel

_COMMON = dict(nu=1.5, B=3.5, B0=1.0, theta=0.0)


@dataclasses.dataclass(frozen=True)
class PaperCase:
    """One parameter set of the paper, with what the paper says it shows."""

    name: str
    title: str
    params: dict
    paper_says: str

    def model(self, **overrides):
        return SatoModel(**{**_COMMON, **self.params, **overrides})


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


def _plot_case(case, sec, traj_ts, traj_ys, load, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    ax.plot(sec[:, 0], sec[:, 1], ",", color="k", alpha=0.8, markersize=1)
    ax.plot(sec[:, 0], sec[:, 1], ".", color="k", markersize=1.5, alpha=0.5)
    ax.set(xlabel="x", ylabel="v = dx/dt", title="(a) Poincaré map, t = nT")
    ax = axes[1]
    ax.plot(traj_ys[:, 0], traj_ys[:, 1], lw=0.5, color="C0")
    eta = case.model().eta
    for xb, lab in ((0.0, "x = 0"), (-float(eta), "x = -η")):
        ax.axvline(xb, color="0.6", lw=0.8, ls="--")
    ax.set(xlabel="x", ylabel="v", title="(b) phase plane")
    ax = axes[2]
    ax.plot(traj_ts, load, lw=0.6, color="C3")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set(xlabel="t", ylabel="P = k(t) g(x, η)", title="(c) dynamic load")
    p = case.model()
    fig.suptitle(
        f"{case.title}: ν={float(p.nu)}, ζ={float(p.zeta)}, B={float(p.B)}, B0={float(p.B0)}, "
        f"η={float(p.eta)}, k: {p.stiffness}"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def paper_figures(out_dir, *, n_transient=300, n_record=2000, n_phase=40, samples_per_period=64,
                  rtol=1e-10, atol=1e-10, cases=SATO_CASES, progress=True, chunk=250):
    """Compute and write the paper's Figs. 1-4 (plus the two other Sato sets of MODELS.md §1).

    **Arguments:**

    - `out_dir`: directory to write `<case>.png` and `<case>.npz` into (created).
    - `n_transient`: mesh periods discarded before recording.
    - `n_record`: Poincaré points per case.
    - `n_phase`: mesh periods of trajectory shown in the phase plane and load panels.
    - `samples_per_period`: trajectory samples per mesh period.
    - `rtol`, `atol`: integrator tolerances (the paper: 1e-9 to 1e-12).
    - `progress`: show a tqdm progress bar.

    **Returns:** a dict case name -> dict of summary numbers (for reports).

    Needs float64 (`jax.config.update("jax_enable_x64", True)`).
    """
    from tqdm.auto import tqdm

    os.makedirs(out_dir, exist_ok=True)
    chunks = [(i, min(chunk, n_record - i)) for i in range(0, n_record, chunk)]
    total = len(cases) * (1 + len(chunks) + 1)
    bar = tqdm(total=total, desc="paper figures", disable=not progress, unit="step")
    summary = {}
    for case in cases:
        model = case.model()
        T = float(model.period)
        t_start = time.perf_counter()
        bar.set_postfix_str(f"{case.name}: transient")
        first = poincare(model, np.zeros(2), n_transient, 1, rtol=rtol, atol=atol)
        bar.update(1)
        y, points = np.asarray(first.ys[0]), []
        t_sec = n_transient * T
        for _, n in chunks:
            bar.set_postfix_str(f"{case.name}: Poincaré")
            sec = poincare(model, y, 0, n + 1, t0=t_sec, rtol=rtol, atol=atol)
            ys = np.asarray(sec.ys)
            points.append(ys[:-1])
            y, t_sec = ys[-1], t_sec + n * T
            bar.update(1)
        points = np.concatenate(points)[:n_record]
        bar.set_postfix_str(f"{case.name}: trajectory")
        t0 = n_transient * T
        ts = t0 + np.arange(n_phase * samples_per_period + 1) * (T / samples_per_period)
        traj = simulate(model, points[0], float(ts[-1]), ts=ts, t0=float(t0), rtol=rtol,
                        atol=atol)
        ys = np.asarray(traj.ys)
        load = np.asarray(dynamic_load(model, traj.ts, traj.ys))
        bar.update(1)
        np.savez(
            os.path.join(out_dir, f"{case.name}.npz"),
            poincare=points, t=np.asarray(traj.ts), y=ys, load=load,
            **{k: np.asarray(getattr(model, k)) for k in ("zeta", "nu", "B", "B0", "eta")},
            stiffness=model.stiffness, rtol=rtol, atol=atol, n_transient=n_transient,
        )
        _plot_case(case, points, np.asarray(traj.ts), ys, load,
                   os.path.join(out_dir, f"{case.name}.png"))
        summary[case.name] = dict(
            seconds=time.perf_counter() - t_start,
            min_load=float(load.min()), max_load=float(load.max()),
            separation=bool(np.any((ys[:, 0] < 0) & (ys[:, 0] > -float(model.eta)))),
            back_contact=bool(np.any(ys[:, 0] <= -float(model.eta))),
        )
    bar.close()
    return summary
