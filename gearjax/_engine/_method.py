r"""Runge-Kutta methods taken from diffrax solvers, fused into one step for the engine.

The coefficients come from the solver's public Butcher tableau (`solver.tableau`), so `solver=`
keeps its meaning: explicit methods (`Tsit5`, `Dopri5`, `Dopri8`, `Bosh3`, ...) and ESDIRK methods
(`Kvaerno3/4/5`, explicit first stage, constant diagonal) whose implicit stages are solved by a
fixed number of Newton iterations on the small stage system (one Jacobian per stage, by
`jax.jacfwd` of the segment vector field at the stage predictor, inverted once by an unrolled
Gaussian elimination with partial pivoting and reused by the stage's iterations).

Dense output: `Tsit5` uses its own fifth-order interpolation (the polynomials of
`diffrax/_solver/tsit5.py`); every other method the cubic Hermite polynomial on the step's end
points and end slopes (what diffrax uses for the Kvaerno methods). The Hermite interpolant is not
accurate enough to place a contact switch at tight tolerances, so for those methods a located
switch is stepped onto exactly (`redo_events`).
"""

import dataclasses

import diffrax
import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class Method:
    """A Runge-Kutta method as plain (hashable) coefficient tuples."""

    name: str
    a: tuple  # (s, s) lower triangle including the diagonal (ESDIRK)
    b: tuple
    b_error: tuple
    c: tuple
    a_predictor: tuple | None  # ESDIRK stage predictors (s, s), None for explicit
    order: int
    error_order: float
    dense: str  # "tsit5" or "hermite"
    last_stage_is_solution: bool
    newton_iterations: int = 2

    @property
    def implicit(self) -> bool:
        return self.a_predictor is not None

    @property
    def stages(self) -> int:
        return len(self.b)

    @property
    def redo_events(self) -> bool:
        return self.dense != "tsit5"


def method_of(solver, newton_iterations: int = 2) -> Method:
    """The `Method` of a diffrax Runge-Kutta solver; `ValueError` for anything else."""
    tab = getattr(solver, "tableau", None)
    if not isinstance(solver, diffrax.AbstractSolver):
        raise ValueError(f"solver = {solver!r} is not a diffrax solver; allowed: an instance of "
                         "diffrax.AbstractSolver, e.g. diffrax.Tsit5()")
    if tab is None or not isinstance(solver, (diffrax.AbstractERK, diffrax.AbstractESDIRK)):
        raise ValueError(
            f"solver = {solver!r} is not supported by the engine; allowed: an explicit "
            "Runge-Kutta solver (diffrax.Tsit5, Dopri5, Dopri8, Bosh3, ...) or an ESDIRK "
            "solver (diffrax.Kvaerno3, Kvaerno4, Kvaerno5)"
        )
    s = tab.num_stages
    a = np.zeros((s, s))
    for i, row in enumerate(tab.a_lower):
        a[i + 1, : len(row)] = row
    pred = None
    if tab.implicit:
        diag = np.asarray(tab.a_diagonal, float)
        if diag[0] != 0 or np.any(diag[1:] == 0):
            raise ValueError(f"solver = {solver!r}: only ESDIRK methods (explicit first stage) "
                             "are supported among the implicit ones")
        a[np.arange(s), np.arange(s)] = diag
        pred = np.zeros((s, s))
        for i, row in enumerate(tab.a_predictor):
            pred[i + 1, : len(row)] = row
        pred = tuple(map(tuple, pred))
    c = np.concatenate([[tab.c1], np.asarray(tab.c, float)])
    b = np.asarray(tab.b_sol, float)
    last = bool(c[-1] == 1.0 and np.array_equal(a[-1], b))
    # diffrax's own error order (5 for Tsit5 and Kvaerno5): the controller's exponent 1/order.
    error_order = float(solver.error_order(diffrax.ODETerm(lambda t, y, args: y)))
    return Method(
        name=type(solver).__name__,
        a=tuple(map(tuple, a)),
        b=tuple(b),
        b_error=tuple(np.asarray(tab.b_error, float)),
        c=tuple(c),
        a_predictor=pred,
        order=int(solver.order(None)),
        error_order=error_order,
        dense="tsit5" if isinstance(solver, diffrax.Tsit5) else "hermite",
        last_stage_is_solution=last,
        newton_iterations=int(newton_iterations),
    )


def _solve_small(A, r):
    """Solve `A x = r` (`r` a vector or a matrix of right-hand sides) for a small static size by
    unrolled Gaussian elimination with partial pivoting (vectorises across lanes, unlike a
    batched LAPACK call)."""
    n = r.shape[0]
    A = [[A[i, j] for j in range(n)] for i in range(n)]
    r = [r[i] for i in range(n)]
    for k in range(n):
        # Partial pivoting by pairwise swaps with the rows below when they are larger.
        for i in range(k + 1, n):
            swap = jnp.abs(A[i][k]) > jnp.abs(A[k][k])
            for j in range(k, n):
                A[k][j], A[i][j] = (jnp.where(swap, A[i][j], A[k][j]),
                                    jnp.where(swap, A[k][j], A[i][j]))
            r[k], r[i] = jnp.where(swap, r[i], r[k]), jnp.where(swap, r[k], r[i])
        for i in range(k + 1, n):
            f = A[i][k] / A[k][k]
            for j in range(k + 1, n):
                A[i][j] = A[i][j] - f * A[k][j]
            r[i] = r[i] - f * r[k]
    x = [None] * n
    for i in range(n - 1, -1, -1):
        acc = r[i]
        for j in range(i + 1, n):
            acc = acc - A[i][j] * x[j]
        x[i] = acc / A[i][i]
    return jnp.stack(x)


def max_over(x):
    """The maximum over a small static vector, unrolled (no reduction: keeps XLA's fusions)."""
    acc = x[0]
    for i in range(1, x.shape[0]):
        acc = jnp.maximum(acc, x[i])
    return acc


def sum_over(x):
    """The sum over a small static vector, unrolled (no reduction: keeps XLA's fusions)."""
    acc = x[0]
    for i in range(1, x.shape[0]):
        acc = acc + x[i]
    return acc


def all_finite(x):
    """`jnp.all(jnp.isfinite(x))` for a small static vector, unrolled."""
    acc = jnp.isfinite(x[0])
    for i in range(1, x.shape[0]):
        acc = acc & jnp.isfinite(x[i])
    return acc


def _comb(coeffs, fs):
    """sum_j coeffs[j] * fs[j] over the nonzero coefficients (static), or None."""
    acc = None
    for cj, fj in zip(coeffs, fs):
        if cj == 0.0:
            continue
        term = cj * fj
        acc = term if acc is None else acc + term
    return acc


def rk_step(method: Method, f, t, y0, h, f0, scale_fn):
    """One step of `method` for `y' = f(t, y)` from `(t, y0)` with step `h` and `f0 = f(t, y0)`.

    Returns `(y1, y_error, stages, ok, points)`: the stage derivatives (a list of `s` arrays;
    not stacked, which under vmap costs transposes), for implicit methods whether every
    stage's Newton iteration converged, and the stage points at which the derivatives were
    evaluated (`stages[i] = f(t + c_i h, points[i])`).
    """
    fs = [f0]
    zs = [y0]
    ok = jnp.ones((), bool)
    s = method.stages
    n = y0.shape[0]
    eye = jnp.eye(n, dtype=y0.dtype)
    for i in range(1, s):
        ci = method.c[i]
        ti = t + ci * h
        inc = _comb(method.a[i][:i], fs)
        base = y0 if inc is None else y0 + h * inc
        if not method.implicit:
            fs.append(f(ti, base))
            zs.append(base)
            continue
        gamma = method.a[i][i]
        pinc = _comb(method.a_predictor[i][:i], fs)
        z = y0 if pinc is None else y0 + h * pinc
        # One Jacobian per stage, at the stage predictor, and one inverse of I - h gamma J
        # reused by the stage's Newton iterations (a chord iteration, as diffrax's default
        # root finder for these methods does): a Jacobian and a factorisation per iteration
        # cost most of the step. A model whose Jacobian does not depend on the state within
        # a segment (an affine vector field) gets exact Newton steps; for any other model
        # the convergence test below rejects a step whose stages did not converge.
        inv = _solve_small(eye - (h * gamma) * _jacobian(f, ti, z), eye)
        dz = None
        for _ in range(method.newton_iterations):
            fz = f(ti, z)
            residual = z - base - (h * gamma) * fz
            dz = _matvec(inv, residual)
            z = z - dz
        # Converged when the last Newton correction is small against the tolerance scale.
        ok = ok & (max_over(jnp.abs(dz) / scale_fn(z)) < 1e-3) & all_finite(z)
        fs.append(f(ti, z))
        zs.append(z)
    y1 = y0 + h * _comb(method.b, fs)
    err = h * _comb(method.b_error, fs)
    return y1, err, fs, ok, zs


def _matvec(A, x):
    """`A @ x` for a small static size, unrolled (no dot: keeps XLA's fusions)."""
    n = x.shape[0]
    rows = []
    for i in range(n):
        acc = A[i, 0] * x[0]
        for j in range(1, n):
            acc = acc + A[i, j] * x[j]
        rows.append(acc)
    return jnp.stack(rows)


def _jacobian(f, t, y):
    import jax

    return jax.jacfwd(lambda yy: f(t, yy))(y)


# Tsit5's interpolation weights b_i(theta) (diffrax/_solver/tsit5.py, `_Tsit5Interpolation`),
# expanded once into monomials: b_i(theta) = sum_p W[i, p] theta^(p+1), p = 0..3.
def _tsit5_weights(th):
    b1 = (-1.0530884977290216 * th * (th - 1.3299890189751412)
          * (th**2 - 1.4364028541716351 * th + 0.7139816917074209))
    b2 = 0.1017 * th**2 * (th**2 - 2.1966568338249754 * th + 1.2949852507374631)
    b3 = 2.490627285651252793 * th**2 * (th**2 - 2.38535645472061657 * th + 1.57803468208092486)
    b4 = -16.54810288924490272 * (th - 1.21712927295533244) * (th - 0.61620406037800089) * th**2
    b5 = 47.37952196281928122 * (th - 1.203071208372362603) * (th - 0.658047292653547382) * th**2
    b6 = -34.87065786149660974 * (th - 1.2) * (th - 0.666666666666666667) * th**2
    b7 = 2.5 * (th - 1) * (th - 0.6) * th**2
    return (b1, b2, b3, b4, b5, b6, b7)


def _monomials():
    # Expand the factored weights exactly (products of numpy polynomials).
    P = np.polynomial.Polynomial
    th = P([0.0, 1.0])
    polys = _tsit5_weights(th)
    w = np.zeros((7, 4))
    for i, poly in enumerate(polys):
        c = np.zeros(5)
        c[: len(poly.coef)] = poly.coef
        w[i] = c[1:]
    return w  # (7, 4): b_i(theta) = sum_p w[i, p] theta^(p + 1)


_TSIT5_W = _monomials()


def dense_coeffs(method: Method, y0, y1, h, fs, f1):
    """Coefficients `[C_1, ..., C_d]` of the step's dense output
    `y(theta) = y0 + sum_p C_p theta^p` (computed once per step, evaluated by Horner)."""
    if method.dense == "tsit5":
        return [h * _comb(tuple(_TSIT5_W[:, p]), fs) for p in range(4)]
    k0 = h * fs[0]
    k1 = h * f1
    a = k0 + k1 + 2 * y0 - 2 * y1
    b = -2 * k0 - k1 - 3 * y0 + 3 * y1
    return [k0, b, a]


def dense_eval(y0, coeffs, th):
    """`y0 + sum_p C_p th^p` by Horner."""
    acc = coeffs[-1]
    for c in coeffs[-2::-1]:
        acc = c + th * acc
    return y0 + th * acc
