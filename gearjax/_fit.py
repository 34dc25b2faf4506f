r"""Fitting model parameters to a transmission-error record by least squares.

Given samples $(t_j, e_j)$, $j = 1..n$, of the transmission error and a model with parameters
$\theta$ (some of its array fields), `fit` minimises

$$L(\theta, s) = \tfrac12 \sum_j r_j^2 + \tfrac12 \sum_k \|w\,c_k\|^2,\qquad
r_j = \frac{h(t_j, y(t_j; \theta, s)) - e_j}{\sigma_j},$$

where $h$ is the observation and $y$ the model's state (of `model.n_state` components). The
observation is component 0 of the state by default (the transmission error $x$ of the gear
models); `observation=i` compares component `i` instead, and a callable $h(\text{model}, t, y)$
any scalar function of the state (e.g. a combination of coordinates).

**Multiple shooting.** The record is cut into $K$ segments at sample indices
$0 = b_0 < b_1 < \dots < b_K = n - 1$. Segment $k$ starts at $t_{b_k}$ from its own fitted
state $s_k$ and is integrated through its samples to $t_{b_{k+1}}$; the continuity defects
$c_k = \varphi_{t_{b_k} \to t_{b_{k+1}}}(s_k) - s_{k+1}$ enter the residual vector with the
weight $w$ (a large $w$ approximates the equality constraint). A chaotic record cannot be fitted
by one trajectory (a perturbation of $\theta$ moves $y(t)$ by $e^{\lambda t}$, the loss is
rugged on a scale that shrinks exponentially with the record length); short segments keep each
solve close to linear in its unknowns. With $K = 1$ this is single shooting.

**Reparametrisation.** The optimiser works in unconstrained variables $u$: a parameter with a
lower bound $a$ is $\theta = a + e^{u}$ (log: $\zeta, \nu, \eta \ge 0$), one in $(a, b)$ is
$\theta = a + (b - a)\,\sigma(u)$ with the logistic $\sigma$ (contact ratio in $(1, 2)$),
unbounded ones (B, B0, θ) are $\theta = u$.

**Standard errors.** At the optimum, with $J_u = \partial r/\partial u$ the Jacobian of the
whole residual vector (data and continuity) in all unknowns, $\hat s^2 = \mathrm{RSS}/(n - p)$
($\mathrm{RSS}$ the data part, $p$ the number of physical parameters plus `n_state` when the
initial state is fitted: the other segment states are pinned by continuity),
$\mathrm{cov}_u = \hat s^2 (J_u^\top J_u)^{-1}$ and, by the chain rule
$\partial r/\partial\theta = J_u\,D^{-1}$ with $D = \mathrm{diag}(d\theta/du)$,

$$\mathrm{cov}_\theta = D\,\mathrm{cov}_u\,D,$$

of which the block of the physical parameters is reported (the segment states are marginalised
over by taking that block of the full inverse). This is the Gauss–Newton (linearised)
approximation, good when the residuals are small and the model is close to linear in $\theta$
over a few standard errors.

**Gradients.** The flow supports forward-mode AD only (see `gearjax._integrate`), so the
Jacobian is computed with `jax.jacfwd` (one vmapped tangent solve per evaluation), by one
compiled function that the standard errors use too.

**Solvers.** `optx.least_squares` runs the fit with a solver object: an optimistix
least-squares solver (default `optx.LevenbergMarquardt`), an optimistix minimiser, or an optax
`GradientTransformation` (wrapped in `optx.OptaxMinimiser`, minimising $L$). The solver sees
the unknowns scaled to unit columns of the starting Jacobian, and gets $r$ and $J$ from the
host: a `jax.custom_jvp` applies $J$ (and its transpose for the minimisers), so the flow is
compiled once, outside the solve, and never linearised by the solver.
"""

import dataclasses
import itertools
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx

from ._custom_types import Array, Float
from ._data import TransmissionErrorData
from ._integrate import _advance_to, _span_periods, _start, check_count, simulate
from ._models._base import AbstractPiecewiseModel, checked_model
from ._options import IntegrationOptions, merge_options
from ._provenance import provenance
from ._status import Status

__all__ = ["FitResult", "SyntheticTransmissionError", "fit", "synthetic_transmission_error",
           "write_fit_report"]

# Parameters of the gear models that must stay positive (log) or inside a range (logistic).
_DEFAULT_BOUNDS = {
    "zeta": (0.0, None),
    "nu": (0.0, None),
    "eta": (0.0, None),
    "k0": (0.0, None),
    "smoothing": (0.0, None),
    "contact_ratio": (1.0, 2.0),
}


# ---------------------------------------------------------------------------------------------
# Synthetic data


@dataclasses.dataclass(frozen=True, eq=False)
class SyntheticTransmissionError(TransmissionErrorData):
    """A `TransmissionErrorData` made from a model, with the noise-free signal kept.

    **Arguments:** those of `TransmissionErrorData`, and

    - `clean`: the noise-free observation at `t`.
    - `states`: the model states at `t`, shape `(n, n_state)`.
    - `noise_std`: the standard deviation of the added Gaussian noise.
    """

    clean: np.ndarray
    states: np.ndarray
    noise_std: float


_NAMED_COMPONENTS = {"x": 0, "v": 1}


def _observe(observation, model, t, y):
    if isinstance(observation, str):
        return y[..., _NAMED_COMPONENTS[observation]]
    if isinstance(observation, int):
        return y[..., observation]
    return observation(model, t, y)


def _check_observation(observation, model):
    """Refuse an observation that is not `"x"`, `"v"`, a state index of `model`, or a callable;
    returns it (a numpy integer as a Python int)."""
    n = model.n_state
    if isinstance(observation, (int, np.integer)) and not isinstance(observation, bool):
        if not 0 <= int(observation) < n:
            raise ValueError(f"observation = {observation!r} is out of range; allowed: a state "
                             f"component 0..{n - 1} (the model's n_state = {n}), 'x', 'v', or "
                             "a callable observation(model, t, y) -> te")
        return int(observation)
    if isinstance(observation, str) and observation in _NAMED_COMPONENTS:
        if _NAMED_COMPONENTS[observation] >= n:
            raise ValueError(f"observation = {observation!r} is component "
                             f"{_NAMED_COMPONENTS[observation]}, out of range for a model with "
                             f"n_state = {n}; allowed: a state component 0..{n - 1}")
        return observation
    if callable(observation) and not isinstance(observation, str):
        return observation
    raise ValueError(f"observation = {observation!r} is not allowed; allowed: 'x' (component "
                     f"0), 'v' (component 1), a state component 0..{n - 1} (the model's "
                     "n_state), or a callable observation(model, t, y) -> te")


def _observed_component(observation):
    """The state component an observation compares (None for a callable)."""
    if isinstance(observation, str):
        return _NAMED_COMPONENTS[observation]
    return observation if isinstance(observation, int) else None


def synthetic_transmission_error(model: AbstractPiecewiseModel, y0, t1, *, n_samples=None,
                                 sample_rate=None, noise=0.01, key=None, t0=0.0,
                                 observation="x", options: IntegrationOptions | None = None,
                                 solver=None, rtol=None,
                                 atol=None) -> SyntheticTransmissionError:
    r"""Measured-like transmission error from a model: samples of its TE plus Gaussian noise.

    $$te_j = h(t_j, y(t_j)) + \epsilon_j,\qquad \epsilon_j \sim N(0, s^2),\qquad
    s = \mathrm{noise}\cdot(\max_j h_j - \min_j h_j).$$

    **Arguments:**

    - `model`, `y0`: the model and its state at `t0`.
    - `t1`: the end of the record.
    - `n_samples`: samples, evenly spaced on `[t0, t1]` (both ends included); or
    - `sample_rate`: samples per unit (dimensionless) time, from `t0`.
    - `noise`: noise standard deviation as a fraction of the clean signal's range (>= 0).
    - `key`: a `jax.random` key (default `jax.random.key(0)`).
    - `t0`: the start of the record.
    - `observation`: what is recorded: `"x"` (component 0 of the state, the gear models'
      transmission error; default), `"v"` (component 1, their $\dot x$), an integer `i`
      (component `i`, $0 \le i <$ `model.n_state`), or `h(model, t, y)` vectorised over
      samples (`y` of shape `(..., n_state)`), e.g. a combination of coordinates.
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`: Tsit5 at
      rtol = atol = 1e-9, the fit's default too: to check a fit against data from another
      integrator, pass e.g. `solver=diffrax.Dopri8(), rtol=1e-11, atol=1e-11`).
    - `solver`, `rtol`, `atol`: shorthands that override the fields of `options` (None: from
      `options`).

    **Returns:** a `SyntheticTransmissionError` (with `sigma` the constant noise level, and the
    clean signal and states).
    """
    model = checked_model(model)
    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol)
    observation = _check_observation(observation, model)
    if (n_samples is None) == (sample_rate is None):
        raise ValueError("give exactly one of n_samples and sample_rate")
    if not (isinstance(noise, (int, float)) and math.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise = {noise!r} is out of range; allowed: noise >= 0")
    if not (math.isfinite(t1) and t1 > t0):
        raise ValueError(f"t1 = {t1!r} is out of range; allowed: t1 > t0 = {t0!r}")
    if n_samples is not None:
        if not (isinstance(n_samples, (int, np.integer)) and n_samples >= 2):
            raise ValueError(f"n_samples = {n_samples!r} is out of range; allowed: integer >= 2")
        ts = np.linspace(t0, t1, int(n_samples))
    else:
        if not (isinstance(sample_rate, (int, float)) and sample_rate > 0):
            raise ValueError(f"sample_rate = {sample_rate!r} is out of range; allowed: > 0")
        count = int(math.floor((t1 - t0) * sample_rate + 1e-9)) + 1
        if count < 2:
            raise ValueError(f"sample_rate = {sample_rate!r} gives {count} sample on "
                             f"[{t0}, {t1}]; allowed: at least 2")
        ts = t0 + np.arange(count) / sample_rate
    sol = simulate(model, y0, float(ts[-1]), ts=ts, t0=t0, options=opts)
    states = np.asarray(sol.ys)
    clean = np.asarray(_observe(observation, model, jnp.asarray(ts), sol.ys))
    std = float(noise * (clean.max() - clean.min()))
    if key is None:
        key = jax.random.key(0)
    eps = np.asarray(jax.random.normal(key, clean.shape, dtype=sol.ys.dtype))
    te = clean + std * eps

    def frozen(a):
        a = np.array(a, dtype=np.float64)
        a.flags.writeable = False
        return a

    sigma = frozen(np.full_like(te, std)) if std > 0 else None
    return SyntheticTransmissionError(t=frozen(ts), te=frozen(te), sigma=sigma,
                                      source="synthetic", clean=frozen(clean),
                                      states=frozen(states), noise_std=std)


# ---------------------------------------------------------------------------------------------
# The least-squares problem


def _to_physical(kind, lo, hi, u):
    if kind == "lower":
        return lo + jnp.exp(u)
    if kind == "upper":
        return hi - jnp.exp(u)
    if kind == "range":
        return lo + (hi - lo) * jax.nn.sigmoid(u)
    return u


def _to_unconstrained(kind, lo, hi, theta):
    if kind == "lower":
        return math.log(theta - lo)
    if kind == "upper":
        return math.log(hi - theta)
    if kind == "range":
        q = (theta - lo) / (hi - lo)
        return math.log(q / (1 - q))
    return theta


def _transform_kind(lo, hi):
    if lo is not None and hi is not None:
        return "range"
    if lo is not None:
        return "lower"
    if hi is not None:
        return "upper"
    return "none"


class _Problem(eqx.Module):
    """Everything the residual function needs; arrays are traced, the rest is static."""

    model: AbstractPiecewiseModel
    options: IntegrationOptions  # sized for the flow between two samples
    seg_ts: Float[Array, "segments samples"]
    seg_te: Float[Array, "segments samples"]
    seg_w: Float[Array, "segments samples"]  # 1/sigma on observed samples, 0 on padding
    y0_fixed: Float[Array, " n_state"] | None
    continuity_weight: Float[Array, ""]
    names: tuple[str, ...] = eqx.field(static=True)
    kinds: tuple[tuple[str, float | None, float | None], ...] = eqx.field(static=True)
    observation: str | int | Callable = eqx.field(static=True)

    @property
    def n_phys(self):
        return len(self.names)

    def unpack(self, u):
        p = self.n_phys
        theta = [_to_physical(k, lo, hi, u[i]) for i, (k, lo, hi) in enumerate(self.kinds)]
        states = u[p:].reshape(-1, self.model.n_state)
        if self.y0_fixed is not None:
            states = jnp.concatenate([self.y0_fixed[None], states], axis=0)
        model = eqx.tree_at(lambda m: [getattr(m, n) for n in self.names], self.model,
                            [t.astype(getattr(self.model, n).dtype) for t, n in
                             zip(theta, self.names)])
        return model, states

    def trajectories(self, u):
        model, states = self.unpack(u)
        ys, status = jax.vmap(lambda y0, ts: _segment(model, self.options, y0, ts))(
            states, self.seg_ts)
        return model, states, _Trajectories(ys, status)

    def residuals(self, u):
        return self.residuals_and_output(u)[0]

    def residuals_and_output(self, u):
        model, states, sols = self.trajectories(u)
        obs = _observe(self.observation, model, self.seg_ts, sols.ys)
        r_data = (self.seg_w * jnp.where(self.seg_w > 0, obs - self.seg_te, 0.0)).reshape(-1)
        gaps = sols.ys[:-1, -1, :] - states[1:]
        r_cont = (self.continuity_weight * gaps).reshape(-1)
        # A failed solve gives NaN states; keep the residual finite but large so that a trust
        # region rejects the step instead of propagating NaN.
        r = jnp.concatenate([r_data, r_cont])
        return jnp.where(jnp.isfinite(r), r, 1e6), (obs, gaps, sols.status)


class _Trajectories(eqx.Module):
    ys: Float[Array, "segments samples n_state"]
    status: Array


def _segment(model, options, y0, ts):
    """The states of one shooting segment at its sample times `ts` (from `y0` at `ts[0]`) and
    its status: a chain of `advance` calls, restarting exactly at each sample."""

    def step(state, t_next):
        state = _advance_to(model, state, t_next, options)
        return state, state.y

    final, ys = jax.lax.scan(step, _start(model, ts[0], y0), ts[1:])
    return jnp.concatenate([y0[None], ys], axis=0), final.status


def _value_and_jac_impl(u, problem):
    return _evaluate_impl(u, problem)[:2]


def _evaluate_impl(u, problem):
    """Residuals, their Jacobian (forward mode) and the model output, in one pass."""

    def f(v):
        r, out = problem.residuals_and_output(v)
        return r, (r, out)

    jac, (r, out) = jax.jacfwd(f, has_aux=True)(u)
    return r, jac, out


_evaluate = eqx.filter_jit(_evaluate_impl)


# ---------------------------------------------------------------------------------------------
# The solver: optimistix, with optax transformations wrapped in `optx.OptaxMinimiser`


_ALLOWED_SOLVERS = ("None (the default: optx.LevenbergMarquardt(rtol=tol, atol=tol)), an "
                    "optimistix least-squares solver (optx.LevenbergMarquardt, "
                    "optx.GaussNewton, optx.Dogleg, optx.IndirectLevenbergMarquardt, ...), an "
                    "optimistix minimiser (optx.BFGS, ...), or an optax.GradientTransformation "
                    "(e.g. optax.adam(1e-2))")


def _check_solver(solver, tol):
    """The optimistix solver that `fit` runs, and its description for the record."""
    if solver is None:
        solver = optx.LevenbergMarquardt(rtol=tol, atol=tol)
    elif isinstance(solver, optax.GradientTransformation):
        # The transformation is a pair of closures: its repr says nothing of its settings.
        described = (f"OptaxMinimiser(optim={type(solver).__name__}(...), rtol={tol!r}, "
                     f"atol={tol!r})")
        return optx.OptaxMinimiser(solver, rtol=tol, atol=tol), described
    elif not isinstance(solver, optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser):
        hint = ""
        if isinstance(solver, diffrax.AbstractSolver):
            hint = "; a diffrax integrator is solver=, the optimiser optimizer="
        elif isinstance(solver, str):
            hint = ("; the optimizer strings are gone, pass a solver object (e.g. "
                    "optx.LevenbergMarquardt(rtol=1e-6, atol=1e-6))")
        raise ValueError(f"optimizer = {solver!r} is not allowed; allowed: {_ALLOWED_SOLVERS}"
                         f"{hint}")
    return solver, eqx.tree_pformat(solver, width=10_000)


class _Record:
    """One fit in progress, as the host evaluation of its residuals sees it."""

    def __init__(self, problem, scale, report):
        self.problem, self.scale, self.report = problem, scale, report
        self.history = []
        # JAX runs a callback with the CPU as default device; the caller's default keeps the
        # flow on the caller's device and `_evaluate`'s cache entry the caller's.
        self.device = jax.config.jax_default_device


# The fits in progress, by id: the compiled solve calls one module-level host function with the
# id of its fit, so it is compiled once for every problem of its size.
_RECORDS: dict[int, _Record] = {}
_NEXT_ID = itertools.count()


def _host_evaluate(z, fit_id):
    r"""$r$ and $\partial r/\partial z$ at the scaled unknowns `z`, by the compiled `_evaluate`
    (the same function the standard errors use, so it compiles once per fit); records the loss
    and reports it."""
    record = _RECORDS[int(fit_id)]
    with jax.default_device(record.device):
        r, jac, _ = _evaluate(jnp.asarray(np.asarray(z) / record.scale), record.problem)
    r, jac = np.asarray(r), np.asarray(jac) / record.scale
    record.history.append(0.5 * float(r @ r))
    record.report(len(record.history), record.history[-1])
    return r, jac


@eqx.filter_custom_jvp
def _objective(z, args):
    r"""The residual vector in the scaled unknowns $z = s \odot u$, for optimistix.

    Its value and Jacobian come from the host (`_host_evaluate`), with a JVP rule that applies
    the Jacobian: linearising the flow's `while_loop` inside optimistix re-ran the whole loop
    for every Jacobian-vector product (an LM step took 0.39 s instead of 12 ms), and a flow
    traced into the solve compiled it a second time beside `_evaluate`. Reverse mode (optax, the
    optimistix minimisers) transposes the same matmul, so it needs no reverse pass through the
    flow either.
    """
    return _host_call(z, args)[0]


def _host_call(z, args):
    fit_id, n_residuals = args
    shapes = (jax.ShapeDtypeStruct((n_residuals,), z.dtype),
              jax.ShapeDtypeStruct((n_residuals, z.size), z.dtype))
    return jax.pure_callback(_host_evaluate, shapes, z, fit_id)


@_objective.def_jvp
def _objective_jvp(primals, tangents):
    z, args = primals
    dz, _ = tangents
    r, jac = _host_call(z, args)
    return r, jac @ dz


@eqx.filter_jit
def _solve(solver, z, fit_id, n_residuals, max_steps):
    sol = optx.least_squares(_objective, solver, z, args=(fit_id, n_residuals),
                             max_steps=max_steps, throw=False)
    return sol.value, sol.result == optx.RESULTS.successful, sol.stats["num_steps"]


def _run_solver(solver, u, problem, max_steps, report):
    r"""`optx.least_squares` of the residuals from `u`: the final point, the loss at each point
    the solver evaluated, whether it met its tolerance, and its step count.

    The solver works in $z = s \odot u$ with $s_i = \|\partial r/\partial u_i\|$ at the
    start (1 for a column that is zero): unit columns of the starting Jacobian, so that a
    damping $\lambda I$ in $z$ is Marquardt's $\lambda\,\mathrm{diag}(J^\top J)$ in $u$ and a
    tolerance means the same for every unknown (they range over orders of magnitude: a log
    damping ratio, a backlash, the states).
    """
    r0, jac0, _ = _evaluate(u, problem)
    norms = np.sqrt(np.sum(np.asarray(jac0) ** 2, axis=0))
    scale = np.where(np.isfinite(norms) & (norms > 0), norms, 1.0)
    fit_id = next(_NEXT_ID)
    record = _RECORDS[fit_id] = _Record(problem, scale, report)
    try:
        # The solver's own work is small dense linear algebra: on the CPU, so that on an
        # accelerator the host call never waits on the device that waits on it.
        with jax.default_device(jax.devices("cpu")[0]):
            z, ok, steps = _solve(solver, jnp.asarray(np.asarray(u) * scale),
                                  jnp.asarray(fit_id), int(r0.size), max_steps)
    finally:
        del _RECORDS[fit_id]
    return jnp.asarray(np.asarray(z) / scale), record.history, bool(ok), int(steps)


# ---------------------------------------------------------------------------------------------
# Results


class FitResult(eqx.Module):
    r"""The outcome of `fit`.

    - `model`: the fitted model (the fitted fields replaced, everything else as given).
    - `params`: fitted values by name (floats).
    - `stderr`: Gauss–Newton standard errors by name (see the module documentation).
    - `covariance`: their covariance matrix, in the order of `names`.
    - `names`: the fitted parameter names.
    - `y0`: the state at the first sample time (fitted or as given).
    - `segment_states`: the fitted state at the start of each shooting segment,
      `(K, n_state)`.
    - `ts`, `te_fit`: the sample times and the model's TE there (segment by segment).
    - `residuals`: `te_fit - te` at the samples (unweighted).
    - `rss`, `dof`, `sigma2`: weighted residual sum of squares, degrees of freedom $n - p$,
      and $\hat s^2 = \mathrm{RSS}/(n - p)$.
    - `max_gap`: the largest continuity defect between segments (0 for one segment).
    - `loss_history`: the loss $\tfrac12\|r\|^2$ at each point the solver evaluated, in
      order (one a step for the optimistix least-squares solvers and optax; a trust-region
      solver's rejected trial points show their larger loss, the last entry is the final
      loss).
    - `converged`: whether the solver met its tolerance within `max_steps` and every solve
      succeeded.
    - `n_steps`, `wall_time`: work done (the solver's step count, the wall time of `fit`).
    - `optimizer`: the optimiser that ran, as its `repr` (an optax transformation is opaque:
      its settings are not shown).
    - `provenance`: what made the fit (set by `fit`: the starting model's fields, the
      integration options, the fit's settings, package versions, backend, date), a
      JSON-serialisable dict (static).
    """

    model: AbstractPiecewiseModel
    params: dict
    stderr: dict
    covariance: np.ndarray
    names: tuple = eqx.field(static=True)
    y0: np.ndarray
    segment_states: np.ndarray
    ts: np.ndarray
    te_fit: np.ndarray
    residuals: np.ndarray
    rss: float
    dof: int
    sigma2: float
    max_gap: float
    loss_history: np.ndarray
    converged: bool
    n_steps: int
    optimizer: str = eqx.field(static=True)
    wall_time: float
    provenance: dict | None = eqx.field(default=None, static=True)

    def summary(self) -> str:
        """A compact text table: each fitted parameter with its standard error, then the fit's
        quality (RSS, dof, sigma, continuity defect) and the work done."""
        width = max(len(n) for n in self.names) if self.names else 4
        lines = [f"{'param':<{width}}  {'value':>14}  {'std. error':>11}"]
        for n in self.names:
            lines.append(f"{n:<{width}}  {self.params[n]:>14.8g}  {self.stderr[n]:>11.3g}")
        lines.append(f"rss = {self.rss:.4g}, dof = {self.dof}, sigma = "
                     f"{np.sqrt(self.sigma2):.4g}, max gap = {self.max_gap:.2g}")
        lines.append(f"{self.optimizer.split('(')[0]}: {self.n_steps} steps, converged = "
                     f"{self.converged}, {self.wall_time:.2f} s")
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Input checks and initial guesses


def _check_positive(name, value):
    if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value)
                                       and value > 0):
        raise ValueError(f"{name} = {value!r} is out of range; allowed: {name} > 0")


def _check_record(ts, te, sigma):
    try:
        ts = np.asarray(ts, dtype=np.float64)
        te = np.asarray(te, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"ts and te must be real 1-D arrays: {e}") from None
    if ts.ndim != 1 or te.ndim != 1:
        raise ValueError(f"ts and te must be 1-D; got shapes ts {ts.shape}, te {te.shape}")
    if ts.shape != te.shape:
        raise ValueError(f"ts and te must have the same length; got len(ts) = {ts.size}, "
                         f"len(te) = {te.size}")
    if not (np.all(np.isfinite(ts)) and np.all(np.isfinite(te))):
        raise ValueError("ts and te must be finite")
    bad = np.flatnonzero(np.diff(ts) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(f"ts must be strictly increasing; ts[{i}] = {ts[i]!r} after "
                         f"ts[{i - 1}] = {ts[i - 1]!r}")
    if sigma is None:
        w = np.ones_like(te)
    else:
        s = np.asarray(sigma, dtype=np.float64)
        try:
            s_all = np.broadcast_to(s, te.shape)
        except ValueError:
            raise ValueError(f"sigma has shape {s.shape}; allowed: a scalar or one value per "
                             f"sample, shape {te.shape}") from None
        bad = np.flatnonzero(~(np.isfinite(s_all) & (s_all > 0)))
        if bad.size:
            where = "sigma" if s.size == 1 else f"sigma[{bad[0]}]"
            raise ValueError(f"{where} = {float(s_all[bad[0]])!r} is out of range; "
                             "allowed: finite sigma > 0")
        w = 1.0 / s_all
    return ts, te, w


def _parameter_guesses(model, params, bounds):
    fields = [f.name for f in dataclasses.fields(model)
              if isinstance(getattr(model, f.name), jax.Array | np.ndarray)
              and jnp.ndim(getattr(model, f.name)) == 0]
    if isinstance(params, str):
        params = (params,)
    if isinstance(params, Mapping):
        names, guesses = tuple(params), dict(params)
    else:
        names, guesses = tuple(params), {}
    if not names:
        raise ValueError("params is empty; name at least one parameter, e.g. ('zeta', 'eta')")
    if len(set(names)) != len(names):
        raise ValueError(f"params = {names!r} names a parameter twice")
    if bounds is not None and not isinstance(bounds, Mapping):
        raise ValueError(f"bounds = {bounds!r} is not a dict; allowed: None or "
                         "{name: (lower, upper)}")
    bounds = dict(bounds or {})
    for name, pair in bounds.items():
        if name not in names:
            raise ValueError(f"bounds names {name!r}, which is not fitted (params = {names})")
        if isinstance(pair, str) or not (isinstance(pair, Sequence | np.ndarray)
                                         and len(pair) == 2):
            raise ValueError(f"bounds for {name!r} = {pair!r} must be a pair (lower, upper); "
                             "allowed: numbers or None for an open side")
    kinds, u0 = [], []
    for name in names:
        if name not in fields:
            raise ValueError(f"params: unknown parameter {name!r} of {type(model).__name__}; "
                             f"allowed: {', '.join(fields)}")
        value = float(guesses.get(name, getattr(model, name)))
        lo, hi = bounds.get(name, _DEFAULT_BOUNDS.get(name, (None, None)))
        lo = None if lo is None or lo == -math.inf else float(lo)
        hi = None if hi is None or hi == math.inf else float(hi)
        if lo is not None and hi is not None and not lo < hi:
            raise ValueError(f"bounds for {name!r} = ({lo}, {hi}): allowed lower < upper")
        _check_bounds_in_range(model, name, lo, hi)
        if not math.isfinite(value) or (lo is not None and value <= lo) or (
                hi is not None and value >= hi):
            allowed = {"range": f"{lo} < {name} < {hi}", "lower": f"{name} > {lo}",
                       "upper": f"{name} < {hi}", "none": "finite"}[_transform_kind(lo, hi)]
            raise ValueError(f"initial guess {name} = {value!r} is out of range; allowed: "
                             f"{allowed} (strictly inside the bounds: the fit reparametrises)")
        kind = _transform_kind(lo, hi)
        kinds.append((kind, lo, hi))
        u0.append(_to_unconstrained(kind, lo, hi, value))
    return names, tuple(kinds), u0


def _check_bounds_in_range(model, name, lo, hi):
    """The fitted values stay strictly inside `(lo, hi)`: both ends must lie in the allowed range
    of the parameter (`model.check()`), or be its open end (e.g. `zeta` > 0 for `zeta >= 0`,
    `nu > 0`)."""
    dtype = getattr(model, name).dtype
    for end, inward in ((lo, math.inf), (hi, -math.inf)):
        if end is None:
            continue
        try:
            checked_model(eqx.tree_at(lambda m: getattr(m, name), model, jnp.asarray(end, dtype)))
        except ValueError as e:
            try:
                just_inside = np.nextafter(end, inward)
                checked_model(eqx.tree_at(lambda m: getattr(m, name), model,
                                          jnp.asarray(just_inside, dtype)))
            except ValueError:
                raise ValueError(f"bounds for {name!r} = ({lo}, {hi}) reach outside its allowed "
                                 f"range: {e}") from None


def _state_from_data(ts, te, i):
    """(x, v) at sample i from a local quadratic fit of the record (for `observation='x'`)."""
    lo, hi = max(0, i - 3), min(ts.size, i + 4)
    c = np.polyfit(ts[lo:hi] - ts[i], te[lo:hi], min(2, hi - lo - 1))
    return np.array([c[-1], c[-2] if c.size > 1 else 0.0])


def _segment_layout(n, segments):
    bounds = np.round(np.linspace(0, n - 1, segments + 1)).astype(int)
    if np.any(np.diff(bounds) < 2):
        raise ValueError(f"segments = {segments} is too many for {n} samples; allowed: at "
                         "least 2 samples per segment")
    return bounds


# ---------------------------------------------------------------------------------------------
# fit


def fit(model: AbstractPiecewiseModel, ts, te, params: Sequence[str] | Mapping[str, float] = (
        "zeta", "eta"), *, y0=None, y0_guess=None, segments: int = 1,
        continuity_weight: float = 100.0, sigma=None, bounds=None, observation="x",
        optimizer=None, max_steps: int = 100, tol: float = 1e-6, progress=None,
        options: IntegrationOptions | None = None, solver=None, rtol=None, atol=None,
        max_segments=None) -> FitResult:
    r"""Fit model parameters (and initial states) to a transmission-error record.

    Least squares between the model's TE at the sample times and the data, with multiple
    shooting, reparametrised bounds and Gauss–Newton standard errors (the maths is in the
    module documentation and `docs/fit.md`).

    **Arguments:**

    - `model`: the model; its values of the fitted fields are the initial guesses and all other
      fields are held fixed.
    - `ts`, `te`: sample times (strictly increasing) and transmission error, in the model's
      dimensionless units (e.g. from `load_transmission_error`).
    - `params`: names of the fitted array fields (e.g. `("zeta", "eta", "B", "B0")`), or a
      mapping name → initial guess.
    - `y0`: the state at `ts[0]`, shape `(model.n_state,)` (`(x, v)` for the one-mesh gear
      models), held fixed; `None` (default) fits it too.
    - `y0_guess`: initial guess for the fitted initial state, shape `(model.n_state,)`
      (default for a two-state model observed in its component 0, `observation="x"` or `0`:
      $(x, \dot x)$ from a local quadratic fit of the record; otherwise required, as the
      record does not give the other states). The other segments' starting states are
      guessed by integrating from it.
    - `segments`: multiple-shooting segments $K \ge 1$; their start states are fitted.
    - `continuity_weight`: the weight $w$ of the continuity defects (in units of `te` per unit
      of state, times `1/sigma` when `sigma` is given).
    - `sigma`: standard uncertainty of `te` (scalar or per sample); residuals are divided by it.
    - `bounds`: `{name: (lower, upper)}` overriding the defaults (`zeta`, `nu`, `eta` > 0;
      `1 < contact_ratio < 2`; others unbounded); `None` for an open side. Bounds reaching
      outside a parameter's allowed range (`model.check()`) are refused.
    - `observation`: what `te` is compared with: `"x"` (default: component 0 of the state,
      the transmission error $x$ of the gear models), `"v"` (component 1), an integer `i`
      (component `i` of the state, $0 \le i <$ `model.n_state`; a ValueError otherwise), or
      `h(model, t, y)`, any scalar observable vectorised over samples (`y` of shape
      `(..., n_state)`), e.g. a relative displacement of two coordinates.
    - `optimizer`: the optimiser object, run by `optx.least_squares`: an optimistix
      least-squares solver
      (`optx.LevenbergMarquardt(rtol, atol)`, `optx.GaussNewton`, `optx.Dogleg`,
      `optx.IndirectLevenbergMarquardt`, ...), an optimistix minimiser (`optx.BFGS`, ...) of
      the loss, or an `optax.GradientTransformation` (e.g. `optax.adam(1e-2)`: the loss is
      minimised by optax through `optx.OptaxMinimiser(optimizer, rtol=tol, atol=tol)`). `None`
      (default): `optx.LevenbergMarquardt(rtol=tol, atol=tol)`. The solver works in the
      unknowns scaled to unit columns of the starting Jacobian, so its tolerances are in those
      units. See `docs/fit.md` for the measurements. (The integrator is `solver`/`options`,
      as at every entry point.)
    - `max_steps`: the solver's step budget.
    - `tol`: the tolerance of the default solver and of an optax one (optimistix's Cauchy
      criterion, relative and absolute, on the step and on the residuals); ignored for a
      solver object, which carries its own.
    - `progress`: `None`, `True` (print the loss at each evaluation to stderr), or
      `f(step, loss)`, called from the solve (a JAX host callback) at each evaluation.
    - `options`: an `IntegrationOptions` for the model's flow (default
      `IntegrationOptions()`: Tsit5 at rtol = atol = 1e-9); `max_steps` there is the flow's
      step budget per segment (`max_steps` here counts solver steps).
    - `solver`, `rtol`, `atol`, `max_segments`: shorthands that override the fields of
      `options` (None: from `options`): `solver` is the diffrax integrator, as at every entry
      point.

    **Returns:** a `FitResult`.
    """
    start = time.perf_counter()
    model = checked_model(model)
    check_count("max_steps", max_steps)
    _check_positive("tol", tol)
    optimizer, described = _check_solver(optimizer, tol)
    report = _reporter(progress)
    problem, u0, (ts, te, w, layout, p_eff) = _build_problem(
        model, ts, te, params, y0=y0, y0_guess=y0_guess, segments=segments,
        continuity_weight=continuity_weight, sigma=sigma, bounds=bounds,
        observation=observation, options=options, solver=solver, rtol=rtol, atol=atol,
        max_segments=max_segments)
    u, history, converged, steps = _run_solver(optimizer, u0, problem, int(max_steps),
                                               report)
    result = _finish(problem, u, history, converged, steps, described, ts, te, w, layout,
                     p_eff, time.perf_counter() - start)
    observed = observation if isinstance(observation, str) else getattr(
        observation, "__qualname__", repr(observation))
    return dataclasses.replace(result, provenance=provenance(
        model, problem.options, entry="fit", params=list(problem.names), y0=y0,
        y0_guess=y0_guess, segments=segments, continuity_weight=continuity_weight,
        sigma=sigma if sigma is None or np.ndim(sigma) == 0 else "per sample",
        bounds=bounds, observation=observed, optimizer=described, max_steps=max_steps,
        tol=tol, n_samples=int(ts.size),
        t_range=[float(ts[0]), float(ts[-1])]))


def _covariance(jac, sigma2, dtheta):
    r"""$\hat s^2 D (J^\top J)^{-1} D$, inverted with column scaling; unidentified → inf."""
    norms = np.sqrt(np.sum(jac**2, axis=0))
    scaled = jac / np.where(norms > 0, norms, 1.0)
    u_svd, sv, vt = np.linalg.svd(scaled, full_matrices=False)
    keep = sv > 1e-10 * sv[0]
    inv = (vt[keep].T / sv[keep] ** 2) @ vt[keep]
    inv = inv / np.where(norms > 0, norms, 1.0)[:, None] / np.where(norms > 0, norms, 1.0)
    cov = sigma2 * dtheta[:, None] * inv * dtheta[None, :]
    # Directions dropped by the truncation: every unknown with a component in them is unknown.
    lost = np.any(np.abs(vt[~keep]) > 1e-6, axis=0) if np.any(~keep) else np.zeros(
        jac.shape[1], bool)
    lost |= norms <= 1e-12 * max(float(norms.max()), 1e-300)
    cov[lost, :] = np.inf
    cov[:, lost] = np.inf
    return cov


def _build_problem(model, ts, te, params, *, y0=None, y0_guess=None, segments=1,
                   continuity_weight=100.0, sigma=None, bounds=None, observation="x",
                   options=None, solver=None, rtol=None, atol=None, max_segments=None):
    """Check the inputs of `fit` and build its least-squares problem and starting point."""
    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol,
                         max_segments=max_segments)
    observation = _check_observation(observation, model)
    n_state = model.n_state
    check_count("segments", segments)
    _check_positive("continuity_weight", continuity_weight)
    ts, te, w = _check_record(ts, te, sigma)
    names, kinds, u_phys = _parameter_guesses(model, params, bounds)
    n = ts.size
    p_eff = len(names) + (n_state if y0 is None else 0)
    if n <= p_eff:
        raise ValueError(f"{n} samples for {p_eff} fitted unknowns; allowed: more samples than "
                         "unknowns")
    layout = _segment_layout(n, int(segments))

    def state(name, value):
        arr = np.asarray(value, dtype=np.float64)
        what = "(x, v) pair" if n_state == 2 else f"state of shape ({n_state},) (the model's " \
            "n_state)"
        if arr.shape != (n_state,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} = {arr.tolist()} must be a finite {what}")
        return arr

    y0 = None if y0 is None else state("y0", y0)
    y0_guess = None if y0_guess is None else state("y0_guess", y0_guess)
    # Initial states of the segments: from the data where the record gives the whole state (a
    # two-state model observed in x), else by integrating from the given state.
    if n_state == 2 and _observed_component(observation) == 0:
        guesses = np.stack([_state_from_data(ts, te, i) for i in layout[:-1]])
    else:
        if y0 is None and y0_guess is None:
            raise ValueError(
                "y0_guess is needed when y0 is fitted and the record does not give the whole "
                f"state (observation = {observation!r} of a model with n_state = {n_state}); "
                f"allowed: y0_guess or y0 of shape ({n_state},)")
        start_state = y0 if y0 is not None else y0_guess
        guesses = np.asarray(simulate(model, start_state, float(ts[-1]), ts=ts[layout[:-1]],
                                      t0=float(ts[0]), options=opts, throw=False).ys)
        guesses = guesses.reshape(-1, n_state)
        guesses = np.where(np.isfinite(guesses), guesses, 0.0)
    if y0 is not None:
        guesses = guesses[1:]
    elif y0_guess is not None:
        guesses[0] = y0_guess

    # Segment sample grids, padded by repeating the segment's last time (a zero-length flow).
    length = int(np.max(np.diff(layout))) + 1
    seg_ts = np.empty((segments, length))
    seg_te = np.zeros((segments, length))
    seg_w = np.zeros((segments, length))
    for k in range(segments):
        a, b = layout[k], layout[k + 1]
        idx = np.arange(a, b + 1)
        seg_ts[k, :idx.size] = ts[idx]
        seg_ts[k, idx.size:] = ts[b]
        observed = idx if k == segments - 1 else idx[:-1]
        seg_te[k, :observed.size] = te[observed]
        seg_w[k, :observed.size] = w[observed]

    span = _span_periods(model, float(ts[0]), float(ts[-1]))
    weight_scale = float(np.median(w))
    problem = _Problem(
        model=model, options=opts.for_span(span / max(n - 1, 1)), seg_ts=jnp.asarray(seg_ts),
        seg_te=jnp.asarray(seg_te),
        seg_w=jnp.asarray(seg_w), y0_fixed=None if y0 is None else jnp.asarray(y0),
        continuity_weight=jnp.asarray(continuity_weight * weight_scale), names=names,
        kinds=kinds, observation=observation)
    u0 = jnp.asarray(np.concatenate([np.asarray(u_phys, dtype=np.float64),
                                     guesses.reshape(-1)]))

    return problem, u0, (ts, te, w, layout, p_eff)


def _reporter(progress):
    if progress is None or progress is False:
        return lambda step, loss: None
    if progress is True:
        def show(step, loss):
            print(f"fit step {step:4d}  loss {loss:.6e}", file=sys.stderr, flush=True)
        return show
    if callable(progress):
        return progress
    raise ValueError(f"progress = {progress!r} is not allowed; allowed: None, True, or a "
                     "callable f(step, loss)")


def _finish(problem, u, history, converged, steps, solver, ts, te, w, layout, p_eff, wall):
    r, jac, (obs, gaps, status) = jax.tree_util.tree_map(np.asarray, _evaluate(u, problem))
    segments = layout.size - 1
    te_fit = np.empty_like(te)
    for k in range(segments):
        a, b = layout[k], layout[k + 1]
        stop = b + 1 if k == segments - 1 else b
        te_fit[a:stop] = obs[k, :stop - a]
    solves_ok = bool(np.all(status == Status.SUCCESS))
    if not solves_ok:
        warnings.warn(f"fit: {int(np.sum(status != 0))} segment solve(s) failed at the final "
                      "parameters; the result is not usable", stacklevel=3)
    residuals = te_fit - te
    rss = float(np.sum((w * residuals) ** 2))
    dof = te.size - p_eff
    sigma2 = rss / dof
    p = problem.n_phys
    model, states = problem.unpack(u)
    # Chain rule: dtheta/du on the diagonal (states are not transformed).
    dtheta = np.ones(u.shape[0])
    for i, (kind, lo, hi) in enumerate(problem.kinds):
        dtheta[i] = float(jax.grad(lambda v: _to_physical(kind, lo, hi, v))(u[i]))
    cov = _covariance(jac, sigma2, dtheta)[:p, :p]
    values = {n: float(getattr(model, n)) for n in problem.names}
    unidentified = [n for i, n in enumerate(problem.names) if not np.isfinite(cov[i, i])]
    if unidentified:
        warnings.warn(f"fit: {', '.join(unidentified)} not identifiable from this record (the "
                      "residuals do not depend on it, or only in a fixed combination with "
                      "others); its standard error is inf", stacklevel=3)
    stderr = {n: float(np.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(problem.names)}
    states = np.asarray(states)
    return FitResult(
        model=model, params=values, stderr=stderr, covariance=cov, names=problem.names,
        y0=states[0], segment_states=states, ts=ts, te_fit=te_fit, residuals=residuals,
        rss=rss, dof=int(dof), sigma2=float(sigma2),
        max_gap=float(np.max(np.abs(gaps))) if gaps.size else 0.0,
        loss_history=np.asarray(history), converged=bool(converged and solves_ok),
        n_steps=steps, optimizer=solver, wall_time=float(wall))


# ---------------------------------------------------------------------------------------------
# Report


def write_fit_report(result: FitResult, out_dir, ts, te, *, name="fit"):
    """Write `<name>.json` (fitted parameters, standard errors, fit statistics) and `<name>.png`
    (data against the fit, and the residuals) into `out_dir` (created if needed).

    **Returns:** `(json_path, png_path)`.
    """
    ts = np.asarray(ts, dtype=np.float64)
    te = np.asarray(te, dtype=np.float64)
    if ts.shape != result.ts.shape or te.shape != ts.shape:
        raise ValueError(f"ts and te must be the fitted record ({result.ts.size} samples); got "
                         f"{ts.size} and {te.size}")
    os.makedirs(out_dir, exist_ok=True)
    json_path = os.path.join(out_dir, f"{name}.json")
    png_path = os.path.join(out_dir, f"{name}.png")
    report = {
        "params": result.params,
        "stderr": result.stderr,
        "covariance": np.asarray(result.covariance).tolist(),
        "names": list(result.names),
        "y0": np.asarray(result.y0).tolist(),
        "segments": int(np.asarray(result.segment_states).shape[0]),
        "rss": result.rss,
        "dof": result.dof,
        "sigma2": result.sigma2,
        "rms_residual": float(np.sqrt(np.mean(result.residuals**2))),
        "max_gap": result.max_gap,
        "converged": result.converged,
        "n_steps": result.n_steps,
        "optimizer": result.optimizer,
        "wall_time_s": result.wall_time,
        "loss_history": np.asarray(result.loss_history).tolist(),
    }
    with open(json_path, "w") as handle:
        json.dump(report, handle, indent=2)
    fig = _fit_figure(result, ts, te)
    fig.savefig(png_path, dpi=120)
    return json_path, png_path


def _fit_figure(result, ts, te):
    """The report's figure: data and fit (segment starts marked), residuals below; legends
    outside the axes, parameters by their symbols in the title."""
    # A standalone Figure, not pyplot: the caller's backend (a notebook's inline one) and
    # figure list stay as they were.
    from matplotlib.figure import Figure

    from .plot import legend_outside, marker_size, symbol

    # Constrained layout: the legends, outside the axes on the right, stay in the figure.
    fig = Figure(figsize=(9, 5), layout="constrained")
    ax, axr = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    ms = float(np.sqrt(marker_size(ts.size)))  # plot's markersize is a diameter
    ax.plot(ts, te, ".", ms=ms, color="0.5", label="data")
    ax.plot(ts, result.te_fit, "-", lw=1, color="C0", label="fit")
    starts = ts[np.searchsorted(ts, _segment_starts(result))][1:]
    for k, t_seg in enumerate(starts):
        ax.axvline(t_seg, color="0.85", lw=0.8, zorder=0,
                   label="segment start" if k == 0 else None)
    ax.set_ylabel("transmission error")
    legend_outside(ax, fontsize=8)
    ax.set_title(", ".join(f"{symbol(n)} = {result.params[n]:.4g} ± {result.stderr[n]:.2g}"
                           for n in result.names), fontsize=9)
    axr.plot(ts, result.residuals, ".", ms=0.7 * ms, color="C3", label="fit − data")
    axr.axhline(0.0, color="0.5", lw=0.8)
    axr.set_xlabel("t (dimensionless)")
    axr.set_ylabel("residual")
    legend_outside(axr, fontsize=8)
    return fig


def _segment_starts(result):
    k = np.asarray(result.segment_states).shape[0]
    n = result.ts.size
    return result.ts[np.round(np.linspace(0, n - 1, k + 1)).astype(int)[:-1]]
