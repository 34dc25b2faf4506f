r"""Pseudo-arclength continuation of periodic orbits, with fold and period-doubling detection.

The unknowns are $z = (Y, \lambda)$: the multiple-shooting states $Y$ of a period-$p$ orbit
(see `_shooting.py`) and one numeric field $\lambda$ of the model. A branch is a curve
$R(Y, \lambda) = 0$. From a point $z_k$ with unit tangent $\tau_k$ (in the metric
$\langle a, b\rangle_W = a^\top W^2 b$, $W^2 = \mathrm{diag}(1/m, \dots, 1/m, w_\lambda^2)$),
the predictor is $z_k + h\tau_k$ and the corrector is Newton's method on

$$R(Y, \lambda) = 0, \qquad \langle \tau_k, z - z_k - h\tau_k\rangle_W = 0$$

(Keller's pseudo-arclength condition), which stays regular at folds, where $\partial R/\partial Y$
is singular. The new tangent solves the bordered system
$[\partial_Y R,\ \partial_\lambda R;\ (W^2\tau_k)^\top]\,\tau = (0, 1)$, normalised, which keeps
the orientation. All derivatives, $\partial_\lambda R$ included, come from forward-mode AD
through the flow; with $\lambda = \nu$ the period $2\pi p/\nu$ and the stiffness breakpoints move
with $\lambda$, which the flow differentiates exactly.

**Test functions** at every point: $\psi_{+} = \det(M - I)$ (a real multiplier through $+1$),
$\psi_{-} = \det(M + I)$ (a real multiplier through $-1$) and $\tau_\lambda$ (the parameter
component of the tangent). A sign change of $\psi_+$ with a sign change of $\tau_\lambda$ is a
*fold*, without one a *branch point*; a sign change of $\psi_-$ is a *period doubling*. (A
Neimark-Sacker bifurcation cannot occur in the damped two-state models: a complex pair has
$|\mu|^2 = \det M = e^{-2\zeta pT} < 1$. A model with more states can have one, a complex
pair crossing the unit circle; it is not located, but `Branch.stable` and the multipliers show
it.) Each one is located by a root solve along the branch:
Illinois false position in the arclength $s$ between the two bracketing points, the test function
being evaluated at the point re-corrected on the branch at every trial $s$, not interpolated.

**Grazing** of each of the model's switching functions (`model.switching_functions`, named by
`model.switching_names`): the minimum of each over the orbit's period is recorded at every point
(`Branch.grazing_tests`, one column per switching function); a sign change is a grazing of kind
`f"grazing_{name}"` (`"grazing_separation"`, `"grazing_back_flank"` for the one-mesh gear
models), located by Newton on the grazing system (`gearjax/_grazing.py`).

The state has `model.n_state` components, so $Y$ has $n m$ entries, $n$ = `n_state`.

**Branch switching** at a period doubling: the period-$2p$ branch leaves the period-$p$ branch
in the direction $(w, 0)$, $w$ the eigenvector of the multiplier $-1$ (propagated along the
$2m$ segments of the doubled orbit). `switch_branch` corrects the guess $Y^* + \epsilon w$ on
the hyperplane $\langle (w, 0), z - z^* - \epsilon(w, 0)\rangle = 0$ (the parameter free), checks
that the result is a genuine period-$2p$ orbit, and continues it.
"""

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._custom_types import Array, Float
from ._grazing import grazing_kinds, locate_grazing, orbit_minimum, switching_names
from ._integrate import check_count
from ._models._base import AbstractPiecewiseModel, checked_model
from ._newton import check_root_finder, root_solve
from ._options import IntegrationOptions, merge_options
from ._provenance import provenance
from ._shooting import (
    ConvergenceError,
    PeriodicOrbit,
    check_shooting_options,
    default_root_finder,
    failed_to_inf,
    floquet_multipliers,
    linearise,
    monodromy_from_blocks,
    scaled_tol,
    solver_name,
    with_parameter,
)
from ._status import Status, status_message

__all__ = ["BifurcationPoint", "Branch", "continuation", "switch_branch"]

FOLD = "fold"
PERIOD_DOUBLING = "period_doubling"
BRANCH_POINT = "branch_point"
GRAZING_SEPARATION = "grazing_separation"  # the one-mesh gear models' grazing kinds
GRAZING_BACK_FLANK = "grazing_back_flank"


@dataclasses.dataclass(frozen=True)
class BifurcationPoint:
    """A located bifurcation of a branch of periodic orbits (host-side record).

    **Fields:**

    - `kind`: `"fold"` (a multiplier through +1 with the parameter turning back),
      `"branch_point"` (a multiplier through +1, the parameter not turning back),
      `"period_doubling"` (a real multiplier through -1), or `f"grazing_{name}"` (the orbit
      touches the boundary of the model's switching function `name` tangentially, `name` one
      of `model.switching_names`): for the one-mesh gear models `"grazing_separation"` (the
      tooth-separation boundary $h_s = 0$: the onset of separation) and
      `"grazing_back_flank"` (the back-flank boundary $h_b = 0$: the onset of back-flank
      contact); see `gearjax/_grazing.py`.
    - `param`, `param_value`: the continuation parameter and its located value.
    - `y`: the orbit's state on the section at the bifurcation, shape `(n_state,)`.
    - `segment_states`: the shooting states there, shape `(m, n_state)`.
    - `multipliers`: the Floquet multipliers there (complex, decreasing modulus).
    - `test_value`: the test function at the located point, near zero: $\\det(M \\mp I)$, or
      for a grazing the minimum of the switching function over the orbit's period.
    - `index`: the bifurcation lies between branch points `index` and `index + 1`.
    - `eigenvector`: real eigenvector of the critical multiplier (unit 2-norm); NaN for a
      grazing.
    - `tangent`: the branch tangent $(Y, \\lambda)$ there.
    - `periods`: the period (in mesh periods) of the orbit that bifurcates.
    - `located`: whether the root solve converged (if not, `param_value` is the best bracket
      estimate).
    - `iterations`: root-solve iterations (each a Newton correction on the branch).
    - `arclength`: its pseudo-arclength along the branch (comparable with `Branch.arclength`).
    - `time`: for a grazing, the time $t^* \\in [0, pT)$ on the orbit where it touches the
      boundary; None otherwise.
    """

    kind: str
    param: str
    param_value: float
    y: np.ndarray
    segment_states: np.ndarray
    multipliers: np.ndarray
    test_value: float
    index: int
    eigenvector: np.ndarray
    tangent: np.ndarray
    periods: int
    located: bool
    iterations: int
    arclength: float
    time: float | None = None

    def __repr__(self):
        mu = ", ".join(f"{m.real:+.6f}{m.imag:+.6f}j" for m in self.multipliers)
        return (f"BifurcationPoint({self.kind}, {self.param}={self.param_value:.10g}, "
                f"y=({', '.join(f'{v:.6g}' for v in self.y)}), multipliers=[{mu}], "
                f"periods={self.periods}, located={self.located})")


@dataclasses.dataclass(frozen=True)
class Branch:
    """A continued branch of period-`periods` orbits (host-side numpy arrays, `n` points).

    **Fields:**

    - `param`: the continuation parameter (a field name of the model).
    - `params`: its values, `(n,)`.
    - `states`: orbit states on the section $t \\equiv 0 \\pmod{pT}$, `(n, n_state)`.
    - `segment_states`: shooting states, `(n, m, n_state)`.
    - `multipliers`: Floquet multipliers, `(n, n_state)` complex, decreasing modulus.
    - `stable`: `(n,)`, all $|\\mu| < 1$.
    - `arclength`: cumulative pseudo-arclength, `(n,)`.
    - `tangents`: unit tangents in $z = (Y, \\lambda)$, `(n, n_state m + 1)`.
    - `fold_test`, `pd_test`: $\\det(M - I)$ and $\\det(M + I)$, `(n,)`.
    - `residuals`, `newton_iters`: the corrector's final residual and its root finder's step
      count (optimistix's `num_steps`).
    - `grazing_tests`: `(n, n_switching)`, the minimum over each orbit's period of each of the
      model's switching functions, in the order of `model.switching_names` (for the one-mesh
      gear models tooth separation $h_s$, back-flank contact $h_b$): the orbit's clearance
      from each contact boundary, negative where it crosses it; a sign change is a grazing.
      None when `locate=False`.
    - `grazing_times`: `(n, n_switching)`, the times on the orbit where those minima are
      attained.
    - `bifurcations`: list of `BifurcationPoint`, in the order met along the branch.
    - `model`: the model (other parameters) of the branch; `periods`, `segments`, `bounds`.
    - `termination`: why the continuation stopped (`"bounds"`, `"max_steps"`, `"min_step"`,
      `"closed"`).
    - `options`: the continuation options (reused by `switch_branch`), a dict; its
      `"integration"` entry is the `IntegrationOptions` of the branch, its `"root_finder"`
      entry the corrector's optimistix solver (None: the default `DampedNewton`; the
      provenance records it by `repr`).
    - `provenance`: what made the branch (the model's fields, the integration options, the
      continuation's settings, package versions, backend, date), a JSON-serialisable dict,
      set by `continuation` and `switch_branch`.
    """

    param: str
    params: np.ndarray
    states: np.ndarray
    segment_states: np.ndarray
    multipliers: np.ndarray
    stable: np.ndarray
    arclength: np.ndarray
    tangents: np.ndarray
    fold_test: np.ndarray
    pd_test: np.ndarray
    residuals: np.ndarray
    newton_iters: np.ndarray
    bifurcations: list
    model: AbstractPiecewiseModel
    periods: int
    segments: int
    bounds: tuple
    termination: str
    options: dict
    provenance: dict | None = None
    grazing_tests: np.ndarray | None = None
    grazing_times: np.ndarray | None = None

    def __len__(self):
        return int(self.params.shape[0])

    def model_at(self, i: int) -> AbstractPiecewiseModel:
        """The model at point `i` of the branch."""
        return with_parameter(self.model, self.param,
                              jnp.asarray(self.params[i], jnp.result_type(self.model.nu)))

    def bifurcations_of(self, kind: str) -> list:
        """The located bifurcations of one kind."""
        return [b for b in self.bifurcations if b.kind == kind]


# ---------------------------------------------------------------------------------------------
# The jitted corrector


class _Correction(eqx.Module):
    z: Float[Array, " n1"]
    jac_y: Float[Array, "n n"]
    jac_p: Float[Array, " n"]
    monodromy: Float[Array, "n_state n_state"]
    blocks: Float[Array, "m n_state n_state"]
    residual: Float[Array, ""]
    n_iter: Array
    converged: Array
    status: Array


@eqx.filter_jit
def _correct(model, options, z_pred, normal, tol, max_dz, param: str, periods: int, m: int,
             max_iter: int, root_finder):
    r"""One `root_solve` of $[R(Y, \lambda);\ n^\top (z - z_{pred})] = 0$ from $z_{pred}$.

    Converged: the root finder succeeded within `max_iter` steps, $\|R\|_2 \le$
    `tol` $(1 + \max|Y|)$, $|n^\top(z - z_{pred})| \le$ `tol`, every integration succeeded at
    the returned point, and the returned point lies within `max_dz` of the predictor (else the
    predictor left the basin or jumped to another branch). The linearisation returned is the
    one at the returned point (`root_solve` reads it from the final state of a Gauss-Newton
    family solver, or evaluates it once more there).
    """
    n = model.n_state * m
    if root_finder is None:
        root_finder = default_root_finder(tol, n + 1)

    def jac(z, args):
        mod, opts, zp, nrm = args
        lin = failed_to_inf(linearise(mod, opts, z[:n].reshape(m, -1), periods, param, z[n],
                                       with_param=True))
        value = jnp.concatenate([lin.residual, jnp.dot(nrm, z - zp)[None]])
        J = jnp.concatenate(
            [jnp.concatenate([lin.jac_y, lin.jac_p[:, None]], axis=1), nrm[None]], axis=0)
        return value, J, (lin.blocks, lin.status)

    def fn(z, args):
        value, _, aux = jac(z, args)
        return value, aux

    def accept(z, value):
        return (jnp.linalg.norm(value[:n]) <= scaled_tol(tol, z[:n])) & (jnp.abs(value[n]) <= tol)

    sol = root_solve(fn, z_pred, root_finder, max_steps=max_iter, accept=accept,
                     args=(model, options, z_pred, normal), has_aux=True, jac=jac)
    blocks, status = sol.aux
    near = jnp.linalg.norm(sol.value - z_pred) <= max_dz
    converged = sol.converged & near & (status == Status.SUCCESS)
    M = monodromy_from_blocks(blocks)
    return _Correction(sol.value, sol.jacobian[:n, :n], sol.jacobian[:n, n], M, blocks,
                       jnp.linalg.norm(sol.residual[:n]), sol.num_steps, converged, status)


# ---------------------------------------------------------------------------------------------
# Host-side helpers


class _Point:
    """One accepted point of a branch (numpy)."""

    def __init__(self, corr: _Correction, tangent, s):
        self.z = np.asarray(corr.z)
        self.jac_y = np.asarray(corr.jac_y)
        self.jac_p = np.asarray(corr.jac_p)
        self.M = np.asarray(corr.monodromy)
        self.blocks = np.asarray(corr.blocks)
        self.residual = float(corr.residual)
        self.n_iter = int(corr.n_iter)
        self.mu = np.asarray(floquet_multipliers(jnp.asarray(self.M)))
        eye = np.eye(self.M.shape[0])
        self.fold = float(np.linalg.det(self.M - eye))
        self.pd = float(np.linalg.det(self.M + eye))
        self.tangent = tangent
        self.s = s


def _numeric_fields(model):
    out = []
    for f in dataclasses.fields(model):
        v = getattr(model, f.name, None)
        if isinstance(v, jax.Array) and v.shape == () and jnp.issubdtype(v.dtype, jnp.floating):
            out.append(f.name)
    return out


def _check_param(model, param):
    allowed = _numeric_fields(model)
    if not isinstance(param, str) or param not in allowed:
        raise ValueError(
            f"param = {param!r} is not a numeric scalar field of {type(model).__name__}; "
            f"allowed: {', '.join(repr(a) for a in allowed)}"
        )


class _Continuer:
    """Holds the static options of one continuation run and the jitted corrector's arguments."""

    def __init__(self, model, param, periods, m, options, newton_tol, max_corrector_iter,
                 param_weight, root_finder=None):
        self.model = model
        self.param = param
        self.periods = periods
        self.m = m
        self.options = options.for_span(periods / m)
        self.dtype = jnp.result_type(model.nu)
        self.tol = jnp.asarray(newton_tol, self.dtype)
        self.max_iter = int(max_corrector_iter)
        self.root_finder = root_finder
        self.n_state = model.n_state
        self.n = n = self.n_state * m
        self.names = switching_names(model)
        self.kinds = grazing_kinds(model)
        self.w2 = np.concatenate([np.full(n, 1.0 / m), [param_weight ** 2]])

    def correct(self, z_pred, normal, max_dz):
        corr = _correct(self.model, self.options, jnp.asarray(z_pred, self.dtype),
                        jnp.asarray(normal, self.dtype), self.tol,
                        jnp.asarray(max_dz, self.dtype), self.param, self.periods, self.m,
                        self.max_iter, self.root_finder)
        ok = bool(corr.converged) and int(corr.status) == Status.SUCCESS
        return corr, ok

    def norm(self, v):
        return math.sqrt(float(v @ (self.w2 * v)))

    def model_at(self, lam):
        return with_parameter(self.model, self.param, jnp.asarray(lam, self.dtype))

    def states(self, z):
        """The shooting states `(m, n_state)` in the unknowns `z`."""
        return z[:self.n].reshape(self.m, self.n_state)

    def grazing(self, p):
        """`(minima, times)`: the minimum over the orbit of point `p` of each switching function
        (in the order of `model.switching_names`) and where it is attained
        (`_grazing.orbit_minimum`), cached."""
        if getattr(p, "graze", None) is None:
            mod = self.model_at(p.z[self.n])
            Y = jnp.asarray(self.states(p.z), self.dtype)
            out = [orbit_minimum(mod, self.options, Y, self.periods, w)
                   for w in range(len(self.names))]
            p.graze = (np.array([float(o.value) for o in out]),
                       np.array([float(o.time) for o in out]))
        return p.graze

    def tangent(self, corr, border):
        """Unit tangent at `corr`, oriented so that its W-product with `border` is positive."""
        A = np.concatenate([np.concatenate([np.asarray(corr.jac_y),
                                            np.asarray(corr.jac_p)[:, None]], axis=1),
                            (self.w2 * border)[None]], axis=0)
        rhs = np.zeros(A.shape[0])
        rhs[-1] = 1.0
        t = np.linalg.solve(A, rhs)
        return t / self.norm(t)


def _locate(ct: _Continuer, kind, test, p0: _Point, p1: _Point, max_iter=60, xtol=1e-12):
    """Root of a test function along the branch between `p0` and `p1` (Illinois false position).

    The trial points are corrected onto the branch with the hyperplane of `p0`'s tangent.
    """
    tau = p0.tangent
    normal = ct.w2 * tau
    s_end = float(normal @ (p1.z - p0.z))
    a, fa = 0.0, test(p0, tau)
    b, fb = s_end, test(p1, tau)
    best = (p1, fb) if abs(fb) < abs(fa) else (p0, fa)
    located = False
    it = 0
    for it in range(1, max_iter + 1):
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        lo, hi = min(a, b), max(a, b)
        if not (lo < c < hi):
            c = 0.5 * (a + b)
        corr, ok = ct.correct(p0.z + c * tau, normal, max(abs(s_end), 1e-6))
        if not ok:
            # The corrector failed: fall back to bisection on the bracket.
            c = 0.5 * (a + b)
            corr, ok = ct.correct(p0.z + c * tau, normal, max(abs(s_end), 1e-6))
            if not ok:
                break
        pc = _Point(corr, ct.tangent(corr, tau), p0.s + c)
        fc = test(pc, tau)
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
    pt, fval = best
    M = pt.M
    target = 1.0 if kind in (FOLD, BRANCH_POINT) else -1.0
    evals, evecs = np.linalg.eig(M)
    j = int(np.argmin(np.abs(evals - target)))
    v = np.real(evecs[:, j])
    v = v / np.linalg.norm(v)
    n = ct.n
    return BifurcationPoint(
        kind=kind, param=ct.param, param_value=float(pt.z[n]),
        y=pt.z[:ct.n_state].copy(), segment_states=ct.states(pt.z).copy(),
        multipliers=pt.mu, test_value=float(fval if kind != FOLD else pt.fold), index=-1,
        eigenvector=v, tangent=pt.tangent, periods=ct.periods, located=located, iterations=it,
        arclength=float(pt.s),
    ), pt


def _locate_grazing(ct: _Continuer, which: int, p0: _Point, p1: _Point):
    """A grazing between branch points `p0` and `p1`: Newton on the grazing system
    $[R(Y, \\lambda); h; \\dot h] = 0$ in $(Y, s^*, \\lambda)$ (`_grazing.locate_grazing`) from
    the linear interpolation of the grazing test; if that fails, Illinois false position on
    the test along the branch (`_locate`)."""
    kind = ct.kinds[which]
    n = ct.n
    (g0, t0), (g1, t1) = ct.grazing(p0), ct.grazing(p1)
    a, b = float(g0[which]), float(g1[which])
    frac = a / (a - b) if a != b else 0.5
    z = p0.z + frac * (p1.z - p0.z)
    near = p0 if abs(a) <= abs(b) else p1
    t_near = float((t0 if near is p0 else t1)[which])
    s_guess = t_near / (ct.periods * float(ct.model_at(near.z[n]).period))
    w0 = np.concatenate([z[:n], [s_guess], [z[n]]])
    sol = locate_grazing(ct.model, ct.options, jnp.asarray(w0, ct.dtype), ct.param,
                         ct.periods, ct.m, which, ct.tol, ct.max_iter + 8, ct.root_finder)
    located = bool(sol.converged)
    pt = None
    if located:
        w = np.asarray(sol.w)
        e = np.zeros(n + 1)
        e[n] = 1.0
        z_loc = np.concatenate([w[:n], [w[n + 1]]])
        corr, ok = ct.correct(z_loc, e, max(ct.norm(p1.z - p0.z), 1e-6))
        if ok and min(p0.z[n], p1.z[n]) - 1e-9 <= float(corr.z[n]) <= max(p0.z[n], p1.z[n]) \
                + 1e-9:
            tau = ct.tangent(corr, p0.tangent)
            pt = _Point(corr, tau, p0.s + float((ct.w2 * p0.tangent) @ (np.asarray(corr.z)
                                                                            - p0.z)))
            iterations = int(sol.n_iter)
    if pt is None:
        def test(q, tau):
            del tau
            return float(ct.grazing(q)[0][which])

        bp, pt = _locate(ct, kind, test, p0, p1)
        located, iterations = bp.located, bp.iterations
    g, t = ct.grazing(pt)
    return BifurcationPoint(
        kind=kind, param=ct.param, param_value=float(pt.z[n]), y=pt.z[:ct.n_state].copy(),
        segment_states=ct.states(pt.z).copy(), multipliers=pt.mu,
        test_value=float(g[which]), index=-1, eigenvector=np.full(ct.n_state, np.nan),
        tangent=pt.tangent, periods=ct.periods, located=located, iterations=iterations,
        arclength=float(pt.s), time=float(t[which]))


def _fold_test(p, tau):
    del tau
    return p.fold


def _pd_test(p, tau):
    del tau
    return p.pd


def _run(ct: _Continuer, p_start: _Point, bounds, step, max_steps, min_step, max_step, locate,
         progress=False, cos_min=0.9, growth=1.5):
    """The predictor-corrector loop from an accepted first point with its tangent."""
    from ._progress import progress_bar as tqdm

    n = ct.n
    lo, hi = bounds
    points = [p_start]
    bar = tqdm(total=max_steps, initial=1, desc="continuation", unit="point",
               disable=not progress)
    bifs = []
    h = step
    termination = "max_steps"
    while len(points) < max_steps:
        p = points[-1]
        tau = p.tangent
        corr, ok = ct.correct(p.z + h * tau, ct.w2 * tau, max(h, 10 * min_step))
        if ok:
            t_new = ct.tangent(corr, tau)
            ok = float(t_new @ (ct.w2 * tau)) >= cos_min or h <= min_step
        if not ok:
            if h <= min_step:
                termination = "min_step"
                break
            h = max(h / 2, min_step)
            continue
        lam = float(corr.z[n])
        if not (lo <= lam <= hi):
            # Land exactly on the bound (hyperplane lambda = bound) and stop.
            bound = hi if lam > hi else lo
            z_pred = np.asarray(p.z + h * tau)
            frac = (bound - p.z[n]) / (z_pred[n] - p.z[n])
            z_pred = p.z + frac * h * tau
            e = np.zeros(n + 1)
            e[n] = 1.0
            corr_b, ok_b = ct.correct(z_pred, e, max(h, 10 * min_step))
            termination = "bounds"
            if not ok_b:
                break
            corr, t_new = corr_b, ct.tangent(corr_b, tau)
        q = _Point(corr, t_new, p.s + float((ct.w2 * tau) @ (np.asarray(corr.z) - p.z)))
        # Bifurcation detection between p and q.
        if locate:
            fold_change = (p.fold > 0) != (q.fold > 0)
            turn = (p.tangent[n] > 0) != (q.tangent[n] > 0)
            found = []
            if fold_change:
                kind = FOLD if turn else BRANCH_POINT
                bp, _ = _locate(ct, kind, _fold_test, p, q)
                found.append(dataclasses.replace(bp, index=len(points) - 1))
            if (p.pd > 0) != (q.pd > 0):
                bp, _ = _locate(ct, PERIOD_DOUBLING, _pd_test, p, q)
                found.append(dataclasses.replace(bp, index=len(points) - 1))
            (gp, _), (gq, _) = ct.grazing(p), ct.grazing(q)
            for which in range(len(ct.names)):
                if (gp[which] > 0) != (gq[which] > 0):
                    bp = _locate_grazing(ct, which, p, q)
                    found.append(dataclasses.replace(bp, index=len(points) - 1))
            bifs.extend(sorted(found, key=lambda b: b.arclength))
        points.append(q)
        bar.update(1)
        bar.set_postfix_str(f"{ct.param} = {float(q.z[n]):.6g}", refresh=False)
        if termination == "bounds":
            break
        # Closed branch (an isola, or a period-2p branch that came back onto itself).
        if len(points) > 3 and ct.norm(q.z - points[0].z) < 0.5 * h and \
                float(q.tangent @ (ct.w2 * points[0].tangent)) > 0:
            termination = "closed"
            break
        # Step adaptation on the corrector's effort (`n_iter`: optimistix steps, the evaluation
        # at the predictor and the final Cauchy-test one included).
        if q.n_iter <= 4:
            h = min(h * growth, max_step)
        elif q.n_iter >= 7:
            h = max(h / growth, min_step)
    bar.close()
    return points, bifs, termination


def _to_branch(ct, points, bifs, bounds, termination, options, entry="continuation"):
    n = ct.n
    locate = options.get("locate", True)
    Z = np.stack([p.z for p in points])
    mu = np.stack([p.mu for p in points])
    return Branch(
        param=ct.param,
        params=Z[:, n].copy(),
        states=Z[:, :ct.n_state].copy(),
        segment_states=Z[:, :n].reshape(-1, ct.m, ct.n_state),
        multipliers=mu,
        stable=np.all(np.abs(mu) < 1, axis=1),
        arclength=np.array([p.s for p in points]),
        tangents=np.stack([p.tangent for p in points]),
        fold_test=np.array([p.fold for p in points]),
        pd_test=np.array([p.pd for p in points]),
        residuals=np.array([p.residual for p in points]),
        newton_iters=np.array([p.n_iter for p in points]),
        grazing_tests=np.stack([ct.grazing(p)[0] for p in points]) if locate else None,
        grazing_times=np.stack([ct.grazing(p)[1] for p in points]) if locate else None,
        bifurcations=bifs,
        model=ct.model,
        periods=ct.periods,
        segments=ct.m,
        bounds=tuple(bounds),
        termination=termination,
        options=options,
        provenance=provenance(
            ct.model, options["integration"], entry=entry, param=ct.param, periods=ct.periods,
            segments=ct.m, bounds=bounds, termination=termination,
            continuation={k: (solver_name(v, options["newton_tol"], ct.n + 1)
                              if k == "root_finder" else v)
                          for k, v in options.items() if k != "integration"}),
    )


def _check_bounds(bounds, lam0, param, model):
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError) as e:
        raise ValueError(f"bounds = {bounds!r} must be a pair (low, high) of numbers") from e
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise ValueError(f"bounds = {bounds!r} is out of range; allowed: finite low < high")
    # The branch stays within the bounds: both must lie in the parameter's allowed range (the
    # model's own check, as at every entry point).
    dtype = jnp.result_type(getattr(model, param))
    for end in (lo, hi):
        try:
            checked_model(with_parameter(model, param, jnp.asarray(end, dtype)))
        except ValueError as e:
            raise ValueError(f"bounds = ({lo!r}, {hi!r}) for {param} reach outside its allowed "
                             f"range: {e}") from None
    if not (lo <= lam0 <= hi):
        raise ValueError(
            f"the starting value {param} = {lam0!r} lies outside bounds = ({lo}, {hi})")
    return lo, hi


def _check_steps(step, max_steps, min_step, max_step):
    if max_step is None:
        max_step = 20 * step
    for name, val in (("step", step), ("min_step", min_step), ("max_step", max_step)):
        if not (isinstance(val, (int, float)) and np.isfinite(val) and val > 0):
            raise ValueError(f"{name} = {val!r} is out of range; allowed: a positive number")
    if not min_step <= step <= max_step:
        raise ValueError(
            f"step sizes must satisfy min_step <= step <= max_step; got {min_step}, {step}, "
            f"{max_step}")
    check_count("max_steps", max_steps)
    return float(max_step)


def continuation(model: AbstractPiecewiseModel, param: str, orbit: PeriodicOrbit, bounds, *,
                 step: float = 0.01, max_steps: int = 200, min_step: float = 1e-6,
                 max_step: float | None = None, direction: int = +1, param_weight: float = 1.0,
                 options: IntegrationOptions | None = None, rtol=None, atol=None, solver=None,
                 newton_tol: float = 1e-8, max_corrector_iter: int = 8, root_finder=None,
                 locate: bool = True, max_solver_steps=None, max_segments=None,
                 refine_events=None, progress: bool = True) -> Branch:
    r"""Pseudo-arclength continuation of a periodic orbit in one numeric model parameter.

    Follows the branch of period-`orbit.periods` orbits through `orbit` in the parameter
    `param` (any scalar array field of the model: `"nu"`, `"B"`, `"zeta"`, `"eta"`, ...),
    through folds, recording per point the parameter, the orbit state, the Floquet multipliers
    and stability; detects folds and period doublings and locates each by a root solve along
    the branch (see the module documentation and `docs/shooting.md`).

    **Arguments:**

    - `model`: the model; its value of `param` is the starting value (the orbit's states are
      re-corrected there first, so `orbit` may come from a nearby parameter).
    - `param`: the field name of the continuation parameter.
    - `orbit`: a `PeriodicOrbit` (its `segment_states`, `periods`, `segments` are used).
    - `bounds`: `(low, high)`; the continuation stops on reaching either (landing exactly on it).
    - `step`: initial pseudo-arclength step $h$ (in the metric of `param_weight`).
    - `max_steps`: maximum number of branch points.
    - `min_step`, `max_step`: limits of the adaptive step (default `max_step = 20 * step`).
      The step grows by 1.5 after a corrector that took at most 4 optimistix steps (the
      evaluation at the predictor, two Newton steps and the final one of the Cauchy test),
      shrinks by 1.5 after one that took 7 or more, and is halved on a failed correction
      (including one that ended further than the step from the predictor) or when the
      tangent turns by more than ~25 degrees in one step.
    - `direction`: `+1` to start towards increasing `param`, `-1` towards decreasing.
    - `param_weight`: weight $w_\lambda$ of the parameter in the arclength metric (the state
      part has weight $1/m$ per component, for every one of the model's `n_state` states).
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`: Tsit5 at
      rtol = atol = 1e-9), as in `gearjax.flow`.
    - `rtol`, `atol`, `solver`, `max_solver_steps` (the flow's `max_steps`; `max_steps` here
      counts branch points), `max_segments`, `refine_events`: shorthands that override the
      fields of `options` (None: from `options`).
    - `newton_tol`: corrector tolerance (residual $\le$ `newton_tol` $(1 + \max|Y|)$, and the
      arclength condition to `newton_tol`).
    - `max_corrector_iter`: the corrector's step budget (optimistix's `max_steps`: every
      evaluation of the bordered system with its Jacobian counts, the one at the predictor
      and line-search trials included).
    - `root_finder`: the corrector's optimistix solver object (any root finder,
      least-squares solver or minimiser, as in `find_periodic_orbit`); None:
      `gearjax.DampedNewton` built from `newton_tol`. Recorded in `Branch.options` (the
      object; its `repr` in the provenance) and reused by `switch_branch`.
    - `locate`: locate bifurcations by root solves (else only the branch is computed): folds,
      branch points, period doublings, and a grazing of each of the model's switching
      functions (kinds `f"grazing_{name}"`, `name` in `model.switching_names`).
    - `progress`: show a tqdm progress bar (on stderr) of the branch points found out of
      `max_steps`, with the current parameter value, as `gearjax.sweep` does (default True).

    **Returns:** a `Branch` with its `bifurcations` (a list of `BifurcationPoint`).

    The model is checked first (`model.check()`, as at every entry point), and so are both
    `bounds`: a bound outside the parameter's allowed range (e.g. `zeta < 0`) is refused with
    the model's message.
    """
    model = checked_model(model)
    _check_param(model, param)
    if not isinstance(orbit, PeriodicOrbit):
        raise ValueError(f"orbit must be a PeriodicOrbit (from find_periodic_orbit), got "
                         f"{type(orbit).__name__}")
    if direction not in (1, -1):
        raise ValueError(f"direction = {direction!r}; allowed: +1 or -1")
    if not (isinstance(param_weight, (int, float)) and param_weight > 0):
        raise ValueError(f"param_weight = {param_weight!r}; allowed: a positive number")
    integration = merge_options(options, solver=solver, rtol=rtol, atol=atol,
                                max_steps=max_solver_steps, max_segments=max_segments,
                                refine_events=refine_events)
    periods, m = orbit.periods, orbit.segments
    check_count("max_corrector_iter", max_corrector_iter)
    check_shooting_options(periods, m, newton_tol, max_corrector_iter, integration)
    if root_finder is not None:
        check_root_finder(root_finder)
    max_step = _check_steps(step, max_steps, min_step, max_step)
    lam0 = float(getattr(model, param))
    bounds = _check_bounds(bounds, lam0, param, model)
    record = dict(step=step, max_steps=max_steps, min_step=min_step, max_step=max_step,
                  param_weight=param_weight, newton_tol=newton_tol,
                  max_corrector_iter=max_corrector_iter, root_finder=root_finder, locate=locate,
                  integration=integration)
    if np.shape(orbit.segment_states) != (m, model.n_state):
        raise ValueError(f"orbit has segment states of shape {np.shape(orbit.segment_states)}; "
                         f"allowed: (segments, n_state) = ({m}, {model.n_state}), an orbit of "
                         f"this model ({type(model).__name__})")
    ct = _Continuer(model, param, periods, m, integration, newton_tol, max_corrector_iter,
                    param_weight, root_finder)
    n = ct.n
    z0 = np.concatenate([np.asarray(orbit.segment_states, float).reshape(-1), [lam0]])
    e = np.zeros(n + 1)
    e[n] = 1.0
    corr, ok = ct.correct(z0, e, 1e3 * (1 + np.max(np.abs(z0))))
    if not ok:
        why = ("integration failed: " + status_message(corr.status)
               if int(corr.status) != Status.SUCCESS else
               f"Newton did not converge (residual {float(corr.residual):.2e})")
        raise ConvergenceError(
            f"continuation: could not correct the starting orbit at {param} = {lam0}: {why}")
    t0 = ct.tangent(corr, e)
    t0 = t0 * direction  # `e` border makes t0[n] > 0
    p0 = _Point(corr, t0, 0.0)
    points, bifs, termination = _run(ct, p0, bounds, step, max_steps, min_step, max_step,
                                     locate, progress)
    return _to_branch(ct, points, bifs, bounds, termination, record)


# The options of `continuation` that `switch_branch` takes by keyword besides its own.
_SWITCH_OPTIONS = ("min_step", "max_step", "param_weight", "newton_tol", "max_corrector_iter",
                   "root_finder", "locate")


def _doubled_direction(bp: BifurcationPoint, blocks, m):
    """The critical eigenvector propagated along the 2m segments of the doubled orbit."""
    w = [bp.eigenvector]
    for i in range(2 * m - 1):
        w.append(blocks[i % m] @ w[-1])
    W = np.stack(w)
    return W / np.linalg.norm(W)


def switch_branch(branch: Branch, bifurcation, *, eps: float | None = None, bounds=None,
                  step: float | None = None, max_steps: int | None = None,
                  direction: int = +1, options: IntegrationOptions | None = None, rtol=None,
                  atol=None, solver=None, max_solver_steps=None, max_segments=None,
                  refine_events=None, progress: bool = True,
                  **continuation_options) -> Branch:
    r"""Switch from a period doubling of `branch` onto the period-doubled branch and continue it.

    The period-$2p$ orbit near the period doubling $(Y^*, \lambda^*)$ is
    $Y^* + \epsilon w + O(\epsilon^2)$ at $\lambda = \lambda^* + O(\epsilon^2)$, $w$ the
    eigenvector of the multiplier $-1$ (on the $2m$ segments of the doubled orbit, $w$
    propagated by the segment transition matrices). The guess is corrected by Newton on the
    period-$2p$ shooting system with the hyperplane $\langle w, Y - Y^* - \epsilon w\rangle = 0$
    (the parameter free), checked to be a genuine period-$2p$ orbit (its two halves differ), and
    continued with `continuation`'s algorithm.

    **Arguments:**

    - `branch`: a `Branch` from `continuation`.
    - `bifurcation`: the index into `branch.bifurcations` of a period doubling, or the
      `BifurcationPoint` itself.
    - `eps`: size of the initial offset along $w$ (default `1e-2 * (1 + max|y*|)`).
    - `bounds`, `step`, `max_steps`: as in `continuation` (default: those of `branch`).
    - `direction`: `+1` to follow the half-branch on the $+w$ side, `-1` the $-w$ side
      (the two are the same orbit shifted by one mesh period).
    - `options`: an `IntegrationOptions` (default: the branch's, `branch.options
      ["integration"]`).
    - `rtol`, `atol`, `solver`, `max_solver_steps`, `max_segments`, `refine_events`:
      shorthands that override the fields of `options` (None: from `options`), as in
      `continuation`.
    - `**continuation_options`: other options of `continuation` (`min_step`, `max_step`,
      `param_weight`, `newton_tol`, `max_corrector_iter`, `root_finder`, `locate`; default:
      those of `branch`, so the branch's root finder corrects the doubled orbit too).
    - `progress`: show a progress bar, as in `continuation` (default True).

    **Returns:** the period-$2p$ `Branch` (with `2m` segments). The bounds are checked
    against the parameter's allowed range, as in `continuation`.
    """
    bp = branch.bifurcations[bifurcation] if isinstance(bifurcation, (int, np.integer)) \
        else bifurcation
    if not isinstance(bp, BifurcationPoint) or bp.kind != PERIOD_DOUBLING:
        raise ValueError(
            f"switch_branch needs a period-doubling point; got {getattr(bp, 'kind', bp)!r}")
    opts = dict(branch.options)
    unknown = sorted(set(continuation_options) - set(_SWITCH_OPTIONS))
    if unknown:
        raise ValueError(f"switch_branch got {', '.join(map(repr, unknown))}, which is not an "
                         f"option; allowed: {', '.join(_SWITCH_OPTIONS)} and the integration "
                         "options (options, rtol, atol, solver, max_solver_steps, "
                         "max_segments, refine_events)")
    opts.update(continuation_options)
    opts.setdefault("root_finder", None)
    if opts["root_finder"] is not None:
        check_root_finder(opts["root_finder"])
    opts["integration"] = merge_options(
        branch.options["integration"] if options is None else options, solver=solver,
        rtol=rtol, atol=atol, max_steps=max_solver_steps, max_segments=max_segments,
        refine_events=refine_events)
    if step is not None:
        opts["step"] = step
    if max_steps is not None:
        opts["max_steps"] = max_steps
    if bounds is None:
        bounds = branch.bounds
    if direction not in (1, -1):
        raise ValueError(f"direction = {direction!r}; allowed: +1 or -1")
    max_step = _check_steps(opts["step"], opts["max_steps"], opts["min_step"],
                            opts.get("max_step"))
    m1 = branch.segments
    periods, m = 2 * branch.periods, 2 * m1
    ct = _Continuer(branch.model, branch.param, periods, m, opts["integration"],
                    opts["newton_tol"],
                    opts["max_corrector_iter"], opts["param_weight"], opts["root_finder"])
    lam = bp.param_value
    bounds = _check_bounds(bounds, lam, branch.param, checked_model(branch.model))
    # Segment transition matrices at the bifurcation, for the period-p system.
    ct1 = _Continuer(branch.model, branch.param, branch.periods, m1, opts["integration"],
                     opts["newton_tol"], opts["max_corrector_iter"], opts["param_weight"],
                     opts["root_finder"])
    z1 = np.concatenate([bp.segment_states.reshape(-1), [lam]])
    e1 = np.zeros(ct1.n + 1)
    e1[-1] = 1.0
    c1, ok = ct1.correct(z1, e1, 1.0)
    if not ok:
        raise ConvergenceError("switch_branch: could not re-correct the period-doubling point")
    W = _doubled_direction(bp, np.asarray(c1.blocks), m1) * direction
    Ybase = np.tile(ct1.states(np.asarray(c1.z)), (2, 1))
    scale = 1 + float(np.max(np.abs(Ybase)))
    if eps is None:
        eps = 1e-2 * scale
    # `W` is unit in the Euclidean norm over all 2m states; eps is the size of the offset of one
    # state, so scale by sqrt(m) (W-metric weight 1/m per component).
    dirn = np.concatenate([W.reshape(-1) * math.sqrt(m), [0.0]])
    dirn = dirn / ct.norm(dirn)
    z_base = np.concatenate([Ybase.reshape(-1), [lam]])
    z_pred = z_base + eps * dirn
    normal = ct.w2 * dirn
    corr, ok = ct.correct(z_pred, normal, 10 * eps)
    if not ok:
        raise ConvergenceError(
            f"switch_branch: Newton for the period-{periods} orbit near {branch.param} = "
            f"{lam:.8g} did not converge (eps = {eps:g}); try another eps")
    Y2 = ct.states(np.asarray(corr.z))
    gap = float(np.max(np.abs(Y2[:m1] - Y2[m1:])))
    if gap < 0.1 * eps:
        raise ConvergenceError(
            f"switch_branch: Newton returned to the period-{branch.periods} orbit (halves "
            f"differ by {gap:.2e}); try a larger eps")
    t0 = ct.tangent(corr, dirn)
    p0 = _Point(corr, t0, 0.0)
    points, bifs, termination = _run(ct, p0, bounds, opts["step"], opts["max_steps"],
                                     opts["min_step"], max_step, opts["locate"], progress)
    opts["max_step"] = max_step
    return _to_branch(ct, points, bifs, bounds, termination, opts, "switch_branch")

