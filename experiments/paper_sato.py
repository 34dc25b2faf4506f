"""Reproduce the paper's Figs. 1-4 (Sato model) and the other Sato parameter sets.

    python experiments/paper_sato.py --out figures

Same as `python -m gearjax paper --cases fig1,fig2,fig3,fig4,sato6c,constant_load --out
figures`. Writes one PNG per parameter set (Poincaré map, phase plane, dynamic load) and the
numbers behind it as NPZ.
"""

import argparse
import json
import os

import jax

jax.config.update("jax_enable_x64", True)

import gearjax as gj  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="figures")
    p.add_argument("--transient", type=int, default=300)
    p.add_argument("--record", type=int, default=2000)
    args = p.parse_args()
    summary = gj.paper_figures(args.out, n_transient=args.transient, n_record=args.record,
                               cases=gj.SATO_CASES)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    for name, s in summary.items():
        print(f"{name:14s} load in [{s['min_load']:.2f}, {s['max_load']:.2f}]  "
              f"separation={s['separation']}  back-flank={s['back_contact']}  {s['seconds']:.0f} s")


if __name__ == "__main__":
    main()
