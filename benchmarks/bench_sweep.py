"""Sweep benchmark: 1000 values of nu x 400 mesh periods of the exact Sato model.

    python benchmarks/bench_sweep.py            # the full benchmark (several minutes on 2 cores)
    python benchmarks/bench_sweep.py --quick    # a small smoke run

Measured in one process on one machine (timings after compilation; compile time separately):

- gearjax, best configuration: Tsit5 (explicit, events located, breakpoints stepped onto),
  the whole batch in one chunk, sharded over every device (host devices on CPU: the script
  sets one per core);
- gearjax, default configuration: `gearjax.sweep` defaults (Kvaerno5 + Newton, default chunks);
- a scipy `solve_ivp` loop (the independent reference integrator of the tests, DOP853 with
  events, at the same tolerance) on a subset, scaled to the full batch;
- a plain compiled fixed-step loop (numba, classical RK4 on the piecewise vector field, both
  cores via `prange`) at the step count that gives the same accuracy as gearjax's best
  configuration on the non-chaotic members (accuracy measured against the scipy reference
  at 1e-12 on a subset).

Every figure is reported as a ratio to gearjax's best configuration.
"""

import argparse
import os
import sys
import time

os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count()}")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
from reference import sato_reference  # noqa: E402

PARAMS = dict(zeta=0.08, B=3.5, B0=1.0, eta=7.0, theta=0.0)  # Fig. 1 set, nu swept
LAW = "trapezoidal"


def period_of(ys, tol=1e-6, max_period=8):
    """Smallest p <= max_period with |y_{i+p} - y_i| < tol over the recorded points, else 0."""
    for p in range(1, max_period + 1):
        if np.max(np.abs(ys[p:] - ys[:-p])) < tol * (1 + np.max(np.abs(ys))):
            return p
    return 0


def numba_sweep(nus, n_periods, steps_per_period):
    """Fixed-step RK4 over all members in parallel; returns the states at every mesh period."""
    import numba

    @numba.njit(cache=False, fastmath=False)
    def rhs(t, x, v, zeta, nu, B, B0, eta, T, tII):
        c = t - np.floor(t / T) * T
        if c < 0.1 * tII:
            k = 4.0 * c / tII + 0.6
        elif c < 0.9 * tII:
            k = 1.0
        elif c < tII:
            k = -4.0 * c / tII + 4.6
        else:
            k = 0.6
        if x >= 0.0:
            g = x
        elif x <= -eta:
            g = x + eta
        else:
            g = 0.0
        return v, B * np.cos(nu * t) + B0 - 2.0 * zeta * v - k * g

    @numba.njit(parallel=True)
    def run(nus, n_periods, n, zeta, B, B0, eta):
        out = np.empty((nus.shape[0], n_periods + 1, 2))
        for i in numba.prange(nus.shape[0]):
            nu = nus[i]
            T = 2 * np.pi / nu
            tII = 0.5 * T
            h = T / n
            x = 0.0
            v = 0.0
            out[i, 0, 0] = x
            out[i, 0, 1] = v
            for p in range(n_periods):
                for s in range(n):
                    t = p * T + s * h
                    k1x, k1v = rhs(t, x, v, zeta, nu, B, B0, eta, T, tII)
                    k2x, k2v = rhs(t + h / 2, x + h / 2 * k1x, v + h / 2 * k1v, zeta, nu, B, B0,
                                   eta, T, tII)
                    k3x, k3v = rhs(t + h / 2, x + h / 2 * k2x, v + h / 2 * k2v, zeta, nu, B, B0,
                                   eta, T, tII)
                    k4x, k4v = rhs(t + h, x + h * k3x, v + h * k3v, zeta, nu, B, B0, eta, T,
                                   tII)
                    x += h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
                    v += h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
                out[i, p + 1, 0] = x
                out[i, p + 1, 1] = v
        return out

    p = PARAMS
    return run(np.asarray(nus, float), n_periods, steps_per_period, p["zeta"], p["B"], p["B0"],
               p["eta"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--record", type=int, default=100)
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--nu", type=float, nargs=2, default=(0.5, 3.0))
    ap.add_argument("--scipy-subset", type=int, default=6)
    ap.add_argument("--skip-default", action="store_true", help="skip the default-config run")
    ap.add_argument("--default-subset", type=int, default=128,
                    help="run the default configuration (Kvaerno5, ~30x slower per member) on "
                         "this many evenly spread members and scale (0: all)")
    ap.add_argument("--quick", action="store_true", help="n=64, 40+10 periods")
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.transient, args.record, args.scipy_subset = 64, 30, 10, 3
    n_periods = args.transient + args.record
    nus = np.linspace(*args.nu, args.n)
    model = gj.SatoModel(nu=1.5, stiffness=LAW, **PARAMS)
    rows = {}

    def timed_sweep(label, values=nus, **kw):
        t = time.perf_counter()
        warm = gj.sweep(model, {"nu": values[: kw.get("chunk_size") or len(values)]},
                        np.zeros(2), 0, args.record, rtol=args.tol, atol=args.tol,
                        progress=False, warn_failed=False, **kw)
        warm_s = time.perf_counter() - t
        t = time.perf_counter()
        res = gj.sweep(model, {"nu": values}, np.zeros(2), args.transient, args.record,
                       rtol=args.tol, atol=args.tol, progress=False, **kw)
        run_s = time.perf_counter() - t
        # The warm-up ran record/(transient+record) of the work of one chunk: remove it.
        chunk = kw.get("chunk_size") or len(values)
        compile_s = warm_s - run_s * (args.record / n_periods) * min(1.0, chunk / len(values))
        scaled = run_s * len(nus) / len(values)
        rows[label] = dict(seconds=scaled, compile=max(compile_s, 0.0), result=res)
        print(f"  {label}: {scaled:.1f} s (+ ~{compile_s:.1f} s compile), "
              f"{res.n_failed} failed, steps/member mean {res.num_steps.mean():.0f} "
              f"max {res.num_steps.max()}", flush=True)
        del warm
        return res

    print(f"devices: {len(jax.devices())} x {jax.devices()[0].platform}; N = {args.n}, "
          f"{args.transient}+{args.record} periods, tol {args.tol:g}", flush=True)
    best = timed_sweep("gearjax best (Tsit5, one chunk, sharded)", solver=diffrax.Tsit5(),
                       chunk_size=len(nus))
    # The issue-13 engine (private, gearjax._engine; not yet behind gj.sweep): Tsit5, one engine
    # per device, 64 lanes each (benchmarks/bench_engine.py compares it with a numba limit).
    from gearjax._engine import batch_models, run_sections

    def engine(n_transient):
        return run_sections(batch_models(model, {"nu": nus}), np.zeros((len(nus), 2)),
                            n_transient, args.record, rtol=args.tol, atol=args.tol,
                            devices=jax.devices())

    t = time.perf_counter()
    engine(1).ys.block_until_ready()
    warm_s = time.perf_counter() - t
    t = time.perf_counter()
    sec = engine(args.transient)
    sec.ys.block_until_ready()
    rows["engine (gearjax._engine, Tsit5, lanes)"] = dict(seconds=time.perf_counter() - t,
                                                          compile=warm_s)
    print(f"  engine: {rows['engine (gearjax._engine, Tsit5, lanes)']['seconds']:.1f} s, "
          f"steps/member mean {float(sec.num_steps.mean()):.0f}", flush=True)
    if not args.skip_default:
        if args.default_subset and args.default_subset < args.n:
            idx = np.linspace(0, args.n - 1, args.default_subset).astype(int)
            timed_sweep(f"gearjax default (Kvaerno5 + Newton), {args.default_subset} members "
                        "scaled", values=nus[idx])
        else:
            timed_sweep("gearjax default (Kvaerno5 + Newton)")

    # scipy loop on a subset (evenly spread), scaled.
    sub = np.linspace(0, args.n - 1, args.scipy_subset).astype(int)
    T = 2 * np.pi / nus
    t = time.perf_counter()
    _ref_sub = [sato_reference(nu=nus[i], law=LAW, y0=(0.0, 0.0),
                              ts=T[i] * np.arange(args.transient, n_periods), rtol=args.tol,
                              atol=args.tol, **PARAMS) for i in sub]
    scipy_s = (time.perf_counter() - t) * args.n / len(sub)
    rows["scipy solve_ivp loop (scaled from subset)"] = dict(seconds=scipy_s, compile=0.0)
    print(f"  scipy: {scipy_s:.0f} s scaled ({len(sub)} members)", flush=True)

    # Accuracy on the non-chaotic members of the subset, against the 1e-12 reference.
    periodic = [j for j, i in enumerate(sub) if period_of(np.asarray(best.ys[i])) > 0]
    exact = {j: sato_reference(nu=nus[sub[j]], law=LAW, y0=(0.0, 0.0),
                               ts=T[sub[j]] * np.arange(args.transient, n_periods), **PARAMS)
             for j in periodic}
    err_gj = max((np.max(np.abs(best.ys[sub[j]] - exact[j])) for j in periodic), default=np.nan)
    print(f"  non-chaotic subset members: {len(periodic)} of {len(sub)}; gearjax best error "
          f"{err_gj:.1e}", flush=True)

    try:
        import numba  # noqa: F401
    except ImportError:
        print("  numba not installed (pip install '.[bench]'): compiled baseline skipped")
    else:
        sub_nus = nus[sub[periodic]] if periodic else nus[sub[:1]]
        n_steps, err_nb = 64, np.inf
        numba_sweep(sub_nus[:1], 1, 8)  # compile
        while n_steps < 16384:
            out = numba_sweep(sub_nus, n_periods - 1, n_steps)[:, args.transient:]
            err_nb = max(np.max(np.abs(out[k] - exact[j])) for k, j in enumerate(periodic)) \
                if periodic else np.nan
            if not periodic or err_nb <= err_gj:
                break
            n_steps *= 2
        # Timed on an evenly spread subset of at most 100 members, scaled to N (the loop cost
        # is the same for every member: fixed steps).
        n_time = min(args.n, 100)
        t = time.perf_counter()
        numba_sweep(nus[np.linspace(0, args.n - 1, n_time).astype(int)], n_periods - 1,
                    n_steps)
        nb_s = (time.perf_counter() - t) * args.n / n_time
        match = "matches" if err_nb <= err_gj else "best reached; does NOT match"
        rows[f"numba RK4 loop, {n_steps} steps/period (err {err_nb:.1e}, {match})"] = dict(
            seconds=nb_s, compile=0.0)
        print(f"  numba: {nb_s:.1f} s at {n_steps} steps/period, error {err_nb:.1e}", flush=True)

    base = rows["gearjax best (Tsit5, one chunk, sharded)"]["seconds"]
    print(f"\nSweep of N={args.n} nu values x {n_periods} mesh periods, exact Sato model "
          f"(Fig. 1 set), tol {args.tol:g}, {len(jax.devices())} device(s)")
    print(f"{'configuration':62s} {'time [s]':>10s} {'ratio to best':>14s} {'compile [s]':>12s}")
    for label, r in rows.items():
        print(f"{label:62s} {r['seconds']:10.2f} {r['seconds'] / base:14.2f} "
              f"{r['compile']:12.1f}")
    return rows


if __name__ == "__main__":
    main()
