"""Regime-map benchmark: Lyapunov exponent and regime for every point of a ν × B grid.

    python benchmarks/bench_regime_map.py            # 40 x 40 grid, extrapolated to 200 x 200
    python benchmarks/bench_regime_map.py --quick    # 8 x 8

Each member: exact Sato model (Fig. 1 set, trapezoidal law), zero initial state, 300 transient
mesh periods, then 300 periods with tangents (Lyapunov spectrum, QR every period) whose Poincaré
points are classified; Tsit5 at rtol = atol = 1e-9. Measured in one process (after compilation):

- gearjax: `gearjax.sweep(..., lyapunov=True, classify=True)` on the lane engine (the default),
  one engine per device (one host device per core on CPU), default chunks; compiled first by
  the same call with `max_steps=1` (the budget is traced: every member fails at once, nothing
  is integrated, the programs are the ones the timed call uses);
- baseline: a plain Python loop of `gearjax.lyapunov_spectrum` calls (one compiled member at a
  time, one core) on a subset, scaled to the grid.

The 200 x 200 figure is a linear extrapolation of the measured grid (the cost is linear in the
number of members at a fixed chunk size), said so in the table.
"""

import argparse
import os
import time

os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count()}")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=40, help="grid points per axis")
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--periods", type=int, default=300, help="periods with tangents")
    ap.add_argument("--loop-subset", type=int, default=8)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--figure", default=None,
                    help="also draw the λ1 map and the regime map to this PNG "
                         "(docs/regime_map_200.png is --n 200)")
    ap.add_argument("--checkpoint", default=None,
                    help="directory for resumable chunks (a long map loses no finished work; a "
                         "resumed run's time covers only the chunks it computed)")
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.transient, args.periods, args.loop_subset = 8, 30, 40, 2
    model = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    grid = gj.grid(nu=np.linspace(1.0, 3.0, args.n), B=np.linspace(0.5, 4.0, args.n))
    n = args.n * args.n
    kw = dict(rtol=1e-9, atol=1e-9, solver=diffrax.Tsit5(), lyapunov=True, classify=True,
              max_period=min(16, args.periods // 2), progress=False, warn_failed=False)
    print(f"devices: {len(jax.devices())} x {jax.devices()[0].platform}; grid {args.n} x "
          f"{args.n}, {args.transient} + {args.periods} periods", flush=True)
    t = time.perf_counter()
    gj.sweep(model, grid, np.zeros(2), args.transient, args.periods, max_steps=1, **kw)
    warm = time.perf_counter() - t
    t = time.perf_counter()
    res = gj.sweep(model, grid, np.zeros(2), args.transient, args.periods,
                   checkpoint=args.checkpoint, **kw)
    sweep_s = time.perf_counter() - t
    counts = {gj.Regime(c).name.lower(): int((res.regime == c).sum())
              for c in np.unique(res.regime)}

    idx = np.linspace(0, n - 1, args.loop_subset).astype(int)
    opts = dict(solver=diffrax.Tsit5(), rtol=1e-9, atol=1e-9)
    first = {k: float(v[idx[0]]) for k, v in grid.items()}
    gj.lyapunov_spectrum(gj.SatoModel(zeta=0.08, B0=1.0, eta=7.0, **first), np.zeros(2),
                         1, args.periods, **opts)  # compile
    t = time.perf_counter()
    for i in idx:
        p = {k: float(v[i]) for k, v in grid.items()}
        gj.lyapunov_spectrum(gj.SatoModel(zeta=0.08, B0=1.0, eta=7.0, **p), np.zeros(2),
                             args.transient, args.periods, **opts)
    loop_s = (time.perf_counter() - t) * n / len(idx)

    per = sweep_s / n
    rows = [
        (f"gearjax sweep(lyapunov, classify), {args.n}x{args.n}, lane engine", sweep_s, 1.0),
        (f"loop of lyapunov_spectrum ({len(idx)} members, scaled to {n})", loop_s,
         loop_s / sweep_s),
    ]
    if args.n < 200:
        rows.append(("gearjax, 200 x 200 (extrapolated from the measured grid)", per * 40000,
                     None))
    print(f"{'configuration':66s} {'time [s]':>10s} {'ratio':>8s}")
    for label, sec, ratio in rows:
        print(f"{label:66s} {sec:10.1f} {'' if ratio is None else f'{ratio:8.2f}'}")
    steps = int(res.num_steps.sum())
    print(f"compile: {warm:.1f} s; {res.n_failed} failed; regimes {counts}; {steps:.3e} steps, "
          f"{sweep_s / steps * 1e9:.0f} ns per member-step (wall)")
    if args.figure:
        draw(res, args.n, args.transient, args.periods, args.figure)


def draw(res, n, transient, periods, path):
    """λ1 over the grid (left) and the regime map (right)."""
    import jax.numpy as jnp
    from matplotlib.figure import Figure

    from gearjax._classify import RegimeMap

    cls = gj.classify(res.ys, res.exponents, res.spread, status=res.status,
                      max_period=min(16, periods // 2))
    names = tuple(res.params)
    rm = RegimeMap({k: jnp.asarray(v) for k, v in res.params.items()}, cls.code, cls.period,
                   cls.threshold, jnp.asarray(res.exponents), jnp.asarray(res.spread),
                   jnp.asarray(res.status), jnp.asarray(res.ys), names)
    fig = Figure(figsize=(16, 6.5), layout="constrained")
    axes = fig.subplots(1, 2)
    gj.plot_map(res, res.exponents[:, 0], "nu", "B", ax=axes[0],
                label="largest Lyapunov exponent λ1", cmap="coolwarm", vmin=-0.12, vmax=0.12)
    axes[0].set_title(f"λ1 (per unit time), {periods} periods after a {transient}-period "
                      "transient")
    gj.plot_regime_map(rm, ax=axes[1], title="regime (classify: period, quasi-periodic, chaotic)")
    fig.suptitle(f"Sato model, exact: ζ = 0.08, B0 = 1, η = 7, trapezoidal k; {n} × {n} grid, "
                 "Tsit5 at 1e-9")
    fig.savefig(path, dpi=90)


if __name__ == "__main__":
    main()
