r"""A piecewise-smooth model of your own, written once: `SwitchedModel` and `check_continuity`.

`AbstractPiecewiseModel` is the low-level interface every analysis drives (segments, integer
contact modes, event conditions, `next_mode`, `enter_piece`, ...). For the common case, a
system whose vector field changes form across $S$ switching surfaces $h_j(t, y) = 0$ and whose
excitation is periodic with $T = 2\pi/\nu$, `SwitchedModel` implements all of it from what a
modeller writes down anyway: the parameters, the state dimension, the surfaces and the smooth
vector field of each region. The guide, with a worked example (the bilinear oscillator of Shaw
& Holmes 1983), is `docs/user_models.md`.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, Float, Int
from ._base import AbstractPiecewiseModel, as_float_array, check_fields, check_parameter

# A state within this distance (relative to 1 + max|y|) of a surface is "on" it for
# `initial_mode`: there the direction of travel decides the side (as `_contact.region_of`).
_BAND = 1e-9


def _broadcast_call(fn, t, y, n: int):
    """`fn(t, y)` of one time and one state `(n,)`, broadcast over leading axes of `t`, `y`."""
    t = jnp.asarray(t)
    y = jnp.asarray(y)
    batch = jnp.broadcast_shapes(jnp.shape(t), y.shape[:-1])
    if batch == ():
        return fn(t, y)
    tb = jnp.broadcast_to(t, batch).reshape(-1)
    yb = jnp.broadcast_to(y, batch + (n,)).reshape(-1, n)
    out = jax.vmap(fn)(tb, yb)
    return out.reshape(batch + out.shape[1:])


def _is_number(value) -> bool:
    if isinstance(value, bool | np.bool_):
        return False
    if isinstance(value, int | float | np.integer | np.floating):
        return True
    return isinstance(value, np.ndarray) and (np.issubdtype(value.dtype, np.integer)
                                              or np.issubdtype(value.dtype, np.floating))


class SwitchedModel(AbstractPiecewiseModel):
    r"""A forced piecewise-smooth model of your own: write the regions and the surfaces once.

    $$y' = f_\sigma(t, y),\qquad \sigma_j = \operatorname{sign} h_j(t, y),\quad j = 0..S-1,$$

    where $h_j$ are the *switching surfaces* (clearances, contact boundaries) and $f_\sigma$
    the smooth vector field of the region with side vector $\sigma \in \{-1, +1\}^S$. The
    excitation is periodic with $T = 2\pi/\nu$ (`nu` is a field), optionally smooth only
    between the time breakpoints `piece_offsets()` of each period. Subclass it and write:

    - the parameters as fields (numbers become float JAX arrays, so that every field can be
      swept, continued, fitted and differentiated; use `eqx.field(static=True)` for flags
      and sizes), among them the forcing frequency `nu`; the dataclass constructor does the
      conversion (a class with its own `__init__` assigns arrays itself, e.g. with
      `jnp.asarray(value, float)`);
    - `n_state`: the state dimension (a class attribute, e.g. `n_state = 2`);
    - `switching_surfaces(t, y)`: the $S$ values $h_j(t, y)$ for one state `y` `(n_state,)`,
      an array `(S,)`;
    - `region_vector_field(t, y, side, piece, t_period)`: $f_\sigma(t, y)$ for one state, with
      `side` the int32 array `(S,)` of $\sigma_j = \pm 1$ (a JAX array: select with
      `jnp.where(side[j] > 0, ..., ...)`, never a Python `if`), `piece` the index of the time
      piece and `t_period` the start of the current period;
    - optionally `piece_offsets()` (default `[0, T]`: a smooth excitation), `switching_names`
      (default `("s0", "s1", ...)`) and `check()` (the parameter ranges, with
      `gearjax.check_fields`; the default checks `nu > 0` only; an override should check
      `nu` too).

    **The requirement: a continuous vector field.** $f_\sigma$ must be continuous across
    every surface, $f_{\sigma}(t, y) = f_{\sigma'}(t, y)$ on $h_j = 0$ where $\sigma, \sigma'$
    differ in entry $j$ (only derivatives may jump: stiffness and damping changes, dead zones,
    stops engaging without impact). The integrators then need no jump of the state, and the
    monodromy matrices and parameter derivatives by AD need no saltation correction
    (saltation matrix $I + (f^+ - f^-)\,\nabla h^\top/(\nabla h \cdot f^-) = I$). An impact
    law (a velocity jump) or a force that jumps (Coulomb friction) is outside this class.
    Check it with `gearjax.check_continuity(model, t, y)` at points on the surfaces; it is not
    checked at construction, where no point on a surface is known in general.

    **What `SwitchedModel` implements.** The contact mode is the side vector $\sigma$ (int32
    `(S,)`, entries $\pm 1$); event condition $j$ is $\sigma_j h_j$, positive inside the
    region, and its downward zero crossing flips $\sigma_j$ (`next_mode`). The initial side of
    a state on a surface (within $10^{-9}(1 + \max|y|)$) is the sign of $\dot h_j$ along the
    flow, and at rest on it the sign of $\ddot h_j$ (the acceleration, as for the gear
    models), $+1$ on a tie. Time pieces do not change the mode (`enter_piece` is the
    identity). Only the exact model: `smoothing` is None (there is no smoothed variant).

    `switching_functions` (the surfaces by value, broadcast over times and states) drives
    the grazing analyses; `vector_field(t, y)` (the field by value, the region from the signs
    of the surfaces) is for plotting and checks. Reference: `docs/user_models.md`.
    """

    def __post_init__(self):
        # Numbers become float arrays: a Python float is a static leaf to JAX, and could not
        # be swept (`gearjax.sweep`), continued or fitted.
        for field in self.__dataclass_fields__.values():
            if field.metadata.get("static", False):
                continue
            value = getattr(self, field.name, None)
            if _is_number(value):
                object.__setattr__(self, field.name,
                                   as_float_array(value, field.name, scalar=False))

    def __check_init__(self):
        n = self.n_state
        if not isinstance(n, int | np.integer) or isinstance(n, bool) or n < 1:
            raise ValueError(f"{type(self).__name__}.n_state = {n!r} is not a state dimension; "
                             "allowed: an integer >= 1 (a class attribute, e.g. n_state = 2)")
        if not isinstance(self.nu, jax.core.Tracer):
            check_parameter("nu", self.nu, low=0.0, low_open=True, allowed="nu > 0")
        y = jax.ShapeDtypeStruct((n,), jnp.result_type(float))
        t = jax.ShapeDtypeStruct((), jnp.result_type(float))
        shape = jax.eval_shape(lambda t, y: jnp.asarray(self.switching_surfaces(t, y)), t,
                               y).shape
        if len(shape) != 1 or shape[0] < 1:
            raise ValueError(
                f"{type(self).__name__}.switching_surfaces(t, y) has shape {shape} for one "
                f"state y of shape ({n},); allowed: a 1-D array (S,) of S >= 1 surfaces "
                "(with the model's fields scalars: a batch of models comes from gearjax.sweep)")
        side = jax.ShapeDtypeStruct(shape, jnp.int32)
        piece = jax.ShapeDtypeStruct((), jnp.int32)
        out = jax.eval_shape(lambda t, y, s, p: jnp.asarray(
            self.region_vector_field(t, y, s, p, t)), t, y, side, piece).shape
        if out != (n,):
            raise ValueError(f"{type(self).__name__}.region_vector_field returns shape {out}; "
                             f"allowed: ({n},), the model's n_state")
        names = self.switching_names
        if len(names) != shape[0]:
            raise ValueError(f"{type(self).__name__}.switching_names = {names!r} has "
                             f"{len(names)} names for {shape[0]} switching surfaces; allowed: "
                             "one name per surface")
        offsets = self.piece_offsets()
        if not isinstance(offsets, jax.core.Tracer) and not isinstance(self.nu, jax.core.Tracer):
            o = np.asarray(offsets, dtype=float)
            period = 2 * np.pi / float(np.max(np.asarray(self.nu)))
            if (o.ndim != 1 or o.size < 2 or o[0] != 0 or np.any(np.diff(o) <= 0)
                    or not np.isclose(o[-1], period, rtol=1e-12, atol=0)):
                raise ValueError(f"{type(self).__name__}.piece_offsets() = {o.tolist()}; "
                                 "allowed: increasing times 0 = o_0 < ... < o_P = T = 2 pi/nu")

    # -- what the user writes -----------------------------------------------------------------

    @abc.abstractmethod
    def switching_surfaces(self, t, y) -> Float[Array, " surfaces"]:
        r"""The switching surfaces $h_j(t, y)$, $j = 0..S-1$, for one time and one state.

        **Arguments:**

        - `t`: the time (a scalar).
        - `y`: the state, shape `(n_state,)`.

        **Returns:** an array `(S,)`; $h_j > 0$ on one side of surface $j$ (`side[j] = +1`),
        $< 0$ on the other.
        """

    @abc.abstractmethod
    def region_vector_field(self, t, y, side, piece, t_period) -> Float[Array, " n_state"]:
        r"""The smooth vector field $f_\sigma(t, y)$ of the region `side`, for one state.

        **Arguments:**

        - `t`: the time (a scalar, absolute).
        - `y`: the state, shape `(n_state,)`.
        - `side`: int32 array `(S,)`, `side[j]` = +1 where $h_j > 0$, -1 where $h_j < 0$
          (a JAX array: use `jnp.where`).
        - `piece`: index of the time piece of `piece_offsets()` (0 for a smooth excitation).
        - `t_period`: the start time of the current period (`t - t_period` in `[0, T]`).

        **Returns:** $y'$, shape `(n_state,)`. Must be continuous across every surface (see
        the class documentation).
        """

    def piece_offsets(self) -> Float[Array, " pieces_plus_one"]:
        """Time breakpoints `0 = o_0 < ... < o_P = T` of the excitation in one period.

        Default `[0, T]` (an excitation smooth over the whole period). Override it when the
        excitation (or a parameter) jumps or kinks at fixed times of the period: the
        integrators end a segment on each breakpoint and `region_vector_field` gets the
        piece's index.
        """
        period = self.period
        return jnp.stack([jnp.zeros_like(period), period])

    @property
    def switching_names(self) -> tuple[str, ...]:
        """Names of the switching surfaces; default `("s0", "s1", ...)`."""
        return tuple(f"s{j}" for j in range(self.n_events))

    def check(self) -> "SwitchedModel":
        """Check the parameters against their ranges; returns the model (default: `nu > 0`).

        Override it to state your parameters' ranges, e.g.
        `return gearjax.check_fields(self, [("nu", "nu", dict(low=0.0, low_open=True,
        allowed="nu > 0")), ("zeta", "zeta", dict(low=0.0, allowed="zeta >= 0"))])`: run by
        the constructor and by every entry point of gearjax (see
        `AbstractPiecewiseModel.check`).
        """
        return check_fields(self, [("nu", "nu", dict(low=0.0, low_open=True,
                                                      allowed="nu > 0"))])

    # -- the AbstractPiecewiseModel interface, implemented once ---------------------------------

    @property
    def smoothing(self) -> None:
        """None: a `SwitchedModel` is integrated exactly (events located), never smoothed."""
        return None

    @property
    def n_events(self) -> int:
        """The number $S$ of switching surfaces (from the shape of `switching_surfaces`)."""
        y = jax.ShapeDtypeStruct((self.n_state,), jnp.result_type(float))
        t = jax.ShapeDtypeStruct((), jnp.result_type(float))
        return int(jax.eval_shape(lambda t, y: jnp.asarray(self.switching_surfaces(t, y)), t,
                                  y).shape[-1])

    def _period_piece(self, t):
        """The start of the period containing `t` and the index of its time piece."""
        period = self.period
        c = jnp.mod(t, period)
        offsets = self.piece_offsets()
        piece = jnp.sum(c >= offsets[1:-1]).astype(jnp.int32)
        return t - c, piece

    def initial_mode(self, t, y) -> Int[Array, " surfaces"]:
        """The side vector of state `y` at time `t` (the sign of each surface; on a surface
        the sign of its first, then second, time derivative along the flow; +1 on a tie)."""
        y = jnp.asarray(y)
        t = jnp.asarray(t, jnp.result_type(y))
        h = jnp.asarray(self.switching_surfaces(t, y))
        side0 = jnp.where(h >= 0, 1, -1).astype(jnp.int32)
        t_period, piece = self._period_piece(t)

        def field(tt, yy):
            return self.region_vector_field(tt, yy, side0, piece, t_period)

        def rate(tt, yy):
            # d h / dt along the flow; the field is continuous, so either side's gives it.
            return jax.jvp(self.switching_surfaces, (tt, yy),
                           (jnp.ones_like(tt), field(tt, yy)))[1]

        h1 = rate(t, y)
        h2 = jax.jvp(rate, (t, y), (jnp.ones_like(t), field(t, y)))[1]
        band = _BAND * (1 + jnp.max(jnp.abs(y)))
        on_surface = jnp.where(jnp.abs(h1) > band, jnp.where(h1 > 0, 1, -1),
                               jnp.where(h2 < 0, -1, 1))
        return jnp.where(jnp.abs(h) > band, side0, on_surface).astype(jnp.int32)

    def segment_vector_field(self, t, y, mode, piece, t_period) -> Float[Array, " n_state"]:
        """`region_vector_field` in the region `mode` (the side vector)."""
        return self.region_vector_field(t, y, mode, piece, t_period)

    def event_conditions(self, t, y, mode, piece, t_period) -> Float[Array, " surfaces"]:
        r"""$\sigma_j h_j(t, y)$: positive inside the region `mode`, zero on its surfaces."""
        del piece, t_period
        h = jnp.asarray(self.switching_surfaces(t, y))
        return mode.astype(h.dtype) * h

    def next_mode(self, mode, event_mask) -> Int[Array, " surfaces"]:
        """The side vector after crossing the surfaces flagged in `event_mask` (flipped)."""
        return jnp.where(event_mask, -mode, mode).astype(jnp.int32)

    def enter_piece(self, t, y, mode, piece, t_period) -> Int[Array, " surfaces"]:
        """The mode is unchanged by a time breakpoint (the identity)."""
        del t, y, piece, t_period
        return mode

    def switching_functions(self, t, y) -> Float[Array, "... surfaces"]:
        """`switching_surfaces` by value, broadcast over leading axes of `t` and `y`."""
        return _broadcast_call(lambda tt, yy: jnp.asarray(self.switching_surfaces(tt, yy)),
                               t, y, self.n_state)

    def vector_field(self, t, y, args=None) -> Float[Array, "... n_state"]:
        """The full vector field $f(t, y)$ by value (the region from the signs of the
        surfaces; on a surface either side's, equal by continuity), broadcast over leading
        axes of `t` and `y`; `f(t, y, args)` with `args` ignored."""
        del args

        def one(tt, yy):
            h = jnp.asarray(self.switching_surfaces(tt, yy))
            side = jnp.where(h >= 0, 1, -1).astype(jnp.int32)
            t_period, piece = self._period_piece(tt)
            return self.region_vector_field(tt, yy, side, piece, t_period)

        return _broadcast_call(one, t, y, self.n_state)


def check_continuity(model: SwitchedModel, t, y, *, tol: float = 1e-8) -> np.ndarray:
    r"""Check that a `SwitchedModel`'s vector field is continuous across its surfaces.

    At each point `(t, y)` on a surface $j$ ($|h_j| \le$ `tol` $(1 + \max|y|)$) the field of
    both sides of surface $j$ is evaluated (the other sides from the signs of their surfaces)
    and compared: the integrators and AD of gearjax assume the jump is zero (see
    `SwitchedModel`). Place the points on the surfaces yourself (e.g. $x = g$ for a stop at
    $x = g$), at the times and velocities you care about.

    **Arguments:**

    - `model`: a `gearjax.SwitchedModel`.
    - `t`: time(s), scalar or broadcastable against the leading axes of `y`.
    - `y`: state(s), `(n_state,)` or `(..., n_state)`.
    - `tol`: the tolerance, relative to `1 + max|y|` on the surface and to `1 + max|f|` on
      the jump.

    **Returns:** the jumps $\max_i |f^+_i - f^-_i|$, shape `(..., S)` (NaN where the point is
    not on surface $j$).

    Raises a ValueError naming the surface, the point and the jump where a jump exceeds
    `tol (1 + max|f|)`, and when no point is on any surface (nothing was checked).
    """
    if not isinstance(model, SwitchedModel):
        raise ValueError(f"model = {model!r} is not a gearjax.SwitchedModel; allowed: a "
                         "subclass of gearjax.SwitchedModel")
    model = type(model).check(model)
    n = model.n_state
    y = jnp.asarray(y, dtype=jnp.result_type(float))
    if y.shape[-1:] != (n,):
        raise ValueError(f"y must have shape (..., {n}) (the model's n_state); got shape "
                         f"{y.shape}")
    if not tol > 0:
        raise ValueError(f"tol = {tol!r} is out of range; allowed: tol > 0")

    both = np.asarray(_jumps(model, jnp.asarray(t, y.dtype), y, tol))
    jumps, scales = both[..., 0, :], both[..., 1, :]
    if np.all(np.isnan(jumps)):
        raise ValueError("no point (t, y) is on a switching surface (|h_j| <= tol (1 + max|y|) "
                         f"for none of them): nothing was checked; allowed: points on the "
                         f"surfaces of {type(model).__name__}")
    bad = np.argwhere(jumps > tol * scales)
    if bad.size:
        idx = tuple(bad[0])
        j = idx[-1]
        point = idx[:-1]
        yy = np.broadcast_to(np.asarray(y), jumps.shape[:-1] + (n,))[point]
        tt = np.broadcast_to(np.asarray(t, dtype=float), jumps.shape[:-1])[point]
        raise ValueError(
            f"the vector field of {type(model).__name__} jumps by {float(jumps[idx]):.3g} "
            f"across surface {model.switching_names[j]!r} at t = {float(tt)!r}, y = "
            f"{yy.tolist()}; allowed: a field continuous across every surface (jump <= "
            f"{tol} (1 + max|f|)), which the integrators and AD assume (no saltation)")
    return jumps


@eqx.filter_jit
def _jumps(model, t, y, tol):
    """The jump of the field across each surface and its scale at each point, `(..., 2, S)`."""

    def one(tt, yy):
        h = jnp.asarray(model.switching_surfaces(tt, yy))
        side = jnp.where(h >= 0, 1, -1).astype(jnp.int32)
        t_period, piece = model._period_piece(tt)
        s = h.shape[0]
        jumps, scales = [], []
        for j in range(s):
            plus = model.region_vector_field(tt, yy, side.at[j].set(1), piece, t_period)
            minus = model.region_vector_field(tt, yy, side.at[j].set(-1), piece, t_period)
            jumps.append(jnp.max(jnp.abs(plus - minus)))
            scales.append(1 + jnp.maximum(jnp.max(jnp.abs(plus)), jnp.max(jnp.abs(minus))))
        on = jnp.abs(h) <= tol * (1 + jnp.max(jnp.abs(yy)))
        return jnp.where(on, jnp.stack(jumps), jnp.nan), jnp.stack(scales)

    return _broadcast_call(lambda tt, yy: jnp.stack(one(tt, yy)), t, y, model.n_state)
