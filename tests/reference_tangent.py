"""Tangent quantities from the independent references: monodromy matrices and Lyapunov exponents.

Imports neither ``gearjax`` nor ``jax``: everything here is built on the scipy flows of
:mod:`reference` (Sato, :func:`reference.sato_reference`) and :mod:`reference_muller` (Müller,
:func:`reference_muller.muller_reference`), which never see the package.

* :func:`fd_jacobian` -- the Jacobian of a map ``R^n -> R^n`` by central finite differences,
  optionally with an error estimate from a second step size.
* :func:`sato_monodromy`, :func:`muller_monodromy` -- the ``p``-period monodromy matrix
  ``D phi_{t0 -> t0 + pT}(y0)`` of the reference flow, by :func:`fd_jacobian` of the reference
  period map.  The exact models' vector fields are continuous across the contact switches and the
  rectangular stiffness jumps at fixed times, so the period map is smooth wherever the orbit
  crosses the switching surfaces transversally; the central difference then errs by ``O(h^2)``
  (truncation) plus ``O(tol / h)`` (the integrator's error, which is not smooth in ``y0`` because
  the accepted step sequence changes).  At ``rtol = atol = 1e-12`` the default ``h = 1e-5``
  balances the two at ~1e-7 relative to ``|M|``; the returned ``fd_error`` (``|M_h - M_{2h}|``,
  max norm) measures it for every call.
* :func:`refine_orbit` -- Newton's method on ``phi^p(y) - y`` with the finite-difference
  Jacobian, so that an orbit state found by the package becomes the *reference's* orbit.
* :func:`qr_lyapunov` -- the classic Benettin/QR estimate of the Lyapunov exponents along a
  reference trajectory: period by period, the FD Jacobian ``J_k`` of the one-period map at the
  current state is applied to an orthonormal frame ``Q_k`` (``Q_0 = I``), ``J_k Q_k = Q_{k+1}
  R_k``, and ``lambda_i = sum_k ln|R_k,ii| / (N T)``.  Cost: 5 reference solves of one period
  each per period (the base step and four offset ones), ~5 ms per solve for the Sato model on one
  core (Fig. 1 set, rtol = 1e-12), i.e. about 25 ms per period: 300 periods take ~8 s.

Parameters are plain dictionaries in the package's spelling (``zeta, nu, B, B0, eta, theta,
contact_ratio, stiffness`` for Sato; plus ``a, b, pitch_errors, pair_stiffness`` for Müller), so
a test can build a model and the reference from the same literal dictionary.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from reference import period, sato_reference
from reference_muller import MullerParams, muller_reference

__all__ = [
    "Monodromy",
    "LyapunovEstimate",
    "fd_jacobian",
    "sato_period_map",
    "muller_period_map",
    "sato_monodromy",
    "muller_monodromy",
    "refine_orbit",
    "qr_lyapunov",
    "sato_lyapunov",
    "muller_lyapunov",
]

_SATO_KEYS = {"zeta", "nu", "B", "B0", "eta", "theta", "contact_ratio", "stiffness", "smoothing"}
_MULLER_KEYS = {"zeta", "nu", "B", "B0", "eta", "theta", "contact_ratio", "a", "b",
                "pitch_errors", "pair_stiffness", "smoothing"}


def _check_keys(params: Mapping, allowed: set, name: str) -> None:
    unknown = set(params) - allowed
    if unknown:
        raise ValueError(f"{name}: unknown parameter(s) {sorted(unknown)}; allowed: "
                         f"{sorted(allowed)}")
    if params.get("smoothing") is not None:
        raise ValueError(f"{name}: smoothing = {params['smoothing']!r}; the reference is the "
                         "exact (unsmoothed) model, allowed: None")


# --------------------------------------------------------------------------------------------------
# Period maps


def sato_period_map(params: Mapping, rtol: float = 1e-12, atol: float = 1e-12
                    ) -> Callable[[np.ndarray, float, float], np.ndarray]:
    """``phi(y, ta, tb)``: the Sato reference flow from ``y`` at ``ta`` to ``tb``.

    ``params`` in the package's spelling (``stiffness`` is the law: ``"trapezoidal"``,
    ``"rectangular"``, ``"sinusoidal"`` or a number).
    """
    _check_keys(params, _SATO_KEYS, "sato_period_map")
    kw = dict(zeta=float(params["zeta"]), nu=float(params["nu"]), B=float(params["B"]),
              B0=float(params["B0"]), eta=float(params["eta"]),
              theta=float(params.get("theta", 0.0)),
              law=params.get("stiffness", "trapezoidal"),
              contact_ratio=float(params.get("contact_ratio", 1.5)))

    def phi(y, ta, tb):
        ys = sato_reference(**kw, y0=np.asarray(y, float), t0=float(ta), ts=[float(ta), float(tb)],
                            rtol=rtol, atol=atol)
        return np.asarray(ys[-1], dtype=float)

    return phi


def _muller_params(params: Mapping) -> MullerParams:
    _check_keys(params, _MULLER_KEYS, "muller_period_map")
    return MullerParams(
        float(params["zeta"]), float(params["nu"]), float(params["B"]), float(params["B0"]),
        float(params["eta"]), float(params.get("contact_ratio", 1.5)),
        float(params.get("a", 0.0)), float(params.get("b", 0.0)),
        tuple(np.atleast_1d(params.get("pitch_errors", (0.0,)))),
        tuple(params.get("pair_stiffness", (0.5, 0.6))), float(params.get("theta", 0.0)))


def muller_period_map(params: Mapping, rtol: float = 1e-12, atol: float = 1e-12
                      ) -> Callable[[np.ndarray, float, float], np.ndarray]:
    """``phi(y, ta, tb)``: the Müller reference flow from ``y`` at ``ta`` to ``tb``."""
    p = _muller_params(params)

    def phi(y, ta, tb):
        ys, _ = muller_reference(p, np.asarray(y, float), [float(tb)], t0=float(ta), rtol=rtol,
                                 atol=atol)
        return np.asarray(ys[-1], dtype=float)

    return phi


# --------------------------------------------------------------------------------------------------
# Finite-difference Jacobians and monodromy matrices


def fd_jacobian(f: Callable[[np.ndarray], np.ndarray], y: np.ndarray, h: float,
                check: bool = True) -> tuple[np.ndarray, float]:
    """Central-difference Jacobian of ``f`` at ``y`` with step ``h`` (per coordinate).

    Returns ``(J, err)``: ``err`` is the max-norm difference between the estimates with steps
    ``h`` and ``2 h`` when ``check`` (truncation ``O(h^2)`` grows 4 times, the ``O(tol / h)``
    integration noise halves: either dominates ``err``), else NaN.
    """
    y = np.asarray(y, dtype=float)
    n = len(y)

    def jac(step):
        cols = []
        for i in range(n):
            e = np.zeros(n)
            e[i] = step
            cols.append((f(y + e) - f(y - e)) / (2.0 * step))
        return np.stack(cols, axis=1)

    J = jac(h)
    err = float(np.max(np.abs(J - jac(2.0 * h)))) if check else math.nan
    return J, err


@dataclass
class Monodromy:
    """A reference monodromy matrix: ``M`` (``n x n``), the end state ``y_end = phi^p(y0)``, the
    finite-difference error estimate ``fd_error`` (max norm, see :func:`fd_jacobian`), the
    multipliers (eigenvalues of ``M``, largest modulus first) and the time span ``pT``."""

    M: np.ndarray
    y_end: np.ndarray
    fd_error: float
    multipliers: np.ndarray
    span: float


def _monodromy(phi, y0, t0, span, h, check):
    y0 = np.asarray(y0, dtype=float)
    t0 = float(t0)
    M, err = fd_jacobian(lambda y: phi(y, t0, t0 + span), y0, h, check)
    mu = np.linalg.eigvals(M)
    mu = mu[np.argsort(-np.abs(mu), kind="stable")]
    return Monodromy(M, phi(y0, t0, t0 + span), err, mu, span)


def sato_monodromy(params: Mapping, y0, t0: float = 0.0, p: int = 1, h: float = 1e-5,
                   rtol: float = 1e-12, atol: float = 1e-12, check: bool = True) -> Monodromy:
    """Monodromy ``D phi_{t0 -> t0 + pT}(y0)`` of the Sato reference by central differences."""
    phi = sato_period_map(params, rtol, atol)
    return _monodromy(phi, y0, t0, p * period(params["nu"]), h, check)


def muller_monodromy(params: Mapping, y0, t0: float = 0.0, p: int = 1, h: float = 1e-5,
                     rtol: float = 1e-12, atol: float = 1e-12, check: bool = True) -> Monodromy:
    """Monodromy ``D phi_{t0 -> t0 + pT}(y0)`` of the Müller reference by central differences.

    ``p`` counts mesh periods (with pitch errors the excitation period is ``len(pitch_errors)``
    mesh periods)."""
    phi = muller_period_map(params, rtol, atol)
    return _monodromy(phi, y0, t0, p * period(params["nu"]), h, check)


def refine_orbit(phi: Callable, y0, t0: float, span: float, h: float = 1e-5,
                 n_newton: int = 6, tol: float = 1e-11) -> tuple[np.ndarray, float]:
    """Newton's method on ``F(y) = phi(y, t0, t0 + span) - y`` with the FD Jacobian ``M - I``.

    Returns ``(y, residual)`` with ``residual = max|F(y)|`` at the returned state (at most
    ``n_newton`` steps; it stops once the residual is below ``tol``).
    """
    y = np.asarray(y0, dtype=float).copy()
    t0 = float(t0)

    def F(q):
        return phi(q, t0, t0 + span) - q

    r = F(y)
    for _ in range(n_newton):
        if np.max(np.abs(r)) < tol:
            break
        J, _ = fd_jacobian(F, y, h, check=False)
        y = y - np.linalg.solve(J, r)
        r = F(y)
    return y, float(np.max(np.abs(r)))


# --------------------------------------------------------------------------------------------------
# Lyapunov exponents by QR


@dataclass
class LyapunovEstimate:
    """Benettin/QR exponents from a reference: ``exponents`` (descending, per unit time),
    ``logs`` (``(N, n)``: ``ln|R_k,ii|`` per period, in frame order), ``spread`` (standard error
    over ``n_blocks`` blocks, as the package defines it), ``y_end`` (the final state) and
    ``max_fd_error`` (largest FD error estimate met; NaN unless ``check``)."""

    exponents: np.ndarray
    logs: np.ndarray
    spread: np.ndarray
    y_end: np.ndarray
    max_fd_error: float


def qr_lyapunov(phi: Callable, y0, t0: float, tau: float, n_periods: int, h: float = 1e-6,
                n_blocks: int = 10, check: bool = False) -> LyapunovEstimate:
    """Benettin/QR Lyapunov exponents of the flow ``phi(y, ta, tb)`` from ``y0`` at ``t0``.

    Interval ``k`` runs over ``[t0 + k tau, t0 + (k + 1) tau]``; its Jacobian ``J_k`` is the
    central FD Jacobian of the one-interval map at the current state (step ``h``), the frame is
    ``J_k Q_k = Q_{k+1} R_k`` (numpy QR, ``Q_0 = I``) and the state advances by the unperturbed
    map.  ``spread`` is the standard error of the ``n_blocks`` block means (``ddof = 1``).
    """
    if not (isinstance(n_periods, int) and n_periods >= 1):
        raise ValueError(f"n_periods = {n_periods!r} is out of range; allowed: integer >= 1")
    y = np.asarray(y0, dtype=float).copy()
    n = len(y)
    Q = np.eye(n)
    logs = np.empty((n_periods, n))
    worst = math.nan
    for k in range(n_periods):
        ta = float(t0) + k * tau
        tb = float(t0) + (k + 1) * tau
        J, err = fd_jacobian(lambda q, ta=ta, tb=tb: phi(q, ta, tb), y, h, check)
        if check:
            worst = err if math.isnan(worst) else max(worst, err)
        Q, R = np.linalg.qr(J @ Q)
        logs[k] = np.log(np.abs(np.diag(R)))
        y = phi(y, ta, tb)
    lam = logs.mean(axis=0) / tau
    nb = min(n_blocks, n_periods)
    if nb >= 2:
        size = n_periods // nb
        blocks = logs[: nb * size].reshape(nb, size, n).sum(axis=1) / (size * tau)
        spread = np.std(blocks, axis=0, ddof=1) / math.sqrt(nb)
    else:
        spread = np.full(n, math.nan)
    order = np.argsort(-lam, kind="stable")
    return LyapunovEstimate(lam[order], logs, spread[order], y, worst)


def sato_lyapunov(params: Mapping, y0, t0: float, n_periods: int, h: float = 1e-6,
                  rtol: float = 1e-12, atol: float = 1e-12, n_blocks: int = 10,
                  check: bool = False) -> LyapunovEstimate:
    """:func:`qr_lyapunov` of the Sato reference, one mesh period per interval."""
    return qr_lyapunov(sato_period_map(params, rtol, atol), y0, t0, period(params["nu"]),
                       n_periods, h, n_blocks, check)


def muller_lyapunov(params: Mapping, y0, t0: float, n_periods: int, h: float = 1e-6,
                    rtol: float = 1e-12, atol: float = 1e-12, n_blocks: int = 10,
                    check: bool = False) -> LyapunovEstimate:
    """:func:`qr_lyapunov` of the Müller reference, one mesh period per interval."""
    return qr_lyapunov(muller_period_map(params, rtol, atol), y0, t0, period(params["nu"]),
                       n_periods, h, n_blocks, check)
