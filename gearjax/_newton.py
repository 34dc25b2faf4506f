r"""The package's one Newton entry point: root finding through optimistix, forward-mode Jacobians.

Shooting (`_shooting.py`), the continuation corrector (`_continuation.py`) and the curves of
`_curves.py` all solve a square system $F(y) = 0$ whose evaluation integrates the gear flow.
`root_solve` hands it to any optimistix root finder, least-squares solver or minimiser
(`optx.root_find(..., throw=False)`) and returns a `RootSolution`: the solution, the residual
and the Jacobian *at the solution*, a convergence flag and the step count.

**Forward mode only, one Jacobian per step.** The flow is a `lax.while_loop` (event location,
adaptive steps), which has no reverse mode; optimistix's Newton-type solvers differentiate
`fn` with `jax.linearize`, which does work through a `while_loop` but by partial evaluation:
the linearised function re-runs the whole loop, primal and tangent, for every direction it is
applied to, and it cannot be transposed (so `optx.Dogleg`, `optx.BFGS`, `options={"jac":
"bwd"}` fail on it). `root_solve` therefore gives `fn` a custom JVP whose tangent is a matrix
product with the Jacobian `jac(y)`, computed once per evaluation by `jax.jacfwd` (or by the
caller's own structured forward-mode Jacobian, e.g. the per-segment transition matrices of
multiple shooting). Every optimistix solver then sees an ordinary differentiable function:
`jax.linearize` costs one `jac` call, the linear map is transposable, and reverse-mode solvers
work too. (Measured costs in `docs/shooting.md`, section "Newton: optimistix".) The derivative
of the solution in `args` (optimistix's `ImplicitAdjoint`) is a product with the dense
Jacobian of the residual in the differentiated leaves of `args`, by forward mode; with the
matrices held constant the whole JVP is linear in the tangents, so reverse mode through the
implicit adjoint works as well (`gearjax.steady_state`, `docs/sensitivity.md`).

**Convergence** is `result == successful` (optimistix's own termination: its Cauchy test on the
step and the residual, within `max_steps`) *and* the caller's `accept(y, f)` test on the
residual at the returned point (e.g. $\|F\|_2 \le \mathrm{tol}\,(1 + \max|y|)$). A solve that
runs out of steps or diverges is reported by `converged = False`, never raised.
"""

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import optimistix as optx

from ._custom_types import Array, Bool, Float, Int

__all__ = ["DampedNewton", "RootSolution", "check_root_finder", "root_solve"]


def _silent(**kwargs):
    del kwargs


class _SearchState(eqx.Module):
    step_size: Float[Array, ""]


class ResidualArmijo(optx.AbstractSearch):
    r"""Backtracking Armijo on $\tfrac12\|F\|^2$ that also accepts any trial whose residual is
    already below `atol` (max-norm).

    At the integration's noise floor the residual cannot decrease any more, so a pure Armijo
    search rejects every confirming step and the solve runs out of steps without ever passing
    optimistix's Cauchy test; a trial inside the tolerance is a solution and is accepted.
    """

    atol: float
    slope: float = 1e-4
    decrease_factor: float = 0.5

    def init(self, y, f_info_struct):
        del y, f_info_struct
        return _SearchState(jnp.array(1.0))

    def step(self, first_step, y, y_eval, f_info, f_eval_info, state):
        y_diff = jax.tree_util.tree_map(lambda a, b: a - b, y_eval, y)
        predicted = f_info.compute_grad_dot(y_diff)
        decrease = f_eval_info.as_min() - f_info.as_min()
        armijo = (decrease <= self.slope * predicted) & (predicted <= 0)
        small = optx.max_norm(f_eval_info.residual) < self.atol
        accept = first_step | armijo | small
        step_size = jnp.where(accept, 1.0, self.decrease_factor * state.step_size)
        step_size = step_size.astype(state.step_size.dtype)
        return step_size, accept, optx.RESULTS.successful, _SearchState(step_size)


class DampedNewton(optx.AbstractGaussNewton):
    r"""Newton's method with a backtracking (Armijo) line search: gearjax's default root finder.

    Each step solves $J\,\delta = -F$ (a QR solve, so a singular $J$ gives the least-squares
    step instead of a failure) and halves the step until
    $\tfrac12\|F(y + \alpha\delta)\|^2 \le (1 - 2c\alpha)\,\tfrac12\|F(y)\|^2$, $c$ = `slope`
    (a failed integration gives $F = \infty$, so it is a rejected trial), or until the trial's
    residual is below `atol` (a trial at the integration's noise floor is a solution even when
    it does not decrease the residual). Every trial costs one function evaluation with its
    Jacobian and counts as one optimistix step. It is `optx.AbstractGaussNewton` with
    `optx.NewtonDescent` and that search, so for a square system it is Newton's method; it
    stops on optimistix's Cauchy test (the last accepted step is below `atol + rtol * |y|`
    and the residual below `atol`, in `norm`).

    **Arguments:**

    - `rtol`, `atol`: the termination tolerances.
    - `norm`: the norm of the termination test (default `optx.max_norm`).
    - `slope`: the Armijo constant $c \in (0, 1)$ (default `1e-4`, the classical value: any
      real decrease is accepted).
    - `linear_solver`: the lineax solver of the Newton system (default
      `lx.AutoLinearSolver(well_posed=None)`, QR).
    """

    rtol: float
    atol: float
    norm: Callable
    descent: optx.NewtonDescent
    search: ResidualArmijo
    verbose: Callable

    def __init__(self, rtol: float, atol: float, norm: Callable = optx.max_norm,
                 slope: float = 1e-4,
                 linear_solver: lx.AbstractLinearSolver = lx.AutoLinearSolver(well_posed=None)):
        self.rtol = rtol
        self.atol = atol
        self.norm = norm
        self.descent = optx.NewtonDescent(linear_solver=linear_solver)
        self.search = ResidualArmijo(atol=atol, slope=slope)
        self.verbose = _silent


_SOLVER_TYPES = (optx.AbstractRootFinder, optx.AbstractLeastSquaresSolver, optx.AbstractMinimiser)


def check_root_finder(root_finder, name: str = "root_finder"):
    """`root_finder` unchanged if it is an optimistix solver object, else a ValueError."""
    if not isinstance(root_finder, _SOLVER_TYPES):
        raise ValueError(
            f"{name} = {root_finder!r} is not an optimistix solver; allowed: None (the default "
            "gearjax.DampedNewton) or an instance of optx.AbstractRootFinder (e.g. "
            "optx.Newton), optx.AbstractLeastSquaresSolver (e.g. optx.LevenbergMarquardt, "
            "optx.GaussNewton, optx.Dogleg) or optx.AbstractMinimiser")
    return root_finder


class RootSolution(eqx.Module):
    """The result of `root_solve`.

    **Fields:**

    - `value`: the returned point $y$.
    - `residual`: $F(y)$ at that point.
    - `jacobian`: $\\partial F/\\partial y$ there, shape `(F.size, y.size)`.
    - `aux`: the auxiliary output of `fn` there (None without `has_aux`).
    - `converged`: optimistix reports success and `accept(y, F(y))` holds.
    - `result`: optimistix's `RESULTS` of the solve.
    - `num_steps`: optimistix's step count (`sol.stats["num_steps"]`; for the Gauss-Newton
      family every trial point of the line search or trust region is a step).
    - `residual_norm`: $\\|F(y)\\|_2$.
    """

    value: Any
    residual: Float[Array, " n"]
    jacobian: Float[Array, "n k"]
    aux: Any
    converged: Bool[Array, ""]
    result: optx.RESULTS
    num_steps: Int[Array, ""]
    residual_norm: Float[Array, ""]


def _with_jacobian(fn, jac, static_args, value_fn=None):
    """`fn(y, args) -> (f, aux)` whose JVP in `y` is the product with `jac(y, args)`.

    `args` is the array part of the caller's `args` (`static_args` the rest). A derivative
    with respect to `args` (optimistix's implicit adjoint, a user differentiating the solve)
    is the product with the dense Jacobian of `value_fn` (default: `fn`'s value) in the
    perturbed leaves of `args` only (symbolic zeros tell which), computed by `jax.jacfwd`
    when asked for. Both products are linear in the tangents with matrices computed from the
    primals, so the JVP is transposable: reverse mode (`jax.grad`, `jax.vjp`) through the
    implicit adjoint works although the flow (a `lax.while_loop`) has none.
    """
    if value_fn is None:
        def value_fn(y, a):
            return fn(y, a)[0]

    def tangent(J, y, dyn, ty, tdyn):
        t_value = None if _is_zero(ty) else J @ ty
        t_args = dense_tangent(lambda d: value_fn(y, eqx.combine(d, static_args)), dyn, tdyn)
        if t_args is not None:
            t_value = t_args if t_value is None else t_value + t_args
        return t_value

    @jax.custom_jvp
    def attach(value, J, y, dyn):
        # `value` = F(y) computed already; the derivative in (y, dyn) is that of F, by the
        # same products (F is not evaluated again).
        del J, y, dyn
        return value

    def attach_jvp(primals, tangents):
        value, J, y, dyn = primals
        _, _, ty, tdyn = tangents
        t_value = tangent(J, y, dyn, ty, tdyn)
        return value, jnp.zeros_like(value) if t_value is None else t_value

    attach.defjvp(attach_jvp, symbolic_zeros=True)

    @jax.custom_jvp
    def f(y, dyn):
        return fn(y, eqx.combine(dyn, static_args))

    def f_jvp(primals, tangents):
        y, dyn = primals
        ty, tdyn = tangents
        value, J, aux = jac(y, eqx.combine(dyn, static_args))
        # The matrices are held constant and the primal outputs carry their derivative through
        # `attach`, never through `jac`'s flow: optimistix's implicit adjoint of a
        # least-squares solve differentiates the gradient J^T F once more (its extra term
        # (dJ) F vanishes at a root), and a derivative through the flow's `while_loop` could
        # not be transposed. So derivatives of the solve are first order, and transposable.
        J = jax.lax.stop_gradient(J)
        aux = jax.tree_util.tree_map(_stop_inexact, aux)
        value = attach(jax.lax.stop_gradient(value), J, y, dyn)
        t_value = tangent(J, y, dyn, ty, tdyn)
        if t_value is None:
            t_value = jnp.zeros_like(value)
        return (value, aux), (t_value, jax.tree_util.tree_map(_zero_tangent, aux))

    f.defjvp(f_jvp, symbolic_zeros=True)
    return f


def _stop_inexact(x):
    return jax.lax.stop_gradient(x) if eqx.is_inexact_array(x) else x


def dense_tangent(fn, primal, tangent, *, with_value: bool = False):
    """The JVP of `fn` at `primal` along `tangent` as a product with a dense Jacobian.

    `fn(primal) -> array pytree` (floating); `tangent` is `primal`'s tangent pytree, symbolic
    zeros (`jax.custom_derivatives.SymbolicZero`) allowed. The Jacobian in the non-zero
    leaves only is computed by `jax.jacfwd` (one forward pass with as many tangents as those
    leaves have entries) and the result is `J @ concat(tangents)`: linear in the tangent with a
    matrix depending on the primal only, hence transposable (reverse mode). Returns None when
    every leaf's tangent is a symbolic zero; with `with_value`, `(fn(primal), tangent)` from the
    same forward pass.
    """
    leaves, treedef = jax.tree_util.tree_flatten(primal)
    t_leaves = treedef.flatten_up_to(tangent) if leaves else []
    live = [i for i, t in enumerate(t_leaves) if not _is_zero(t)
            and jnp.issubdtype(jnp.result_type(leaves[i]), jnp.inexact)]
    if not live:
        return None
    sizes = [int(jnp.size(leaves[i])) for i in live]
    w0 = jnp.concatenate([jnp.ravel(leaves[i]) for i in live])

    def of_w(w):
        new = list(leaves)
        start = 0
        for i, n in zip(live, sizes, strict=True):
            new[i] = w[start:start + n].reshape(jnp.shape(leaves[i])).astype(
                jnp.result_type(leaves[i]))
            start += n
        out = fn(jax.tree_util.tree_unflatten(treedef, new))
        return out, out

    J, value = jax.jacfwd(of_w, has_aux=True)(w0)
    # Held constant (first order), as in `_with_jacobian`: the product stays transposable
    # under a second differentiation.
    J = jax.lax.stop_gradient(J)
    tw = jnp.concatenate([jnp.ravel(t_leaves[i]).astype(w0.dtype) for i in live])
    out = jax.tree_util.tree_map(lambda Jl: Jl @ tw, J)
    return (value, out) if with_value else out


def _is_zero(t):
    return isinstance(t, jax.custom_derivatives.SymbolicZero)


def _zero_tangent(x):
    x = jnp.asarray(x)
    if jnp.issubdtype(x.dtype, jnp.inexact):
        return jnp.zeros_like(x)
    return jnp.zeros(x.shape, jax.dtypes.float0)


def root_solve(fn, y0, solver, *, max_steps: int, accept: Callable, args=None,
               has_aux: bool = False, jac: Callable | None = None,
               value_fn: Callable | None = None) -> RootSolution:
    r"""Solve $F(y) = 0$ with an optimistix solver, forward-mode Jacobians, no exceptions.

    **Arguments:**

    - `fn`: $F$, `fn(y, args) -> f` (or `(f, aux)` with `has_aux`); `y0` and `f` are 1-D
      arrays (square or not: least-squares solvers accept both).
    - `y0`: the initial guess, a 1-D floating array.
    - `solver`: any optimistix root finder, least-squares solver or minimiser (see
      `check_root_finder`), e.g. `DampedNewton(rtol, atol)`, `optx.Newton(rtol, atol)`,
      `optx.LevenbergMarquardt(rtol, atol)`.
    - `max_steps`: optimistix's step budget (a Python int: one compilation per value).
    - `accept`: `accept(y, f) -> bool array`, the caller's residual test at the returned
      point, e.g. `lambda y, f: jnp.linalg.norm(f) <= tol * (1 + jnp.max(jnp.abs(y)))`.
    - `args`: passed to `fn` and `jac` (a pytree; its arrays may be traced or
      differentiated: the derivative in them is the forward-mode JVP of `fn`).
    - `has_aux`: whether `fn` returns `(f, aux)`.
    - `jac`: optional `jac(y, args) -> (f, J, aux)` (`aux` None without `has_aux`), the value
      and its Jacobian by forward mode; default `jax.jacfwd` of `fn`. It defines the
      derivative every solver sees (see the module documentation). `RootSolution`'s
      residual, Jacobian and aux at the returned point are read from the final solver state
      for the Gauss-Newton family (`DampedNewton`, `optx.LevenbergMarquardt`,
      `optx.GaussNewton`, `optx.Dogleg`: their returned point is the last evaluated one) and
      come from one more `jac` evaluation for other solvers (e.g. `optx.Newton`, whose last
      step is not evaluated).
    - `value_fn`: optional `value_fn(y, args) -> f`, $F$ alone (no Jacobian, no aux), used
      for the derivative in `args` (default: `fn`'s value; pass it when `fn` computes its
      Jacobian too, so that the forward pass in `args` does not carry second derivatives).

    **Returns:** a `RootSolution`. Call inside `jit`; nothing is raised on failure
    (`throw=False`): read `converged` and `result`. A non-finite trial point is given an
    infinite residual without calling `jac`; a solve that ends on one returns `y0`.
    """
    check_root_finder(solver)
    if has_aux:
        fn_aux = fn
    else:
        def fn_aux(y, a):
            return fn(y, a), None
    if jac is None:
        def jac(y, a):
            J, (value, aux) = jax.jacfwd(lambda yy: _dup(fn_aux(yy, a)), has_aux=True)(y)
            return value, J, aux

    def safe_jac(y, packed):
        # A non-finite trial point (a diverged step) is not handed to `jac` (an integration
        # from NaN runs to its step limit): it has an infinite residual, a rejected trial.
        a, y_safe = packed
        finite = jnp.all(jnp.isfinite(y))
        value, J, aux = jac(jnp.where(finite, y, y_safe), a)
        return jnp.where(finite, value, jnp.inf), J, aux

    def safe_fn(y, packed):
        value, _, aux = safe_jac(y, packed)
        return value, aux

    safe_value = None if value_fn is None else (lambda y, packed: value_fn(y, packed[0]))
    # The fallback point travels in the arguments, not in a closure: a custom JVP must not
    # close over a tracer (inside `jit`, `y0` is one; differentiating the solve failed on it).
    packed = (args, jax.lax.stop_gradient(y0))
    dyn_args, static_args = eqx.partition(packed, eqx.is_array)
    f = _with_jacobian(safe_fn, safe_jac, static_args, safe_value)
    sol = optx.root_find(f, solver, y0, dyn_args, has_aux=True, max_steps=max_steps,
                         throw=False)
    final = _final_from_state(solver, sol, y0, safe_fn, packed)
    if final is None:
        y = jnp.where(jnp.all(jnp.isfinite(sol.value)), sol.value, y0)
        # Not differentiated (a derivative through `jac`'s flow has no reverse mode): the
        # returned point carries the implicit derivative, residual, Jacobian and aux do not.
        value, J, aux = safe_jac(jax.lax.stop_gradient(y), jax.lax.stop_gradient(packed))
    else:
        y, value, J, aux = final
    ok = sol.result == optx.RESULTS.successful
    converged = ok & jnp.all(jnp.isfinite(value)) & accept(y, value)
    return RootSolution(value=y, residual=value, jacobian=J, aux=aux if has_aux else None,
                        converged=converged, result=sol.result,
                        num_steps=jnp.asarray(sol.stats["num_steps"], jnp.int32),
                        residual_norm=jnp.linalg.norm(value))


def _final_from_state(solver, sol, y0, fn, args):
    """`(y, F(y), J(y), aux(y))` read from the final state of a Gauss-Newton-family solve.

    The returned `y` of `optx.AbstractGaussNewton` solvers is the last *accepted* point, and
    their state holds the residual, the Jacobian operator (here a product with the matrix of
    `jac`, so `as_matrix` is exact and costs no evaluation) and the aux there: reading them
    saves one more evaluation of `jac` and, above all, a second copy of the flow in the
    compiled program (compile time). The state's layout is optimistix's internal one
    (`_GaussNewtonState.f_info`, `.aux`); anything unexpected returns None and `root_solve`
    evaluates `jac` instead (`tests/test_shooting.py` checks that the fast path is taken).
    """
    if not isinstance(solver, optx.AbstractGaussNewton):
        return None
    try:
        state = sol.state[0] if isinstance(sol.state, tuple) else sol.state
        value = state.f_info.residual
        J = state.f_info.jac.as_matrix()
        _, aux = state.aux
    except (AttributeError, IndexError, TypeError, ValueError):
        return None
    value_struct, aux_struct = eqx.filter_eval_shape(fn, y0, args)
    if (jax.eval_shape(lambda: value) != value_struct
            or J.shape != (value.size, y0.size)
            or jax.tree_util.tree_structure(aux) != jax.tree_util.tree_structure(aux_struct)):
        return None
    return sol.value, value, J, aux


def _dup(out):
    value, aux = out
    return value, (value, aux)
