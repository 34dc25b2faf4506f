"""The lean batched engine (issue 13) against the compiled limit and against `gj.sweep`.

    python benchmarks/bench_engine.py                 # the bench_sweep.py case (1000 nu)
    python benchmarks/bench_engine.py --members 128   # a smaller run

Case (as `bench_sweep.py`): the exact Sato model, Fig. 1 set (zeta 0.08, B 3.5, B0 1, eta 7,
trapezoidal, eps 1.5), nu in [0.5, 3], zero state, 300 transient + 100 recorded mesh periods,
rtol = atol = 1e-9. In one process:

- the engine (`gearjax._engine.run_sections`) with Tsit5 and with Kvaerno5, one engine per
  device (the script sets one host device per core), 128 lanes per device;
- `gj.sweep(..., solver=diffrax.Tsit5())`, the present sweep (the whole batch in one chunk);
- the compiled limit: an adaptive Tsit5 with event location and breakpoint stepping written in
  numba (`prange` over the cores), same case, same tolerance, same controller;
- errors against a scipy reference at 1e-12 on the periodic members of an evenly spread subset.

The CPU may be shared with other jobs: compare the ratios within one run, not the seconds.
"""

import argparse
import functools
import math
import os
import sys
import time

os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count()}")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402
from gearjax._engine import batch_models, run_sections  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
# The case of bench_sweep.py, shared with it (Fig. 1 set, nu swept).
from bench_sweep import LAW, PARAMS, period_of  # noqa: E402
from reference import sato_reference  # noqa: E402


# Tsit5 coefficients (diffrax's tableau), and its interpolation expanded into monomials.
def _tsit5():
    tab = diffrax.Tsit5.tableau
    a = np.zeros((7, 7))
    for i, row in enumerate(tab.a_lower):
        a[i + 1, : len(row)] = row
    c = np.concatenate([[0.0], tab.c])
    from gearjax._engine._method import _TSIT5_W

    return a, c, np.asarray(tab.b_sol), np.asarray(tab.b_error), np.asarray(_TSIT5_W)


def numba_sections(nus, n_transient, n_record, rtol, atol):
    A, C, BS, BE, W = _tsit5()
    return _numba_kernel()(np.asarray(nus, float), n_transient, n_record, rtol, atol, A, C, BS,
                           BE, W)


@functools.lru_cache(maxsize=1)
def _numba_kernel():
    """Adaptive Tsit5 in numba over all members in parallel (`prange`): steps clipped onto the
    stiffness breakpoints, contact switches found by the sign of x (or x + eta) at the end of an
    accepted step and located by 4 safeguarded Newton iterations on the Tsit5 dense output,
    the state projected onto the boundary there; I controller (safety 0.9, factors in
    [0.2, 10]) on the max norm. Returns the section points and the steps per member."""
    import numba

    p = PARAMS
    zeta, Bf, B0, eta = p["zeta"], p["B"], p["B0"], p["eta"]

    @numba.njit(inline="always")
    def accel(c, x, v, region, piece, nu, tII):
        if piece == 0:
            k = 4.0 * c / tII + 0.6
        elif piece == 1:
            k = 1.0
        elif piece == 2:
            k = -4.0 * c / tII + 4.6
        else:
            k = 0.6
        if region == 2:
            g = x
        elif region == 0:
            g = x + eta
        else:
            g = 0.0
        return B0 + Bf * math.cos(nu * c) - 2.0 * zeta * v - k * g

    @numba.njit(inline="always")
    def cond(x, region, which):
        # which 0: the lower boundary of the region, 1: the upper; positive inside.
        if region == 2:
            return x if which == 0 else 1.0
        if region == 1:
            return x + eta if which == 0 else -x
        return 1.0 if which == 0 else -(x + eta)

    @numba.njit(parallel=True, fastmath=False)
    def run(nus, n_transient, n_record, rtol, atol, A, C, BS, BE, W):
        n = nus.shape[0]
        out = np.full((n, n_record, 2), np.nan)
        steps = np.zeros(n, np.int64)
        for i in numba.prange(n):
            nu = nus[i]
            T = 2.0 * np.pi / nu
            tII = 0.5 * T
            offs = np.array([0.0, 0.1 * tII, 0.9 * tII, tII, T])
            kx = np.empty(7)
            kv = np.empty(7)
            t, x, v = 0.0, 0.0, 0.0
            region = 2  # x = 0, v = 0, accelerating into contact
            piece, m = 0, 0
            h = 1e-3
            n_steps = 0
            while True:
                tp = m * T
                t_end = (m + 1) * T if piece == 3 else tp + offs[piece + 1]
                rem = t_end - t
                clip = h >= rem
                hh = rem if clip else h
                for s in range(7):
                    xs, vs = x, v
                    for j in range(s):
                        xs += hh * A[s, j] * kx[j]
                        vs += hh * A[s, j] * kv[j]
                    kx[s] = vs
                    kv[s] = accel(t + C[s] * hh - tp, xs, vs, region, piece, nu, tII)
                x1, v1, ex, ev = x, v, 0.0, 0.0
                for s in range(7):
                    x1 += hh * BS[s] * kx[s]
                    v1 += hh * BS[s] * kv[s]
                    ex += hh * BE[s] * kx[s]
                    ev += hh * BE[s] * kv[s]
                err = max(abs(ex) / (atol + rtol * max(abs(x), abs(x1))),
                          abs(ev) / (atol + rtol * max(abs(v), abs(v1))))
                n_steps += 1
                if not err < 1.0:
                    h = hh * max(0.2, min(0.9, 0.9 * err ** -0.2)) if err < 1e300 else hh * 0.2
                    continue
                fac = 10.0 if err == 0 else min(10.0, max(1.0, 0.9 * err ** -0.2))
                which = -1
                for w in range(2):
                    if cond(x1, region, w) < 0.0:
                        which = w
                if which >= 0:
                    # Dense output x(th) = x + sum_p cx[p] th^(p+1); Newton from regula falsi.
                    cx = np.zeros(4)
                    cv = np.zeros(4)
                    for q in range(4):
                        for s in range(7):
                            cx[q] += hh * W[s, q] * kx[s]
                            cv[q] += hh * W[s, q] * kv[s]
                    g0 = cond(x, region, which)
                    g1 = cond(x1, region, which)
                    lo, hi = 0.0, 1.0
                    th = g0 / (g0 - g1) if g0 - g1 > 0 else 0.5
                    sign = 1.0 if (region == 2 or (region == 1 and which == 0)) else -1.0
                    for _ in range(4):
                        xt = x + th * (cx[0] + th * (cx[1] + th * (cx[2] + th * cx[3])))
                        dxt = cx[0] + th * (2 * cx[1] + th * (3 * cx[2] + th * 4 * cx[3]))
                        gt = cond(xt, region, which)
                        dgt = sign * dxt
                        if gt > 0:
                            lo = th
                        else:
                            hi = th
                        tn = th - gt / dgt if dgt != 0 else 0.5 * (lo + hi)
                        th = tn if lo <= tn <= hi else 0.5 * (lo + hi)
                    v_e = v + th * (cv[0] + th * (cv[1] + th * (cv[2] + th * cv[3])))
                    boundary = 0.0 if (region == 2 or (region == 1 and which == 1)) else -eta
                    t, x, v = t + th * hh, boundary, v_e
                    region = region - 1 if which == 0 else region + 1
                    h = hh * fac
                    continue
                h = max(h, hh * fac) if clip else hh * fac
                if clip:
                    t, x, v = t_end, x1, v1
                    piece += 1
                    if piece == 4:
                        piece = 0
                        m += 1
                        rec = m - n_transient
                        if 0 <= rec < n_record:
                            out[i, rec, 0] = x
                            out[i, rec, 1] = v
                        if rec == n_record - 1:
                            break
                else:
                    t, x, v = t + hh, x1, v1
            steps[i] = n_steps
        return out, steps

    return run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--members", type=int, default=1000)
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--record", type=int, default=100)
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--lanes", type=int, default=128)
    ap.add_argument("--subset", type=int, default=8, help="members checked against scipy")
    ap.add_argument("--skip-sweep", action="store_true", help="skip gj.sweep (slow)")
    ap.add_argument("--skip-kvaerno", action="store_true")
    ap.add_argument("--one-core", action="store_true",
                    help="one device for the engine and one numba thread: a per-core comparison "
                         "that a CPU shared with other jobs distorts less")
    args = ap.parse_args(argv)
    n, n_tr, n_rec, tol = args.members, args.transient, args.record, args.tol
    nus = np.linspace(0.5, 3.0, n)
    devices = jax.devices()[:1] if args.one_core else jax.devices()
    if args.one_core:
        import numba

        numba.set_num_threads(1)
    print(f"devices: {len(devices)} x {devices[0].platform}; {n} members, {n_tr}+{n_rec} "
          f"periods, tol {tol:g}, {args.lanes} lanes per device", flush=True)
    rows = {}

    def timed(label, fn, warm):
        t = time.perf_counter()
        warm()
        warm_s = time.perf_counter() - t
        t, c = time.perf_counter(), time.process_time()
        ys, steps, status = fn()
        run_s, cpu_s = time.perf_counter() - t, time.process_time() - c
        rows[label] = dict(seconds=run_s, compile=warm_s, ys=ys, steps=steps, status=status,
                           cpu_ns=cpu_s / np.sum(steps) * 1e9)
        print(f"  {label}: {run_s:.2f} s (first call with a 1-period transient {warm_s:.1f} s), "
              f"steps/member {np.mean(steps):.0f}, CPU {rows[label]['cpu_ns']:.0f} ns per "
              f"member-step, failed {int(np.sum(status != 0))}", flush=True)

    base = gj.SatoModel(nu=1.5, stiffness=LAW, **PARAMS)
    models = batch_models(base, {"nu": nus})
    y0 = np.zeros((n, 2))

    def engine(solver, n_transient):
        sec = run_sections(models, y0, n_transient, n_rec, solver=solver, rtol=tol, atol=tol,
                           lanes=args.lanes, devices=devices)
        sec.ys.block_until_ready()
        return np.asarray(sec.ys), np.asarray(sec.num_steps), np.asarray(sec.status)

    timed("engine, Tsit5", lambda: engine(diffrax.Tsit5(), n_tr),
          lambda: engine(diffrax.Tsit5(), 1))
    if not args.skip_kvaerno:
        timed("engine, Kvaerno5", lambda: engine(diffrax.Kvaerno5(), n_tr),
              lambda: engine(diffrax.Kvaerno5(), 1))

    try:
        import numba  # noqa: F401
    except ImportError:
        print("  numba not installed (pip install '.[bench]'): compiled limit skipped")
    else:
        def nb(n_transient, which=nus):
            ys, steps = numba_sections(which, n_transient, n_rec, tol, tol)
            return ys, steps, np.where(np.all(np.isfinite(ys), axis=(1, 2)), 0, 1)

        timed("numba adaptive Tsit5 + events, prange", lambda: nb(n_tr), lambda: nb(1, nus[:2]))

    if not args.skip_sweep:
        def sweep(n_transient):
            res = gj.sweep(base, {"nu": nus}, np.zeros(2), n_transient, n_rec, rtol=tol,
                           atol=tol, solver=diffrax.Tsit5(), chunk_size=n, progress=False,
                           warn_failed=False)
            return res.ys, res.num_steps, res.status

        timed("gj.sweep, Tsit5, one chunk", lambda: sweep(n_tr), lambda: sweep(1))

    # Errors on the periodic members of an evenly spread subset, against scipy at 1e-12.
    ref_key = "engine, Tsit5"
    sub = np.linspace(0, n - 1, min(args.subset, n)).astype(int)
    periodic = [i for i in sub if period_of(rows[ref_key]["ys"][i]) > 0]
    exact = {}
    for i in periodic:
        T = 2 * np.pi / nus[i]
        exact[i] = sato_reference(nu=nus[i], law=LAW, y0=(0.0, 0.0),
                                  ts=T * np.arange(n_tr, n_tr + n_rec), **PARAMS)
    print(f"  periodic members of the subset: {len(periodic)} of {len(sub)} (nu = "
          f"{', '.join(f'{nus[i]:.3f}' for i in periodic)})", flush=True)
    limit = rows.get("numba adaptive Tsit5 + events, prange", rows[ref_key])["seconds"]
    print(f"\n{n} members x {n_tr + n_rec} mesh periods, exact Sato model (Fig. 1 set), tol "
          f"{tol:g}, {len(devices)} device(s); the CPU may be shared: compare ratios")
    print(f"{'run':44s} {'time [s]':>9s} {'/ numba':>8s} {'first [s]':>10s} {'steps/mbr':>10s} "
          f"{'CPU ns/step':>12s} {'max err':>9s}")
    for label, r in rows.items():
        err = max((np.max(np.abs(r["ys"][i] - exact[i])) for i in periodic), default=np.nan)
        r["error"] = err
        print(f"{label:44s} {r['seconds']:9.2f} {r['seconds'] / limit:8.2f} "
              f"{r['compile']:10.1f} {np.mean(r['steps']):10.0f} {r['cpu_ns']:12.0f} {err:9.1e}")
    if "engine, Kvaerno5" in rows:
        print(f"Kvaerno5 / Tsit5 (engine): "
              f"{rows['engine, Kvaerno5']['seconds'] / rows['engine, Tsit5']['seconds']:.2f}")
    return rows


if __name__ == "__main__":
    main()
