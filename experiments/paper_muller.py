"""Reproduce the paper's Figs. 5-8 (Müller model) and the random pitch-error case.

    python experiments/paper_muller.py --out figures

`gearjax.paper_figures` on `gearjax.MULLER_CASES` (the same as `python -m gearjax paper --cases
fig5,fig6,fig7,fig8,random_pitch --out figures`): for each parameter set (ν = 1.5, B = 3.5,
B0 = 1, zero initial state) writes `<case>.png` with (a) the stroboscopic Poincaré map, (b) the
phase plane, (c) the dynamic load, and `<case>.npz` with the numbers behind it; `random_pitch`
adds random base-pitch errors f_pi = ±2 (z = 17 teeth, key 0) to the Fig. 8 set, with the
section taken every z periods (the excitation's period) and every mesh period. `summary.json`
lists per case the load range, whether the teeth separate or touch on the back flank, and how
many distinct points the section has (a periodic response has few).

Integration: `gearjax.IntegrationOptions()` (Tsit5 at rtol = atol = 1e-9; on these non-stiff
sets Tsit5 was 1.5 times faster than Kvaerno5 at 1e-10, the default before) unless `--solver`,
`--rtol`, `--atol`. docs/models.md's table was measured at 1e-10: add `--rtol 1e-10 --atol
1e-10` to repeat it.
"""

import argparse
import inspect
import json
import os

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import optimistix as optx  # noqa: E402

import gearjax as gj  # noqa: E402

_SOLVERS = dict(tsit5=diffrax.Tsit5, dopri5=diffrax.Dopri5, dopri8=diffrax.Dopri8,
                kvaerno5=lambda: diffrax.Kvaerno5(
                    root_finder=diffrax.with_stepsize_controller_tols(optx.Newton)()))


def run(cases, doc, argv=None):
    """Parse `--out`, `--transient`, `--record`, `--phase`, `--solver`, `--rtol`, `--atol`, and
    write `gearjax.paper_figures` of `cases` and their `summary.json` into `--out`."""
    defaults = inspect.signature(gj.paper_figures).parameters
    opts = gj.IntegrationOptions()
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--out", default="figures", help="output directory")
    ap.add_argument("--transient", type=int, default=defaults["n_transient"].default,
                    help="mesh periods of transient")
    ap.add_argument("--record", type=int, default=defaults["n_record"].default,
                    help="Poincaré points per figure")
    ap.add_argument("--phase", type=int, default=defaults["n_phase"].default,
                    help="mesh periods in the phase-plane and dynamic-load panels")
    ap.add_argument("--solver", default=type(opts.solver).__name__.lower(),
                    choices=sorted(_SOLVERS), help="diffrax solver")
    ap.add_argument("--rtol", type=float, default=opts.rtol, help="relative tolerance")
    ap.add_argument("--atol", type=float, default=opts.atol, help="absolute tolerance")
    args = ap.parse_args(argv)
    options = gj.IntegrationOptions(solver=_SOLVERS[args.solver](), rtol=args.rtol,
                                    atol=args.atol)
    summary = gj.paper_figures(args.out, n_transient=args.transient, n_record=args.record,
                               n_phase=args.phase, options=options, cases=cases)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    for name, s in summary.items():
        print(f"{name:14s} load in [{s['min_load']:.2f}, {s['max_load']:.2f}]  "
              f"separation={s['separation']}  back-flank={s['back_contact']}  "
              f"distinct section points={s['distinct_section_points']}  {s['seconds']:.0f} s")
    print(f"wrote {len(summary)} figures to {args.out}")


if __name__ == "__main__":
    run(gj.MULLER_CASES, __doc__)
