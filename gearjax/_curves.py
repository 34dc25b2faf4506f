r"""Two-parameter continuation of bifurcations of periodic orbits: fold, period doubling, grazing.

(Skeleton: the result types. The algorithm follows.)
"""

import dataclasses

import numpy as np

from ._models._base import AbstractGearModel

__all__ = ["BifurcationCurve", "SpecialPoint", "bifurcation_curve"]

FOLD = "fold"
PERIOD_DOUBLING = "period_doubling"
GRAZING_SEPARATION = "grazing_separation"
GRAZING_BACK_FLANK = "grazing_back_flank"
CURVE_KINDS = (FOLD, PERIOD_DOUBLING, GRAZING_SEPARATION, GRAZING_BACK_FLANK)

CUSP = "cusp"
FOLD_FLIP = "fold_flip"
CROSSING = "crossing"


@dataclasses.dataclass(frozen=True)
class SpecialPoint:
    """A codimension-two point located on a `BifurcationCurve` (host-side record).

    **Fields:**

    - `kind`: `"cusp"` (two fold curves meet: the fold curve turns back in the parameter
      plane), `"fold_flip"` (a multiplier at +1 and another at -1) or `"crossing"` (the curve
      crosses a curve of another kind, named by `crossed`).
    - `crossed`: for a crossing, the kind of the other curve (`"fold"`, `"period_doubling"`,
      `"grazing_separation"`, `"grazing_back_flank"`); else None.
    - `values`: `{param: value}` of both parameters there.
    - `y`, `segment_states`, `multipliers`: the orbit there.
    - `test_value`: the test function at the located point (near zero).
    - `index`: the point lies between curve points `index` and `index + 1`.
    - `arclength`: its pseudo-arclength along the curve.
    - `located`: whether the root solve converged.
    """

    kind: str
    crossed: str | None
    values: dict
    y: np.ndarray
    segment_states: np.ndarray
    multipliers: np.ndarray
    test_value: float
    index: int
    arclength: float
    located: bool


@dataclasses.dataclass(frozen=True)
class BifurcationCurve:
    """A curve of codimension-one bifurcations in the plane of two model fields (`n` points).

    **Fields:**

    - `kind`: `"fold"`, `"period_doubling"`, `"grazing_separation"` or `"grazing_back_flank"`.
    - `params`: the two field names, `(first, second)`: `first` is the branch's parameter,
      `second` the one added.
    - `values`: `{name: (n,) array}` of both parameters along the curve.
    - `states`: the orbit's state on the section $t \\equiv 0 \\pmod{pT}$, `(n, 2)`.
    - `segment_states`: the shooting states, `(n, m, 2)`.
    - `multipliers`: Floquet multipliers, `(n, 2)` complex, decreasing modulus.
    - `stable`: `(n,)`, the orbit's stability (all $|\\mu| < 1$).
    - `grazing_times`: for a grazing curve the time on the orbit where it touches the contact
      boundary, `(n,)` (in $[0, pT)$); None otherwise.
    - `arclength`: cumulative pseudo-arclength, `(n,)`.
    - `special_points`: list of `SpecialPoint`, in the order met.
    - `termination`: why the continuation stopped (`"bounds"`, `"max_steps"`, `"min_step"`,
      `"closed"`).
    - `model`, `periods`, `segments`: the orbit's model (other fields) and shape.
    - `bounds`: `{name: (low, high)}` of both parameters.
    - `provenance`: what made the curve, a JSON-serialisable dict.
    """

    kind: str
    params: tuple
    values: dict
    states: np.ndarray
    segment_states: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    grazing_times: np.ndarray | None
    arclength: np.ndarray
    special_points: list
    termination: str
    model: AbstractGearModel
    periods: int
    segments: int
    bounds: dict
    provenance: dict | None = None

    def __len__(self):
        return int(self.states.shape[0])

    def special_points_of(self, kind: str) -> list:
        """The located special points of one kind."""
        return [p for p in self.special_points if p.kind == kind]


def bifurcation_curve(branch, point, param, *, bounds, step=0.01, **kwargs):
    """Continue a located bifurcation of `branch` in a second parameter `param` (to come)."""
    raise NotImplementedError("bifurcation_curve: under construction")
