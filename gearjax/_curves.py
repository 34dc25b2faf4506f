r"""Two-parameter continuation of bifurcations of periodic orbits: fold, period doubling, grazing.

A fold, period doubling or grazing point located on a branch of period-$p$ orbits
(`gearjax.continuation`, parameter $\lambda_1$) is a codimension-one bifurcation: with a second
model field $\lambda_2$ free it lies on a curve in the $(\lambda_1, \lambda_2)$ plane. The curve
is continued by pseudo-arclength on an *extended system* $F(u) = 0$, $u = (Y, [s^*], \lambda_1,
\lambda_2)$, with one more unknown than equations:

- **fold** ($\mu = +1$) and **period doubling** ($\mu = -1$): $F = [R(Y; \lambda);\ \sigma]$,
  $R$ the multiple-shooting residual (`_shooting.py`) and $\sigma$ the *minimally augmented*
  test function of MatCont/BifurcationKit: with $A$ the shooting Jacobian $\partial R/\partial Y$
  (for the period doubling, the same block matrix with the wrap-around block $+I$ instead of
  $-I$, whose determinant is $\pm\det(M + I)$), $\sigma$ solves the bordered system
  $\begin{pmatrix} A & b\\ c^\top & 0\end{pmatrix}\begin{pmatrix} v\\ \sigma\end{pmatrix}
  = \begin{pmatrix} 0\\ 1\end{pmatrix}$, which is zero exactly where $A$ is singular. The
  border vectors $b, c$ are the left and right singular vectors of $A$'s smallest singular value
  at the last accepted point (updated along the curve). $F$'s Jacobian needs the derivatives of
  the monodromy matrix: forward-mode AD over forward-mode AD through the exact flow.
- **grazing** of any of the model's switching functions (kind `f"grazing_{name}"`, `name` in
  `model.switching_names`: `"grazing_separation"`, `"grazing_back_flank"` for the one-mesh gear
  models): the phase $s^* = t^*/(pT)$ of the touching point is an unknown and
  $F = [R;\ h(t^*, y(t^*));\ \dot h(t^*)]$ (`gearjax/_grazing.py`); first derivatives only.

The state has `model.n_state` components ($Y$ has $n m$ entries).

The corrector is Newton's method through optimistix (`optimistix.root_find`, on $F$ plus the
pseudo-arclength condition), the tangent the bordered null vector of $\partial F/\partial u$,
and the step adapts as in `gearjax.continuation`.

**Codimension-two points** are found by test functions along the curve, each located by
Illinois false position in the arclength with every trial point corrected onto the curve:

- *cusp* (on a fold curve, where two fold curves meet): the curve's direction in the parameter
  plane reverses. On a fold curve the parameter part of the tangent is confined to one line
  ($w^\top R_{\lambda_1}\lambda_1' + w^\top R_{\lambda_2}\lambda_2' = 0$, $w$ the left null
  vector), so both components vanish together at the cusp; the test is
  $\tau_\lambda \cdot \tau_\lambda^{\mathrm{prev}}$.
- *fold-flip* (a multiplier at +1 and another at -1): $\det(M + I)$ changes sign on a fold
  curve, $\det(M - I)$ on a period-doubling curve.
- *crossings* with a grazing curve (on a fold or period-doubling curve, the minimum of a
  switching function over the orbit changes sign), and on a grazing curve with a fold or
  period-doubling curve ($\det(M \mp I)$ changes sign) or with the grazing of another switching
  function.

A curve stops on reaching either parameter's bounds, landing exactly on the bound.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._grazing import (
    GRAZING_PREFIX,
    grazing_kinds,
    grazing_system,
    grazing_which,
    orbit_minimum,
    replace_fields,
    switching_names,
)
from ._models._base import AbstractPiecewiseModel, checked_model
from ._newton import check_root_finder
from ._options import IntegrationOptions, merge_options
from ._provenance import provenance
from ._shooting import ConvergenceError, floquet_multipliers, linearise, monodromy_from_blocks
from ._status import Status, status_message

__all__ = ["BifurcationCurve", "SpecialPoint", "bifurcation_curve"]

FOLD = "fold"
PERIOD_DOUBLING = "period_doubling"
GRAZING_SEPARATION = "grazing_separation"
GRAZING_BACK_FLANK = "grazing_back_flank"
# The kinds of curve of the one-mesh gear models; a model's own are `curve_kinds(model)`.
CURVE_KINDS = (FOLD, PERIOD_DOUBLING, GRAZING_SEPARATION, GRAZING_BACK_FLANK)


def curve_kinds(model) -> tuple[str, ...]:
    """The kinds of bifurcation curve of `model`: fold, period doubling, and a grazing kind
    `f"grazing_{name}"` for each of its switching functions."""
    return (FOLD, PERIOD_DOUBLING, *grazing_kinds(model))


def is_curve_kind(kind) -> bool:
    """Whether `kind` names a kind of curve of some model (fold, period doubling, a grazing)."""
    return isinstance(kind, str) and (kind in (FOLD, PERIOD_DOUBLING)
                                      or (kind.startswith(GRAZING_PREFIX)
                                          and len(kind) > len(GRAZING_PREFIX)))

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
      or a grazing kind of the model, e.g. `"grazing_separation"`, `"grazing_back_flank"`);
      else None.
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

    - `kind`: `"fold"`, `"period_doubling"`, or a grazing kind `f"grazing_{name}"` of the
      model (`"grazing_separation"`, `"grazing_back_flank"` for the one-mesh gear models).
    - `params`: the two field names, `(first, second)`: `first` is the branch's parameter,
      `second` the one added.
    - `values`: `{name: (n,) array}` of both parameters along the curve.
    - `states`: the orbit's state on the section $t \\equiv 0 \\pmod{pT}$, `(n, n_state)`.
    - `segment_states`: the shooting states, `(n, m, n_state)`.
    - `multipliers`: Floquet multipliers, `(n, n_state)` complex, decreasing modulus.
    - `stable`: `(n,)`, the orbit's stability apart from the critical multiplier: all other
      $|\\mu| < 1$ (on a fold or period-doubling curve the multiplier at $\\pm 1$ is left out;
      on a grazing curve all count). Where it is False the bifurcation happens on an unstable
      orbit and is not seen in a forward simulation.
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
    model: AbstractPiecewiseModel
    periods: int
    segments: int
    bounds: dict
    provenance: dict | None = None

    def __len__(self):
        return int(self.states.shape[0])

    def special_points_of(self, kind: str) -> list:
        """The located special points of one kind."""
        return [p for p in self.special_points if p.kind == kind]




# ---------------------------------------------------------------------------------------------
# The extended systems (pure JAX)

# Relative step of the central difference that differentiates the fold/period-doubling test
# function (error ~ step^2 from truncation plus tol/step from the integration: 1e-5 balances
# them at the default tolerance 1e-9, both ~1e-4 relative at worst).
_FD_STEP = 1e-5


def _is_grazing(kind):
    return kind not in (FOLD, PERIOD_DOUBLING)


def _n_extra(kind):
    return 1 if _is_grazing(kind) else 0


def _test_matrix(jac_y, m, kind):
    """The shooting Jacobian (fold) or its antiperiodic variant (period doubling)."""
    if kind == PERIOD_DOUBLING:
        wrap = jnp.zeros((m, m), jac_y.dtype).at[m - 1, 0].set(2.0)
        n_state = jac_y.shape[0] // m
        return jac_y + jnp.kron(wrap, jnp.eye(n_state, dtype=jac_y.dtype))
    return jac_y


def _bordered(A, b, c):
    """$\\sigma$ and $v$ of the bordered system $[A\\ b; c^\\top\\ 0](v, \\sigma) = (0, 1)$."""
    n = A.shape[0]
    top = jnp.concatenate([A, b[:, None]], axis=1)
    bottom = jnp.concatenate([c, jnp.zeros((1,), A.dtype)])[None]
    rhs = jnp.zeros((n + 1,), A.dtype).at[n].set(1.0)
    sol = jnp.linalg.solve(jnp.concatenate([top, bottom], axis=0), rhs)
    return sol[n], sol[:n]


def _system(model, options, u, border, kind: str, names: tuple, periods: int, m: int):
    """$F(u)$ of the curve's extended system and the worst flow status."""
    n = model.n_state * m
    if _is_grazing(kind):
        w = u
        return grazing_system(model, options, w, names, periods, m, grazing_which(model, kind))

    def raw(uu):
        mod = replace_fields(model, names, uu[n:])
        lin = linearise(mod, options, uu[:n].reshape(m, -1), periods)
        sigma, _ = _bordered(_test_matrix(lin.jac_y, m, kind), border[0], border[1])
        return lin.residual, sigma, lin.status

    # The shooting rows are differentiated by AD as everywhere; the test function's row needs
    # second derivatives of the flow, which nested forward-mode AD through the event-located
    # flow does not give exactly (the segment end times are differentiated to first order: see
    # the module documentation), so its directional derivative is a central difference of the
    # exact first-order (AD) test function.
    @jax.custom_jvp
    def sigma_of(uu):
        return raw(uu)[1]

    @sigma_of.defjvp
    def _sigma_jvp(primals, tangents):
        (uu,), (du,) = primals, tangents
        size = jnp.max(jnp.abs(du))
        safe = jnp.where(size > 0, size, 1.0)
        eps = _FD_STEP * (1 + jnp.max(jnp.abs(uu))) / safe
        d = (raw(uu + eps * du)[1] - raw(uu - eps * du)[1]) / (2 * eps)
        return raw(uu)[1], jnp.where(size > 0, d, jnp.zeros_like(d))

    residual, _, status = raw(u)
    return jnp.concatenate([residual, sigma_of(u)[None]]), status


class _CurveCorrection(eqx.Module):
    u: jax.Array
    jac: jax.Array  # dF/du at u
    blocks: jax.Array  # segment transition matrices at u
    test_matrix: jax.Array  # A (fold) / antiperiodic A (period doubling) at u
    residual: jax.Array
    n_iter: jax.Array
    converged: jax.Array
    status: jax.Array


@eqx.filter_jit
def _correct(model, options, u_pred, normal, border, tol, max_du, kind: str, names: tuple,
             periods: int, m: int, max_iter: int, root_finder):
    r"""Newton (`_newton.root_solve`, optimistix) on $[F(u);\ n^\top(u - u_{pred})] = 0$ from
    $u_{pred}$; `root_finder` None: the package default (`DampedNewton`)."""
    from ._newton import root_solve
    from ._shooting import default_root_finder

    n = model.n_state * m
    if root_finder is None:
        root_finder = default_root_finder(tol, u_pred.shape[0])

    def G(u, _):
        F, st = _system(model, options, u, border, kind, names, periods, m)
        F = jnp.where(st == Status.SUCCESS, F, jnp.inf)
        return jnp.concatenate([F, jnp.dot(normal, u - u_pred)[None]]), st

    def accept(u, g):
        return ((jnp.linalg.norm(g[:-1]) <= tol * (1 + jnp.max(jnp.abs(u[:n]))))
                & (jnp.abs(g[-1]) <= tol))

    sol = root_solve(G, u_pred, root_finder, max_steps=max_iter, accept=accept, has_aux=True)
    u = sol.value
    mod = replace_fields(model, names, u[n + _n_extra(kind):])
    lin = linearise(mod, options, u[:n].reshape(m, -1), periods)
    A = _test_matrix(lin.jac_y, m, kind) if not _is_grazing(kind) else lin.jac_y
    status = jnp.maximum(sol.aux, lin.status)
    ok = (sol.converged & (status == Status.SUCCESS) & jnp.all(jnp.isfinite(u))
          & (jnp.linalg.norm(u - u_pred) <= max_du))
    return _CurveCorrection(u, sol.jacobian[:-1], lin.blocks, A,
                            jnp.linalg.norm(sol.residual[:-1]), sol.num_steps, ok, status)


# ---------------------------------------------------------------------------------------------
# Host side: points, tangents, test functions


class _CurvePoint:
    """One accepted point of a curve (numpy)."""

    def __init__(self, corr: _CurveCorrection, tangent, s, m):
        self.u = np.asarray(corr.u)
        self.jac = np.asarray(corr.jac)
        self.blocks = np.asarray(corr.blocks)
        self.A = np.asarray(corr.test_matrix)
        self.residual = float(corr.residual)
        self.n_iter = int(corr.n_iter)
        self.M = np.asarray(monodromy_from_blocks(jnp.asarray(self.blocks)))
        self.mu = np.asarray(floquet_multipliers(jnp.asarray(self.M)))
        eye = np.eye(self.M.shape[0])
        self.fold = float(np.linalg.det(self.M - eye))
        self.pd = float(np.linalg.det(self.M + eye))
        self.tangent = tangent
        self.s = s
        self.graze = None


class _Tracer:
    """The static settings of one curve and the jitted corrector's arguments."""

    def __init__(self, model, kind, names, periods, m, options, tol, max_iter, weights,
                 solver):
        self.model = model
        self.kind = kind
        self.names = tuple(names)
        self.periods = periods
        self.m = m
        self.options = options.for_span(periods / m)
        self.dtype = jnp.result_type(model.nu)
        self.tol = jnp.asarray(tol, self.dtype)
        self.max_iter = int(max_iter)
        self.solver = solver
        self.n_state = model.n_state
        self.n_switching = len(switching_names(model))
        n = self.n_state * m
        self.k = _n_extra(kind)
        self.n = n
        self.w2 = np.concatenate([np.full(n, 1.0 / m), np.ones(self.k),
                                  np.asarray(weights, float) ** 2])
        self.border = (np.zeros(n), np.zeros(n))

    def lam(self, u):
        return u[self.n + self.k:]

    def states(self, u):
        """The shooting states `(m, n_state)` in the unknowns `u`."""
        return u[:self.n].reshape(self.m, self.n_state)

    def set_border(self, A):
        """Border vectors from the smallest singular value of `A` (fold, period doubling)."""
        if _is_grazing(self.kind):
            return
        U, _, Vt = np.linalg.svd(A)
        self.border = (U[:, -1].copy(), Vt[-1].copy())

    def correct(self, u_pred, normal, max_du):
        corr = _correct(self.model, self.options, jnp.asarray(u_pred, self.dtype),
                        jnp.asarray(normal, self.dtype),
                        tuple(jnp.asarray(b, self.dtype) for b in self.border), self.tol,
                        jnp.asarray(max_du, self.dtype), self.kind, self.names, self.periods,
                        self.m, self.max_iter, self.solver)
        return corr, bool(corr.converged)

    def norm(self, v):
        return math.sqrt(float(v @ (self.w2 * v)))

    def tangent(self, jac, border):
        A = np.concatenate([np.asarray(jac), (self.w2 * border)[None]], axis=0)
        rhs = np.zeros(A.shape[0])
        rhs[-1] = 1.0
        t = np.linalg.solve(A, rhs)
        return t / self.norm(t)

    def grazing(self, p):
        """Minimum over the orbit of each switching function (cached on `p`)."""
        if p.graze is None:
            mod = replace_fields(self.model, self.names,
                                 jnp.asarray(self.lam(p.u), self.dtype))
            Y = jnp.asarray(self.states(p.u), self.dtype)
            out = [orbit_minimum(mod, self.options, Y, self.periods, w)
                   for w in range(self.n_switching)]
            p.graze = np.array([float(o.value) for o in out])
        return p.graze


def _tests(tr: _Tracer):
    """The codimension-two test functions of a curve of kind `tr.kind`: a list of
    `(special kind, crossed kind, test(point, reference point))`."""

    def cusp(p, ref):
        return float(tr.lam(p.tangent) @ tr.lam(ref.tangent))

    def fold(p, ref):
        return p.fold

    def pd(p, ref):
        return p.pd

    def graze(which):
        return lambda p, ref: float(tr.grazing(p)[which])

    kind = tr.kind
    out = []
    if kind == FOLD:
        out += [(CUSP, None, cusp), (FOLD_FLIP, None, pd)]
    elif kind == PERIOD_DOUBLING:
        out += [(FOLD_FLIP, None, fold)]
    else:
        out += [(CROSSING, FOLD, fold), (CROSSING, PERIOD_DOUBLING, pd)]
    for which, name in enumerate(grazing_kinds(tr.model)):
        if name != kind:
            out.append((CROSSING, name, graze(which)))
    return out


def _locate(tr: _Tracer, test, p0: _CurvePoint, p1: _CurvePoint, max_iter=40, xtol=1e-10):
    """Root of `test` along the curve between `p0` and `p1` (Illinois false position in the
    arclength; every trial point corrected onto the curve on `p0`'s tangent hyperplane)."""
    tau = p0.tangent
    normal = tr.w2 * tau
    s_end = float(normal @ (p1.u - p0.u))
    a, fa = 0.0, test(p0, p0)
    b, fb = s_end, test(p1, p0)
    best = (p1, fb) if abs(fb) < abs(fa) else (p0, fa)
    located = False
    for _ in range(max_iter):
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        if not (min(a, b) < c < max(a, b)):
            c = 0.5 * (a + b)
        corr, ok = tr.correct(p0.u + c * tau, normal, max(abs(s_end), 1e-6))
        if not ok:
            c = 0.5 * (a + b)
            corr, ok = tr.correct(p0.u + c * tau, normal, max(abs(s_end), 1e-6))
            if not ok:
                break
        pc = _CurvePoint(corr, tr.tangent(corr.jac, tau), p0.s + c, tr.m)
        fc = test(pc, p0)
        if abs(fc) <= abs(best[1]):
            best = (pc, fc)
        if fc == 0.0:
            located = True
            break
        if (fc > 0) != (fb > 0):
            a, fa = b, fb
        else:
            fa = fa / 2
        b, fb = c, fc
        if abs(b - a) <= xtol * (1 + abs(s_end)):
            located = True
            break
    return best[0], best[1], located


def _special(tr, kind, crossed, test, p0, p1, index):
    pt, val, located = _locate(tr, test, p0, p1)
    lam = tr.lam(pt.u)
    return SpecialPoint(kind=kind, crossed=crossed,
                        values={nm: float(v) for nm, v in zip(tr.names, lam)},
                        y=pt.u[:tr.n_state].copy(), segment_states=tr.states(pt.u).copy(),
                        multipliers=pt.mu, test_value=float(val), index=index,
                        arclength=float(pt.s), located=located)


def _run(tr: _Tracer, p_start, bounds, step, max_steps, min_step, max_step, locate, progress,
         cos_min=0.9, growth=1.5):
    """The predictor-corrector loop along the curve (cf. `_continuation._run`)."""
    from ._progress import progress_bar as tqdm

    points = [p_start]
    specials = []
    tests = _tests(tr) if locate else []
    bar = tqdm(total=max_steps, initial=1, desc=f"{tr.kind} curve", unit="point",
               disable=not progress)
    h = step
    termination = "max_steps"
    lo = np.array([b[0] for b in bounds])
    hi = np.array([b[1] for b in bounds])
    j0 = tr.n + tr.k
    while len(points) < max_steps:
        p = points[-1]
        tau = p.tangent
        corr, ok = tr.correct(p.u + h * tau, tr.w2 * tau, max(h, 10 * min_step))
        if ok:
            t_new = tr.tangent(corr.jac, tau)
            ok = float(t_new @ (tr.w2 * tau)) >= cos_min or h <= min_step
        if not ok:
            if h <= min_step:
                termination = "min_step"
                break
            h = max(h / 2, min_step)
            continue
        lam = tr.lam(np.asarray(corr.u))
        out = (lam < lo) | (lam > hi)
        if np.any(out):
            # Land exactly on the first bound crossed (hyperplane lambda_j = bound) and stop.
            lam0 = tr.lam(p.u)
            bound = np.where(lam > hi, hi, lo)
            with np.errstate(divide="ignore", invalid="ignore"):
                fr = np.where(out, (bound - lam0) / (lam - lam0), np.inf)
            j = int(np.argmin(fr))
            u_pred = p.u + float(fr[j]) * (np.asarray(corr.u) - p.u)
            e = np.zeros_like(p.u)
            e[j0 + j] = 1.0
            u_pred[j0 + j] = bound[j]
            corr_b, ok_b = tr.correct(u_pred, e, max(h, 10 * min_step))
            termination = "bounds"
            if not ok_b:
                break
            corr, t_new = corr_b, tr.tangent(corr_b.jac, tau)
        q = _CurvePoint(corr, t_new, p.s + float((tr.w2 * tau) @ (np.asarray(corr.u) - p.u)),
                        tr.m)
        found = []
        for kind, crossed, test in tests:
            if (test(p, p) > 0) != (test(q, p) > 0):
                found.append(_special(tr, kind, crossed, test, p, q, len(points) - 1))
        specials.extend(sorted(found, key=lambda sp: sp.arclength))
        points.append(q)
        tr.set_border(q.A)
        bar.update(1)
        bar.set_postfix_str(", ".join(f"{nm} = {v:.6g}" for nm, v in zip(tr.names, tr.lam(q.u))),
                            refresh=False)
        if termination == "bounds":
            break
        if len(points) > 3 and tr.norm(q.u - points[0].u) < 0.5 * h and \
                float(q.tangent @ (tr.w2 * points[0].tangent)) > 0:
            termination = "closed"
            break
        # Step adaptation on the corrector's effort (optimistix's step count, which counts the
        # confirming evaluation too: the thresholds of `continuation`).
        if q.n_iter <= 4:
            h = min(h * growth, max_step)
        elif q.n_iter >= 7:
            h = max(h / growth, min_step)
    bar.close()
    return points, specials, termination


def _stable(mu, kind):
    """All multipliers inside the unit circle, the critical one (+1 on a fold curve, -1 on a
    period-doubling curve) left out."""
    mu = np.asarray(mu)
    keep = np.ones(mu.shape, bool)
    if kind in (FOLD, PERIOD_DOUBLING):
        target = 1.0 if kind == FOLD else -1.0
        keep[np.arange(mu.shape[0]), np.argmin(np.abs(mu - target), axis=1)] = False
    return np.all(np.where(keep, np.abs(mu) < 1, True), axis=1)


@eqx.filter_jit
def _test_matrix_at(model, options, u, kind: str, names: tuple, periods: int, m: int):
    n = model.n_state * m
    mod = replace_fields(model, names, u[n + _n_extra(kind):])
    lin = linearise(mod, options, u[:n].reshape(m, -1), periods)
    return _test_matrix(lin.jac_y, m, kind), lin.status


def _check_bounds(name, bounds, value, model):
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError) as e:
        raise ValueError(f"bounds for {name} = {bounds!r} must be a pair (low, high) of "
                         "numbers") from e
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"bounds for {name} = {bounds!r} are out of range; allowed: finite "
                         "low < high")
    dtype = jnp.result_type(getattr(model, name))
    for end in (lo, hi):
        try:
            checked_model(replace_fields(model, (name,), (jnp.asarray(end, dtype),)))
        except ValueError as e:
            raise ValueError(f"bounds for {name} = ({lo!r}, {hi!r}) reach outside its allowed "
                             f"range: {e}") from None
    if not lo <= value <= hi:
        raise ValueError(f"the starting value {name} = {value!r} lies outside its bounds "
                         f"({lo}, {hi})")
    return lo, hi


def bifurcation_curve(branch, point, param: str, *, bounds, step: float = 0.01,
                      max_steps: int = 200, min_step: float = 1e-6,
                      max_step: float | None = None, direction: int = +1,
                      branch_bounds=None, param_weights=(1.0, 1.0),
                      options: IntegrationOptions | None = None, rtol=None, atol=None,
                      solver=None, newton_tol: float | None = None,
                      max_corrector_iter: int = 12, root_finder=None, locate: bool = True,
                      progress: bool = True) -> BifurcationCurve:
    r"""Continue a fold, period doubling or grazing of `branch` in a second model field `param`.

    The located bifurcation `point` of `branch` (a one-parameter branch from
    `gearjax.continuation`, parameter $\lambda_1$ = `branch.param`) is followed in the plane
    $(\lambda_1, \lambda_2)$, $\lambda_2$ = `param`, by pseudo-arclength continuation of its
    defining system (see the module documentation): the orbit's multiple-shooting equations plus
    a multiplier at +1 (fold), at -1 (period doubling), or the grazing condition with its time on
    the orbit. Jacobians come from forward-mode AD through the exact flow; the orbit keeps the
    branch's shooting segments (use several for unstable orbits). Codimension-two points met on
    the way (cusps, fold-flip points, crossings with the other kinds of curve) are located and
    returned in `special_points`.

    **Arguments:**

    - `branch`: a `Branch` from `continuation` or `switch_branch`.
    - `point`: an index into `branch.bifurcations`, or a `BifurcationPoint` of kind `"fold"`,
      `"period_doubling"`, or a grazing kind `f"grazing_{name}"` of the model (`name` in
      `model.switching_names`; `"grazing_separation"`, `"grazing_back_flank"` for the one-mesh
      gear models).
    - `param`: the second parameter, a numeric scalar field of the model other than
      `branch.param`; its starting value is the branch model's.
    - `bounds`: `(low, high)` for `param`; the curve stops on reaching it (landing exactly on
      it), or on reaching `branch_bounds` for the first parameter (default: `branch.bounds`).
    - `step`, `max_steps`, `min_step`, `max_step`, `direction`: as in `continuation`
      (`direction = +1` starts towards increasing `param`).
    - `param_weights`: weights of the two parameters in the arclength metric (the state part
      has weight $1/m$ per component, the grazing phase weight 1).
    - `options`, `rtol`, `atol`, `solver`: the integration options (default: the branch's).
    - `newton_tol`: corrector tolerance (default: the branch's).
    - `max_corrector_iter`: Newton iterations per correction.
    - `root_finder`: the corrector's optimistix solver object (any root finder, least-squares
      solver or minimiser, e.g. `optx.Newton(rtol, atol)`; default: the branch's, else the
      package's `DampedNewton`), run by `optx.root_find` with forward-mode Jacobians (see
      `gearjax/_newton.py`); convergence is judged by the residual, as in `continuation`.
    - `locate`: locate codimension-two points.
    - `progress`: show a progress bar.

    **Returns:** a `BifurcationCurve`.
    """
    from ._continuation import BifurcationPoint, Branch, _check_param, _check_steps

    if not isinstance(branch, Branch):
        raise ValueError(f"branch must be a Branch (from continuation), got "
                         f"{type(branch).__name__}")
    bp = branch.bifurcations[point] if isinstance(point, (int, np.integer)) else point
    kinds = curve_kinds(branch.model)
    if not isinstance(bp, BifurcationPoint) or bp.kind not in kinds:
        raise ValueError(f"point = {getattr(bp, 'kind', bp)!r} cannot be continued; allowed: a "
                         f"BifurcationPoint (or its index in branch.bifurcations) of kind "
                         f"{', '.join(map(repr, kinds))}")
    model = checked_model(branch.model)
    _check_param(model, param)
    if param == branch.param:
        raise ValueError(f"param = {param!r} is the branch's own parameter; allowed: another "
                         "numeric field")
    if direction not in (1, -1):
        raise ValueError(f"direction = {direction!r}; allowed: +1 or -1")
    try:
        weights = tuple(float(w) for w in param_weights)
    except (TypeError, ValueError):
        weights = ()
    if len(weights) != 2 or not all(np.isfinite(w) and w > 0 for w in weights):
        raise ValueError(f"param_weights = {param_weights!r}; allowed: two positive numbers")
    max_step = _check_steps(step, max_steps, min_step, max_step)
    integration = merge_options(branch.options["integration"] if options is None else options,
                                solver=solver, rtol=rtol, atol=atol)
    tol = branch.options["newton_tol"] if newton_tol is None else newton_tol
    if not (isinstance(tol, (int, float)) and 0 < tol < 1):
        raise ValueError(f"newton_tol = {tol!r} is out of range; allowed: 0 < newton_tol < 1")
    if root_finder is None:
        root_finder = branch.options.get("root_finder")
    if root_finder is not None:
        check_root_finder(root_finder)
    names = (branch.param, param)
    lam2 = float(getattr(model, param))
    b1 = branch.bounds if branch_bounds is None else branch_bounds
    all_bounds = (_check_bounds(branch.param, b1, bp.param_value, model),
                  _check_bounds(param, bounds, lam2, model))
    kind = bp.kind
    m, periods = branch.segments, branch.periods
    tr = _Tracer(model, kind, names, periods, m, integration, tol, max_corrector_iter,
                 weights, root_finder)
    extra = []
    if _is_grazing(kind):
        nu = bp.param_value if branch.param == "nu" else float(model.nu)
        extra = [bp.time / (periods * 2 * np.pi / nu)]
    u0 = np.concatenate([np.asarray(bp.segment_states, float).reshape(-1), extra,
                         [bp.param_value, lam2]])
    A0, st = _test_matrix_at(model, tr.options, jnp.asarray(u0, tr.dtype), kind, names,
                             periods, m)
    if int(st) != Status.SUCCESS:
        raise ConvergenceError("bifurcation_curve: the orbit at the starting point could not be "
                               "integrated: " + status_message(st))
    tr.set_border(np.asarray(A0))
    e = np.zeros_like(u0)
    e[-1] = 1.0
    corr, ok = tr.correct(u0, e, 1e3 * (1 + np.max(np.abs(u0))))
    if not ok:
        why = ("integration failed: " + status_message(corr.status)
               if int(corr.status) != Status.SUCCESS else
               f"Newton did not converge (residual {float(corr.residual):.2e})")
        raise ConvergenceError(f"bifurcation_curve: could not correct the starting {kind} point "
                               f"at {branch.param} = {bp.param_value}, {param} = {lam2}: {why}")
    p0 = _CurvePoint(corr, tr.tangent(corr.jac, e) * direction, 0.0, m)
    tr.set_border(p0.A)
    points, specials, termination = _run(tr, p0, all_bounds, step, max_steps, min_step,
                                         max_step, locate, progress)
    U = np.stack([p.u for p in points])
    n = tr.n
    mu = np.stack([p.mu for p in points])
    values = {nm: U[:, n + tr.k + i].copy() for i, nm in enumerate(names)}
    grazing_times = None
    if tr.k:
        spans = periods * 2 * np.pi / (values["nu"] if "nu" in values else
                                       float(model.nu) * np.ones(len(points)))
        grazing_times = (U[:, n] - np.floor(U[:, n])) * spans
    settings = dict(point=dict(kind=kind, index=int(bp.index), param_value=bp.param_value),
                    step=step, max_steps=max_steps, min_step=min_step, max_step=max_step,
                    direction=direction, param_weights=weights, newton_tol=tol,
                    max_corrector_iter=max_corrector_iter,
                    root_finder=repr(root_finder) if root_finder is not None else None,
                    locate=locate)
    return BifurcationCurve(
        kind=kind, params=names, values=values, states=U[:, :tr.n_state].copy(),
        segment_states=U[:, :n].reshape(-1, m, tr.n_state), multipliers=mu,
        stable=_stable(mu, kind), grazing_times=grazing_times,
        arclength=np.array([p.s for p in points]), special_points=specials,
        termination=termination, model=model, periods=periods, segments=m,
        bounds=dict(zip(names, all_bounds)),
        provenance=provenance(model, integration, entry="bifurcation_curve", kind=kind,
                              params=list(names), bounds={k: list(v) for k, v in
                                                          zip(names, all_bounds)},
                              termination=termination, curve=settings))
