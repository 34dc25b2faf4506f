"""Reproduce the paper's Figs. 1-4 (Sato model) and the other Sato parameter sets.

    python experiments/paper_sato.py --out figures

`gearjax.paper_figures` on `gearjax.SATO_CASES` (the same as `python -m gearjax paper --cases
fig1,fig2,fig3,fig4,sato6c,constant_load --out figures`): one PNG per parameter set (Poincaré
map, phase plane, dynamic load), the numbers behind it as NPZ, and `summary.json` (per case the
load range, whether the teeth separate or touch on the back flank, how many distinct points the
section has). Integration: `gearjax.IntegrationOptions()` unless `--solver`, `--rtol`, `--atol`.
"""

from paper_muller import run

import gearjax as gj

if __name__ == "__main__":
    run(gj.SATO_CASES, __doc__)
