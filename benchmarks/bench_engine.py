"""The lean batched engine (issue 13) against the compiled limit and against `gj.sweep`.

    python benchmarks/bench_engine.py                 # the bench_sweep.py case (1000 nu)
    python benchmarks/bench_engine.py --members 128   # a smaller run

Case (as `bench_sweep.py`): the exact Sato model, Fig. 1 set (zeta 0.08, B 3.5, B0 1, eta 7,
trapezoidal, eps 1.5), nu in [0.5, 3], zero state, 300 transient + 100 recorded mesh periods,
rtol = atol = 1e-9. In one process:

- the engine (`gearjax._engine.run_sections`) with Tsit5 and with Kvaerno5, one engine per
  device (the script sets one host device per core), 128 lanes per device;
- `gj.sweep(..., solver=diffrax.Tsit5())`, the present sweep (the whole batch in one chunk);
- the compiled limit (`benchmarks/_limit.py`, shared with `bench_sweep.py`): an adaptive Tsit5
  with event location and breakpoint stepping written in numba (`prange` over the cores), same
  case, same tolerance, same controller;
- errors against a scipy reference at 1e-12 on the periodic members of an evenly spread subset.

The CPU may be shared with other jobs: compare the ratios within one run, not the seconds.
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
from gearjax._engine import batch_models, run_sections  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
# The case and the compiled limit, shared with bench_sweep.py (benchmarks/_limit.py).
from _limit import LAW, PARAMS, numba_sections, period_of  # noqa: E402
from reference import sato_reference  # noqa: E402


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
