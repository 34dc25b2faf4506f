"""Reproduce the paper's Figs. 5-8 (Müller model) and the random pitch-error case.

    python experiments/paper_muller.py --out figures

Same as `python -m gearjax paper --cases fig5,fig6,fig7,fig8,random_pitch --solver tsit5
--out figures` (this script passes its arguments on to that command):
for each parameter set of `gearjax.MULLER_CASES` (ν = 1.5, B = 3.5, B0 = 1, zero initial
state) writes `<case>.png` with (a) the stroboscopic Poincaré map, (b) the phase plane, (c) the
dynamic load, and `<case>.npz` with the numbers behind it; `random_pitch` adds random base-pitch
errors f_pi = ±2 (z = 17 teeth, key 0) to the Fig. 8 set, with the section taken every z
periods (the excitation's period) and every mesh period. `summary.json` lists per case the load
range, whether the teeth separate or touch on the back flank, and how many distinct points the
section has (a periodic response has few).
"""

import sys

from gearjax._cli import main as gearjax_command  # the `gearjax` console-script entry point

# Tsit5, gearjax's default solver (IntegrationOptions(): Tsit5 at 1e-9), named so that the
# figures do not follow a change of default; on these non-stiff sets it was 1.5 times faster than
# Kvaerno5 at 1e-10 (the default before). docs/models.md's table was measured at 1e-10: add
# `--rtol 1e-10` to repeat it.
CASES = ["--cases", "fig5,fig6,fig7,fig8,random_pitch", "--solver", "tsit5"]

if __name__ == "__main__":
    sys.exit(gearjax_command(["paper", *CASES, *sys.argv[1:]]))
