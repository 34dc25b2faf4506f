"""Independent numpy/scipy reference for the Müller spring-palisade model of gearjax.

Imports neither ``jax`` nor ``gearjax``: it is written from the reading in ``docs/models.md``
(section "The Müller spring-palisade model"), not from ``gearjax/_models/muller.py``, and keeps
its own bookkeeping: a dictionary of the teeth in mesh (tooth number -> contact state) instead of
the package's (new, old) slots, path positions from each tooth's own entry time, and ties between
pairs resolved after every event by re-reading every pair's state from the position and the
relative velocity (the package instead couples tied pairs in its mode).

The model, in dimensionless time ``t``, state ``y = (x, v)``, mesh period ``T = 2 pi / nu``::

    x'' + 2 zeta x' + sum_j F_j = B0 + B cos(nu t + theta)

    F_j = c_j (x - e_j)          drive flank in contact (x >= e_j)
        = c_j (x + eta + eb_j)   back flank in contact (x <= -eta - eb_j)
        = 0                      otherwise

Tooth ``n`` (pitch error ``y_p[n mod z]``) enters mesh at ``t = n T`` and leaves at
``(n + eps) T``; its path coordinate is ``xi = (t - n T) / (eps T)`` in ``[0, 1)``; its
deviations are ``e = -y_p + a r(xi) + b xi`` (drive) and ``eb = +y_p + a r(xi) + b xi`` (back)
with the tip relief ``r(xi) = (xi_e - xi)^2`` on ``xi < xi_e = (eps - 1)/eps``, ``0`` on
``[xi_e, xi_x)``, ``(xi - xi_x)^2`` on ``xi >= xi_x = 1/eps``; the pair stiffness ``c_j`` is
``c_double`` in the two double-contact zones and ``c_single`` in the single-contact zone.

Where each convention comes from (so that a change of the package's code cannot leak in here):

* ``/work/shared/MODELS.md`` section 3: one one-sided spring per pair in mesh for ``eps T``, the
  force law ``c max(0, x - e) - c max(0, -x - eta - e^b)``, the pair stiffness giving 1 in double
  and 0.6 in single contact, the Sato fixed point at ``a = b = 0``;
* the paper's Eq. (3.2): the brackets ``y + y_p - ...``, so ``e = -y_p + ...`` (a positive error
  touches earlier on the drive flank), and the entry parabola ``a [(eps - 1) t_z - v C1]^2``,
  zero at the end of the double-contact zone, which in ``xi`` units is ``a (xi_e - xi)^2``;
* ``docs/models.md`` section 2.1-2.2 (the project's reading of the garbled (3.2)): the units of
  ``xi`` (the path of contact, ``eps t_z``), the exit parabola mirrored about ``xi_x``, tooth ``n
  mod z`` entering at ``nT``, and the back flank: the opposite pitch shift (a rigid shift of the
  pair's dead zone) and the same profile terms (neither MODELS.md nor the paper says).

Integration: scipy ``solve_ivp`` (DOP853, rtol = atol = 1e-13 by default) restarted at every
output time, at every tooth entry (``n T``), at every end of double contact (``n T + (eps-1)T``),
and at every contact switch, located by terminal events (one per pair and reachable neighbour
state, with the crossing direction), with a check for crossings the step-end sign test misses
(grazing, see :func:`muller_reference`). ``eta = inf`` (no back flank) is allowed.

Accuracy: on a chaotic set the tolerance limits the result: on the Fig. 8 set with ``eps = 1.6``
and five pitch errors drawn in ``+-2``, over 25 periods, rtol = atol = 1e-12 and 1e-13 differ by
1e-7, 1e-13 and 1e-14 by 1e-9 (measured), hence the default 1e-13 (1.3 times the cost of 1e-12;
the package's Tsit5 at 1e-11 is within 5e-9 of it there, against 1e-7 of the 1e-12 reference).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

__all__ = ["MullerParams", "deviation", "mesh_force", "muller_reference"]

DRIVE, FREE, BACK = "drive", "free", "back"
_FIRST_STEP = 1e-8  # first step of a solve that restarts at a switch (see muller_reference)


class MullerParams:
    """Plain container of the model's parameters (floats and a numpy array of pitch errors)."""

    def __init__(self, zeta, nu, B, B0, eta, contact_ratio=1.5, a=0.0, b=0.0, pitch_errors=(0.0,),
                 pair_stiffness=(0.5, 0.6), theta=0.0):
        self.zeta, self.nu, self.B, self.B0 = float(zeta), float(nu), float(B), float(B0)
        self.eta, self.eps, self.a, self.b = float(eta), float(contact_ratio), float(a), float(b)
        self.yp = np.asarray(pitch_errors, dtype=float).reshape(-1)
        self.c_double, self.c_single = (float(c) for c in pair_stiffness)
        self.theta = float(theta)
        self.T = 2 * math.pi / self.nu

    def zone(self, xi):
        """0: entry double-contact zone, 1: single-contact zone, 2: exit double-contact zone."""
        if xi < (self.eps - 1) / self.eps:
            return 0
        return 1 if xi < 1 / self.eps else 2

    def xi(self, tooth, t):
        """Path coordinate of ``tooth`` at time ``t``."""
        return (t - tooth * self.T) / (self.eps * self.T)


def deviation(p: MullerParams, tooth: int, t: float, zone: int | None = None):
    """Drive and back deviations of tooth ``tooth`` at time ``t`` and their time derivative."""
    xi = p.xi(tooth, t)
    if zone is None:
        zone = p.zone(xi)
    xi_e, xi_x = (p.eps - 1) / p.eps, 1 / p.eps
    if zone == 0:
        relief, relief_dxi = (xi_e - xi) ** 2, -2 * (xi_e - xi)
    elif zone == 1:
        relief, relief_dxi = 0.0, 0.0
    else:
        relief, relief_dxi = (xi - xi_x) ** 2, 2 * (xi - xi_x)
    profile = p.a * relief + p.b * xi
    rate = (p.a * relief_dxi + p.b) / (p.eps * p.T)
    y = p.yp[tooth % len(p.yp)]
    return profile - y, profile + y, rate


def _stiffness(p: MullerParams, zone: int) -> float:
    return p.c_single if zone == 1 else p.c_double


def teeth_in_mesh(p: MullerParams, t: float):
    """Teeth ``n`` with ``n T <= t < (n + eps) T``."""
    n_hi = math.floor(t / p.T)
    return [n for n in range(n_hi - 2, n_hi + 1) if n * p.T <= t < (n + p.eps) * p.T]


def mesh_force(p: MullerParams, t: float, x: float) -> float:
    """The mesh force (dynamic load) by value at time ``t`` and position ``x``."""
    total = 0.0
    for n in teeth_in_mesh(p, t):
        e, eb, _ = deviation(p, n, t)
        c = _stiffness(p, p.zone(p.xi(n, t)))
        total += c * (max(0.0, x - e) - max(0.0, -x - p.eta - eb))
    return total


def _decide(p, tooth, t, x, v, zone, band):
    """Contact state of a tooth from the position; on a boundary, from the relative velocity."""
    e, eb, rate = deviation(p, tooth, t, zone)
    gap_drive = x - e
    gap_back = -x - p.eta - eb
    if abs(gap_drive) <= band:
        return FREE if v - rate < 0 else DRIVE
    if abs(gap_back) <= band:
        return FREE if -v - rate < 0 else BACK
    if gap_drive > 0:
        return DRIVE
    return BACK if gap_back > 0 else FREE


def _band(p: MullerParams) -> float:
    """Width of the boundary band of :func:`_decide` (rounding of a located switch)."""
    return 1e-9 * (1.0 + (abs(p.eta) if math.isfinite(p.eta) else 0.0))


def _bisect_first(f, a: float, b: float) -> float:
    """First root of ``f`` on ``[a, b]`` with ``f(b) > 0``, ``f(a) <= 0`` (``f`` continuous).

    ``f(a) < 0``: ``brentq``.  ``f(a) == 0`` (rounding right after a switch): the interval is
    sampled, geometrically refined towards ``a``, for a point with ``f < 0``; the sign change after
    it is polished by ``brentq``; with none, ``a`` is returned.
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
    j = neg[0] + np.nonzero(fs[neg[0]:] > 0.0)[0][0]
    return brentq(f, s[j - 1], s[j], xtol=1e-15, rtol=4 * np.finfo(float).eps)


def muller_reference(p: MullerParams, y0, ts, t0=0.0, rtol=1e-13, atol=1e-13, max_restarts=None,
                     grazing=True, return_events=False):
    """States of the Müller model at the times ``ts`` (increasing, ``>= t0``), from ``y0``.

    Returns an array ``(len(ts), 2)`` and, as a second value, the number of located switches;
    with ``return_events=True`` a third value, a dict: ``"switches"``, the list of switches ``(t,
    tooth, old state, new state)`` (pairs that switch together, a tie, are one entry: the pair
    that triggered), and ``"grazing_recovered"``, the number of switches found by the check below.

    Grazing: ``solve_ivp`` compares the sign of an event function only at accepted steps, so a gap
    that crosses its boundary and comes back within one step is invisible to it (a flank touched
    for a moment, or a contact lost for a moment). With ``grazing=True`` each watched gap's time
    derivative (``v - de/dt`` for the drive gap ``x - e``, ``-v - de/dt`` for the back gap ``-x -
    eta - e^b``) is also a non-terminal event, in the direction of a maximum of ``direction *
    gap``; at each such extremum (located by scipy on the step's dense output) a positive
    ``direction * gap`` without a reported crossing means the boundary was crossed unseen: the
    first crossing is located by ``brentq`` on the dense output between the last accepted step
    before the extremum and the extremum (``xtol = 1e-15``) and taken as the switch. What remains
    invisible is a gap with two extrema between two accepted steps and, like any sign-based check,
    a maximum that lies within rounding of the boundary. The same check is ``tests/reference.py``'s
    for the Sato model, written again here so that the two references share no code.
    """
    ts = np.asarray(ts, dtype=float)
    T, t_double = p.T, (p.eps - 1) * p.T
    band = _band(p)
    back_flank = math.isfinite(p.eta)
    t_end = float(ts[-1])
    m0, m1 = math.floor(t0 / T) - 1, math.ceil(t_end / T) + 1
    breaks = [m * T + o for m in range(m0, m1 + 1) for o in (0.0, t_double)]
    stops = sorted({float(t) for t in ts} | {b for b in breaks if t0 < b < t_end})
    # Merge stops closer than rounding (a breakpoint computed two ways).
    merged = []
    for s in stops:
        if s < t0 - 1e-12:
            continue
        if merged and abs(s - merged[-1]) <= 1e-12 * max(1.0, abs(s)):
            continue
        merged.append(s)
    t, y = float(t0), np.asarray(y0, dtype=float).copy()
    states: dict[int, str] = {}
    out, n_switches, restarts, n_grazing = {}, 0, 0, 0
    switched = False
    switches = []
    max_restarts = max_restarts or 200 * len(merged) + 1000
    for stop in merged:
        if stop <= t:
            if abs(stop - t) <= 1e-12 * max(1.0, abs(t)):
                out[stop] = y.copy()
            continue
        mid = 0.5 * (t + stop)
        mesh = teeth_in_mesh(p, mid)
        zones = {n: p.zone(p.xi(n, mid)) for n in mesh}
        states = {n: states[n] if n in states else
                  _decide(p, n, t, y[0], y[1], zones[n], band) for n in mesh}

        while t < stop:
            restarts += 1
            if restarts > max_restarts:
                raise RuntimeError("muller_reference: too many restarts")
            snap = dict(states)

            def rhs(tt, yy, snap=snap):
                x, v = yy
                force = 0.0
                for n, st in snap.items():
                    if st == FREE:
                        continue
                    e, eb, _ = deviation(p, n, tt, zones[n])
                    c = _stiffness(p, zones[n])
                    force += c * (x - e) if st == DRIVE else c * (x + p.eta + eb)
                acc = p.B0 + p.B * math.cos(p.nu * tt + p.theta) - 2 * p.zeta * v - force
                return [v, acc]

            # (gap, direction, tooth, target, gap rate): gap crossing zero in direction switches
            cands = []
            for n, st in snap.items():
                def gap_drive(tt, yy, n=n):
                    return yy[0] - deviation(p, n, tt, zones[n])[0]

                def gap_back(tt, yy, n=n):
                    return -yy[0] - p.eta - deviation(p, n, tt, zones[n])[1]

                def rate_drive(tt, yy, n=n):
                    return yy[1] - deviation(p, n, tt, zones[n])[2]

                def rate_back(tt, yy, n=n):
                    return -yy[1] - deviation(p, n, tt, zones[n])[2]

                if st == DRIVE:
                    cands.append((gap_drive, -1, n, FREE, rate_drive))
                elif st == BACK:
                    cands.append((gap_back, -1, n, FREE, rate_back))
                else:
                    cands.append((gap_drive, +1, n, DRIVE, rate_drive))
                    if back_flank:
                        cands.append((gap_back, +1, n, BACK, rate_back))
            events = []
            for gap, direction, *_ in cands:
                fn = (lambda g: (lambda tt, yy: g(tt, yy)))(gap)
                fn.terminal, fn.direction = True, direction
                events.append(fn)
            if grazing:
                for _gap, direction, _n, _target, rate in cands:
                    fn = (lambda r: (lambda tt, yy: r(tt, yy)))(rate)
                    fn.terminal, fn.direction = False, -direction  # max of direction * gap
                    events.append(fn)
            # Right after a switch the switched gap is a rounding error off zero: a first step
            # that passed over a short excursion would end on the far side, and scipy's brentq,
            # started from that near-zero value, could return the restart time itself (measured on
            # the grazing test: a zero-length sojourn, then the same crossing again, forever). A
            # short first step (DOP853 grows steps at most tenfold a step) moves the gap clear of
            # rounding first: |gap'| * 1e-8 >> 1e-16 |x| for |gap'| >> 1e-8 |x|.
            first = min(_FIRST_STEP, stop - t) if switched else None
            sol = solve_ivp(rhs, (t, stop), y, method="DOP853", rtol=rtol, atol=atol,
                            events=events or None, dense_output=grazing and bool(cands),
                            first_step=first)
            switched = False
            if sol.status < 0:
                raise RuntimeError(f"muller_reference: solve_ivp failed: {sol.message}")
            hit = None  # (time, state, candidate index)
            if sol.status == 1:
                for i in range(len(cands)):
                    if len(sol.t_events[i]) and (hit is None or sol.t_events[i][0] < hit[0]):
                        hit = (float(sol.t_events[i][0]), np.asarray(sol.y_events[i][0]), i)
            if grazing and cands:
                # Crossings scipy did not report: a watched quantity direction * gap that is
                # positive at an extremum inside a step, or at an accepted step point (possible
                # when a restart state lies a rounding error past its boundary, so that scipy's
                # sign test is already "crossed" at the start).
                steps = np.asarray(sol.t, dtype=float)
                for i, (gap, direction, *_) in enumerate(cands):
                    probes = [(float(tm), np.asarray(ym)) for tm, ym in
                              zip(sol.t_events[len(cands) + i], sol.y_events[len(cands) + i])]
                    probes += [(float(tk), sol.y[:, k]) for k, tk in enumerate(steps) if k > 0]
                    for tm, ym in sorted(probes, key=lambda q: q[0]):
                        if tm <= t or (hit is not None and tm >= hit[0]):
                            continue
                        if direction * gap(tm, ym) <= 0.0:
                            continue
                        before = steps[steps < tm]
                        ta = float(before[-1]) if len(before) else t

                        def f(s, gap=gap, direction=direction):
                            return direction * gap(s, sol.sol(s))

                        if f(ta) > 0.0:
                            ta = t
                        te = _bisect_first(f, ta, tm)
                        if hit is None or te < hit[0]:
                            hit = (te, np.asarray(sol.sol(te), dtype=float), i)
                            n_grazing += 1
                        break
            if hit is not None:
                t, y = hit[0], hit[1].copy()
                switched = True
                _gap, _direction, n_hit, target, _rate = cands[hit[2]]
                switches.append((t, n_hit, states[n_hit], target))
                states[n_hit] = target
                n_switches += 1
                # Pairs on a boundary at the same instant (equal deviations): re-read them.
                for n in states:
                    if n != n_hit:
                        states[n] = _decide(p, n, t, y[0], y[1], zones[n], band)
            else:
                t, y = stop, sol.y[:, -1].copy()
        out[stop] = y.copy()
    result = np.array([out[min(out, key=lambda s, q=q: abs(s - q))] for q in ts])
    if return_events:
        return result, n_switches, {"switches": switches, "grazing_recovered": n_grazing}
    return result, n_switches
