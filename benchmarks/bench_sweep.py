"""Sweep benchmark (issue 13): 1000 values of nu x 400 mesh periods of the exact Sato model.

    python benchmarks/bench_sweep.py              # the full case (minutes on 2 cores)
    python benchmarks/bench_sweep.py --quick      # a smoke run: 64 members x 40+10 periods,
                                                  # Kvaerno5, reference engine and Muller
                                                  # rows skipped (--skip with no name: all)
    python benchmarks/bench_sweep.py --one-core   # one JAX device and one numba thread

Case: the exact Sato model, Fig. 1 set (`benchmarks/_limit.py`), nu in [0.5, 3], zero initial
state, 300 transient + 100 recorded mesh periods, rtol = atol = 1e-9. In one process, on one
machine, each row is timed by calling it twice: "compile" is the first call minus the second,
"time" is the second (JAX's compilation caches are cleared before each row, so every row pays
its own compilation, as in a fresh process):

- the compiled limit: an adaptive Tsit5 with event location and breakpoint stepping written in
  numba, `prange` over the cores (`_limit.numba_sections`; its compile is its first call on two
  members);
- gearjax's best call, `gj.sweep(model, {"nu": nus}, np.zeros(2), 300, 100,
  solver=diffrax.Tsit5(), chunk_size=len(nus))`;
- the default call, `gj.sweep(model, {"nu": nus}, np.zeros(2), 300, 100)`;
- the implicit ESDIRK `solver=diffrax.Kvaerno5()` on the lane engine (otherwise the best call);
- the reference engine, `engine="diffrax", solver=diffrax.Tsit5()` (default chunks);
- a `gj.MullerModel` (the literal Fig. 8 set of `tests/paper_params.py`) swept over the same nu,
  as the best call: its time per step against the Sato model's;
- a loop of scipy `solve_ivp` (`tests/reference.py`, DOP853 + events, same tolerance) on an
  evenly spread subset, scaled to the batch.

Every row's error is against the scipy reference at 1e-12 (`tests/reference.py`,
`tests/reference_muller.py`) on the checked members of the scipy subset: periodic in the
reference, and reached robustly (the reference at the case's tolerance agrees within 1e-6).
The final table computes each target of issue 13 and whether it is met. The CPU may be shared
with other jobs (the load is printed): ratios within one run mean more than seconds.
"""

import argparse
import os
import platform
import subprocess
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402  (gives JAX one CPU device per core)

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "tests"))
from _limit import LAW, PARAMS, numba_sections, period_of  # noqa: E402
from paper_params import MULLER_SETS, muller_params  # noqa: E402
from reference import sato_reference  # noqa: E402
from reference_muller import muller_reference  # noqa: E402

TOL = 1e-9  # the case's tolerance; also gj.sweep's default (the default call passes none)
REF_TOL = 1e-12  # the scipy reference of the error column
ROBUST = 1e-6  # a member is checked where the reference at TOL is this close to REF_TOL's
MULLER_SET = "fig8"

# Row keys, in the order they run; the optional ones can be skipped (--skip).
LIMIT, BEST, DEFAULT, KVAERNO, REFERENCE, MULLER, SCIPY = (
    "limit", "best", "default", "kvaerno", "reference", "muller", "scipy")
OPTIONAL = (DEFAULT, KVAERNO, REFERENCE, MULLER)
QUICK_SKIP = (KVAERNO, REFERENCE, MULLER)


def machine():
    """`(cores, CPU model name)` of this machine."""
    name = platform.processor() or "?"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        for line in out.splitlines():
            if line.startswith("Model name"):
                name = line.split(":", 1)[1].strip()
    except OSError:
        pass
    return os.cpu_count(), name


def load():
    """The 1, 5 and 15 minute load averages, as text."""
    try:
        return "/".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def twice(fn, clear=True):
    """Call `fn` twice, after clearing JAX's compilation caches if `clear`.

    **Returns:** `(result of the second call, seconds of the second call, first - second)`.
    """
    if clear:
        jax.clear_caches()
    t = time.perf_counter()
    fn()
    first = time.perf_counter() - t
    t = time.perf_counter()
    out = fn()
    second = time.perf_counter() - t
    return out, second, max(first - second, 0.0)


def max_error(ys, exact, members):
    """Max |ys[i] - exact[i]| over `members` (NaN if there are none)."""
    return max((float(np.max(np.abs(np.asarray(ys[i]) - exact[i]))) for i in members),
               default=float("nan"))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000, help="members (values of nu)")
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--record", type=int, default=100)
    ap.add_argument("--nu", type=float, nargs=2, default=(0.5, 3.0))
    ap.add_argument("--scipy-subset", type=int, default=6,
                    help="evenly spread members run by the scipy loop (timed, scaled) and "
                         "checked against the 1e-12 reference")
    ap.add_argument("--reference-subset", type=int, default=0,
                    help="run the reference engine (engine='diffrax') on this many evenly "
                         "spread members (plus the scipy subset) and scale; 0: all")
    ap.add_argument("--one-core", action="store_true",
                    help="everything on one JAX device and one numba thread (a per-core "
                         "comparison that a shared CPU distorts less)")
    ap.add_argument("--skip", nargs="*", choices=OPTIONAL, default=None,
                    help="rows not to run (their targets read 'skipped'); default none, with "
                         f"--quick {' '.join(QUICK_SKIP)}")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: 64 members, 40+10 periods, scipy subset 2, rows "
                         f"{', '.join(QUICK_SKIP)} skipped (each compiles for 10-20 s; "
                         "bench_engine.py --quick runs Kvaerno5 on the lanes), and JAX's caches "
                         "kept between rows (the default call reuses the best call's program)")
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.transient, args.record, args.scipy_subset = 64, 40, 10, 2
    skip = set(QUICK_SKIP if args.quick and args.skip is None else args.skip or ())
    # Each row pays its own compilation (as in a fresh process), except in a quick run.
    clear = not args.quick
    n, n_tr, n_rec = args.n, args.transient, args.record
    for name, val, lo in (("--n", n, 2), ("--transient", n_tr, 0), ("--record", n_rec, 2),
                          ("--scipy-subset", args.scipy_subset, 1),
                          ("--reference-subset", args.reference_subset, 0)):
        if val < lo:
            raise ValueError(f"{name} = {val} is out of range; allowed: an integer >= {lo}")
    n_periods = n_tr + n_rec
    nus = np.linspace(*args.nu, n)
    model = gj.SatoModel(nu=1.5, stiffness=LAW, **PARAMS)
    muller = gj.MullerModel(**MULLER_SETS[MULLER_SET])
    devices = jax.devices()[:1] if args.one_core else jax.devices()
    try:
        import numba
    except ImportError as e:
        raise SystemExit("bench_sweep.py needs numba for the compiled limit: pip install "
                         "'.[bench]'") from e

    if args.one_core:
        numba.set_num_threads(1)
    # In one-core mode every gearjax call (the default one too) also gets `devices`.
    dev = dict(devices=devices) if args.one_core else {}
    cores, cpu = machine()
    print(f"machine: {cores} cores, {cpu}; load {load()}; JAX: {len(devices)} x "
          f"{devices[0].platform} device(s), numba: {numba.get_num_threads()} thread(s)")
    print(f"case: exact Sato model (Fig. 1 set), N = {n} nu in [{args.nu[0]:g}, "
          f"{args.nu[1]:g}], {n_tr}+{n_rec} mesh periods, tol {TOL:g}, zero initial state",
          flush=True)
    rows = {}

    def row(key, label, seconds, compile_s, steps, ys=None, members=None):
        steps = np.asarray(steps)
        rows[key] = dict(label=label, seconds=seconds, compile=compile_s,
                         steps_mean=float(np.mean(steps)), total_steps=float(np.sum(steps)),
                         ys=ys, scale=n / (len(members) if members is not None else n))
        print(f"  {label}: {seconds:.2f} s (compile {compile_s:.1f} s), steps/member "
              f"{np.mean(steps):.0f}", flush=True)

    # The compiled limit: compiled by a first call on two members, then timed.
    t = time.perf_counter()
    numba_sections(nus[:2], 1, 2, TOL, TOL)
    compile_nb = time.perf_counter() - t
    t = time.perf_counter()
    ys_nb, steps_nb = numba_sections(nus, n_tr, n_rec, TOL, TOL)
    row(LIMIT, f"limit: numba adaptive Tsit5 + events, prange ({numba.get_num_threads()} "
        "threads)", time.perf_counter() - t, compile_nb, steps_nb, ys_nb)

    def sweep(m=model, values=nus, **kw):
        return lambda: gj.sweep(m, {"nu": values}, np.zeros(2), n_tr, n_rec, **dev, **kw)

    def sweep_row(key, label, fn, members=None):
        if key in skip:
            return None
        res, seconds, compile_s = twice(fn, clear)
        if res.n_failed:
            print(f"  ({label}: {res.n_failed} members failed)")
        row(key, label, seconds * (n / len(res.ys)), compile_s, res.num_steps, res.ys,
            members)
        return res

    quiet = dict(rtol=TOL, atol=TOL, progress=False)
    sweep_row(BEST, "gearjax best: solver=Tsit5(), chunk_size=len(nus)",
              sweep(solver=diffrax.Tsit5(), chunk_size=n, **quiet))
    sweep_row(DEFAULT, f"gearjax default call: gj.sweep(model, {{'nu': nus}}, y0, {n_tr}, {n_rec})"
              + (" + devices" if args.one_core else ""), sweep())
    sweep_row(KVAERNO, "implicit: solver=Kvaerno5(), chunk_size=len(nus), lanes",
              sweep(solver=diffrax.Kvaerno5(), chunk_size=n, **quiet))

    sub = np.unique(np.linspace(0, n - 1, min(args.scipy_subset, n)).astype(int))
    if args.reference_subset and args.reference_subset < n:
        idx = np.union1d(np.linspace(0, n - 1, args.reference_subset).astype(int), sub)
        ref_label = (f"reference engine: engine='diffrax', solver=Tsit5() ({idx.size} of {n} "
                     "members, scaled)")
    else:
        idx = np.arange(n)
        ref_label = "reference engine: engine='diffrax', solver=Tsit5()"
    res = sweep_row(REFERENCE, ref_label,
                    sweep(values=nus[idx], engine="diffrax", solver=diffrax.Tsit5(), **quiet),
                    members=idx)
    if res is not None:
        rows[REFERENCE]["ys"] = dict(zip(idx.tolist(), res.ys))
    sweep_row(MULLER, f"Muller model ({MULLER_SET} set), Tsit5, chunk_size=len(nus)",
              sweep(m=muller, solver=diffrax.Tsit5(), chunk_size=n, **quiet))

    # The scipy loop on the subset (at the case's tolerance), scaled to the batch.
    T = 2 * np.pi / nus

    def ts_of(i):
        return T[i] * np.arange(n_tr, n_periods)

    t = time.perf_counter()
    ys_sp = {i: sato_reference(nu=nus[i], law=LAW, y0=(0.0, 0.0), ts=ts_of(i), rtol=TOL,
                               atol=TOL, **PARAMS) for i in sub}
    scipy_s = (time.perf_counter() - t) * n / len(sub)
    rows[SCIPY] = dict(label=f"scipy solve_ivp loop, DOP853 + events ({len(sub)} members "
                             "scaled)", seconds=scipy_s, compile=float("nan"),
                       steps_mean=float("nan"), total_steps=float("nan"), ys=ys_sp)
    print(f"  scipy loop: {scipy_s:.0f} s scaled from {len(sub)} members", flush=True)

    # Errors against the references at 1e-12 on the subset's members that are periodic there
    # and reached robustly: a second reference solve at the case's tolerance agrees with it on
    # every recorded point (a member on a long chaotic transient is excluded: there any two
    # correct integrators part, measured on the Muller set at nu = 1.498).
    def checked(exact, coarse, what):
        out = []
        for i in sub:
            p = period_of(exact[i])
            gap = float(np.max(np.abs(coarse[i] - exact[i])))
            ok = p > 0 and gap <= ROBUST * (1 + float(np.max(np.abs(exact[i]))))
            out += [i] if ok else []
            print(f"    {what} nu = {nus[i]:.3f}: period {p or '-'} at {REF_TOL:g}, "
                  f"{TOL:g} vs {REF_TOL:g} {gap:.1e}: {'checked' if ok else 'not checked'}")
        return out

    exact = {i: sato_reference(nu=nus[i], law=LAW, y0=(0.0, 0.0), ts=ts_of(i), rtol=REF_TOL,
                               atol=REF_TOL, **PARAMS) for i in sub}
    periodic = checked(exact, ys_sp, "Sato")
    exact_m, periodic_m = {}, []
    if MULLER in rows:
        def muller_ref(i, tol):
            return muller_reference(muller_params(dict(MULLER_SETS[MULLER_SET], nu=nus[i])),
                                    np.zeros(2), ts_of(i), rtol=tol, atol=tol)[0]

        exact_m = {i: muller_ref(i, REF_TOL) for i in sub}
        periodic_m = checked(exact_m, {i: muller_ref(i, TOL) for i in sub}, "Muller")
    for key, r in rows.items():
        ex, per = (exact_m, periodic_m) if key == MULLER else (exact, periodic)
        r["error"] = max_error(r["ys"], ex, per)

    limit = rows[LIMIT]["seconds"]
    print(f"\nN = {n} nu x {n_periods} mesh periods ({n_tr} + {n_rec}), exact Sato model "
          f"(Fig. 1 set), tol {TOL:g}; {len(devices)} JAX device(s), "
          f"{numba.get_num_threads()} numba thread(s); load {load()}")
    print(f"{'row':78s} {'time [s]':>9s} {'/ limit':>8s} {'compile [s]':>11s} "
          f"{'steps/member':>12s} {'ns/step':>8s} {'max err':>8s}")
    for r in rows.values():
        ns = r["seconds"] / r["total_steps"] / r["scale"] * 1e9 if "scale" in r else np.nan
        print(f"{r['label']:78s} {r['seconds']:9.2f} {r['seconds'] / limit:8.2f} "
              f"{r['compile']:11.1f} {r['steps_mean']:12.0f} {ns:8.0f} {r['error']:8.1e}")
    print(f"(max err: against scipy at {REF_TOL:g} over the {len(periodic)} checked members of "
          f"the scipy subset of {len(sub)}"
          + (f", the Muller row over its {len(periodic_m)}" if exact_m else "")
          + "; ns/step: wall time per member-step)")

    def per_step(key):
        r = rows[key]
        return r["seconds"] / (r["total_steps"] * r["scale"])

    def seconds(key):
        return rows[key]["seconds"] if key in rows else float("nan")

    best = rows[BEST]["seconds"]
    # (target, needed rows, measured ratio, bound, kind): met is computed from the ratio.
    targets = [
        ("gearjax best call <= 1.5x the limit", (BEST,), best / limit, 1.5, "<="),
        ("default call <= 3x the limit", (DEFAULT,), seconds(DEFAULT) / limit, 3.0, "<="),
        ("Kvaerno5 <= 3x the Tsit5 (best) row", (KVAERNO,), seconds(KVAERNO) / best, 3.0,
         "<="),
        ("best call >= 600x faster than the scipy loop", (SCIPY,), scipy_s / best, 600.0,
         ">="),
        ("Muller per step <= 2x Sato per step (best row)", (MULLER,),
         per_step(MULLER) / per_step(BEST) if MULLER in rows else float("nan"), 2.0, "<="),
    ]
    print(f"\n{'target':52s} {'measured':>9s} {'met':>7s}")
    met = {}
    for text, needs, value, bound, kind in targets:
        if not all(k in rows for k in needs):
            met[text] = None
            print(f"{text:52s} {'-':>9s} {'skipped':>7s}")
            continue
        met[text] = bool(value <= bound if kind == "<=" else value >= bound)
        print(f"{text:52s} {value:8.2f}x {'yes' if met[text] else 'no':>7s}")
    return rows, met


if __name__ == "__main__":
    main()
