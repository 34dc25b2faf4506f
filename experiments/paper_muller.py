"""Reproduce the paper's Figs. 5-8 (Müller model) and the random pitch-error case.

    python experiments/paper_muller.py --out figures

Same as `python -m gearjax paper --cases fig5,fig6,fig7,fig8,random_pitch --out figures`:
for each parameter set of `gearjax.MULLER_CASES` (ν = 1.5, B = 3.5, B0 = 1, zero initial
state) writes `<case>.png` with (a) the stroboscopic Poincaré map, (b) the phase plane, (c) the
dynamic load, and `<case>.npz` with the numbers behind it; `random_pitch` adds random base-pitch
errors f_pi = ±2 (z = 17 teeth, key 0) to the Fig. 8 set, with the section taken every z
periods (the excitation's period) and every mesh period. `summary.json` lists per case the load
range, whether the teeth separate or touch on the back flank, and how many distinct points the
section has (a periodic response has few).
"""

import argparse
import json
import os

import diffrax
import jax

jax.config.update("jax_enable_x64", True)

import gearjax as gj  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="figures")
    p.add_argument("--transient", type=int, default=300, help="mesh periods discarded")
    p.add_argument("--record", type=int, default=2000, help="Poincaré points per case")
    p.add_argument("--phase", type=int, default=40, help="mesh periods in panels (b), (c)")
    args = p.parse_args()
    # Tsit5: on these non-stiff sets 1.5 times faster than the default Kvaerno5 at 1e-10.
    summary = gj.paper_figures(args.out, n_transient=args.transient, n_record=args.record,
                               n_phase=args.phase, solver=diffrax.Tsit5(),
                               cases=gj.MULLER_CASES)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    for name, s in summary.items():
        print(f"{name:13s} load in [{s['min_load']:.2f}, {s['max_load']:.2f}]  "
              f"back-flank={s['back_contact']}  "
              f"distinct section points={s['distinct_section_points']}  {s['seconds']:.0f} s")


if __name__ == "__main__":
    main()
