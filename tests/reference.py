"""Independent numpy/scipy references for the gear models of gearjax.

This module deliberately imports neither ``gearjax`` nor ``jax``: it is the oracle the package is
tested against.  Everything is float64 numpy.  The equations are those of ``/work/shared/MODELS.md``
(sections 1, 2, 5); the Sato et al. single-mesh model reads, in dimensionless time ``t`` with state
``y = (x, v)`` and mesh period ``T = 2 pi / nu``::

    x'' + 2 zeta x' + k(t) g(x, eta) = B cos(nu t + theta) + B0

    g(x, eta) = x         (x >= 0)          region +1, drive-flank contact
              = 0         (-eta < x < 0)    region  0, separation (inside the backlash)
              = x + eta   (x <= -eta)       region -1, back-flank contact

Two independent references are provided:

* :func:`sato_reference` -- scipy ``solve_ivp`` (DOP853, tolerances 1e-12 by default) run
  *piecewise*: the time axis is cut at every stiffness breakpoint of every mesh period, and inside
  each time piece the contact region is carried explicitly as a discrete state; the right-hand side
  of one solve is the region's own smooth (affine in ``x``) vector field, and terminal events at ``x
  = 0`` and ``x = -eta`` stop the solve exactly at a contact switch, where it restarts in the new
  region.  The machinery is the generic :func:`reference_flow`, reusable for other piecewise-smooth
  models.

* :func:`rectangular_closed_form` -- for the rectangular (or a constant) stiffness, between switches
  the ODE is linear with constant coefficients and harmonic forcing, so its solution is written in
  closed form (:class:`LinearPiece`); switching times are bracketed on a fine sub-grid (with a check
  for grazing excursions between grid points) and polished with ``brentq`` at ``xtol = 1e-15``.  No
  ODE integrator is involved.

Plus the closed forms of the linear case (:func:`linear_steady_state`,
:func:`linear_floquet_multipliers`) and the stiffness laws (:func:`stiffness`, :func:`breakpoints`).

Conventions
-----------
* Regions are the integers ``+1`` (drive contact, ``x >= 0``), ``0`` (separation) and ``-1`` (back
  contact, ``x <= -eta``).  ``eta = inf`` is allowed (no back flank).
* At a switch the position is set *exactly* onto the boundary (``x = 0`` or ``x = -eta``); the
  velocity is continuous.  The vector field is continuous across the switch (``g`` is continuous),
  so no saltation/jump of the state occurs; only the smoothness class changes.
* The initial region is chosen from ``x``; at ``x`` exactly on a boundary, from the sign of ``v``;
  if ``v == 0`` too, from the sign of the acceleration there (which is the bare forcing, because
  ``g = 0`` on both sides of either boundary); a zero acceleration picks the contact region ``+1``
  at ``x = 0`` and the separation region at ``x = -eta``.
* Stiffness values exactly at a jump time of the rectangular law follow the half-open intervals of
  MODELS.md (``[0, t_II)`` is ``1``); the integrators never evaluate ``k`` at a jump because they
  stop there and use each piece's own formula (:func:`stiffness_piece`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

__all__ = [
    "LAWS",
    "period",
    "double_contact_time",
    "stiffness",
    "stiffness_piece",
    "backlash",
    "breakpoints",
    "choose_region",
    "sato_rhs",
    "Events",
    "FlowResult",
    "reference_flow",
    "sato_reference",
    "linear_steady_state",
    "linear_floquet_multipliers",
    "LinearPiece",
    "rectangular_closed_form",
]

LAWS = ("trapezoidal", "rectangular", "sinusoidal")


# --------------------------------------------------------------------------------------------------
# Stiffness laws and backlash
# --------------------------------------------------------------------------------------------------


def period(nu: float) -> float:
    """Mesh period ``T = 2 pi / nu``."""
    return 2.0 * math.pi / float(nu)


def double_contact_time(nu: float, contact_ratio: float = 1.5) -> float:
    """Duration of double-pair contact in one mesh period, ``t_II = (eps - 1) T``."""
    eps = float(contact_ratio)
    if not (1.0 < eps <= 2.0):
        raise ValueError(f"contact_ratio must lie in (1, 2], got {eps}")
    return (eps - 1.0) * period(nu)


def _is_constant(law: Any) -> bool:
    return not isinstance(law, str)


def breakpoints(law: Any, nu: float, contact_ratio: float = 1.5) -> np.ndarray:
    """Offsets within one mesh period where ``k`` has a kink or a jump, including ``0`` and ``T``.

    * trapezoidal (2.4): ``[0, 0.1 t_II, 0.9 t_II, t_II, T]`` (kinks; ``k`` is continuous),
    * rectangular (2.5): ``[0, t_II, T]`` (jumps),
    * sinusoidal (2.6) and constant ``k0``: ``[0, T]`` (``k`` is smooth; the period ends are kept so
      that every law yields a partition of the period).

    Offsets equal to each other (``t_II = T`` when ``contact_ratio = 2``) are merged.  The absolute
    breakpoint times are ``n T + offset``.
    """
    T = period(nu)
    if _is_constant(law) or law == "sinusoidal":
        return np.array([0.0, T])
    tII = double_contact_time(nu, contact_ratio)
    if law == "trapezoidal":
        b = [0.0, 0.1 * tII, 0.9 * tII, tII, T]
    elif law == "rectangular":
        b = [0.0, tII, T]
    else:
        raise ValueError(f"unknown stiffness law {law!r}; expected one of {LAWS} or a float")
    return np.unique(np.array(b, dtype=float))


def _segment_formula(law: Any, j: int, tII: float, nu: float) -> Callable[[Any, Any], Any]:
    """Smooth formula ``k(c, t)`` of segment ``j`` (``c``: offset in the period, ``t``: time)."""
    if _is_constant(law):
        k0 = float(law)
        return lambda c, t: k0 + 0.0 * c
    if law == "sinusoidal":
        return lambda c, t: 0.8 + 0.2 * np.cos(nu * t)
    if law == "trapezoidal":
        return [
            lambda c, t: 4.0 * c / tII + 0.6,
            lambda c, t: 1.0 + 0.0 * c,
            lambda c, t: -4.0 * c / tII + 4.6,
            lambda c, t: 0.6 + 0.0 * c,
        ][j]
    if law == "rectangular":
        return [lambda c, t: 1.0 + 0.0 * c, lambda c, t: 0.6 + 0.0 * c][j]
    raise ValueError(f"unknown stiffness law {law!r}")


def stiffness(law: Any, t: Any, nu: float, contact_ratio: float = 1.5) -> np.ndarray:
    """Mesh stiffness ``k(t)`` of MODELS.md section 1, vectorised over ``t``.

    With ``c = t mod T``, ``T = 2 pi / nu``, ``t_II = (contact_ratio - 1) T``:

    * ``"trapezoidal"``: ``4c/t_II + 0.6`` on ``[0, 0.1 t_II)``, ``1`` on ``[0.1 t_II, 0.9 t_II)``,
      ``-4c/t_II + 4.6`` on ``[0.9 t_II, t_II)``, ``0.6`` on ``[t_II, T)``;
    * ``"rectangular"``: ``1`` on ``[0, t_II)``, ``0.6`` on ``[t_II, T)``;
    * ``"sinusoidal"``: ``0.8 + 0.2 cos(nu t)``;
    * a number ``k0``: the constant ``k0``.
    """
    t = np.asarray(t, dtype=float)
    if _is_constant(law):
        return np.full_like(t, float(law))
    if law == "sinusoidal":
        return 0.8 + 0.2 * np.cos(nu * t)
    T = period(nu)
    tII = double_contact_time(nu, contact_ratio)
    c = np.mod(t, T)
    if law == "trapezoidal":
        return np.select(
            [c < 0.1 * tII, c < 0.9 * tII, c < tII],
            [4.0 * c / tII + 0.6, np.ones_like(c), -4.0 * c / tII + 4.6],
            default=0.6,
        )
    if law == "rectangular":
        return np.where(c < tII, 1.0, 0.6)
    raise ValueError(f"unknown stiffness law {law!r}; expected one of {LAWS} or a float")


def stiffness_piece(
    law: Any, ta: float, tb: float, nu: float, contact_ratio: float = 1.5
) -> Callable[[float], float]:
    """Smooth stiffness formula valid on a time piece ``[ta, tb]`` that contains no breakpoint.

    The segment is identified from the midpoint of the piece; the returned ``k(t)`` uses that
    segment's polynomial/constant formula with ``c = t - n T`` (``n`` the period of the midpoint),
    so it is evaluated without any ``mod`` or comparison near the piece ends.
    """
    T = period(nu)
    offs = breakpoints(law, nu, contact_ratio)
    mid = 0.5 * (ta + tb)
    n = math.floor(mid / T)
    c_mid = mid - n * T
    j = int(np.clip(np.searchsorted(offs, c_mid, side="right") - 1, 0, len(offs) - 2))
    smooth = _is_constant(law) or law == "sinusoidal"
    tII = 0.0 if smooth else double_contact_time(nu, contact_ratio)
    f = _segment_formula(law, j, tII, nu)
    t_start = n * T
    return lambda t: float(f(t - t_start, t))


def backlash(x: Any, eta: float) -> np.ndarray:
    """Dead-zone function (2.3): ``x`` for ``x >= 0``, ``0`` on ``(-eta, 0)``, ``x + eta`` below."""
    x = np.asarray(x, dtype=float)
    return np.where(x >= 0.0, x, np.where(x <= -eta, x + eta, 0.0))


def sato_rhs(t, y, zeta, nu, B, B0, eta, theta=0.0, law="trapezoidal", contact_ratio=1.5):
    """Plain (non-smooth) right-hand side of the Sato model, ``g`` and ``k`` evaluated pointwise.

    Not used by the references (it has kinks in ``x`` and jumps in ``t``); provided for naive
    cross-checks only.
    """
    x, v = y
    k = float(stiffness(law, t, nu, contact_ratio))
    a = B * math.cos(nu * t + theta) + B0 - 2.0 * zeta * v - k * float(backlash(x, eta))
    return np.array([v, a])


def choose_region(x: float, v: float, a_free: float, eta: float) -> int:
    """Contact region of state ``(x, v)``; ``a_free`` is the acceleration at ``g = 0``.

    ``+1`` if ``x > 0``, ``0`` if ``-eta < x < 0``, ``-1`` if ``x < -eta``.  On a boundary the sign
    of ``v`` decides (moving into a region selects it), then the sign of ``a_free`` (on either
    boundary ``g = 0``, so the acceleration there is the forcing minus damping, which is ``a_free``
    when ``v = 0``).  With ``eta = 0`` the separation region is empty and ``x = 0`` maps to
    ``+1``/``-1``.
    """
    if x > 0.0:
        return 1
    if x < -eta:
        return -1
    if -eta < x < 0.0:
        return 0
    if eta == 0.0:  # x == 0 == -eta
        s = v if v != 0.0 else a_free
        return 1 if s >= 0.0 else -1
    if x == 0.0:
        s = v if v != 0.0 else a_free
        return 1 if s >= 0.0 else 0
    # x == -eta
    s = v if v != 0.0 else a_free
    return -1 if s < 0.0 else 0


# --------------------------------------------------------------------------------------------------
# Generic piecewise-smooth flow with explicit regions
# --------------------------------------------------------------------------------------------------


@dataclass
class Events:
    """Switching events of a piecewise-smooth run: times and the regions left and entered."""

    t: np.ndarray
    from_region: list
    to_region: list

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class FlowResult:
    """Output of :func:`reference_flow`: states at the requested times, events, statistics."""

    ts: np.ndarray
    ys: np.ndarray
    events: Events
    nfev: int = 0
    nsolves: int = 0
    final_region: Any = None
    info: dict = field(default_factory=dict)


def _merge_breaks(t0: float, tend: float, extra: np.ndarray) -> np.ndarray:
    extra = np.asarray(extra, dtype=float)
    extra = extra[(extra > t0) & (extra < tend)]
    return np.unique(np.concatenate([[t0], extra, [tend]]))


def _first_crossing(f: Callable[[float], float], a: float, b: float) -> float:
    """First root of ``f`` in ``[a, b]`` where ``f`` passes from ``< 0`` to ``> 0``; ``f(b) > 0``.

    ``f(a) < 0``: ``brentq`` on ``[a, b]``.  ``f(a) == 0`` (the sojourn started on the boundary):
    the interval is sampled, geometrically refined towards ``a``, for a point inside (``f < 0``);
    the crossing after it is polished by ``brentq``.  With no inside point, ``a`` is returned.
    """
    if f(a) < 0.0:
        return brentq(f, a, b, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    w = b - a
    s = np.unique(np.concatenate([a + w * 2.0 ** -np.arange(45.0, 0.0, -1.0),
                                  a + w * np.linspace(0.0, 1.0, 65)[1:]]))
    fs = np.array([f(q) for q in s])
    neg = np.nonzero(fs < 0.0)[0]
    if len(neg) == 0:
        return a
    pos = np.nonzero(fs[neg[0]:] > 0.0)[0]
    j = neg[0] + pos[0]
    return brentq(f, s[j - 1], s[j], xtol=1e-15, rtol=4 * np.finfo(float).eps)


def reference_flow(
    rhs: Callable[[float, np.ndarray, Any, tuple], Sequence[float]],
    events_of: Callable[[Any], list],
    t0: float,
    y0: Sequence[float],
    ts: Sequence[float],
    region0: Any,
    time_breaks: Sequence[float] = (),
    rtol: float = 1e-12,
    atol: float = 1e-12,
    method: str = "DOP853",
    dense: bool = False,
    max_step: float = np.inf,
    max_zero_progress: int = 8,
    grazing: bool = True,
) -> FlowResult:
    """Integrate a piecewise-smooth ODE with explicit discrete regions and known time breakpoints.

    The vector field is ``y' = rhs(t, y, region, piece)``, where for a fixed ``region`` and a fixed
    time ``piece = (ta, tb)`` (an interval between consecutive ``time_breaks``) the map is smooth in
    ``(t, y)``.  The time axis ``[t0, ts[-1]]`` is cut at every break (and, unless ``dense``, at
    every output time, so outputs are integration end points rather than interpolants).  Inside a
    piece, ``solve_ivp`` runs with terminal events ``events_of(region)``: a list of ``(h(t, y),
    direction, target)``; when ``h`` crosses zero in ``direction`` the solve stops at the located
    event time ``te`` (scipy's ``brentq`` on the step's dense output), and ``target(te, ye) ->
    (new_region, y_new)`` gives the region to continue in and the (projected) state to restart from.
    The region carries over across time breaks.

    Direction handling: an event function is zero at the restart point (the state was projected onto
    the boundary) and scipy triggers an event with direction ``d`` when ``h_old*d <= 0 <= h_new*d``;
    because the new region is the one the trajectory moves *into*, ``h_new`` has the sign that does
    not trigger.  A grazing restart whose rounding makes it re-trigger at once is a zero-length
    sojourn; it is followed through (at most ``max_zero_progress`` in a row, else ``RuntimeError``).

    Grazing: scipy only compares event signs at accepted steps, so an excursion through a boundary
    that starts and ends inside one step is invisible to it.  An event may carry a fourth entry
    ``dh(t, y)``, the time derivative of ``h`` along the flow; with ``grazing=True`` a
    *non-terminal* event on ``dh`` (direction ``-direction``, i.e. a local maximum of
    ``direction*h``) is added. If at such an extremum ``direction*h > 0`` although no crossing was
    reported, the trajectory left the region unseen: the first crossing is located by ``brentq`` on
    the step's dense output between the last accepted step and the extremum (``xtol = 1e-15``), and
    treated as the event. The count is returned in ``FlowResult.info["grazing_recovered"]``.  (An
    exact tangency, ``h = dh = 0``, is no crossing and keeps the region.)

    ``region0`` is a region label or a callable ``region0(t0, y0) -> label``.
    Returns a :class:`FlowResult` with ``ys[i]`` the state at ``ts[i]``.
    """
    ts = np.asarray(ts, dtype=float)
    y = np.array(y0, dtype=float)
    if ts.ndim != 1 or len(ts) == 0:
        raise ValueError("ts must be a non-empty 1-d array")
    if np.any(np.diff(ts) < 0) or ts[0] < t0:
        raise ValueError("ts must be non-decreasing and >= t0")
    tend = float(ts[-1])
    region = region0(t0, y) if callable(region0) else region0
    extra = np.asarray(time_breaks, dtype=float)
    if not dense:
        extra = np.concatenate([extra, ts])
    grid = _merge_breaks(float(t0), tend, extra)

    ys = np.full((len(ts), len(y)), np.nan)
    ys[ts == t0] = y
    ev_t: list[float] = []
    ev_from: list = []
    ev_to: list = []
    nfev = 0
    nsolves = 0
    zero_count = 0
    n_grazing = 0

    for ta, tb in zip(grid[:-1], grid[1:]):
        piece = (float(ta), float(tb))
        t = float(ta)
        while t < tb:
            span = tb - t
            if span <= 1e-13 * (1.0 + abs(t)):
                # Sliver of a piece left after an event that landed within rounding of its end: one
                # explicit Euler step (error O(span^2), i.e. below 1e-26).
                y = y + span * np.asarray(rhs(t, y, region, piece), dtype=float)
                t = float(tb)
                break
            evs = [tuple(e) + (None,) * (4 - len(e)) for e in events_of(region)]
            fns = []
            for h, direction, _target, _dh in evs:
                fn = (lambda hh: (lambda tt, yy: hh(tt, yy)))(h)
                fn.terminal = True
                fn.direction = direction
                fns.append(fn)
            graze = []  # (event index, position in fns)
            for i, (_h, direction, _target, dh) in enumerate(evs):
                if dh is not None and grazing:
                    fn = (lambda dd: (lambda tt, yy: dd(tt, yy)))(dh)
                    fn.terminal = False
                    fn.direction = -direction  # d*h has a local maximum
                    graze.append((i, len(fns)))
                    fns.append(fn)
            reg = region
            sol = solve_ivp(
                lambda tt, yy: rhs(tt, yy, reg, piece),
                (t, float(tb)),
                y,
                method=method,
                rtol=rtol,
                atol=atol,
                events=fns or None,
                dense_output=dense or bool(graze),
                max_step=max_step,
            )
            nsolves += 1
            nfev += sol.nfev
            if sol.status < 0:
                raise RuntimeError(f"solve_ivp failed at t={t}: {sol.message}")
            t_reached = float(sol.t[-1])
            # the earliest switch: a located terminal event, or a crossing pair missed between two
            # accepted steps and revealed by an extremum of the boundary function past the boundary
            hit = None  # (te, ye, event index)
            if sol.status == 1:
                for i in range(len(evs)):
                    if len(sol.t_events[i]) and (hit is None or sol.t_events[i][0] < hit[0]):
                        hit = (float(sol.t_events[i][0]), np.array(sol.y_events[i][0]), i)
            for i, pos in graze:
                h, direction = evs[i][0], evs[i][1]
                for tm, ym in zip(sol.t_events[pos], sol.y_events[pos]):
                    if tm <= t or (hit is not None and tm >= hit[0]):
                        continue
                    if direction * h(tm, ym) > 0.0:
                        steps = sol.t[sol.t <= tm]
                        ta_ = float(steps[-1]) if len(steps) else t
                        if direction * h(ta_, sol.sol(ta_)) > 0.0:
                            ta_ = t
                        f = (lambda hh, dd: (lambda s_: dd * hh(s_, sol.sol(s_))))(h, direction)
                        te_ = _first_crossing(f, ta_, float(tm))
                        if hit is None or te_ < hit[0]:
                            hit = (te_, sol.sol(te_), i)
                            n_grazing += 1
                        break
            t_stop = hit[0] if hit is not None else t_reached
            if dense:
                lo, hi = np.searchsorted(ts, t, "left"), np.searchsorted(ts, t_stop, "right")
                if hi > lo:
                    ys[lo:hi] = sol.sol(ts[lo:hi]).T
            if hit is not None:
                te, ye, best = hit
                new_region, y_new = evs[best][2](te, ye)
                ev_t.append(te)
                ev_from.append(region)
                ev_to.append(new_region)
                if te - t <= 1e-14 * (1.0 + abs(t)):
                    zero_count += 1
                    if zero_count > max_zero_progress:
                        raise RuntimeError(
                            f"{zero_count} zero-length sojourns in a row at t={te}: chattering?"
                        )
                else:
                    zero_count = 0
                t, y, region = te, np.array(y_new, dtype=float), new_region
                if dense:
                    # outputs exactly at te must show the projected state
                    ys[ts == te] = y
            else:
                t = float(tb)
                y = np.array(sol.y[:, -1], dtype=float)
        if not dense:
            lo, hi = np.searchsorted(ts, tb, "left"), np.searchsorted(ts, tb, "right")
            ys[lo:hi] = y

    if np.isnan(ys).any():  # pragma: no cover - defensive
        raise RuntimeError("some output times were not reached")
    return FlowResult(
        ts=ts,
        ys=ys,
        events=Events(np.array(ev_t), ev_from, ev_to),
        nfev=nfev,
        nsolves=nsolves,
        final_region=region,
        info={"grazing_recovered": n_grazing},
    )


# --------------------------------------------------------------------------------------------------
# Sato model through reference_flow
# --------------------------------------------------------------------------------------------------


def _sato_events(eta: float):
    """Event lists per region: ``(h, direction, target, dh)``; exact projection on the boundary."""
    back = np.isfinite(eta)

    def on_zero(region):
        return lambda t, y: (region, np.array([0.0, y[1]]))

    def on_back(region):
        return lambda t, y: (region, np.array([-eta, y[1]]))

    def h_zero(t, y):
        return y[0]

    def h_back(t, y):
        return y[0] + eta

    def dh(t, y):  # d/dt of both boundary functions
        return y[1]

    table = {
        1: [(h_zero, -1, on_zero(0), dh)],
        0: [(h_zero, +1, on_zero(1), dh)] + ([(h_back, -1, on_back(-1), dh)] if back else []),
        -1: [(h_back, +1, on_back(0), dh)],
    }
    if eta == 0.0:
        # empty separation band: switch straight between the two flanks
        table = {
            1: [(h_zero, -1, on_zero(-1), dh)],
            -1: [(h_zero, +1, on_zero(1), dh)],
            0: table[0],
        }
    return table.__getitem__


def sato_reference(
    zeta: float,
    nu: float,
    B: float,
    B0: float,
    eta: float,
    theta: float = 0.0,
    law: Any = "trapezoidal",
    contact_ratio: float = 1.5,
    y0: Sequence[float] = (0.0, 0.0),
    t0: float = 0.0,
    ts: Sequence[float] | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    dense: bool = False,
    max_step: float = np.inf,
    return_events: bool = False,
    full: bool = False,
    grazing: bool = True,
):
    """Exact-model reference of the Sato equation by piecewise ``solve_ivp`` (DOP853).

    ``x'' + 2 zeta x' + k(t) g(x, eta) = B cos(nu t + theta) + B0`` from ``y(t0) = y0``.

    * time pieces: cut at ``n T + offset`` for every ``offset`` in :func:`breakpoints` (and at every
      ``ts`` unless ``dense=True``, in which case outputs come from DOP853's 7th-order dense
      output); inside a piece ``k`` is the piece's smooth formula (:func:`stiffness_piece`);
    * regions: the region ``r`` is carried explicitly and the right-hand side of a solve is
      ``[v, B cos(nu t + theta) + B0 - 2 zeta v - k(t) g_r(x)]`` with ``g_{+1} = x``, ``g_0 = 0``,
      ``g_{-1} = x + eta`` (affine, so smooth); terminal events ``x = 0`` (down from ``+1``, up from
      ``0``) and ``x + eta = 0`` (down from ``0``, up from ``-1``) stop the solve, the state is
      projected exactly onto the boundary and the solve restarts in the neighbouring region.
    * ``ts`` defaults to the Poincaré section ``t0 + n T``, ``n = 0..20``.

    Returns ``ys`` (``(len(ts), 2)``); with ``return_events=True`` returns ``(ys, events)`` where
    ``events.t`` are the switching times and ``events.from_region``/``to_region`` the regions;
    ``full=True`` returns the whole :class:`FlowResult`.

    Grazing: with ``grazing=True`` (default) every extremum of ``x`` inside a region is checked
    (non-terminal events on ``v = 0``, see :func:`reference_flow`), so a shallow excursion through
    a boundary that falls between two accepted DOP853 steps is still found and switched on.
    Without it, such an excursion (depth ~ (v^2 / a)) is missed; because ``g`` is continuous its
    effect on the state is only of the order of ``k * depth * duration``.
    """
    T = period(nu)
    if ts is None:
        ts = t0 + T * np.arange(21)
    ts = np.asarray(ts, dtype=float)
    tend = float(ts[-1])
    offs = breakpoints(law, nu, contact_ratio)
    n0, n1 = math.floor(t0 / T), math.ceil(tend / T)
    tb = (np.arange(n0, n1 + 1)[:, None] * T + offs[None, :]).ravel()

    kcache: dict = {}

    def kfun(piece):
        f = kcache.get(piece)
        if f is None:
            f = stiffness_piece(law, piece[0], piece[1], nu, contact_ratio)
            kcache.clear()
            kcache[piece] = f
        return f

    zeta2 = 2.0 * zeta
    cos = math.cos

    def rhs(t, y, region, piece):
        x, v = y[0], y[1]
        a = B * cos(nu * t + theta) + B0 - zeta2 * v
        if region == 1:
            a -= kfun(piece)(t) * x
        elif region == -1:
            a -= kfun(piece)(t) * (x + eta)
        return [v, a]

    y0 = np.array(y0, dtype=float)

    def region0(t, y):
        a_free = B * cos(nu * t + theta) + B0 - zeta2 * y[1]
        return choose_region(float(y[0]), float(y[1]), a_free, eta)

    res = reference_flow(
        rhs,
        _sato_events(eta),
        float(t0),
        y0,
        ts,
        region0,
        time_breaks=tb,
        rtol=rtol,
        atol=atol,
        dense=dense,
        max_step=max_step,
        grazing=grazing,
    )
    if full:
        return res
    if return_events:
        return res.ys, res.events
    return res.ys


# --------------------------------------------------------------------------------------------------
# Linear closed forms
# --------------------------------------------------------------------------------------------------


def linear_steady_state(zeta, k0, nu, B, B0, theta, t):
    """Periodic steady state of ``x'' + 2 zeta x' + k0 x = B cos(nu t + theta) + B0`` (``k0 > 0``).

    ``x(t) = B0/k0 + Re(A e^{i(nu t + theta)})``, ``A = B / (k0 - nu^2 + 2 i zeta nu)``,
    ``v(t) = Re(i nu A e^{i(nu t + theta)})``.  It is the Sato model's steady state whenever it
    stays in ``x >= 0`` (no contact loss), i.e. ``B0/k0 >= |A|``.  Returns ``(x, v)`` arrays.
    """
    t = np.asarray(t, dtype=float)
    A = B / (k0 - nu**2 + 2j * zeta * nu)
    z = A * np.exp(1j * (nu * t + theta))
    return B0 / k0 + z.real, (1j * nu * z).real


def linear_floquet_multipliers(zeta, k0, T):
    """Floquet multipliers of ``x'' + 2 zeta x' + k0 x = f(t)`` over a period ``T``.

    The monodromy matrix is ``expm([[0, 1], [-k0, -2 zeta]] T)`` with eigenvalues
    ``exp((-zeta +/- i sqrt(k0 - zeta^2)) T)`` (the square root taken complex, so the overdamped
    case ``zeta^2 > k0`` gives two real multipliers).  Returns a complex array of shape ``(2,)``,
    the ``+`` root first.
    """
    w = np.sqrt(complex(k0 - zeta**2))
    return np.exp(np.array([-zeta + 1j * w, -zeta - 1j * w]) * T)


def _phi1(z):
    """``phi1(z) = (e^z - 1)/z`` (``1`` at ``z = 0``), accurate for small ``|z|``."""
    z = np.asarray(z, dtype=float)
    zs = np.where(z == 0.0, 1.0, z)
    return np.where(z == 0.0, 1.0, np.expm1(zs) / zs)


def _phi2(z):
    """``phi2(z) = (e^z - 1 - z)/z^2`` (``1/2`` at ``z = 0``); series for ``|z| < 1``."""
    z = np.asarray(z, dtype=float)
    ser = np.zeros_like(z)
    term = np.full_like(z, 0.5)
    for n in range(2, 24):  # sum_{m>=0} z^m/(m+2)!, |z| < 1: truncation < 1/24!
        ser = ser + term
        term = term * z / (n + 1)
    zs = np.where(np.abs(z) < 1.0, 1.0, z)
    direct = (np.expm1(zs) - zs) / zs**2
    return np.where(np.abs(z) < 1.0, ser, direct)


class LinearPiece:
    """Closed form of ``x'' + 2 zeta x' + k x = B cos(nu t + theta) + C`` from ``(ts, x0, v0)``.

    ``k >= 0`` constant (``k = 0`` is the separation region, ``C`` the constant load; in back
    contact ``C = B0 - k eta``).  With ``tau = t - ts`` and the phase ``phi = nu ts + theta``, the
    harmonic particular solution is ``xH = Re(A e^{i(nu tau + phi)})``, ``A = B / (k - nu^2 + 2 i
    zeta nu)``.

    ``k > 0``: particular ``xH + C/k``; homogeneous part, with ``d = zeta^2 - k``, ``s = sqrt|d|``,
    ``a = x0 - xp(0)``, ``b = v0 - vp(0)``::

        x_h = e^{-zeta tau} [ a Cf(tau) + (b + zeta a) Sf(tau) ]
        v_h = e^{-zeta tau} [ b Cf(tau) + (a d - zeta (b + zeta a)) Sf(tau) ]

    with ``Cf = cos(s tau), Sf = sin(s tau)/s`` (``d < 0``), ``cosh``, ``sinh/s`` (``d > 0``) and
    ``1, tau`` (``d = 0``), since ``Cf' = d Sf`` and ``Sf' = Cf`` in all three cases.

    ``k = 0`` (separation): ``u = x'`` obeys ``u' + 2 zeta u = F``, so with ``z = -2 zeta tau``,
    ``a = x0 - xH(0)``, ``b = v0 - vH(0)``::

        x = xH + a + b tau phi1(z) + C tau^2 phi2(z),    v = vH + b e^{z} + C tau phi1(z)

    with ``phi1(z) = (e^z - 1)/z`` and ``phi2(z) = (e^z - 1 - z)/z^2`` evaluated without
    cancellation (this also covers ``zeta = 0``: ``phi1 = 1``, ``phi2 = 1/2``).  The naive split
    into ``C tau/(2 zeta)`` and ``e^{-2 zeta tau}`` terms would cancel ``~1/zeta``-sized parts.
    """

    def __init__(self, ts, x0, v0, zeta, k, nu, B, theta, C):
        self.ts, self.zeta, self.k, self.nu = float(ts), float(zeta), float(k), float(nu)
        self.C = float(C)
        if k < 0.0:
            raise ValueError("k must be >= 0")
        den = k - nu**2 + 2j * zeta * nu
        if den == 0:
            raise ZeroDivisionError("undamped resonance: k == nu^2 with zeta == 0")
        self.Aphi = B / den * np.exp(1j * (nu * ts + theta))
        xH0, vH0 = self._harmonic(np.array(0.0))
        xc0 = self.C / self.k if self.k != 0.0 else 0.0
        self.a = float(x0) - float(xH0) - xc0
        self.b = float(v0) - float(vH0)
        self.d = zeta**2 - k
        self.s = math.sqrt(abs(self.d))

    def _harmonic(self, tau):
        zz = self.Aphi * np.exp(1j * self.nu * tau)
        return zz.real, (1j * self.nu * zz).real

    def __call__(self, tau):
        """State ``(x, v)`` at local time ``tau = t - ts`` (array or scalar)."""
        tau = np.asarray(tau, dtype=float)
        xH, vH = self._harmonic(tau)
        s, d, z = self.s, self.d, self.zeta
        if self.k == 0.0:
            w = -2.0 * z * tau
            p1 = _phi1(w)
            x = xH + self.a + self.b * tau * p1 + self.C * tau**2 * _phi2(w)
            v = vH + self.b * np.exp(w) + self.C * tau * p1
            return x, v
        if d < 0.0:
            Cf, Sf = np.cos(s * tau), np.sin(s * tau) / s
        elif d > 0.0:
            Cf, Sf = np.cosh(s * tau), np.sinh(s * tau) / s
        else:
            Cf, Sf = np.ones_like(tau), tau
        e = np.exp(-z * tau)
        p = self.b + z * self.a
        xh = e * (self.a * Cf + p * Sf)
        vh = e * (self.b * Cf + (self.a * d - z * p) * Sf)
        return xh + xH + self.C / self.k, vh + vH


def _first_exit(piece: LinearPiece, L: float, bound: float, direction: int, h: float):
    """First ``tau`` in ``(0, L]`` where ``H = direction (x - bound)`` turns positive, or ``None``.

    ``H(0) <= 0``: the piece starts inside its region, possibly on the boundary (after a switch).
    Bracketing on a uniform grid of step ``<= h``; besides sign changes of ``H`` between grid
    points, an interval where ``dH/dtau = direction v`` goes from ``+`` to ``-`` (an interior
    maximum of ``H``) is checked for a grazing excursion: the maximum is located by ``brentq`` on
    ``v`` and, if ``H > 0`` there, the crossing is bracketed between the grid point and the maximum.
    When the piece starts on the boundary and leaves again within the first grid interval (a short
    sojourn, e.g. a shallow dip into a region), the first interval is rescanned on a 32 times finer
    grid, recursively, down to ``1e-13``.  Crossings are polished with ``brentq`` (``xtol =
    1e-15``).
    """

    def Hf(tt):
        return direction * (float(piece(tt)[0]) - bound)

    def dHf(tt):
        return direction * float(piece(tt)[1])

    def scan(c, n):
        tau = np.linspace(0.0, c, n)
        x, v = piece(tau)
        H = direction * (x - bound)
        H[0] = min(H[0], 0.0)  # on the boundary at most (rounding of the closed form at tau = 0)
        dH = direction * v
        cross = np.nonzero(H[1:] > 0.0)[0]
        graze = np.nonzero((H[:-1] <= 0.0) & (H[1:] <= 0.0) & (dH[:-1] > 0.0) & (dH[1:] < 0.0))[0]
        for i in sorted(set(cross[:1].tolist()) | set(graze.tolist())):
            a, b = tau[i], tau[i + 1]
            if H[i + 1] <= 0.0:  # grazing candidate: H has a maximum inside (a, b)
                b = brentq(dHf, a, b, xtol=1e-15, maxiter=200)
                if Hf(b) <= 0.0:
                    continue
            if H[i] < 0.0:
                return brentq(Hf, a, b, xtol=1e-15, maxiter=200)
            if i == 0:  # starts on the boundary and is outside again before tau[1]: refine
                return 0.0 if b < 1e-13 else scan(b, 33)
            return float(a)  # a grid point exactly on the boundary
        return None

    return scan(float(L), max(2, int(math.ceil(L / h)) + 1))


def rectangular_closed_form(
    zeta: float,
    nu: float,
    B: float,
    B0: float,
    eta: float,
    theta: float = 0.0,
    contact_ratio: float = 1.5,
    y0: Sequence[float] = (0.0, 0.0),
    t0: float = 0.0,
    ts: Sequence[float] | None = None,
    law: Any = "rectangular",
    grid_step: float = 0.02,
    return_events: bool = False,
):
    """Exact piecewise closed-form solution of the Sato model, rectangular or constant stiffness.

    Between two consecutive *switches* (stiffness jumps at ``n T`` and ``n T + t_II``, and contact
    switches ``x = 0``, ``x = -eta``) the equation is ``x'' + 2 zeta x' + k_r x = B cos(nu t +
    theta) + C_r`` with constant coefficients: ``k_r = k`` and ``C_r = B0`` in drive contact, ``k_r
    = 0`` and ``C_r = B0`` in separation, ``k_r = k`` and ``C_r = B0 - k eta`` in back contact.  Its
    solution is :class:`LinearPiece` (homogeneous + particular, all damping cases, including ``k =
    0``). Contact switches are found by :func:`_first_exit` (grid of step ``grid_step`` + grazing
    check + brentq at ``xtol = 1e-15``); at a switch the position is set onto the boundary and a new
    closed-form piece starts.  No ODE solver is used.  ``law`` is ``"rectangular"`` or a number
    (constant ``k``).

    Returns ``ys`` at ``ts`` (default ``t0 + n T``, ``n = 0..20``), or ``(ys, events)`` with
    ``return_events=True`` (see :func:`sato_reference`).
    """
    if isinstance(law, str) and law != "rectangular":
        raise ValueError("the closed form exists for the rectangular and constant laws only")
    T = period(nu)
    if ts is None:
        ts = t0 + T * np.arange(21)
    ts = np.asarray(ts, dtype=float)
    if np.any(np.diff(ts) < 0) or ts[0] < t0:
        raise ValueError("ts must be non-decreasing and >= t0")
    tend = float(ts[-1])
    offs = breakpoints(law, nu, contact_ratio)
    n0, n1 = math.floor(t0 / T), math.ceil(tend / T)
    grid = _merge_breaks(
        float(t0), tend, (np.arange(n0, n1 + 1)[:, None] * T + offs[None, :]).ravel()
    )

    x, v = float(y0[0]), float(y0[1])
    region = choose_region(x, v, B * math.cos(nu * t0 + theta) + B0 - 2 * zeta * v, eta)
    ys = np.full((len(ts), 2), np.nan)
    ev_t, ev_from, ev_to = [], [], []
    back = np.isfinite(eta)
    if eta == 0.0:
        exits = {1: [(0.0, -1, -1)], -1: [(0.0, +1, 1)], 0: []}
    else:
        exits = {
            1: [(0.0, -1, 0)],
            0: [(0.0, +1, 1)] + ([(-eta, -1, -1)] if back else []),
            -1: [(-eta, +1, 0)],
        }
    i_out = 0
    zero_count = 0
    for ta, tb in zip(grid[:-1], grid[1:]):
        k = float(stiffness(law, 0.5 * (ta + tb), nu, contact_ratio))
        t = float(ta)
        while True:
            kr = 0.0 if region == 0 else k
            C = B0 - k * eta if region == -1 else B0
            piece = LinearPiece(t, x, v, zeta, kr, nu, B, theta, C)
            L = tb - t
            best = None
            if L > 0.0:
                for bound, direction, target in exits[region]:
                    te = _first_exit(piece, L, bound, direction, grid_step)
                    if te is not None and (best is None or te < best[0]):
                        best = (te, bound, target)
            t_next = t + best[0] if best is not None else float(tb)
            # outputs in [t, t_next]
            j = i_out
            while j < len(ts) and ts[j] <= t_next:
                j += 1
            if j > i_out:
                xs, vs = piece(ts[i_out:j] - t)
                ys[i_out:j, 0], ys[i_out:j, 1] = xs, vs
            if best is None:
                i_out = j
                x, v = (float(q) for q in piece(L))
                t = float(tb)
                break
            # switch: outputs exactly at t_next get the projected state from the next piece
            i_out = int(np.searchsorted(ts, t_next, "left"))
            te, bound, target = best
            zero_count = zero_count + 1 if te <= 1e-14 * (1.0 + abs(t)) else 0
            if zero_count > 8:
                raise RuntimeError(f"{zero_count} zero-length sojourns in a row at t={t}")
            v = float(piece(te)[1])
            x = bound
            ev_t.append(t_next)
            ev_from.append(region)
            ev_to.append(target)
            region = target
            t = t_next
            if t >= tb:
                break
    # outputs at tend exactly (left from a switch landing on tend)
    if np.isnan(ys[-1]).any() or i_out < len(ts):
        ys[i_out:] = (x, v)
    if return_events:
        return ys, Events(np.array(ev_t), ev_from, ev_to)
    return ys
