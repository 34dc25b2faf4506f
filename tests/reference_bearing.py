"""Independent numpy/scipy reference for the gear pair on flexible bearings with clearances.

The oracle of ``gearjax.GearBearingModel``; it imports neither ``gearjax`` nor ``jax`` (only
``tests/reference.py``, itself an independent oracle, for the stiffness laws, ``choose_region`` and
the generic piecewise machinery :func:`reference.reference_flow`).  Float64 numpy throughout.

Equations as implemented (``docs/models.md`` section 3, after Kahraman & Singh, J. Sound Vib.
146(1), 1991), dimensionless time ``t``, mesh period ``T = 2 pi / nu``, state
``y = (x, x', u_p, u_p', u_g, u_g')``::

    x''                                  = B0 + B cos(nu t + theta) - w
    mu_p u_p'' = -2 zeta_p u_p' - kappa_p g_c(u_p, eta_p) - w
    mu_g u_g'' = -2 zeta_g u_g' - kappa_g g_c(u_g, eta_g) + w

    w     = k(t) g(delta, eta) + 2 zeta delta'       (the mesh force; damping in every state)
    delta = x + u_p - u_g                            (the mesh compression)

    g(d, eta)    = d (d >= 0),        0 (-eta < d < 0),  d + eta (d <= -eta)     (section 1)
    g_c(u, eta_b) = u - eta_b (u >= eta_b), 0 (|u| < eta_b), u + eta_b (u <= -eta_b)

``k(t)`` is one of the laws of ``reference.stiffness`` (trapezoidal, rectangular, sinusoidal, or a
constant ``k0``), with ``t_II = (contact_ratio - 1) T``.  With ``u_p = u_g = 0`` held, the first
equation is the Sato model of ``reference.sato_reference``.

Conventions
-----------
* **Regions** (a tuple ``(r_mesh, r_pinion, r_gear)`` of integers, 27 contact modes):

  - mesh, as ``reference.py``: ``+1`` drive contact (``delta >= 0``), ``0`` separated, ``-1``
    back-flank contact (``delta <= -eta``); ``eta = inf`` (no back flank) is allowed;
  - each bearing: ``+1`` (``u >= eta_b``), ``0`` (``|u| < eta_b``), ``-1`` (``u <= -eta_b``).
    Under the static load the pinion sits in ``-1`` (``u_p = -(B0/kappa_p + eta_p)``) and the gear
    in ``+1``.

  Inside a region every dead zone is replaced by its affine branch, so the right-hand side of one
  solve is smooth (:func:`bearing_rhs`); :func:`bearing_rhs_full` evaluates the dead zones by
  value instead (for cross-checks).
* **Switching functions**, in the order of ``docs/models.md``, each positive on the side named::

      0: delta            1: delta + eta          (mesh)
      2: u_p - eta_p      3: -u_p - eta_p         (pinion bearing)
      4: u_g - eta_g      5: -u_g - eta_g         (gear bearing)

  :func:`switching_functions` returns them.  The solver watches the ones that bound the current
  region: mesh ``+1`` leaves through a downward zero of 0, region ``0`` through an upward zero of
  0 or a downward zero of 1, region ``-1`` through an upward zero of 1; bearing ``+1`` through a
  downward zero of 2 (4), ``0`` through an upward zero of 2 or of 3, ``-1`` through a downward zero
  of 3 (the event functions are written as ``u - eta_b`` and ``u + eta_b``, the same zeros).
  Terminal events stop the solve (scipy's ``brentq`` on DOP853's dense output), the state is set
  onto the boundary (``x = b - u_p + u_g`` for the mesh, ``u = +/- eta_b`` for a bearing;
  velocities continuous) and the solve restarts in the neighbouring region.  The vector field is
  continuous across every switch: no saltation.
* **Restart nudge.** The restart position is not exactly on the boundary but ``1e-14 (1 + s)``
  inside the new region (``s`` the size of the terms of the switching function: ``|x| + |u_p|
  + |u_g|`` for the mesh, ``eta_b`` for a bearing), so that the new region's switching function
  starts strictly on its inner side.  With the state exactly on the boundary, a sojourn shorter
  than DOP853's first step (a bearing touching its clearance for 9e-3 time units, say) ends that
  step on the far side; scipy then locates the "event" at the start (``brentq`` with a zero end
  point), and the restarts alternate between the two regions at one instant (measured: 31
  zero-length sojourns in a row, a ``RuntimeError``).  The nudge changes the state by ~1e-14, far
  below the tolerances; the vector field is continuous, so nothing else changes.
* **Empty dead zones.** ``eta = 0`` (mesh) switches straight between ``+1`` and ``-1``, as
  ``reference.py``.  ``eta_b = 0`` (bearing): ``g_c(u, 0) = u`` on both sides, one linear law, so
  by default *no* switching function is watched and that bearing's switch count stays 0 (its label
  is ``+1`` or ``-1`` from the initial state and is kept); ``watch_zero_clearance=True`` switches
  between ``+1`` and ``-1`` at ``u = 0`` instead (same trajectory: 3e-12 over 4 periods; many
  restarts when ``u`` oscillates about 0).  ``eta_b = inf`` (no bearing restoring force) keeps the
  bearing in region ``0``.
* **Time pieces**: the solve is cut at every stiffness breakpoint ``n T + offset``
  (``reference.breakpoints``) and, unless ``dense=True``, at every output time; inside a piece
  ``k`` is the piece's own formula (``reference.stiffness_piece``), so the rectangular law's jumps
  are exact.
* **Grazing**: every extremum of a watched switching function inside a solve is checked
  (non-terminal events on its time derivative, see ``reference.reference_flow``), so a shallow
  excursion through a boundary that starts and ends within one DOP853 step is still switched on;
  the count is ``BearingResult.info["grazing_recovered"]``.
* **Initial regions** from the state; on a boundary the sign of the boundary function's velocity
  decides, then the sign of its acceleration (the vector field evaluated by value, which is the
  same on both sides of a boundary), as ``reference.choose_region``.
* **Output times**: a number ``t_end`` means every section time ``n T`` in ``[t0, t_end]`` (``n``
  an integer) plus ``t_end``; an array gives the output times themselves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from reference import (
    LAWS,
    Events,
    backlash,
    breakpoints,
    choose_region,
    period,
    reference_flow,
    stiffness,
    stiffness_piece,
)
from scipy.linalg import expm

__all__ = [
    "BearingParams",
    "as_params",
    "bearing_dead_zone",
    "switching_functions",
    "bearing_rhs",
    "bearing_rhs_full",
    "initial_regions",
    "BearingResult",
    "bearing_reference",
    "bearing_flow",
    "bearing_monodromy_fd",
    "bearing_poincare_sensitivity",
    "insensitive_sections",
    "bearing_trace",
    "bearing_linear_system",
    "bearing_linear_steady_state",
    "bearing_linear_monodromy",
    "bearing_static_equilibrium",
]

DEAD_ZONES = ("mesh", "pinion", "gear")


# --------------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class BearingParams:
    """Parameters of ``docs/models.md`` section 3, with the field names of its table.

    ``law`` is the stiffness law (``"trapezoidal"``, ``"rectangular"``, ``"sinusoidal"`` or a
    positive number ``k0``); :func:`as_params` also accepts it under ``SatoModel``'s name
    ``stiffness``.  The bearing fields have no defaults (a forgotten one is an error, not a
    silent value).  Out-of-range values raise ``ValueError`` naming the field, its value and the
    allowed range.
    """

    zeta: float
    nu: float
    B: float
    B0: float
    eta: float
    theta: float = 0.0
    law: Any = "trapezoidal"
    contact_ratio: float = 1.5
    mu_p: float
    mu_g: float
    kappa_p: float
    kappa_g: float
    zeta_p: float
    zeta_g: float
    eta_p: float
    eta_g: float

    def __post_init__(self):
        def bad(name, allowed):
            value = getattr(self, name)
            raise ValueError(f"{name} = {value!r} is out of range; allowed: {allowed}")

        for name in ("zeta", "zeta_p", "zeta_g"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                bad(name, f"0 <= {name} < inf")
        for name in ("nu", "mu_p", "mu_g", "kappa_p", "kappa_g"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0):
                bad(name, f"0 < {name} < inf")
        for name in ("eta", "eta_p", "eta_g"):
            if not getattr(self, name) >= 0.0:  # inf allowed (no back flank / free bearing)
                bad(name, f"{name} >= 0 (inf allowed)")
        for name in ("B", "B0", "theta"):
            if not math.isfinite(getattr(self, name)):
                bad(name, "a finite number")
        if not (1.0 < self.contact_ratio <= 2.0):
            bad("contact_ratio", "1 < contact_ratio <= 2")
        if isinstance(self.law, str):
            if self.law not in LAWS:
                bad("law", f"one of {LAWS} or a positive number")
        elif not (math.isfinite(float(self.law)) and float(self.law) > 0.0):
            bad("law", f"one of {LAWS} or a positive number")


def as_params(p: BearingParams | dict) -> BearingParams:
    """A :class:`BearingParams` from itself or from a dict of its fields (``stiffness`` is read as
    ``law``; numbers are converted to ``float``)."""
    if isinstance(p, BearingParams):
        return p
    d = dict(p)
    if "stiffness" in d:
        if "law" in d:
            raise ValueError("give the stiffness law once, as 'law' or as 'stiffness'")
        d["law"] = d.pop("stiffness")
    for k, v in d.items():
        if k != "law" or not isinstance(v, str):
            d[k] = float(v)
    return BearingParams(**d)


def bearing_dead_zone(u: Any, eta_b: float) -> np.ndarray:
    """Symmetric dead zone ``g_c(u, eta_b)``: ``u - eta_b`` above ``eta_b``, ``0`` inside, ``u +
    eta_b`` below ``-eta_b`` (``g_c(u, 0) = u``; ``eta_b = inf`` gives 0)."""
    u = np.asarray(u, dtype=float)
    return np.where(u >= eta_b, u - eta_b, np.where(u <= -eta_b, u + eta_b, 0.0))


def switching_functions(y: Sequence[float], params: BearingParams | dict) -> np.ndarray:
    """The six switching functions of the module docstring, in its order (shape ``(6,)``)."""
    p = as_params(params)
    x, _, up, _, ug, _ = (float(q) for q in y)
    d = x + up - ug
    return np.array([d, d + p.eta, up - p.eta_p, -up - p.eta_p, ug - p.eta_g, -ug - p.eta_g])


# --------------------------------------------------------------------------------------------------
# Vector fields
# --------------------------------------------------------------------------------------------------



def _bearing_law(u: float, eta_b: float, region: int) -> float:
    """The bearing dead zone's law in `region` (+1: u - eta_b, -1: u + eta_b, 0: no force)."""
    if region == 1:
        return u - eta_b
    if region == -1:
        return u + eta_b
    return 0.0

def _field(t, y, regions, k, p: BearingParams):
    """The region's smooth vector field with stiffness value ``k`` (a list of 6 floats)."""
    x, v, up, vp, ug, vg = y
    rm, rp, rg = regions
    d = x + up - ug
    w = 2.0 * p.zeta * (v + vp - vg)
    if rm == 1:
        w += k * d
    elif rm == -1:
        w += k * (d + p.eta)
    gp = _bearing_law(up, p.eta_p, rp)
    gg = _bearing_law(ug, p.eta_g, rg)
    return [
        v,
        p.B0 + p.B * math.cos(p.nu * t + p.theta) - w,
        vp,
        -(2.0 * p.zeta_p * vp + p.kappa_p * gp + w) / p.mu_p,
        vg,
        -(2.0 * p.zeta_g * vg + p.kappa_g * gg - w) / p.mu_g,
    ]


def bearing_rhs(t: float, y: Sequence[float], regions: tuple, piece: tuple,
                params: BearingParams | dict) -> np.ndarray:
    """Smooth right-hand side of one contact mode and one stiffness piece.

    **Arguments:**

    - `t`, `y`: time and state ``(x, x', u_p, u_p', u_g, u_g')``.
    - `regions`: ``(r_mesh, r_pinion, r_gear)``, each ``+1``, ``0`` or ``-1`` (module docstring);
      every dead zone is replaced by its affine branch in that region.
    - `piece`: ``(ta, tb)``, a time interval containing no stiffness breakpoint; ``k`` is that
      piece's own formula (``reference.stiffness_piece``).
    - `params`: :class:`BearingParams` or a dict of its fields.

    **Returns:** ``y'`` (shape ``(6,)``).
    """
    p = as_params(params)
    k = stiffness_piece(p.law, piece[0], piece[1], p.nu, p.contact_ratio)(t)
    return np.array(_field(float(t), [float(q) for q in y], tuple(regions), k, p))


def bearing_rhs_full(t: float, y: Sequence[float], params: BearingParams | dict) -> np.ndarray:
    """Right-hand side with the dead zones and ``k(t)`` evaluated by value (no regions).

    Kinked in ``y`` and, for the rectangular law, discontinuous in ``t``; the reference never
    integrates it (it is for cross-checks and for the accelerations that pick initial regions).
    ``k`` at a jump time follows the half-open intervals of ``reference.stiffness``.
    """
    p = as_params(params)
    x, v, up, vp, ug, vg = (float(q) for q in y)
    d = x + up - ug
    k = float(stiffness(p.law, t, p.nu, p.contact_ratio))
    w = k * float(backlash(d, p.eta)) + 2.0 * p.zeta * (v + vp - vg)
    gp = float(bearing_dead_zone(up, p.eta_p))
    gg = float(bearing_dead_zone(ug, p.eta_g))
    return np.array([
        v,
        p.B0 + p.B * math.cos(p.nu * t + p.theta) - w,
        vp,
        -(2.0 * p.zeta_p * vp + p.kappa_p * gp + w) / p.mu_p,
        vg,
        -(2.0 * p.zeta_g * vg + p.kappa_g * gg - w) / p.mu_g,
    ])


def _bearing_region(u: float, v: float, a: float, eta_b: float) -> int:
    if math.isinf(eta_b):
        return 0
    # the symmetric dead zone is the mesh's with the boundaries shifted by eta_b: u - eta_b >= 0
    # (+1), -2 eta_b < u - eta_b < 0 (0), u - eta_b <= -2 eta_b (-1); both sums are exact
    return choose_region(u - eta_b, v, a, 2.0 * eta_b)


def initial_regions(t: float, y: Sequence[float], params: BearingParams | dict) -> tuple:
    """Contact mode ``(r_mesh, r_pinion, r_gear)`` of state ``y`` at time ``t``.

    Away from a boundary the position decides; on one, the sign of the velocity of the boundary
    function (``delta'`` or ``u'``), then of its acceleration from :func:`bearing_rhs_full` (the
    field is continuous, so the value on the boundary is that of both sides), as
    ``reference.choose_region``.
    """
    p = as_params(params)
    y = [float(q) for q in y]
    a = bearing_rhs_full(t, y, p)
    rm = choose_region(y[0] + y[2] - y[4], y[1] + y[3] - y[5], a[1] + a[3] - a[5], p.eta)
    rp = _bearing_region(y[2], y[3], a[3], p.eta_p)
    rg = _bearing_region(y[4], y[5], a[5], p.eta_g)
    return (rm, rp, rg)


# --------------------------------------------------------------------------------------------------
# Events and the piecewise reference
# --------------------------------------------------------------------------------------------------


def _nudge(scale: float) -> float:
    """How far into the new region a restart is placed: 1e-14 (1 + scale), ``scale`` the size of
    the terms of the switching function (far above their rounding, far below the tolerances)."""
    return 1e-14 * (1.0 + scale)


def _events_table(p: BearingParams, watch_zero_clearance: bool):
    """``events_of(regions)`` for ``reference.reference_flow``: ``(h, direction, target, dh)``."""

    def mesh_events(r):
        eta = p.eta

        def h0(t, y):
            return y[0] + y[2] - y[4]

        def h1(t, y):
            return y[0] + y[2] - y[4] + eta

        def dh(t, y):
            return y[1] + y[3] - y[5]

        def onto(bound, new):
            def target(t, y, regions):
                z = np.array(y, dtype=float)
                side = 1.0 if new > regions[0] else -1.0
                z[0] = bound + side * _nudge(abs(z[0]) + abs(z[2]) + abs(z[4])) - z[2] + z[4]
                return (new,) + tuple(regions[1:]), z
            return target

        if eta == 0.0:
            table = {1: [(h0, -1, onto(0.0, -1), dh)], -1: [(h0, +1, onto(0.0, 1), dh)], 0: []}
        else:
            back = math.isfinite(eta)
            table = {
                1: [(h0, -1, onto(0.0, 0), dh)],
                0: [(h0, +1, onto(0.0, 1), dh)] + ([(h1, -1, onto(-eta, -1), dh)] if back else []),
                -1: [(h1, +1, onto(-eta, 0), dh)],
            }
        return table[r]

    def bearing_events(j, r):
        i = 2 * j  # position index of u in y
        eta_b = p.eta_p if j == 1 else p.eta_g

        def hp(t, y):
            return y[i] - eta_b

        def hm(t, y):
            return y[i] + eta_b

        def dh(t, y):
            return y[i + 1]

        def onto(bound, new):
            def target(t, y, regions):
                z = np.array(y, dtype=float)
                side = 1.0 if new > regions[j] else -1.0
                z[i] = bound + side * _nudge(abs(bound))
                reg = list(regions)
                reg[j] = new
                return tuple(reg), z
            return target

        if math.isinf(eta_b):
            return []
        if eta_b == 0.0:
            if not watch_zero_clearance:
                return []
            table = {1: [(hp, -1, onto(0.0, -1), dh)], -1: [(hp, +1, onto(0.0, 1), dh)], 0: []}
        else:
            table = {
                1: [(hp, -1, onto(eta_b, 0), dh)],
                0: [(hp, +1, onto(eta_b, 1), dh), (hm, -1, onto(-eta_b, -1), dh)],
                -1: [(hm, +1, onto(-eta_b, 0), dh)],
            }
        return table[r]

    cache: dict = {}

    def events_of(regions):
        evs = cache.get(regions)
        if evs is None:
            evs = []
            for h, direction, target, dh in (mesh_events(regions[0])
                                             + bearing_events(1, regions[1])
                                             + bearing_events(2, regions[2])):
                tgt = (lambda tg, reg: (lambda t, y: tg(t, y, reg)))(target, regions)
                evs.append((h, direction, tgt, dh))
            cache[regions] = evs
        return evs

    return events_of


@dataclass
class BearingResult:
    """Output of :func:`bearing_reference`.

    - `ts`, `ys`: the output times and the states there (``(len(ts), 6)``).
    - `sections`: the boolean mask of the outputs at a section time ``n T``; `section_times`,
      `section_states` the corresponding rows.
    - `switches`: ``{"mesh": n, "pinion": n, "gear": n}``, the number of region changes of each
      dead zone over the run.
    - `events`: ``reference.Events`` with the switching times and the modes left and entered
      (``(r_mesh, r_pinion, r_gear)`` tuples).
    - `initial_regions`, `final_regions`: the modes at the start and at the end.
    - `nfev`, `info`: statistics (``info["grazing_recovered"]``, ``info["nsolves"]``).
    """

    ts: np.ndarray
    ys: np.ndarray
    sections: np.ndarray
    switches: dict
    events: Events
    initial_regions: tuple
    final_regions: tuple
    nfev: int = 0
    info: dict = field(default_factory=dict)

    @property
    def section_times(self) -> np.ndarray:
        return self.ts[self.sections]

    @property
    def section_states(self) -> np.ndarray:
        return self.ys[self.sections]

    def switches_in(self, ta: float, tb: float) -> dict:
        """Switch counts per dead zone for the events with ``ta < t <= tb``."""
        out = dict.fromkeys(DEAD_ZONES, 0)
        for t, a, b in zip(self.events.t, self.events.from_region, self.events.to_region):
            if ta < t <= tb:
                for j, name in enumerate(DEAD_ZONES):
                    out[name] += int(a[j] != b[j])
        return out


def _output_times(ts, t0: float, T: float) -> np.ndarray:
    if np.ndim(ts) == 0:
        t_end = float(ts)
        if t_end < t0:
            raise ValueError(f"t_end = {t_end} is out of range; allowed: t_end >= t0 = {t0}")
        n0 = math.ceil(t0 / T - 1e-9)
        n1 = math.floor(t_end / T + 1e-9)
        out = T * np.arange(n0, n1 + 1, dtype=float)
        out = np.clip(out, t0, t_end)
        if len(out) == 0 or abs(out[-1] - t_end) > 1e-9 * (1.0 + abs(t_end)):
            out = np.append(out, t_end)
        return out
    out = np.asarray(ts, dtype=float)
    if out.ndim != 1 or len(out) == 0:
        raise ValueError("ts must be a number (t_end) or a non-empty 1-d array of output times")
    return out


def bearing_reference(
    params: BearingParams | dict,
    y0: Sequence[float],
    ts: Any,
    t0: float = 0.0,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    *,
    dense: bool = False,
    max_step: float = np.inf,
    grazing: bool = True,
    watch_zero_clearance: bool = False,
) -> BearingResult:
    """Exact-model reference of the gear pair on bearings by piecewise ``solve_ivp`` (DOP853).

    Time cut at every stiffness breakpoint (and output time unless `dense`), the contact mode
    carried as discrete state, terminal events on the switching functions that bound the current
    mode, restart in the new mode with the state projected onto the boundary, grazing check on
    every extremum of a watched switching function (module docstring).

    **Arguments:**

    - `params`: :class:`BearingParams` or a dict of its fields.
    - `y0`: the state ``(x, x', u_p, u_p', u_g, u_g')`` at `t0`.
    - `ts`: a number ``t_end`` (outputs at every section time ``n T`` in ``[t0, t_end]`` and at
      ``t_end``) or a non-decreasing 1-d array of output times ``>= t0``.
    - `t0`: the initial time.
    - `rtol`, `atol`: DOP853 tolerances.
    - `dense`: take outputs from DOP853's dense output instead of cutting the solve there.
    - `max_step`: passed to ``solve_ivp``.
    - `grazing`: check extrema for excursions a step-based event detection misses.
    - `watch_zero_clearance`: with ``eta_b = 0``, switch that bearing's label at ``u = 0``.

    **Returns:** a :class:`BearingResult`.
    """
    p = as_params(params)
    T = period(p.nu)
    t0 = float(t0)
    out = _output_times(ts, t0, T)
    y0 = np.array(y0, dtype=float)
    if y0.shape != (6,):
        raise ValueError(f"y0 must have shape (6,), got {y0.shape}")
    offs = breakpoints(p.law, p.nu, p.contact_ratio)
    n0, n1 = math.floor(t0 / T), math.ceil(float(out[-1]) / T)
    tb = (np.arange(n0, n1 + 1)[:, None] * T + offs[None, :]).ravel()
    # A breakpoint within rounding of an output time (n T computed two ways) is moved onto it:
    # otherwise reference_flow's dense mode steps the sliver between them by Euler and leaves that
    # output unset.
    idx = np.searchsorted(out, tb)
    for cand in (out[np.clip(idx - 1, 0, len(out) - 1)], out[np.clip(idx, 0, len(out) - 1)]):
        tb = np.where(np.abs(tb - cand) <= 1e-12 * (1.0 + np.abs(cand)), cand, tb)

    kcache: dict = {}

    def kfun(piece):
        f = kcache.get(piece)
        if f is None:
            f = stiffness_piece(p.law, piece[0], piece[1], p.nu, p.contact_ratio)
            kcache.clear()
            kcache[piece] = f
        return f

    def rhs(t, y, regions, piece):
        return _field(t, y, regions, kfun(piece)(t), p)

    r0 = initial_regions(t0, y0, p)
    res = reference_flow(
        rhs,
        _events_table(p, watch_zero_clearance),
        t0,
        y0,
        out,
        r0,
        time_breaks=tb,
        rtol=rtol,
        atol=atol,
        dense=dense,
        max_step=max_step,
        grazing=grazing,
    )
    switches = dict.fromkeys(DEAD_ZONES, 0)
    for a, b in zip(res.events.from_region, res.events.to_region):
        for j, name in enumerate(DEAD_ZONES):
            switches[name] += int(a[j] != b[j])
    n = out / T
    sections = np.abs(n - np.round(n)) <= 1e-9 * (1.0 + np.abs(n))
    info = dict(res.info, nsolves=res.nsolves)
    return BearingResult(ts=out, ys=res.ys, sections=sections, switches=switches,
                         events=res.events, initial_regions=r0, final_regions=res.final_region,
                         nfev=res.nfev, info=info)


def bearing_flow(params: BearingParams | dict, y0: Sequence[float], t1: float, t0: float = 0.0,
                 **kw) -> np.ndarray:
    """The reference state at ``t1`` from ``y0`` at ``t0`` (keywords: :func:`bearing_reference`)."""
    return bearing_reference(params, y0, np.array([float(t1)]), t0=t0, **kw).ys[-1]


# --------------------------------------------------------------------------------------------------
# Finite-difference monodromy and sensitivity
# --------------------------------------------------------------------------------------------------


def bearing_monodromy_fd(
    params: BearingParams | dict,
    y0: Sequence[float],
    periods: int,
    h: float = 1e-6,
    *,
    t0: float = 0.0,
    all_sections: bool = False,
    **kw,
) -> np.ndarray:
    """Jacobian of the state after `periods` mesh periods w.r.t. ``y0``, by central differences.

    ``J[:, j] = (phi(y0 + h e_j) - phi(y0 - h e_j)) / (2 h)`` with ``phi`` the reference flow
    from `t0` to ``t0 + periods T`` (12 runs of :func:`bearing_reference`; keywords such as
    `rtol`, `atol` pass through).  The flow is piecewise smooth with identity saltation, so this
    is the monodromy matrix wherever the number of switches does not change within ``+/- h``
    (no grazing).  Truncation ``O(h^2)``, rounding ``~ tol / h``.

    **Returns:** shape ``(6, 6)``; with ``all_sections=True`` shape ``(periods, 6, 6)``, the
    Jacobians after ``1, ..., periods`` periods.
    """
    periods = int(periods)
    if periods < 1:
        raise ValueError(f"periods = {periods} is out of range; allowed: periods >= 1")
    p = as_params(params)
    T = period(p.nu)
    ts = float(t0) + T * np.arange(1, periods + 1)
    y0 = np.array(y0, dtype=float)
    J = np.zeros((periods, 6, 6))
    for j in range(6):
        e = np.zeros(6)
        e[j] = h
        yp = bearing_reference(p, y0 + e, ts, t0=t0, **kw).ys
        ym = bearing_reference(p, y0 - e, ts, t0=t0, **kw).ys
        J[:, :, j] = (yp - ym) / (2.0 * h)
    return J if all_sections else J[-1]


def bearing_poincare_sensitivity(
    params: BearingParams | dict, y0: Sequence[float], periods: int, h: float = 1e-6, **kw
) -> np.ndarray:
    """Sensitivity of the section points ``y(t0 + n T)``, ``n = 1..periods``, to the initial state.

    ``S_n = max_{i, j} |J_n[i, j]|`` (the largest entry of the FD Jacobian after ``n`` periods,
    :func:`bearing_monodromy_fd`): an error ``e`` in one component of ``y0`` (or committed by an
    integrator at the start) moves the ``n``-th section point by at most about ``S_n |e|`` per
    component.  Returns shape ``(periods,)``.
    """
    J = bearing_monodromy_fd(params, y0, periods, h, all_sections=True, **kw)
    return np.abs(J).max(axis=(1, 2))


def insensitive_sections(
    params: BearingParams | dict,
    y0: Sequence[float],
    periods: int,
    error: float,
    tol: float,
    h: float = 1e-6,
    **kw,
) -> np.ndarray:
    """Boolean mask over ``n = 1..periods``: ``S_n * error <= tol`` (see
    :func:`bearing_poincare_sensitivity`), i.e. the section points where an initial or local
    error of size `error` cannot exceed `tol`, so a comparison at tolerance `tol` is meaningful.
    """
    return bearing_poincare_sensitivity(params, y0, periods, h, **kw) * float(error) <= float(tol)


# --------------------------------------------------------------------------------------------------
# Closed forms
# --------------------------------------------------------------------------------------------------


def bearing_trace(params: BearingParams | dict) -> float:
    """Divergence of the vector field, ``-2 zeta - 2 (zeta_p + zeta)/mu_p - 2 (zeta_g + zeta)/mu_g``
    (the same in every contact mode and stiffness piece), so ``det M = exp(trace T)``."""
    p = as_params(params)
    return -2.0 * p.zeta - 2.0 * (p.zeta_p + p.zeta) / p.mu_p - 2.0 * (p.zeta_g + p.zeta) / p.mu_g


def _constant_k(p: BearingParams, k0: float | None) -> float:
    if k0 is not None:
        return float(k0)
    if isinstance(p.law, str):
        raise ValueError(f"law = {p.law!r}: the closed forms need a constant stiffness (a number)")
    return float(p.law)


def bearing_linear_system(params: BearingParams | dict, regions: tuple = (1, -1, 1),
                          k0: float | None = None):
    """The affine system ``y' = A y + b0 + bc cos(nu t + theta)`` of one mode, constant ``k0``.

    Written out from the equations (not from :func:`bearing_rhs`): in mode ``(r_m, r_p, r_g)``
    the mesh law is ``k_m (delta + c_m)`` with ``k_m = k0, c_m = 0`` (``+1``), ``k_m = 0``
    (``0``), ``k_m = k0, c_m = eta`` (``-1``); a bearing's is ``kappa (u + c)`` with ``c = -eta_b``
    (``+1``), ``kappa -> 0`` (``0``), ``c = +eta_b`` (``-1``).  ``k0`` defaults to ``params.law``
    (which must then be a number).

    **Returns:** ``(A, b0, bc)``, shapes ``(6, 6)``, ``(6,)``, ``(6,)``.
    """
    p = as_params(params)
    k = _constant_k(p, k0)
    rm, rp, rg = regions
    km = 0.0 if rm == 0 else k
    cm = p.eta if rm == -1 else 0.0
    kp = 0.0 if rp == 0 else p.kappa_p
    cp = -p.eta_p if rp == 1 else (p.eta_p if rp == -1 else 0.0)
    kg = 0.0 if rg == 0 else p.kappa_g
    cg = -p.eta_g if rg == 1 else (p.eta_g if rg == -1 else 0.0)
    z2 = 2.0 * p.zeta
    # w = km (x + up - ug + cm) + z2 (x' + up' - ug')
    wrow = np.array([km, z2, km, z2, -km, -z2])
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[1] = -wrow
    A[3] = -wrow / p.mu_p
    A[3, 2] -= kp / p.mu_p
    A[3, 3] -= 2.0 * p.zeta_p / p.mu_p
    A[5] = wrow / p.mu_g
    A[5, 4] -= kg / p.mu_g
    A[5, 5] -= 2.0 * p.zeta_g / p.mu_g
    w0 = km * cm
    b0 = np.array([0.0, p.B0 - w0, 0.0, -(kp * cp + w0) / p.mu_p, 0.0,
                   -(kg * cg - w0) / p.mu_g])
    bc = np.array([0.0, p.B, 0.0, 0.0, 0.0, 0.0])
    return A, b0, bc


def bearing_linear_steady_state(params: BearingParams | dict, t: Any, regions: tuple = (1, -1, 1),
                                k0: float | None = None) -> np.ndarray:
    """Periodic steady state of :func:`bearing_linear_system` (a complex linear solve).

    ``y(t) = -A^{-1} b0 + Re(Y e^{i (nu t + theta)})``, ``(i nu I - A) Y = bc``.  It is the
    model's steady state wherever it stays in `regions` (check the switching functions).
    Returns shape ``(len(t), 6)`` (``(6,)`` for a scalar ``t``).
    """
    p = as_params(params)
    A, b0, bc = bearing_linear_system(p, regions, k0)
    ys = -np.linalg.solve(A, b0)
    Y = np.linalg.solve(1j * p.nu * np.eye(6) - A, bc.astype(complex))
    t = np.asarray(t, dtype=float)
    ph = np.exp(1j * (p.nu * t[..., None] + p.theta))
    return ys + (Y * ph).real


def bearing_linear_monodromy(params: BearingParams | dict, regions: tuple = (1, -1, 1),
                             k0: float | None = None) -> np.ndarray:
    """Monodromy ``expm(A T)`` of :func:`bearing_linear_system` over one mesh period."""
    p = as_params(params)
    A, _, _ = bearing_linear_system(p, regions, k0)
    return expm(A * period(p.nu))


def bearing_static_equilibrium(params: BearingParams | dict, k0: float | None = None) -> np.ndarray:
    """The static equilibrium of ``docs/models.md`` (``B = 0``, constant ``k0``, all in contact).

    ``w = B0``, ``delta = B0/k0``, ``u_p = -(B0/kappa_p + eta_p)``, ``u_g = B0/kappa_g + eta_g``,
    ``x = delta - u_p + u_g``, velocities 0 (mode ``(1, -1, 1)`` for ``B0 > 0``).  ``k0``
    defaults to ``params.law``.  Returns shape ``(6,)``.
    """
    p = as_params(params)
    k = _constant_k(p, k0)
    d = p.B0 / k
    up = -(p.B0 / p.kappa_p + p.eta_p)
    ug = p.B0 / p.kappa_g + p.eta_g
    return np.array([d - up + ug, 0.0, up, 0.0, ug, 0.0])
