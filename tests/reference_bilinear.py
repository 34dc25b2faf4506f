"""Closed-form reference for the bilinear (piecewise-linear) oscillator with one clearance.

Like ``tests/reference.py`` it imports neither ``gearjax`` nor ``jax``: it is the oracle the user
model of ``tests/test_user_model.py`` is tested against.  The oscillator (Shaw & Holmes, J. Sound
Vib. 90(1), 1983) reads::

    x'' + 2 zeta x' + x + alpha (x - g) H(x - g) = F cos(nu t)

with a stop of relative stiffness ``alpha`` engaging beyond the gap ``g``.  On each side it is a
linear oscillator with constant coefficients (free: stiffness 1, load 0; engaged: stiffness
``1 + alpha``, load ``alpha g``), so between switches its solution is a closed form, the
``LinearPiece`` of ``tests/reference.py`` (homogeneous exponentials + the harmonic particular
solution).  Switching times (``x = g``) are bracketed on a grid of step ``grid_step`` with a check
for grazing excursions between grid points and polished by ``brentq`` at ``xtol = 1e-15``
(``reference._first_exit``); at a switch ``x`` is set onto ``g`` and the velocity carried over
(the vector field is continuous there: no jump).  No ODE solver is involved.

Plus the closed forms of the response that never reaches the gap: the linear steady state
:func:`linear_steady_state` and its grazing gap :func:`grazing_gap`.
"""

from __future__ import annotations

import math

import numpy as np
from reference import LinearPiece, _first_exit

__all__ = ["bilinear_flow", "period_map", "period_map_jacobian", "linear_steady_state",
           "grazing_gap", "initial_side"]


def initial_side(x, v, t, zeta, gap, F, nu):
    """+1 (engaged, ``x >= g``) or -1 (free): on the stop the velocity decides, at rest on it the
    acceleration (the same on both sides there); free on a tie (zero acceleration)."""
    band = 1e-9 * (1.0 + max(abs(x), abs(v)))
    if abs(x - gap) > band:
        return 1 if x > gap else -1
    if abs(v) > band:
        return 1 if v > 0 else -1
    a = F * math.cos(nu * t) - 2 * zeta * v - x
    return 1 if a > 0 else -1


def bilinear_flow(zeta, alpha, gap, F, nu, y0, ts, t0=0.0, grid_step=0.02,
                  return_switches=False):
    """States at the times ``ts`` (non-decreasing, ``>= t0``) from ``y0 = (x, v)`` at ``t0``.

    Returns ``ys`` ``(len(ts), 2)``, or ``(ys, switch_times)`` with ``return_switches=True``.
    """
    ts = np.asarray(ts, dtype=float)
    if np.any(np.diff(ts) < 0) or ts[0] < t0:
        raise ValueError("ts must be non-decreasing and >= t0")
    x, v = float(y0[0]), float(y0[1])
    t = float(t0)
    side = initial_side(x, v, t, zeta, gap, F, nu)
    ys = np.full((len(ts), 2), np.nan)
    switches = []
    i_out = 0
    tend = float(ts[-1])
    while True:
        k, C = (1.0 + alpha, alpha * gap) if side > 0 else (1.0, 0.0)
        piece = LinearPiece(t, x, v, zeta, k, nu, F, 0.0, C)
        L = tend - t
        te = _first_exit(piece, L, gap, -side, grid_step) if L > 0 else None
        t_next = t + te if te is not None else tend
        j = i_out
        while j < len(ts) and ts[j] <= t_next:
            j += 1
        if j > i_out:
            xs, vs = piece(ts[i_out:j] - t)
            ys[i_out:j, 0], ys[i_out:j, 1] = xs, vs
        i_out = j
        if te is None:
            break
        v = float(piece(te)[1])
        x = gap
        t = t_next
        side = -side
        switches.append(t)
        if len(switches) > 2 and switches[-1] - switches[-3] < 1e-13:
            raise RuntimeError(f"chattering at t = {t}")
    if return_switches:
        return ys, np.asarray(switches)
    return ys


def period_map(zeta, alpha, gap, F, nu, y, periods=1):
    """The stroboscopic map ``y(0) -> y(periods T)``, ``T = 2 pi / nu``."""
    T = 2 * math.pi / nu
    return bilinear_flow(zeta, alpha, gap, F, nu, y, [0.0, periods * T])[-1]


def period_map_jacobian(zeta, alpha, gap, F, nu, y, periods=1, step=1e-6):
    """Central finite differences of :func:`period_map` (the monodromy matrix at a fixed point)."""
    y = np.asarray(y, dtype=float)
    J = np.empty((2, 2))
    for i in range(2):
        e = np.zeros(2)
        e[i] = step
        J[:, i] = (period_map(zeta, alpha, gap, F, nu, y + e, periods)
                   - period_map(zeta, alpha, gap, F, nu, y - e, periods)) / (2 * step)
    return J


def linear_steady_state(zeta, F, nu, t):
    """The periodic response ``x = Re(A e^{i nu t})``, ``A = F / (1 - nu^2 + 2 i zeta nu)``, of the
    free side (a response that never reaches the gap); returns ``(x, v)`` at ``t``."""
    A = F / (1 - nu**2 + 2j * zeta * nu)
    z = A * np.exp(1j * nu * np.asarray(t, dtype=float))
    return np.stack([z.real, (1j * nu * z).real], axis=-1)


def grazing_gap(zeta, F, nu):
    """The gap at which the linear steady state just touches the stop: its amplitude |A| (its
    mean is 0)."""
    return abs(F / (1 - nu**2 + 2j * zeta * nu))
