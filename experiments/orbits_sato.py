"""Periodic orbits of the Sato model: the fold pair of the primary resonance, and the
period-doubling cascade at the paper's parameters.

1. Primary resonance (trapezoidal stiffness, zeta = 0.05, B = 0.2, B0 = 1, eta = 50): the
   period-1 branch in nu by pseudo-arclength continuation. Contact loss (x < 0) softens the
   mesh, the resonance bends towards low nu and folds twice: between the two folds three orbits
   coexist (two stable, the middle one unstable). Up- and down-sweeps of nu by simulation
   (`gearjax.poincare`, each run started from the previous end state) are overlaid and jump at
   the folds (hysteresis).
2. Period doublings at the paper's set (nu = 1.5, B = 3.5, B0 = 1, eta = 7, trapezoidal
   stiffness), continued in zeta from 0.08 (Fig. 1) upwards: the period-1 orbit doubles, the
   period-2 branch is followed by branch switching and doubles again, and so on (`--levels`).
   A brute-force sweep of zeta from 0.2 down to 0.02 is overlaid.

Writes `fold_pair.png`, `pd_cascade.png` and `bifurcations.md` (table of the located values)
to `--out`. Default run: a few minutes on 2 CPU cores (most of it compilation).
Integration: Tsit5 at rtol = atol = `--tol` (default 1e-9: gearjax's `IntegrationOptions()`);
the table of `docs/shooting.md` was made with `--tol 1e-10`.

    python experiments/orbits_sato.py --out out/orbits_sato
    python experiments/orbits_sato.py --out /tmp/orbits --levels 1 --sweep-points 4 \
        --transient 20 --max-points 30                       # a quick check of the script
"""

import argparse
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402
import optimistix as optx  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402

FOLD_SET = dict(zeta=0.05, B=0.2, B0=1.0, eta=50.0, stiffness="trapezoidal")
PAPER = dict(nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal")


def options_of(name, tol):
    """The `IntegrationOptions` of `--solver` and `--tol`."""
    solver = {"tsit5": diffrax.Tsit5, "dopri8": diffrax.Dopri8,
              # implicit, with a Newton root finder (as `python -m gearjax --solver kvaerno5`)
              "kvaerno5": lambda: diffrax.Kvaerno5(
                  root_finder=diffrax.with_stepsize_controller_tols(optx.Newton)())}[name]()
    return gj.IntegrationOptions(solver=solver, rtol=tol, atol=tol)


def peak_to_peak(model, y0, periods, opts, n=64):
    """max x - min x over `periods` mesh periods from `y0` (sampled at n points per period)."""
    T = float(model.period)
    ts = np.linspace(0.0, periods * T, n * periods + 1)
    sol = gj.simulate(model, y0, periods * T, ts=ts, options=opts, throw=False)
    x = np.asarray(sol.ys[:, 0])
    return float(np.nanmax(x) - np.nanmin(x))


def sweep(model_of, values, y0, n_transient, n_record, opts):
    """Brute-force sweep: Poincare points at each value, each run started where the last ended."""
    params, points = [], []
    y = jnp.asarray(y0)
    for v in values:
        sec = gj.poincare(model_of(v), y, n_transient, n_record, options=opts, throw=False)
        ys = np.asarray(sec.ys)
        if int(sec.status) != 0 or not np.all(np.isfinite(ys)):
            continue
        params.extend([v] * n_record)
        points.append(ys)
        y = jnp.asarray(ys[-1])
    return np.asarray(params), np.concatenate(points, axis=0)


def fold_pair(args, opts, rows, timings):
    t0 = time.perf_counter()
    start = gj.SatoModel(nu=1.3, **FOLD_SET)
    orbit = gj.find_periodic_orbit(start, [1.0, 0.5], options=opts)
    t1 = time.perf_counter()
    orbit = gj.find_periodic_orbit(start, [0.9, 0.4], options=opts)
    timings["one shooting solve after compilation (nu = 1.3, period 1)"] = \
        time.perf_counter() - t1
    branch = gj.continuation(start, "nu", orbit, (0.45, 1.3), step=0.05, max_step=0.2,
                             direction=-1, options=opts)
    timings[f"continuation in nu, {len(branch)} points (incl. compilation)"] = \
        time.perf_counter() - t0
    for b in branch.bifurcations:
        rows.append(("period 1, nu (primary resonance)", b))

    # Up- and down-sweeps by simulation.
    values = np.linspace(0.45, 1.0, args.sweep_points)
    up = sweep(lambda v: gj.SatoModel(nu=v, **FOLD_SET), values, [1.8, 0.1], args.transient, 1,
               opts)
    down = sweep(lambda v: gj.SatoModel(nu=v, **FOLD_SET), values[::-1],
                 branch.states[np.argmin(np.abs(branch.params - 1.0))], args.transient, 1,
                 opts)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    gj.plot_branch(branch, ax=axes[0], color="C0", label="period-1 branch (continuation)")
    axes[0].scatter(up[0], up[1][:, 0], s=22, marker=">", facecolors="none", edgecolors="C2",
                    label="up-sweep (simulation)", zorder=3)
    axes[0].scatter(down[0], down[1][:, 0], s=8, marker="<", color="C3",
                    label="down-sweep (simulation)", zorder=4)
    axes[0].set_xlim(0.45, 1.0)
    axes[0].legend(fontsize=7)
    axes[0].set_title("section state x(t = 0 mod T)")

    # Peak-to-peak response: the classic frequency-response picture.
    amp = np.array([peak_to_peak(branch.model_at(i), branch.states[i], 1, opts)
                    for i in range(len(branch))])
    amp_up = np.array([peak_to_peak(gj.SatoModel(nu=v, **FOLD_SET), y, 1, opts)
                       for v, y in zip(*up)])
    amp_down = np.array([peak_to_peak(gj.SatoModel(nu=v, **FOLD_SET), y, 1, opts)
                         for v, y in zip(*down)])
    def peak_to_peak_x(br):
        return amp

    gj.plot_branch(branch, ax=axes[1], component=peak_to_peak_x, color="C0")
    axes[1].scatter(up[0], amp_up, s=22, marker=">", facecolors="none", edgecolors="C2",
                    zorder=3)
    axes[1].scatter(down[0], amp_down, s=8, marker="<", color="C3", zorder=4)
    axes[1].set_xlim(0.45, 1.0)
    axes[1].set_ylabel("peak-to-peak x")
    axes[1].set_title("response amplitude")
    fig.suptitle("Sato model, trapezoidal k, zeta=0.05, B=0.2, B0=1, eta=50: fold pair and "
                 "hysteresis (solid stable, dashed unstable)", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "fold_pair.png", dpi=130)
    plt.close(fig)
    return branch


def cascade(args, opts, rows, timings):
    t0 = time.perf_counter()
    model = gj.SatoModel(zeta=0.08, **PAPER)
    orbit = gj.find_periodic_orbit(model, [-1.07, 0.6], options=opts)
    branch = gj.continuation(model, "zeta", orbit, (0.02, 0.2), step=0.01, options=opts)
    lower = gj.continuation(model, "zeta", orbit, (0.02, 0.2), step=0.01, direction=-1,
                            options=opts)
    branches = [branch]
    for b in branch.bifurcations:
        rows.append(("period 1, zeta (from 0.08 up)", b))
    for b in lower.bifurcations:
        rows.append(("period 1, zeta (from 0.08 down)", b))
    for level in range(1, args.levels):
        parent = branches[-1]
        pds = [i for i, b in enumerate(parent.bifurcations) if b.kind == "period_doubling"]
        if not pds:
            break
        child = gj.switch_branch(parent, pds[0], bounds=(0.02, 0.2),
                                 step=0.01 / 2 ** level, max_steps=args.max_points)
        branches.append(child)
        for b in child.bifurcations:
            rows.append((f"period {child.periods}, zeta", b))
    timings["period-doubling cascade (all levels, incl. compilation)"] = time.perf_counter() - t0

    zetas = np.linspace(0.2, 0.02, args.sweep_points)
    brute = sweep(lambda z: gj.SatoModel(zeta=z, **PAPER), zetas, [0.0, 0.0], args.transient,
                  32, opts)
    fig, ax = plt.subplots(figsize=(8, 5))
    for k, br in enumerate(branches):
        gj.plot_branch(br, ax=ax, color=f"C{k}", label=f"period {br.periods}",
                       overlay=brute if k == 0 else None)
    gj.plot_branch(lower, ax=ax, color="C0")
    ax.set_xlim(0.02, 0.2)
    ax.legend(fontsize=8)
    ax.set_title("Sato model, paper set (nu=1.5, B=3.5, B0=1, eta=7, trapezoidal k): "
                 "period doublings in zeta\n(grey: brute-force Poincare points)", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "pd_cascade.png", dpi=130)
    plt.close(fig)
    return branches


def write_table(args, rows, timings, branches):
    lines = ["# Located bifurcations of periodic orbits (Sato model)", "",
             f"Integration: {args.solver} at rtol = atol = {args.tol:g}.", "",
             "| branch | kind | parameter | located value | multipliers | root solve |",
             "|---|---|---|---|---|---|"]
    for name, b in rows:
        mu = ", ".join(f"{m.real:+.6f}" + (f"{m.imag:+.6f}i" if abs(m.imag) > 0 else "")
                       for m in b.multipliers)
        lines.append(f"| {name} | {b.kind} | {b.param} | {b.param_value:.10f} | {mu} | "
                     f"{'converged' if b.located else 'NOT converged'}, {b.iterations} it |")
    pd = [b.param_value for name, b in rows if b.kind == "period_doubling" and "zeta" in name]
    if len(pd) >= 3:
        lines += ["", "Feigenbaum ratios (zeta_{k-1} - zeta_k) / (zeta_k - zeta_{k+1}) "
                  "(-> 4.669 in the limit):", ""]
        for k in range(1, len(pd) - 1):
            lines.append(f"- {(pd[k - 1] - pd[k]) / (pd[k] - pd[k + 1]):.4f}")
    lines += ["", "Timings (this run, seconds):", ""]
    lines += [f"- {k}: {v:.3f}" for k, v in timings.items()]
    lines += ["", "Branches of the cascade:", ""]
    for br in branches:
        lines.append(f"- period {br.periods}: {len(br)} points, zeta in "
                     f"[{br.params.min():.5f}, {br.params.max():.5f}], ended by "
                     f"{br.termination}")
    (args.out / "bifurcations.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/orbits_sato"))
    parser.add_argument("--solver", choices=["tsit5", "dopri8", "kvaerno5"], default="tsit5",
                        help="tsit5 (gearjax's default), dopri8, or the implicit kvaerno5 "
                             "(Newton root finder; slower on these non-stiff sets)")
    parser.add_argument("--tol", type=float, default=1e-9,
                        help="rtol = atol (default 1e-9, gearjax's default; docs/shooting.md's "
                             "table: 1e-10)")
    parser.add_argument("--levels", type=int, default=3,
                        help="period-doubling levels to follow (1: period 1 only)")
    parser.add_argument("--sweep-points", type=int, default=60)
    parser.add_argument("--transient", type=int, default=200,
                        help="mesh periods discarded at each brute-force sweep value")
    parser.add_argument("--max-points", type=int, default=200,
                        help="maximum points per continued branch")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    opts = options_of(args.solver, args.tol)
    rows, timings = [], {}
    fold_pair(args, opts, rows, timings)
    branches = cascade(args, opts, rows, timings)
    write_table(args, rows, timings, branches)


if __name__ == "__main__":
    main()
