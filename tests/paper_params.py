"""Literal parameter sets of the paper, and their translation into the references' arguments.

Imports neither ``jax`` nor ``gearjax``. A test that compares the package with a reference builds
*both sides from one literal dictionary*: ``gj.SatoModel(**d)`` / ``gj.MullerModel(**d)`` for the
package, ``sato_ref(d, ...)`` / ``muller_params(d)`` for the reference. Nothing is read back from
the package's model object, so a model that stores or derives a parameter wrongly (a ``zeta``
scaled by 1 %, the wrong default stiffness per pair) disagrees with the reference.

The sets are those of ``/work/shared/MODELS.md`` (the paper's Figs. 1-8; common values
``nu = 1.5, B = 3.5, B0 = 1, theta = 0``). Each dictionary holds exactly the keyword arguments of
the package's constructor; quantities the package derives (the mesh period, the double-contact
time, the default pair stiffness, the default contact ratio) are computed here from the literal
values, independently of the package.
"""

import math

import numpy as np
from reference import rectangular_closed_form, sato_reference
from reference_muller import MullerParams, muller_reference

COMMON = dict(nu=1.5, B=3.5, B0=1.0)

# MODELS.md section 1: the Sato model (contact ratio 1.5 by default).
SATO_SETS = {
    "fig1": dict(COMMON, zeta=0.08, eta=7.0, stiffness="trapezoidal"),
    "fig2": dict(COMMON, zeta=0.02, eta=14.0, stiffness="trapezoidal"),
    "fig3": dict(COMMON, zeta=0.02, eta=7.0, stiffness="rectangular"),
    "fig4": dict(COMMON, zeta=0.08, eta=7.0, stiffness="sinusoidal"),
    "sato6c": dict(COMMON, zeta=0.02, eta=7.0, stiffness="trapezoidal"),
    "constant_load": dict(COMMON, zeta=0.02, eta=1.0, stiffness="trapezoidal", B=0.0),
}

# MODELS.md section 3: the Müller model (a = b = 0 unless given; no pitch errors).
MULLER_SETS = {
    "fig5": dict(COMMON, zeta=0.02, eta=100.0, a=0.0, b=0.0),
    "fig6": dict(COMMON, zeta=0.08, eta=100.0, a=0.0, b=0.0),
    "fig7": dict(COMMON, zeta=0.02, eta=100.0, a=20.0, b=2.0),
    "fig8": dict(COMMON, zeta=0.02, eta=7.0, a=20.0, b=2.0),
}

# The defaults that MODELS.md fixes for both models: contact ratio 1.5 (so that the mean of the
# rectangular law equals the 0.8 of the sinusoidal one), and for the Müller model the pair
# stiffness that gives 1 in double and 0.6 in single contact (0.5 per pair, then 0.6).
DEFAULT_CONTACT_RATIO = 1.5
DEFAULT_PAIR_STIFFNESS = (0.5, 0.6)

_SATO_KEYS = {"zeta", "nu", "B", "B0", "eta", "theta", "stiffness", "contact_ratio"}
_MULLER_KEYS = {"zeta", "nu", "B", "B0", "eta", "theta", "contact_ratio", "a", "b",
                "pitch_errors", "pair_stiffness"}


def period(d: dict) -> float:
    """The mesh period ``T = 2 pi / nu`` of a literal set."""
    return 2 * math.pi / float(d["nu"])


def section_times(d: dict, n: int, t0: float = 0.0, phase: float = 0.0) -> np.ndarray:
    """``t0 + (k + phase) T`` for ``k = 0..n``, from the literal ``nu``."""
    return t0 + period(d) * (np.arange(n + 1) + phase)


def _check_keys(d: dict, allowed: set, what: str):
    unknown = set(d) - allowed
    if unknown:
        # E.g. smoothing (the references are exact) or f_pi/key (pass literal pitch errors).
        raise ValueError(f"{sorted(unknown)} have no counterpart in the {what} reference")


def sato_args(d: dict) -> dict:
    """The keyword arguments of ``reference.sato_reference`` for a literal Sato set."""
    _check_keys(d, _SATO_KEYS, "Sato")
    law = d.get("stiffness", "trapezoidal")
    return dict(zeta=float(d["zeta"]), nu=float(d["nu"]), B=float(d["B"]), B0=float(d["B0"]),
                eta=float(d["eta"]), theta=float(d.get("theta", 0.0)),
                law=law if isinstance(law, str) else float(law),
                contact_ratio=float(d.get("contact_ratio", DEFAULT_CONTACT_RATIO)))


def sato_ref(d: dict, y0, ts, t0: float = 0.0, **kw):
    """``reference.sato_reference`` at the literal set ``d``: the states at ``ts``."""
    return sato_reference(**sato_args(d), y0=np.asarray(y0, float), t0=t0, ts=np.asarray(ts),
                          **kw)


def rectangular_ref(d: dict, y0, ts, **kw):
    """``reference.rectangular_closed_form`` (the exact piecewise oracle) at the literal set."""
    args = sato_args(d)
    law = args.pop("law")
    if isinstance(law, str) and law != "rectangular":
        raise ValueError(f"stiffness = {law!r}: the closed form needs 'rectangular' or a number")
    return rectangular_closed_form(**args, law=law, y0=y0, ts=np.asarray(ts), **kw)


def muller_params(d: dict) -> MullerParams:
    """``reference_muller.MullerParams`` for a literal Müller set (explicit pitch errors only)."""
    _check_keys(d, _MULLER_KEYS, "Müller")
    return MullerParams(
        zeta=float(d["zeta"]), nu=float(d["nu"]), B=float(d["B"]), B0=float(d["B0"]),
        eta=float(d["eta"]), contact_ratio=float(d.get("contact_ratio", DEFAULT_CONTACT_RATIO)),
        a=float(d.get("a", 0.0)), b=float(d.get("b", 0.0)),
        pitch_errors=np.asarray(d.get("pitch_errors", (0.0,)), float),
        pair_stiffness=tuple(float(c) for c in d.get("pair_stiffness", DEFAULT_PAIR_STIFFNESS)),
        theta=float(d.get("theta", 0.0)),
    )


def muller_ref(d: dict, y0, ts, t0: float = 0.0, **kw):
    """``reference_muller.muller_reference`` at the literal set: ``(states at ts, switches)``."""
    return muller_reference(muller_params(d), np.asarray(y0, float), np.asarray(ts), t0=t0, **kw)


def muller_flow(d: dict, y0, t1: float) -> np.ndarray:
    """The reference Müller state at ``t1`` from ``y0`` at 0."""
    return muller_ref(d, y0, [t1])[0][-1]
