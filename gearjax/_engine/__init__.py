"""The lean batched Poincaré engine (issue 13): lanes, fused Runge-Kutta steps, located switches.

Private for now; `docs/engine.md` describes it and what remains to wire it into `sweep`.
"""

from ._loop import Sections as Sections
from ._loop import batch_models as batch_models
from ._loop import run_sections as run_sections
from ._method import method_of as method_of
from ._trig import fast_cos as fast_cos
from ._trig import fast_sin as fast_sin
from ._trig import with_fast_trig as with_fast_trig
