"""Reproduce the paper's Figs. 1-4 (Sato model) and the other Sato parameter sets.

    python experiments/paper_sato.py --out figures

Same as `python -m gearjax paper --cases fig1,fig2,fig3,fig4,sato6c,constant_load --out
figures` (this script passes its arguments on to that command). Writes one PNG per parameter
set (Poincaré map, phase plane, dynamic load) and the numbers behind it as NPZ.
"""

import sys

from gearjax._cli import main as gearjax_command  # the `gearjax` console-script entry point

CASES = ["--cases", "fig1,fig2,fig3,fig4,sato6c,constant_load"]

if __name__ == "__main__":
    sys.exit(gearjax_command(["paper", *CASES, *sys.argv[1:]]))
