"""Orbit checks from the independent references: closure, FD monodromy, switching-function minima.

Imports neither ``gearjax`` nor ``jax``: everything is built on the scipy flows of
:mod:`reference` (Sato) and :mod:`reference_muller` (Müller) and the tangent tools of
:mod:`reference_tangent`, for the tests of the bifurcation and grazing curves (gearjax issue 15).

* :func:`orbit_check` -- for a state ``y0`` at ``t0`` and a span of ``periods`` mesh periods:
  the closure error ``max|phi(y0) - y0|`` of the reference flow, its monodromy by central finite
  differences (:func:`reference_tangent.sato_monodromy` / ``muller_monodromy``) with the
  multipliers, and the minimum over the span of each switching function with the time where it
  is attained (:class:`SwitchingMinimum`); optionally after Newton on the reference's period map
  (:func:`reference_tangent.refine_orbit`), so that the state checked is the *reference's* orbit.
* :func:`linear_grazing_B`, :func:`linear_grazing_time`, :func:`linear_minimum`,
  :func:`linear_orbit_state` -- closed forms of the linear case (constant stiffness ``k0``, no
  contact loss): the tooth-separation grazing curve in ``(nu, B)`` and the orbit on it.

Switching functions (positive away from the contact boundary they watch; MODELS.md §1 and §3,
and the sign conventions of ``tests/reference_muller.py``)::

    Sato:    h_s = x              (tooth separation: x < 0 leaves the drive flank)
             h_b = x + eta        (back-flank contact at x <= -eta)
    Müller:  h_s = max_j (x - e_j(t))        = x - min_j e_j          (j: the pairs in mesh)
             h_b = min_j (x + eta + eb_j(t)) = x + eta + min_j eb_j

with ``e_j``, ``eb_j`` the pair's drive and back deviations of :func:`reference_muller.deviation`
(a pair is in drive contact while ``x >= e_j``, on its back flank while ``x <= -eta - eb_j``).
``h_s > 0`` while some pair is in drive contact, ``h_b > 0`` while no pair touches its back flank.

How a minimum is located (:func:`_minimise`).  The span is cut into sub-intervals on which ``h``
is smooth: for the Sato model ``h`` is ``C^1`` in ``t`` everywhere (``v`` is continuous; the
vector field is continuous in ``x`` and the rectangular stiffness jumps only change ``x''``), so
the span is one piece; for the Müller model the cuts are the tooth entries ``n T`` and the ends of
double contact ``n T + (eps - 1) T`` (where a pair enters or leaves the max/min, so ``h`` can
jump), and the *kinks* of ``min_j e_j`` (times where the two pairs' deviations are equal: they
depend on ``t`` only, located by ``brentq`` on the kinematics). On each piece ``h`` is sampled on
a fine grid (``samples`` per mesh period); every sign change ``- -> +`` of ``dh/dt`` between two
samples (``dh_s/dt = v`` for Sato, ``v - de_j/dt`` of the active pair for Müller) is refined by
``brentq`` on ``dh/dt`` (``xtol = 1e-13``), each evaluation *re-integrating* the reference to the
candidate time exactly, from an anchor state at the bracket's left end that is itself an
integration end point from ``y0``; the piece's end values (one-sided limits with the piece's pair
formulas) are candidates too, and the minimum is the least candidate.

Samples: the Sato reference gives them from DOP853's 7th-order dense output (one solve over the
span): at rtol = atol = 1e-12 they differ from integration end points by at most 8e-12 (measured
on the Fig. 1 set at 41 times), far below what the bracketing needs; the refined value is an end
point in any case. ``tests/reference_muller.py`` has no dense output, so the Müller samples are
end points of a solve restarted at every sample time (about 1 ms a sample). What stays invisible
is a minimum and a maximum of ``h`` within one sample interval (``dh/dt`` without a sign change
at the samples): with the default 1000 samples a period, a feature shorter than ``T / 1000``.
Measured (tests/test_reference_orbits.py): the minimum of ``x`` on the linear grazing orbit is
``3e-13`` (closed form: 0) at the closed-form time to ``3e-13``; on the Müller Fig. 8 set the
minima of ``h_s`` and ``h_b`` lie within ``9e-11`` and ``6e-13`` of brute force (the least of a
grid of end points of spacing ``4e-5`` around the least of 1001 over the period).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from reference import linear_steady_state, period, sato_reference
from reference_muller import MullerParams, deviation, muller_reference, teeth_in_mesh
from reference_tangent import (
    _SATO_KEYS,
    _check_keys,
    _muller_params,
    muller_monodromy,
    muller_period_map,
    refine_orbit,
    sato_monodromy,
    sato_period_map,
)
from scipy.optimize import brentq

__all__ = [
    "MODELS",
    "SwitchingMinimum",
    "OrbitCheck",
    "orbit_check",
    "switching_minima",
    "linear_amplitude",
    "linear_minimum",
    "linear_grazing_B",
    "linear_grazing_time",
    "linear_orbit_state",
]

MODELS = ("sato", "muller")


# --------------------------------------------------------------------------------------------------
# Result types


@dataclass
class SwitchingMinimum:
    """The minimum of one switching function over a span.

    - ``value``: ``min h`` (an infimum where ``h`` jumps: the one-sided limit counts);
    - ``time``: where it is attained, in ``[t0, t0 + span]``;
    - ``state``: the reference state ``(x, v)`` there;
    - ``kind``: ``"interior"`` (a root of ``dh/dt``), ``"kink"`` (two pairs' deviations equal,
      Müller), ``"break"`` (a tooth enters or leaves mesh, Müller: the one-sided limit),
      ``"end"`` (an end of the span) or ``"none"`` (``eta = inf``: no back flank, ``value = inf``).
    """

    value: float
    time: float
    state: np.ndarray
    kind: str


@dataclass
class OrbitCheck:
    """What :func:`orbit_check` measured on the reference flow.

    - ``model``: ``"sato"`` or ``"muller"``; ``t0``, ``span`` (``periods`` mesh periods);
    - ``y0``: the state checked (after Newton when ``refine``), ``y_start`` the one passed in,
      ``refine_residual`` Newton's final ``max|phi(y) - y|`` (NaN unless ``refine``);
    - ``y_end``: ``phi(y0)``, the reference state at ``t0 + span``; ``closure``:
      ``max|y_end - y0|``;
    - ``monodromy``: the FD monodromy ``D phi(y0)`` and ``fd_error`` its step-halving error
      estimate (NaN when not computed); ``multipliers``: its eigenvalues, largest modulus first
      (the order of :class:`reference_tangent.Monodromy`);
    - ``h_s``, ``h_b``: the :class:`SwitchingMinimum` of tooth separation and back-flank contact.
    """

    model: str
    t0: float
    span: float
    y_start: np.ndarray
    y0: np.ndarray
    refine_residual: float
    y_end: np.ndarray
    closure: float
    monodromy: np.ndarray
    fd_error: float
    multipliers: np.ndarray
    h_s: SwitchingMinimum
    h_b: SwitchingMinimum


# --------------------------------------------------------------------------------------------------
# The two models' flows and switching functions


def _sato_kwargs(params: Mapping) -> dict:
    _check_keys(params, _SATO_KEYS, "orbit_check")
    return dict(zeta=float(params["zeta"]), nu=float(params["nu"]), B=float(params["B"]),
                B0=float(params["B0"]), eta=float(params["eta"]),
                theta=float(params.get("theta", 0.0)),
                law=params.get("stiffness", "trapezoidal"),
                contact_ratio=float(params.get("contact_ratio", 1.5)))


class _Sato:
    """Sato model: samples from the dense output, end points by re-integration."""

    exact_samples = False  # dense output, not integration end points

    def __init__(self, params, rtol, atol):
        self.kw = _sato_kwargs(params)
        self.eta = self.kw["eta"]
        self.T = period(self.kw["nu"])
        self.rtol, self.atol = rtol, atol

    def samples(self, y0, t0, ts):
        return sato_reference(**self.kw, y0=y0, t0=t0, ts=ts, dense=True, rtol=self.rtol,
                              atol=self.atol)

    def flow(self, y, ta, tb):
        if tb == ta:
            return np.asarray(y, dtype=float).copy()
        return sato_reference(**self.kw, y0=np.asarray(y, float), t0=float(ta),
                              ts=[float(ta), float(tb)], rtol=self.rtol, atol=self.atol)[-1]

    def breaks(self, t0, t1):
        return []

    def kinks(self, which, ta, tb):
        return []

    def h(self, which, ta, tb):
        """``(h(t, y), dh/dt(t, y))`` valid on the piece ``[ta, tb]``."""
        shift = 0.0 if which == "s" else self.eta
        return (lambda t, y: float(y[0]) + shift), (lambda t, y: float(y[1]))


class _Muller:
    """Müller model: samples and end points are both end points of ``muller_reference``."""

    exact_samples = True

    def __init__(self, params, rtol, atol):
        self.p: MullerParams = _muller_params(params)
        self.eta = self.p.eta
        self.T = self.p.T
        self.rtol, self.atol = rtol, atol

    def samples(self, y0, t0, ts):
        # In chunks of 64 samples, each from the last end point of the one before:
        # muller_reference matches its outputs to ts in O(len(ts)^2) (2.5 s of 5.9 s for 1000).
        ts = np.asarray(ts, dtype=float)
        out, y, t = [], np.asarray(y0, dtype=float), float(t0)
        for i in range(0, len(ts), 64):
            chunk = ts[i:i + 64]
            ys, _ = muller_reference(self.p, y, chunk, t0=t, rtol=self.rtol, atol=self.atol)
            out.append(ys)
            y, t = ys[-1], float(chunk[-1])
        return np.concatenate(out)

    def flow(self, y, ta, tb):
        if tb == ta:
            return np.asarray(y, dtype=float).copy()
        ys, _ = muller_reference(self.p, np.asarray(y, float), [float(tb)], t0=float(ta),
                                 rtol=self.rtol, atol=self.atol)
        return ys[-1]

    def breaks(self, t0, t1):
        """Tooth entries ``n T`` and double-contact ends ``n T + (eps - 1) T`` in ``(t0, t1)``."""
        T, td = self.T, (self.p.eps - 1.0) * self.T
        out = []
        for n in range(math.floor(t0 / T) - 1, math.ceil(t1 / T) + 2):
            for b in (n * T, n * T + td):
                if t0 < b < t1 and not _close(b, t0) and not _close(b, t1):
                    out.append(b)
        return sorted(out)

    def _pairs(self, ta, tb):
        """Teeth in mesh on the piece ``[ta, tb]`` with their zones (read at the midpoint)."""
        mid = 0.5 * (ta + tb)
        return [(n, self.p.zone(self.p.xi(n, mid))) for n in teeth_in_mesh(self.p, mid)]

    def _deviations(self, which, pairs, t):
        """The watched deviation of each pair (``e_j`` for ``h_s``, ``eb_j`` for ``h_b``), rates."""
        out = []
        for n, zone in pairs:
            e, eb, rate = deviation(self.p, n, t, zone)
            out.append((e if which == "s" else eb, rate))
        return out

    def kinks(self, which, ta, tb):
        """Times in ``(ta, tb)`` where the two pairs' watched deviations are equal (kinks)."""
        pairs = self._pairs(ta, tb)
        if len(pairs) < 2:
            return []

        def d(t):
            (e0, _), (e1, _) = self._deviations(which, pairs, t)[:2]
            return e0 - e1

        ts = np.linspace(ta, tb, 257)
        ds = np.array([d(t) for t in ts])
        keep = ds != 0.0  # an identically equal pair (no errors, a = b = 0) has no kink
        ts, ds = ts[keep], ds[keep]
        out = []
        for i in np.nonzero(np.sign(ds[:-1]) != np.sign(ds[1:]))[0]:
            r = brentq(d, ts[i], ts[i + 1], xtol=1e-15, rtol=4 * np.finfo(float).eps)
            if not _close(r, ta) and not _close(r, tb):
                out.append(r)
        return out

    def h(self, which, ta, tb):
        pairs = self._pairs(ta, tb)
        eta = self.eta

        def active(t):
            devs = self._deviations(which, pairs, t)
            return min(devs, key=lambda q: q[0])  # the least deviation rules max/min

        if which == "s":
            def h(t, y):
                return float(y[0]) - active(t)[0]

            def dh(t, y):
                return float(y[1]) - active(t)[1]
        else:
            def h(t, y):
                return float(y[0]) + eta + active(t)[0]

            def dh(t, y):
                return float(y[1]) + active(t)[1]
        return h, dh


def _close(a, b):
    return abs(a - b) <= 1e-12 * max(1.0, abs(a), abs(b))


def _model(model_name, params, rtol, atol):
    if model_name == "sato":
        return _Sato(params, rtol, atol)
    if model_name == "muller":
        return _Muller(params, rtol, atol)
    raise ValueError(f"model_name = {model_name!r} is not a reference model; allowed: {MODELS}")


# --------------------------------------------------------------------------------------------------
# Minima of the switching functions


def _minimise(model, which, y0, t0, span, grid, states, cuts, kinds):
    """The least candidate of ``h`` over ``[t0, t0 + span]``, see the module docstring.

    ``grid``/``states``: the samples (all cuts included); ``cuts``: the piece ends, ``kinds``
    their labels.
    """
    best = None

    def consider(value, t, y, kind):
        nonlocal best
        if best is None or value < best.value:
            best = SwitchingMinimum(float(value), float(t), np.asarray(y, dtype=float), kind)

    for j in range(len(cuts) - 1):
        ta, tb = cuts[j], cuts[j + 1]
        h, dh = model.h(which, ta, tb)
        lo = int(np.searchsorted(grid, ta, "left"))
        hi = int(np.searchsorted(grid, tb, "right"))
        ts, ys = grid[lo:hi], states[lo:hi]
        dhs = np.array([dh(t, y) for t, y in zip(ts, ys)])

        def end_point(i):
            """The state at sample ``i`` as an integration end point from ``y0``."""
            return ys[i] if model.exact_samples else model.flow(y0, t0, float(ts[i]))

        for i, kind in ((0, kinds[j]), (len(ts) - 1, kinds[j + 1])):  # the piece's ends
            y = end_point(i)
            consider(h(float(ts[i]), y), ts[i], y, kind)
        for i in np.nonzero((dhs[:-1] < 0.0) & (dhs[1:] >= 0.0))[0]:
            a, b = float(ts[i]), float(ts[i + 1])
            ya = end_point(i)  # the anchor

            def g(t, a=a, ya=ya):
                return dh(t, model.flow(ya, a, t))

            ga, gb = g(a), g(b)
            if ga < 0.0 < gb:
                t_star = brentq(g, a, b, xtol=1e-13, rtol=4 * np.finfo(float).eps)
            else:  # the sign change was within the samples' rounding of an end
                t_star = a if ga >= 0.0 else b
            y = model.flow(ya, a, t_star)
            consider(h(t_star, y), t_star, y, "interior")
    return best


def switching_minima(model_name: str, params: Mapping, y0, span: float, t0: float = 0.0,
                     samples: int = 1000, rtol: float = 1e-12, atol: float = 1e-12
                     ) -> tuple[SwitchingMinimum, SwitchingMinimum]:
    """Minima of ``h_s`` and ``h_b`` over ``[t0, t0 + span]`` along the reference from ``y0``.

    **Arguments:**

    - ``model_name``: ``"sato"`` or ``"muller"``.
    - ``params``: the parameter dictionary in the package's spelling (as
      :func:`reference_tangent.sato_period_map` / ``muller_period_map`` take it).
    - ``y0``: the state ``(x, v)`` at ``t0``.
    - ``span``: the length of the window (``> 0``).
    - ``samples``: sampling density, samples per mesh period (``>= 16``).
    - ``rtol``, ``atol``: the reference's tolerances.

    **Returns:** ``(h_s minimum, h_b minimum)``, each a :class:`SwitchingMinimum`.
    """
    model = _model(model_name, params, rtol, atol)
    y0 = _check_state(y0)
    span = float(span)
    if not (math.isfinite(span) and span > 0.0):
        raise ValueError(f"span = {span!r} is out of range; allowed: a finite number > 0")
    if not (isinstance(samples, int | np.integer) and samples >= 16):
        raise ValueError(f"samples = {samples!r} is out of range; allowed: an integer >= 16")
    t0 = float(t0)
    t1 = t0 + span
    breaks = model.breaks(t0, t1)
    pieces = [t0] + breaks + [t1]
    cuts_of, kinds_of = {}, {}
    for which in ("s", "b"):
        cuts, kinds = [t0], ["end"]
        for ta, tb in zip(pieces[:-1], pieces[1:]):
            for k in model.kinks(which, ta, tb):
                cuts.append(k)
                kinds.append("kink")
            cuts.append(tb)
            kinds.append("break" if tb < t1 else "end")
        cuts_of[which], kinds_of[which] = cuts, kinds
    n = max(2, math.ceil(samples * span / model.T)) + 1
    grid = np.unique(np.concatenate([np.linspace(t0, t1, n), cuts_of["s"], cuts_of["b"]]))
    states = model.samples(y0, t0, grid)
    m_s = _minimise(model, "s", y0, t0, span, grid, states, cuts_of["s"], kinds_of["s"])
    if math.isfinite(model.eta):
        m_b = _minimise(model, "b", y0, t0, span, grid, states, cuts_of["b"], kinds_of["b"])
    else:
        m_b = SwitchingMinimum(math.inf, math.nan, np.full(2, math.nan), "none")
    return m_s, m_b


# --------------------------------------------------------------------------------------------------
# The orbit check


def _check_state(y0) -> np.ndarray:
    y = np.asarray(y0, dtype=float)
    if y.shape != (2,) or not np.all(np.isfinite(y)):
        raise ValueError(f"y0 = {y0!r} is out of range; allowed: two finite numbers (x, v)")
    return y


def orbit_check(model_name: str, params: Mapping, y0, periods: int = 1, t0: float = 0.0, *,
                refine: bool = False, n_newton: int = 8, newton_tol: float = 1e-11,
                monodromy: bool = True, h: float = 1e-5, fd_check: bool = True,
                samples: int = 1000, rtol: float = 1e-12, atol: float = 1e-12) -> OrbitCheck:
    """Check a (candidate) periodic orbit on the independent reference flow.

    Integrates the reference from ``y0`` at ``t0`` over ``periods`` mesh periods ``T = 2 pi /
    nu`` and measures closure, FD monodromy and the switching-function minima (module
    docstring). The closure error is the max norm ``max|phi(y0) - y0|``.

    **Arguments:**

    - ``model_name``: ``"sato"`` (:func:`reference.sato_reference`) or ``"muller"``
      (:func:`reference_muller.muller_reference`).
    - ``params``: the parameter dictionary in the package's spelling (``zeta, nu, B, B0, eta,
      theta, contact_ratio, stiffness`` for Sato; ``a, b, pitch_errors, pair_stiffness`` instead
      of ``stiffness`` for Müller); ``smoothing`` must be absent or None (the reference is exact).
    - ``y0``: the state ``(x, v)`` at ``t0``.
    - ``periods``: the span in mesh periods (an integer ``>= 1``; with pitch errors on ``z``
      teeth the excitation repeats every ``z`` periods).
    - ``t0``: the start time (the Poincaré section's phase).
    - ``refine``: first replace ``y0`` by Newton on the reference's ``periods``-period map
      (:func:`reference_tangent.refine_orbit`, ``n_newton`` steps at most, stopping below
      ``newton_tol``), so that the orbit checked is the reference's own.
    - ``monodromy``: compute the FD monodromy (``4`` extra period maps, ``8`` with ``fd_check``);
      without it ``monodromy``/``multipliers`` are NaN.
    - ``h``: the FD step; ``fd_check``: also estimate its error from the step ``2 h``.
    - ``samples``: samples per mesh period for the minima (``>= 16``).
    - ``rtol``, ``atol``: the reference's tolerances (the tangent module's default 1e-12).

    **Returns:** an :class:`OrbitCheck`.

    On a grazing orbit (a minimum of ``h_s`` or ``h_b`` at zero) the period map is not
    differentiable to FD accuracy: the perturbed orbits dip ``O(h)`` into the other contact
    region, which changes the map by ``O(h^{3/2})``, so the central difference errs by
    ``O(h^{1/2})``. Measured on the linear grazing orbit (``nu = 1.3, zeta = 0.05, k0 = 1``,
    ``h = 1e-5``): multipliers off by 8e-4, with ``fd_error`` = 6.5e-4 flagging it. Use the FD
    monodromy there only with that in mind (or a one-sided orbit a little off the curve).
    """
    model = _model(model_name, params, rtol, atol)
    y_start = _check_state(y0)
    if not (isinstance(periods, int | np.integer) and not isinstance(periods, bool)
            and periods >= 1):
        raise ValueError(f"periods = {periods!r} is out of range; allowed: an integer >= 1")
    t0 = float(t0)
    span = int(periods) * model.T
    phi: Callable = (sato_period_map if model_name == "sato" else muller_period_map)(
        params, rtol, atol)
    y = y_start.copy()
    residual = math.nan
    if refine:
        y, residual = refine_orbit(phi, y, t0, span, h=h, n_newton=n_newton, tol=newton_tol)
    if monodromy:
        fn = sato_monodromy if model_name == "sato" else muller_monodromy
        mono = fn(params, y, t0=t0, p=int(periods), h=h, rtol=rtol, atol=atol, check=fd_check)
        M, fd_error, mu, y_end = mono.M, mono.fd_error, mono.multipliers, mono.y_end
    else:
        M, fd_error, mu = np.full((2, 2), math.nan), math.nan, np.full(2, math.nan + 0j)
        y_end = phi(y, t0, t0 + span)
    m_s, m_b = switching_minima(model_name, params, y, span, t0, samples, rtol, atol)
    return OrbitCheck(model_name, t0, span, y_start, y, residual, np.asarray(y_end),
                      float(np.max(np.abs(np.asarray(y_end) - y))), M, fd_error, mu, m_s, m_b)


# --------------------------------------------------------------------------------------------------
# Closed forms of the linear case


def _check_linear(nu, zeta, k0):
    nu, zeta, k0 = float(nu), float(zeta), float(k0)
    if not (math.isfinite(nu) and nu > 0.0):
        raise ValueError(f"nu = {nu!r} is out of range; allowed: nu > 0")
    if not (math.isfinite(zeta) and zeta >= 0.0):
        raise ValueError(f"zeta = {zeta!r} is out of range; allowed: zeta >= 0")
    if not (math.isfinite(k0) and k0 > 0.0):
        raise ValueError(f"k0 = {k0!r} is out of range; allowed: k0 > 0")
    if zeta == 0.0 and k0 == nu**2:
        raise ValueError(f"nu = {nu!r} with zeta = 0 is the undamped resonance nu^2 = k0 = {k0!r}"
                         "; allowed: zeta > 0 or nu^2 != k0")
    return nu, zeta, k0


def linear_amplitude(nu: float, zeta: float, k0: float) -> tuple[float, float]:
    r"""Gain and phase lag of ``x'' + 2 zeta x' + k0 x = cos(nu t)``.

    Returns ``(G, phase)`` with ``G = 1 / sqrt((k0 - nu^2)^2 + (2 zeta nu)^2)`` and ``phase =
    atan2(2 zeta nu, k0 - nu^2)`` in ``[0, pi]``: the steady state of forcing ``B cos(nu t +
    theta)`` is ``B G cos(nu t + theta - phase)``.
    """
    nu, zeta, k0 = _check_linear(nu, zeta, k0)
    return 1.0 / math.hypot(k0 - nu**2, 2.0 * zeta * nu), math.atan2(2.0 * zeta * nu, k0 - nu**2)


def linear_minimum(nu: float, zeta: float, k0: float, B: float, B0: float, theta: float = 0.0
                   ) -> tuple[float, float]:
    """Minimum of ``x`` on the linear steady state, and the time in ``[0, T)`` where it is.

    ``x = B0/k0 + A cos(nu t + theta - phase)`` (:func:`linear_amplitude`, ``A = B G``) has its
    minimum ``B0/k0 - |A|`` where the cosine is ``-sign(B)``. It is the Sato model's orbit (with
    ``stiffness = k0``) only while that minimum is ``>= 0`` (no contact loss). At ``B = 0`` every
    time is a minimum: ``0`` is returned. Returns ``(x_min, t_min)``.
    """
    G, phase = linear_amplitude(nu, zeta, k0)
    B, B0, theta = float(B), float(B0), float(theta)
    T = 2.0 * math.pi / nu
    if B == 0.0:
        return B0 / k0, 0.0
    target = math.pi if B > 0.0 else 0.0  # nu t + theta - phase = target (mod 2 pi)
    t = math.fmod((target + phase - theta) / nu, T)
    if t < 0.0:
        t += T
    if t >= T:  # rounding of fmod/+=
        t -= T
    return B0 / k0 - abs(B) * G, t


def linear_grazing_B(nu: float, zeta: float, k0: float, B0: float) -> float:
    """The forcing amplitude ``B > 0`` at which the linear orbit grazes tooth separation.

    ``min x = B0/k0 - B G = 0`` gives ``B = (B0 / k0) sqrt((k0 - nu^2)^2 + (2 zeta nu)^2)``: the
    tooth-separation grazing curve of the Sato model with constant stiffness ``k0`` in the ``(nu,
    B)`` plane (for ``B`` below it the orbit never loses contact and is the linear steady state;
    above it the linear orbit would dip into ``x < 0``). The curve is symmetric in the sign of
    ``B`` (a shift of ``theta`` by ``pi``); the positive branch is returned. It does not depend on
    ``theta`` or ``eta``.

    **Arguments:** ``nu > 0``, ``zeta >= 0``, ``k0 > 0``, ``B0 > 0`` (with ``B0 <= 0`` the static
    state is not in drive contact: no orbit is clear of every contact).

    **Returns:** ``B`` (a float).
    """
    G, _ = linear_amplitude(nu, zeta, k0)
    B0 = float(B0)
    if not (math.isfinite(B0) and B0 > 0.0):
        raise ValueError(f"B0 = {B0!r} is out of range; allowed: B0 > 0")
    return B0 / float(k0) / G


def linear_grazing_time(nu: float, zeta: float, k0: float, B0: float, theta: float = 0.0
                        ) -> tuple[float, np.ndarray]:
    """Time in ``[0, T)`` where the grazing linear orbit touches ``x = 0``, and its state there.

    At ``B = linear_grazing_B(nu, zeta, k0, B0)`` the minimum is where ``nu t + theta - phase =
    pi`` (:func:`linear_amplitude`). The state is the closed-form orbit
    (:func:`reference.linear_steady_state`) evaluated there: ``(0, 0)`` up to rounding, with
    ``x'' = B G nu^2 > 0`` (a quadratic tangency).

    **Returns:** ``(t, y)``, ``y = array([x, v])``.
    """
    B = linear_grazing_B(nu, zeta, k0, B0)
    _, t = linear_minimum(nu, zeta, k0, B, B0, theta)
    return t, linear_orbit_state(nu, zeta, k0, B, B0, theta, t)


def linear_orbit_state(nu: float, zeta: float, k0: float, B: float, B0: float,
                       theta: float = 0.0, t: float = 0.0) -> np.ndarray:
    """State ``(x, v)`` at time ``t`` of the linear period-1 orbit (:func:`linear_steady_state`).

    ``x = B0/k0 + Re(A e^{i(nu t + theta)})``, ``A = B / (k0 - nu^2 + 2 i zeta nu)``: the Sato
    model's periodic orbit at ``stiffness = k0`` while ``B <= linear_grazing_B``.
    """
    nu, zeta, k0 = _check_linear(nu, zeta, k0)
    x, v = linear_steady_state(zeta, k0, nu, float(B), float(B0), float(theta), float(t))
    return np.array([float(x), float(v)])
