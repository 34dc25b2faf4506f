"""Bifurcation curves of the Fig. 1 set in the (nu, B) plane, drawn over its regime map.

    python experiments/bifurcation_curves.py --out figures/curves [--n 200] [--quick]

Exact Sato model, the paper's Fig. 1 set (zeta = 0.08, B0 = 1, eta = 7, trapezoidal stiffness),
over the range of docs/regime_map_200.png: nu in [1, 3], B in [0.5, 4].

1. **Seeds.** Period-1 orbits are continued in nu (`gj.continuation`, 2 shooting segments,
   Tsit5 at 1e-10) at a few values of B from a Poincaré point of a simulation; every
   period doubling, fold and grazing located on them is a seed.
2. **Curves.** Each seed is continued in B in both directions (`gj.bifurcation_curve`) until it
   leaves the plane. A seed lying on a curve already drawn (same kind, within 1e-6 in B) is
   skipped.
3. **The map.** `gj.regime_map` over an n x n grid from the zero state (300 transient, 64
   recorded periods, points only), and for every cell the minimum of x over two mesh periods
   from its last recorded Poincaré point (128 samples a period, `gj.advance`): the cell shows
   tooth separation where it is negative.
4. **How well the curves bound the map** (measured, written to OUT/curves.json):
   - across the period-doubling curve: where it crosses a grid column (nu fixed), the cells k
     = 1, 2, 3 cells below and above it: the fraction of such pairs that are period 1 on one
     side and period 2 on the other (and what the other pairs are);
   - the tooth-separation grazing curve: in every column it crosses once, the cells above it
     should separate and those below not: the fraction of cells that agree, over the cells next
     to the curve and over the whole column.

Writes OUT/curves.png (the map with the curves), OUT/curves.json (the curves' special points
and the measures), the curves themselves (OUT/curves.npz) and the map (OUT/map.npz: regime
code, period and min x per cell).
"""

import argparse
import json
import os
import time

os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count()}")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402

BASE = dict(zeta=0.08, B0=1.0, eta=7.0)
NU_RANGE, B_RANGE = (1.0, 3.0), (0.5, 4.0)
OPTS = dict(solver=diffrax.Tsit5(), rtol=1e-10, atol=1e-10)


def seeds(b_levels, max_steps):
    """Located bifurcations of period-1 branches in nu at the given B values."""
    out = []
    for B in b_levels:
        model = gj.SatoModel(nu=1.5, B=B, **BASE)
        ps = gj.poincare(model, np.zeros(2), 300, 1, **OPTS)
        y0 = np.asarray(ps.ys)[-1]
        try:
            orbit = gj.find_periodic_orbit(model, y0, segments=2, **OPTS)
        except gj.ConvergenceError as e:
            print(f"B = {B}: no period-1 orbit from the simulation ({e}); skipped")
            continue
        for direction in (+1, -1):
            # Steps of at most 0.02 in nu: two bifurcations within one step (the two edges of
            # a narrow instability tongue) would cancel in the sign tests.
            br = gj.continuation(model, "nu", orbit, NU_RANGE, step=0.02, max_step=0.02,
                                 max_steps=max_steps, direction=direction, progress=False,
                                 **OPTS)
            for bp in br.bifurcations:
                if bp.kind in ("fold", "period_doubling", "grazing_separation",
                               "grazing_back_flank") and bp.located:
                    out.append((br, bp))
            print(f"B = {B}, direction {direction:+d}: {len(br)} points, "
                  f"{[(b.kind, round(b.param_value, 6)) for b in br.bifurcations]}")
    return out


def on_curve(curves, kind, nu, B, tol=1e-6):
    for c in curves:
        if c.kind != kind:
            continue
        x, y = c.values["nu"], c.values["B"]
        for i in range(len(c) - 1):
            if min(x[i], x[i + 1]) - 1e-9 <= nu <= max(x[i], x[i + 1]) + 1e-9:
                f = 0.0 if x[i + 1] == x[i] else (nu - x[i]) / (x[i + 1] - x[i])
                if abs(y[i] + f * (y[i + 1] - y[i]) - B) < max(tol, 1e-3 * abs(y[i + 1] - y[i])):
                    return True
    return False


def continue_seeds(found, max_steps, step, max_step):
    curves = []
    for br, bp in found:
        if on_curve(curves, bp.kind, bp.param_value, float(br.model.B)):
            continue
        for direction in (+1, -1):
            t = time.perf_counter()
            try:
                c = gj.bifurcation_curve(br, bp, "B", bounds=B_RANGE, step=step,
                                         max_step=max_step, max_steps=max_steps,
                                         direction=direction, progress=False)
            except gj.ConvergenceError as e:
                print(f"{bp.kind} at nu = {bp.param_value:.6f}: {e}")
                continue
            curves.append(c)
            specials = [(s.kind, s.crossed, {k: round(v, 6) for k, v in s.values.items()})
                        for s in c.special_points]
            print(f"{c.kind} curve from nu = {bp.param_value:.6f}, B = {float(br.model.B)}, "
                  f"direction {direction:+d}: {len(c)} points, {c.termination}, "
                  f"{time.perf_counter() - t:.1f} s; special points {specials}")
    return curves


@jax.jit
def _min_x(nu, B, y, samples):
    model = gj.SatoModel(nu=nu, B=B, **BASE)
    ts = 2 * model.period * jnp.arange(1, samples.shape[0] + 1) / samples.shape[0]

    def step(state, t1):
        s = gj.advance(model, state, t1)
        return s, s.y[0]

    start = gj.FlowState.start(model, 0.0, y)
    _, xs = jax.lax.scan(step, start, ts)
    return jnp.minimum(jnp.min(xs), y[0])


def min_x(nus, Bs, ys, per_period=128, chunk=512):
    samples = jnp.zeros(2 * per_period)
    f = jax.vmap(_min_x, in_axes=(0, 0, 0, None))
    out = []
    for i in range(0, len(nus), chunk):
        sl = slice(i, i + chunk)
        out.append(np.asarray(f(jnp.asarray(nus[sl]), jnp.asarray(Bs[sl]), jnp.asarray(ys[sl]),
                                samples)))
    return np.concatenate(out)


def crossings(curve, nu):
    """B values where a curve's polyline crosses the column nu."""
    x, y = curve.values["nu"], curve.values["B"]
    out = []
    for i in range(len(curve) - 1):
        if (x[i] - nu) * (x[i + 1] - nu) < 0 or x[i] == nu:
            f = 0.0 if x[i + 1] == x[i] else (nu - x[i]) / (x[i + 1] - x[i])
            out.append(y[i] + f * (y[i + 1] - y[i]))
    return out


def _unique(values, tol):
    """Sorted values, those within `tol` of the previous one dropped (a curve drawn twice,
    from two seeds, crosses a column once)."""
    out = []
    for b in sorted(values):
        if not out or b - out[-1] > tol:
            out.append(b)
    return out


def measures(curves, nus, Bs, code, period, sep):
    """How the curves bound the map's regions (see the module docstring). Crossings of one
    column by curves of one kind closer than half a cell are one crossing (the same curve
    continued from two seeds)."""
    tol = 0.5 * (Bs[1] - Bs[0])
    res = {}
    pd = [c for c in curves if c.kind == "period_doubling"]
    # Right at the curve a multiplier is near -1 and the transient decays slowly, so the cells
    # are compared at k = 1, 2, 3 cells on either side of each crossing.
    by_offset = {}
    for k in (1, 2, 3):
        pairs = agree = 0
        seen = {}
        for i, nu in enumerate(nus):
            for b in _unique((b for c in pd for b in crossings(c, nu)), tol):
                j = int(np.searchsorted(Bs, b))  # Bs[j - 1] < b <= Bs[j]
                lo, hi = j - k, j - 1 + k
                if lo < 0 or hi >= len(Bs):
                    continue
                pairs += 1
                cells = tuple(gj.regime_label(int(code[i, jj]), int(period[i, jj]))
                              for jj in (lo, hi))
                seen[cells] = seen.get(cells, 0) + 1
                agree += set(cells) == {"period 1", "period 2"}
        by_offset[k] = dict(pairs=pairs, period1_vs_period2=agree,
                            fraction=agree / pairs if pairs else None,
                            pairs_seen={f"{a} | {b}": n for (a, b), n in
                                        sorted(seen.items(), key=lambda kv: -kv[1])[:6]})
    res["period_doubling"] = by_offset
    gs = [c for c in curves if c.kind == "grazing_separation"]
    near_n = near_ok = col_n = col_ok = 0
    for i, nu in enumerate(nus):
        bs = _unique((b for c in gs for b in crossings(c, nu)), tol)
        if len(bs) != 1:
            continue
        want = Bs > bs[0]
        got = sep[i]
        col_n += len(Bs)
        col_ok += int(np.sum(want == got))
        j = np.searchsorted(Bs, bs[0])
        for jj in (j - 1, j):
            if 0 <= jj < len(Bs):
                near_n += 1
                near_ok += int(want[jj] == got[jj])
    res["grazing_separation"] = dict(
        cells_next_to_curve=near_n, agree_next_to_curve=near_ok,
        fraction_next_to_curve=near_ok / near_n if near_n else None,
        cells_in_columns=col_n, agree_in_columns=col_ok,
        fraction_in_columns=col_ok / col_n if col_n else None)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="figures/curves")
    ap.add_argument("--n", type=int, default=200, help="map cells per axis")
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--record", type=int, default=64)
    ap.add_argument("--b-levels", type=float, nargs="+", default=[1.0, 2.0, 3.5])
    ap.add_argument("--max-steps", type=int, default=200, help="points per curve at most")
    ap.add_argument("--max-step", type=float, default=0.02,
                    help="largest arclength step along a curve (dense enough that the drawn "
                         "polyline stays within a map cell of the curve)")
    ap.add_argument("--map", default=None,
                    help="reuse the map.npz of an earlier run with the same --n (the map is "
                         "the slow part: 15 min at n = 200 on 2 cores)")
    ap.add_argument("--quick", action="store_true", help="a small smoke run")
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.transient, args.record, args.max_steps = 8, 40, 8, 12
        args.b_levels = [3.5]
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    found = seeds(args.b_levels, 200 if not args.quick else 20)
    curves = continue_seeds(found, args.max_steps, min(0.05, args.max_step) if not args.quick
                            else 0.2, args.max_step if not args.quick else 1.0)
    t_curves = time.perf_counter() - t0
    print(f"{len(curves)} curves in {t_curves:.0f} s")

    model = gj.SatoModel(nu=1.5, B=3.5, **BASE)
    nus = np.linspace(*NU_RANGE, args.n)
    Bs = np.linspace(*B_RANGE, args.n)
    shape = (args.n, args.n)  # grid order: nu outer, B inner
    if args.map is not None:
        saved = np.load(args.map)
        if saved["code"].shape != shape or not (np.allclose(saved["nu"], nus)
                                                 and np.allclose(saved["B"], Bs)):
            raise SystemExit(f"--map {args.map} is not a {args.n} x {args.n} map of this plane")
        code, period, mx = saved["code"], saved["period"], saved["min_x"].reshape(-1)
        t_map = t_sep = 0.0
    else:
        t = time.perf_counter()
        rmap = gj.regime_map(model, gj.grid(nu=nus, B=Bs), np.zeros(2), args.transient,
                             args.record, 0, max_period=min(16, args.record // 2),
                             progress=False, solver=diffrax.Tsit5(), rtol=1e-9, atol=1e-9)
        t_map = time.perf_counter() - t
        flat_nu, flat_B = np.asarray(rmap.params["nu"]), np.asarray(rmap.params["B"])
        last = np.asarray(rmap.points)[:, -1]
        t = time.perf_counter()
        mx = min_x(flat_nu, flat_B, np.nan_to_num(last))
        t_sep = time.perf_counter() - t
        code = np.asarray(rmap.code).reshape(shape)
        period = np.asarray(rmap.period).reshape(shape)
    sep = (mx < 0).reshape(shape)
    m = measures(curves, nus, Bs, code, period, sep)
    print(json.dumps(m, indent=1))

    n_cells = args.n * args.n
    rmap = gj.RegimeMap(
        params=dict(zip(("nu", "B"), (jnp.asarray(a.reshape(-1)) for a in
                                      np.meshgrid(nus, Bs, indexing="ij")))),
        code=jnp.asarray(code.reshape(-1)), period=jnp.asarray(period.reshape(-1)),
        threshold=jnp.zeros(n_cells), exponents=jnp.full((n_cells, 2), jnp.nan),
        spread=jnp.full((n_cells, 2), jnp.nan), status=jnp.zeros(n_cells, jnp.int32),
        points=jnp.zeros((n_cells, 1, 2)), names=("nu", "B"))
    fig, ax = plt.subplots(figsize=(10, 6.5), layout="constrained")
    gj.plot_regime_map(rmap, ax=ax, curves=curves,
                       title=f"Fig. 1 set (ζ = 0.08, B0 = 1, η = 7): regime map {args.n} × "
                             f"{args.n} and bifurcation curves")
    fig.savefig(os.path.join(args.out, "curves.png"), dpi=130)
    plt.close(fig)

    specials = [dict(curve=c.kind, kind=s.kind, crossed=s.crossed, values=s.values,
                     located=s.located) for c in curves for s in c.special_points]
    summary = dict(
        curves=[dict(kind=c.kind, points=len(c), termination=c.termination,
                     nu=[float(c.values["nu"].min()), float(c.values["nu"].max())],
                     B=[float(c.values["B"].min()), float(c.values["B"].max())])
                for c in curves],
        special_points=specials, measures=m,
        seconds=dict(curves=round(t_curves, 1), map=round(t_map, 1),
                     separation=round(t_sep, 1)),
        map=dict(n=args.n, transient=args.transient, record=args.record),
        provenance=curves[0].provenance if curves else None)
    with open(os.path.join(args.out, "curves.json"), "w") as f:
        json.dump(summary, f, indent=1, default=float)
    np.savez(os.path.join(args.out, "map.npz"), nu=nus, B=Bs, code=code, period=period,
             min_x=mx.reshape(shape))
    np.savez(os.path.join(args.out, "curves.npz"),
             **{f"{k}_{c.kind}_{name}": c.values[name]
                for k, c in enumerate(curves) for name in c.params})
    print(f"wrote {args.out}/curves.png, curves.json, curves.npz")


if __name__ == "__main__":
    main()
