r"""Periodic steady states and their sensitivities to the model's fields.

A steady state is a periodic orbit $y^*(\theta)$ of the $pT$-map (found by shooting,
`gearjax.find_periodic_orbit`'s Newton), its load measures (`gearjax.load_measures` over one
orbit period) and its Floquet multipliers, all functions of the model's fields $\theta$.

**Implicit differentiation.** The orbit solves $R(Y, \theta) = 0$ (the shooting residual);
by the implicit function theorem

$$\frac{dY^*}{d\theta} = -\Big(\frac{\partial R}{\partial Y}\Big)^{-1}
\frac{\partial R}{\partial \theta},$$

which is what optimistix's `ImplicitAdjoint` of the root solve (`gearjax._newton.root_solve`)
computes: the Newton iterations are never differentiated. $\partial R/\partial Y$ is the
shooting Jacobian (block transition matrices), $\partial R/\partial\theta$ a dense Jacobian by
forward mode over the differentiated fields only.

**Reverse mode.** The flow is a `lax.while_loop`, which JAX cannot transpose. Every function
whose derivative passes through the flow (the residual in the root solve, the load measures,
the multipliers) has a custom JVP whose tangent is the product with a dense Jacobian
computed by forward mode (`jax.jacfwd` over the perturbed inputs only: symbolic zeros tell
which), a linear map with a matrix of primals: transposable. So `jax.grad`, `jax.vjp`,
`jax.jacrev` and `eqx.filter_grad` work, at the cost of forward mode (the number of design
fields is small): a reverse pass costs the same Jacobians as a forward one. Derivatives are
first order (the matrices are held constant).

**The measures** are those of `gearjax.load_measures` (peak, RMS, minimum, mean dynamic load
over $B_0$; RMS and peak-to-peak transmission error); the peak's derivative is Danskin's
(the partial derivative at the fixed refined time; see `gearjax._loads`). **The multipliers**
are the eigenvalues of the monodromy matrix $M(Y^*(\theta), \theta)$, a derivative of the
flow, so their sensitivities are second derivatives of the flow (forward over forward); their
derivative is that of the eigenvalues (a simple eigenvalue is differentiable; at a double one,
where a real pair becomes complex, it is not).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._custom_types import Array
from ._integrate import FlowState, FlowStats, _resolve, check_count
from ._loads import LoadMeasures, _measure
from ._models._base import checked_model
from ._newton import dense_tangent
from ._options import IntegrationOptions, merge_options
from ._shooting import (
    PeriodicOrbit,
    _initial_segments,
    _shoot,
    check_shooting_options,
    floquet_multipliers,
    linearise,
    monodromy_from_blocks,
)

__all__ = ["SteadyState", "orbit_sensitivities", "steady_state"]

_SCALARS = ("peak", "rms", "minimum", "mean", "te_rms", "te_peak_to_peak")
QUANTITIES = (*_SCALARS, "multipliers", "y0")


class SteadyState(eqx.Module):
    """A periodic steady state: the orbit, its load measures and its Floquet multipliers.

    **Fields:**

    - `orbit`: the `PeriodicOrbit` (its `y0` and `segment_states` carry the implicit
      derivative; its own `monodromy` and `multipliers` are not differentiated).
    - `measures`: the `LoadMeasures` over one orbit period from `orbit.y0` at $t = 0$.
    - `multipliers`: the Floquet multipliers (complex, decreasing modulus), differentiable in
      the model's fields (forward and reverse mode).
    """

    orbit: PeriodicOrbit
    measures: LoadMeasures
    multipliers: Array


def dense_jvp(fn, y, model):
    """`fn(y, model)` (a pytree of floating arrays) with a transposable custom JVP.

    The tangent is the product with the dense Jacobian of `fn` in `y` and in the model's
    perturbed floating fields (symbolic zeros tell which), computed by `jax.jacfwd` in one
    forward pass, so reverse mode works through the flows inside `fn`.
    """
    dyn, static = eqx.partition(model, eqx.is_inexact_array)

    @jax.custom_jvp
    def f(y, dyn):
        return fn(y, eqx.combine(dyn, static))

    def f_jvp(primals, tangents):
        out = dense_tangent(lambda p: fn(p[0], eqx.combine(p[1], static)), primals, tangents,
                            with_value=True)
        if out is None:
            value = f(*primals)
            return value, jax.tree_util.tree_map(jnp.zeros_like, value)
        return out

    f.defjvp(f_jvp, symbolic_zeros=True)
    return f(y, dyn)


def _measures_of(cfg, periods: int, samples: int):
    def fn(y, model):
        t0 = jnp.zeros((), y.dtype)
        state = FlowState(t0, y, jnp.asarray(model.initial_mode(t0, y), jnp.int32),
                          jnp.zeros((), jnp.int32), FlowStats.zeros())
        return _measure(model, cfg, state, periods, samples)[0]

    return fn


def _multipliers_of(options, periods: int, segments: int):
    def fn(y_flat, model):
        lin = linearise(model, options, y_flat.reshape(segments, -1), periods)
        mu = floquet_multipliers(monodromy_from_blocks(lin.blocks))
        return jnp.stack([jnp.real(mu), jnp.imag(mu)])

    return fn


@eqx.filter_jit
def _steady(model, shoot_opts, cfg, Y0, tol, periods: int, max_iter: int, samples: int):
    orbit = _shoot(model, shoot_opts, Y0, tol, periods, max_iter, None)
    Y = orbit.segment_states
    measures = dense_jvp(_measures_of(cfg, periods, samples), orbit.y0, model)
    parts = dense_jvp(_multipliers_of(shoot_opts, periods, Y.shape[0]), Y.reshape(-1), model)
    mu = jax.lax.complex(parts[0], parts[1])
    return SteadyState(orbit=orbit, measures=measures, multipliers=mu)


def _guess(model, y0_guess, segments, periods, opts, dtype):
    n = model.n_state
    if isinstance(y0_guess, jax.core.Tracer):
        shape = y0_guess.shape
        guess = y0_guess.astype(dtype)
    else:
        guess = np.asarray(y0_guess, dtype=float)
        shape = guess.shape
        if not np.all(np.isfinite(guess)):
            raise ValueError(f"y0_guess = {guess.tolist()} is not finite; allowed: finite "
                             "states")
        guess = jnp.asarray(guess, dtype)
    if shape == (segments, n):
        return guess
    if shape != (n,):
        raise ValueError(f"y0_guess must have shape ({n},) or (segments, {n}) = ({segments}, "
                         f"{n}) (the model's n_state); got {shape}")
    if segments == 1:
        return guess[None]
    return _initial_segments(model, opts, guess, int(periods), int(segments))[0]


def _prepare(model, y0_guess, periods, segments, options, newton_tol, max_iter, samples):
    model = checked_model(model)
    opts = merge_options(options)
    check_shooting_options(periods, segments, newton_tol, max_iter, opts)
    check_count("samples", samples, 3)
    if not hasattr(model, "mesh_force_in_piece") or not hasattr(model, "B0"):
        raise ValueError(f"model = {type(model).__name__} has no mesh_force_in_piece and B0; "
                         "allowed: a model with a mesh force and a static load (SatoModel, "
                         "MullerModel, GearBearingModel)")
    dtype = jnp.result_type(model.nu)
    shoot_opts = opts.for_span(periods / segments)
    Y0 = _guess(model, y0_guess, int(segments), int(periods), shoot_opts, dtype)
    return model, shoot_opts, _resolve(opts, 1.0), Y0, jnp.asarray(newton_tol, dtype)


def steady_state(model, y0_guess, periods: int = 1, *, segments: int = 1,
                 options: IntegrationOptions | None = None, newton_tol: float = 1e-8,
                 max_iter: int = 50, samples: int = 32) -> SteadyState:
    r"""The periodic steady state of a model: orbit, load measures and Floquet multipliers.

    Finds the period-`periods` orbit by shooting (as `gearjax.find_periodic_orbit`, default
    `gearjax.DampedNewton`), measures the dynamic load and the transmission error over one
    orbit period (`gearjax.load_measures` from `orbit.y0` at $t = 0$, `periods` mesh periods)
    and computes the multipliers, all differentiable in the model's array fields: the orbit
    implicitly (optimistix's implicit adjoint: $dY^*/d\theta = -R_Y^{-1} R_\theta$, the Newton
    iterations are not differentiated), the measures and multipliers through dense forward-mode
    Jacobians wrapped in custom JVPs, so that forward mode (`jax.jvp`, `jax.jacfwd`) and
    reverse mode (`jax.grad`, `jax.vjp`, `eqx.filter_grad`) both work (see `gearjax._steady`
    and `docs/sensitivity.md`).

    Pure JAX: `jit`- and `vmap`-able (no host check on traced values: nothing is raised when
    Newton fails; read `orbit.converged` and `orbit.status`).

    **Arguments:**

    - `model`: a model with `mesh_force_in_piece` and `B0` (`SatoModel`, `MullerModel`,
      `GearBearingModel`).
    - `y0_guess`: the Newton guess, the state at $t = 0$ `(n_state,)` or all segment states
      `(segments, n_state)`; not differentiated.
    - `periods`: $p$, the orbit's period in mesh periods (a Müller model with pitch errors:
      a multiple of `z`).
    - `segments`: shooting segments (see `find_periodic_orbit`).
    - `options`: an `IntegrationOptions` (default `IntegrationOptions()`); for derivatives
      compared with finite differences use tight tolerances (1e-12).
    - `newton_tol`, `max_iter`: Newton's tolerance and step budget (see
      `find_periodic_orbit`).
    - `samples`: load samples per stiffness piece, ends included (see `load_measures`).

    **Returns:** a `SteadyState`.
    """
    model, shoot_opts, cfg, Y0, tol = _prepare(model, y0_guess, periods, segments, options,
                                               newton_tol, max_iter, samples)
    return _steady(model, shoot_opts, cfg, Y0, tol, int(periods), int(max_iter), int(samples))


def _check_fields(model, fields):
    if isinstance(fields, str):
        fields = (fields,)
    fields = tuple(fields)
    if not fields:
        raise ValueError("fields = () is empty; allowed: names of the model's scalar fields")
    for name in fields:
        value = getattr(model, name, None) if isinstance(name, str) else None
        if not (eqx.is_inexact_array(value) and jnp.ndim(value) == 0):
            raise ValueError(
                f"fields entry {name!r} is not a scalar floating field of "
                f"{type(model).__name__}; allowed: e.g. 'zeta', 'B', 'B0', 'eta', 'nu'"
                + (", 'a', 'b'" if hasattr(model, "a") else ""))
    if len(set(fields)) != len(fields):
        raise ValueError(f"fields = {fields!r} repeats a name; allowed: distinct names")
    return fields


def orbit_sensitivities(model, y0_guess, fields, *, periods: int = 1, segments: int = 1,
                        mode: str = "forward",
                        quantities=("peak", "rms", "te_rms", "multipliers"),
                        options: IntegrationOptions | None = None, newton_tol: float = 1e-8,
                        max_iter: int = 50, samples: int = 32):
    r"""Derivatives of steady-state quantities with respect to model fields, as an xarray.

    The steady state is `gearjax.steady_state`'s (the orbit differentiated implicitly through
    optimistix's implicit adjoint); the Jacobian of the chosen `quantities` in the chosen
    `fields` is computed in forward mode (`jax.jacfwd`: one pass with a tangent per field) or
    in reverse mode (`jax.jacrev`: one cotangent per output entry, through the transposable
    dense-Jacobian JVPs). Both give the same numbers to round-off.

    **Arguments:**

    - `model`, `y0_guess`, `periods`, `segments`, `options`, `newton_tol`, `max_iter`,
      `samples`: as in `steady_state`.
    - `fields`: names of scalar floating fields of the model (e.g. `("zeta", "B", "eta")`;
      Müller: `"a"`, `"b"`).
    - `mode`: `"forward"` or `"reverse"`.
    - `quantities`: any of `"peak"`, `"rms"`, `"minimum"`, `"mean"`, `"te_rms"`,
      `"te_peak_to_peak"` (the `LoadMeasures`), `"multipliers"`, `"y0"` (the orbit's state at
      $t = 0$).

    **Returns:** an `xarray.Dataset` with dimension `field` (coordinate: the names) and, where
    needed, `multiplier` (1..n, decreasing modulus) and `state` (0..n-1). For each scalar
    quantity `q`: `q` (its value) and `d_q` (`field`); for the multipliers: `multipliers`
    (complex, `multiplier`), `d_multipliers` (complex, $d\mu = d\,\mathrm{Re}\,\mu + i\,
    d\,\mathrm{Im}\,\mu$, `(field, multiplier)`), `abs_multipliers` and `d_abs_multipliers`
    ($d|\mu|$); for `y0`: `y0` and `d_y0` (`(field, state)`). Attributes: `mode`,
    `converged` (the orbit's Newton converged and its integration succeeded), `fields`.
    """
    import xarray as xr

    fields = _check_fields(checked_model(model), fields)
    if mode not in ("forward", "reverse"):
        raise ValueError(f"mode = {mode!r} is not a mode; allowed: 'forward' or 'reverse'")
    if isinstance(quantities, str):
        quantities = (quantities,)
    quantities = tuple(quantities)
    bad = [q for q in quantities if q not in QUANTITIES]
    if bad or not quantities:
        raise ValueError(f"quantities = {quantities!r}: {bad or 'empty'}; allowed: a non-empty "
                         f"subset of {QUANTITIES}")
    model, shoot_opts, cfg, Y0, tol = _prepare(model, y0_guess, periods, segments, options,
                                               newton_tol, max_iter, samples)
    theta0 = jnp.stack([getattr(model, f) for f in fields])

    def values(theta):
        mdl = eqx.tree_at(lambda m: tuple(getattr(m, f) for f in fields), model,
                          tuple(theta[i] for i in range(len(fields))))
        ss = _steady(mdl, shoot_opts, cfg, Y0, tol, int(periods), int(max_iter), int(samples))
        out = {q: getattr(ss.measures, q) for q in quantities if q in _SCALARS}
        if "multipliers" in quantities:
            mu = ss.multipliers
            out["multipliers_re"] = jnp.real(mu)
            out["multipliers_im"] = jnp.imag(mu)
            out["abs_multipliers"] = jnp.abs(mu)
        if "y0" in quantities:
            out["y0"] = ss.orbit.y0
        return out, (out, ss.orbit.converged & (ss.orbit.status == 0))

    jac_fn = jax.jacfwd if mode == "forward" else jax.jacrev
    jac, (value, converged) = jax.jit(jac_fn(lambda th: values(th), has_aux=True))(theta0)
    # Move the field axis (last in the Jacobians) first.
    d = {k: np.moveaxis(np.asarray(v), -1, 0) for k, v in jac.items()}
    v = {k: np.asarray(a) for k, a in value.items()}
    data = {}
    for q in quantities:
        if q in _SCALARS:
            data[q] = ((), v[q])
            data[f"d_{q}"] = (("field",), d[q])
        elif q == "multipliers":
            data["multipliers"] = (("multiplier",), v["multipliers_re"] + 1j * v["multipliers_im"])
            data["d_multipliers"] = (("field", "multiplier"),
                                     d["multipliers_re"] + 1j * d["multipliers_im"])
            data["abs_multipliers"] = (("multiplier",), v["abs_multipliers"])
            data["d_abs_multipliers"] = (("field", "multiplier"), d["abs_multipliers"])
        else:
            data["y0"] = (("state",), v["y0"])
            data["d_y0"] = (("field", "state"), d["y0"])
    coords = {"field": list(fields)}
    if "multipliers" in quantities:
        coords["multiplier"] = np.arange(1, model.n_state + 1)
    if "y0" in quantities:
        coords["state"] = np.arange(model.n_state)
    return xr.Dataset(data, coords=coords,
                      attrs=dict(mode=mode, converged=int(bool(converged)),
                                 fields=",".join(fields)))
