"""The interface every gear model implements, and shared parameter checks."""

import abc
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._custom_types import Array, Float, Int


def as_float_array(value, name: str, *, scalar: bool = True,
                   field: str | None = None) -> Float[Array, "..."]:
    """Convert a numeric parameter to a floating-point JAX array (ints become the default float).

    With `scalar=True` (a scalar field given to a model's constructor) an array of any other
    shape is refused: a batch of models is built by `gearjax.sweep` or by `jax.vmap` over a
    function that builds one model, not by an array-valued field. `field` names the model field
    that holds the value when it differs from the argument `name` (the message tells to sweep
    the field).
    """
    if isinstance(value, jax.core.Tracer):
        arr = value
    else:
        try:
            arr = jnp.asarray(value)
        except TypeError as e:
            raise ValueError(f"{name} must be a number, got {value!r}") from e
        if not (jnp.issubdtype(arr.dtype, jnp.floating)
                or jnp.issubdtype(arr.dtype, jnp.integer)):
            raise ValueError(f"{name} must be a real number, got {value!r}")
        if not jnp.issubdtype(arr.dtype, jnp.floating) or isinstance(value, (int, float)):
            # Python numbers become strongly typed arrays of the default float dtype.
            arr = jnp.asarray(value, dtype=jax.dtypes.canonicalize_dtype(jnp.float64))
    if scalar and jnp.ndim(arr) != 0:
        raise ValueError(
            f"{name} has shape {jnp.shape(arr)}; allowed: a scalar (one model has one value of "
            f"{name}). For a batch of values use gearjax.sweep(model, {{{field or name!r}: "
            "values}, "
            "...), or jax.vmap a function that builds one model from one value"
        )
    return arr


def _concrete(x):
    """The value of `x` as numpy, or None when it is traced."""
    if x is None or isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def check_parameter(name, value, *, low=-math.inf, high=math.inf, low_open=False,
                    high_open=False, allowed: str):
    """Check a parameter against its allowed range; returns `value` (checked).

    A concrete value (or a batch of values, any shape) outside the range raises a ValueError
    naming the parameter, the first bad value and the allowed range. A traced value (inside
    `jit`, `vmap`, `jax.jacfwd`, ...) is returned wrapped by `equinox.error_if`, which raises
    at run time with the same message (less the value) if any entry is out of range: use the
    returned value for the check to take effect. Non-finite values are refused too.
    """
    if value is None:
        return value
    arr = _concrete(value)
    if arr is None:
        bad, msg = _traced_check(name, value, low=low, high=high, low_open=low_open,
                                 high_open=high_open, allowed=allowed)
        return eqx.error_if(value, bad, msg)
    if arr.ndim == 0:
        # The common case (one model), in Python floats: a few microseconds per parameter.
        v = float(arr)
        if not math.isfinite(v):
            raise ValueError(f"{name} = {value!r} is not finite; allowed: {allowed}")
        if (v <= low if low_open else v < low) or (v >= high if high_open else v > high):
            raise ValueError(f"{name} = {v!r} is out of range; allowed: {allowed}")
        return value
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} = {value!r} is not finite; allowed: {allowed}")
    bad_low = (arr <= low) if low_open else (arr < low)
    bad_high = (arr >= high) if high_open else (arr > high)
    bad = bad_low | bad_high
    if np.any(bad):
        shown = arr if arr.ndim == 0 else arr[bad].reshape(-1)[0]
        raise ValueError(f"{name} = {float(shown)!r} is out of range; allowed: {allowed}")
    return value


def _traced_check(name, x, *, low=-math.inf, high=math.inf, low_open=False, high_open=False,
                  allowed: str):
    """The predicate (any entry bad) and message of `check_parameter` for a traced value."""
    bad = ~jnp.isfinite(x)
    if low > -math.inf:
        bad = bad | ((x <= low) if low_open else (x < low))
    if high < math.inf:
        bad = bad | ((x >= high) if high_open else (x > high))
    return jnp.any(bad), f"{name} is out of range (or not finite); allowed: {allowed}"


_FINITE = dict(allowed="any finite number")


def common_checks(model, extra=()) -> list:
    """The `check_fields` list of a gear model: the fields every model has (zeta, nu, B, B0,
    eta, theta, contact_ratio), then the model's own `extra` checks, then `smoothing` when the
    model is smoothed. One place for the ranges the Sato and Müller models share."""
    checks = [
        ("zeta", "zeta", dict(low=0.0, allowed="zeta >= 0")),
        ("nu", "nu", dict(low=0.0, low_open=True, allowed="nu > 0")),
        ("B", "B", _FINITE),
        ("B0", "B0", _FINITE),
        ("eta", "eta", dict(low=0.0, allowed="eta >= 0")),
        ("theta", "theta", _FINITE),
        ("contact_ratio", "contact_ratio",
         dict(low=1.0, high=2.0, low_open=True, high_open=True,
              allowed="1 < contact_ratio < 2")),
        *extra,
    ]
    if model.smoothing is not None:
        checks.append(("smoothing", "smoothing", dict(
            low=0.0, low_open=True, allowed="smoothing > 0 (or None for the exact model)")))
    return checks


def check_fields(model, checks):
    """Apply `check_parameter` to fields of `model`; returns the model with checked fields.

    `checks`: `(field, name, kwargs)` triples (`name` is the parameter's name in messages, e.g.
    the constructor argument). Concrete fields are only checked (the same model comes back);
    traced ones are replaced by their `equinox.error_if`-wrapped values.
    """
    fields, values, preds, msgs = [], [], [], []
    for field, name, kwargs in checks:
        value = getattr(model, field)
        if isinstance(value, jax.core.Tracer):
            bad, msg = _traced_check(name, value, **kwargs)
            fields.append(field)
            values.append(value)
            preds.append(bad)
            msgs.append(msg)
        else:
            check_parameter(name, value, **kwargs)
    if not fields:
        return model
    # One run-time check (one `lax.cond`) for all traced fields, naming the first bad one.
    preds = jnp.stack(preds)
    values = eqx.branched_error_if(tuple(values), jnp.any(preds), jnp.argmax(preds), msgs)
    return eqx.tree_at(lambda m: tuple(getattr(m, f) for f in fields), model, values)


def checked_model(model, name: str = "model"):
    """`model.check()` for an entry point of gearjax; a non-model is refused by name."""
    if not isinstance(model, AbstractPiecewiseModel):
        raise ValueError(f"{name} = {model!r} is not a gearjax model; allowed: an "
                         "AbstractPiecewiseModel such as gearjax.SatoModel, gearjax.MullerModel, "
                         "gearjax.GearBearingModel or a gearjax.SwitchedModel of your own")
    # (Called through the class: an equinox bound method is a module built per access.)
    return type(model).check(model)


def period_and_piece(model, t):
    """Index (a float) of the mesh period containing `t` and the piece of that period, snapped
    onto a breakpoint within rounding (64 ulp of `max(|t|, T)`): the one rule by which the
    integrators and the models place a time."""
    t = jnp.asarray(t)
    period = model.period
    offsets = model.piece_offsets()
    tol = 64 * jnp.finfo(t.dtype).eps * jnp.maximum(jnp.abs(t), period)
    m = jnp.floor(t / period)
    # Snap onto a period start when within rounding of it.
    m = jnp.where(t - m * period >= period - tol, m + 1, m)
    m = jnp.where(t - m * period < -tol, m - 1, m)
    c = t - m * period
    piece = jnp.zeros(jnp.shape(c), jnp.int32)
    for k in range(1, offsets.shape[0] - 1):
        piece = piece + ((c + tol) >= offsets[k]).astype(jnp.int32)
    return m, piece


class AbstractPiecewiseModel(eqx.Module):
    r"""A forced piecewise-smooth model with `n_state` states: the interface every analysis of
    gearjax drives (`simulate`, `poincare`, `sweep`, `find_periodic_orbit`, `continuation`,
    `bifurcation_curve`, `lyapunov_spectrum`, `fit`, ...).

    The excitation is periodic with the mesh period $T = 2\pi/\nu$ (field `nu`). The integrators
    split time into *segments*: each segment lies within one smooth *piece* of one period
    (between the time breakpoints `piece_offsets` of the excitation) and within one contact
    *mode* (any integer array the model uses, e.g. which side of each clearance the state is
    on). Inside a segment the vector field is smooth, so the solver keeps its order; a segment
    ends at the next breakpoint, or at a located event (an event condition crossing zero
    downwards), after which `next_mode` gives the new mode. Smoothed models (`smoothing` not
    None) have a single mode and no events.

    The gear models (`SatoModel`, `MullerModel`: `AbstractGearModel`; `GearBearingModel`) and a
    model of your own (`gearjax.SwitchedModel`, the short way to write one) implement it.
    Concrete models provide all abstract variables and methods; `check`, the model's range
    check (the default checks nothing), is the one concrete method a model overrides.
    """

    nu: eqx.AbstractVar[Float[Array, ""]]
    smoothing: eqx.AbstractVar[Float[Array, ""] | None]

    def check(self) -> "AbstractPiecewiseModel":
        """Check every parameter against its allowed range; returns the model.

        The one check of a model's values: the constructor runs it, and so does every entry
        point of gearjax (`simulate`, `poincare`, `flow`, `advance`, `FlowState.start`,
        `sweep`, `find_periodic_orbit`, `continuation`, `lyapunov_spectrum`, `fit`, ...), so a
        model changed with `eqx.tree_at` is refused like a bad constructor argument: a
        ValueError naming the parameter, its value and the allowed range. Fields may hold a
        batch of values (as `gearjax.sweep` builds); each value is checked. Traced fields
        (inside `jit`/`vmap`/`jax.jacfwd`) are checked at run time by `equinox.error_if`: the
        returned model carries those checks, use it.

        The default checks nothing: a model of your own states its ranges by overriding
        `check` (raise a ValueError naming the parameter, return the model, e.g. with
        `gearjax.check_fields`); it is the one concrete method a model overrides.
        """
        return self

    def __check_init__(self):
        type(self).check(self)

    @property
    def period(self) -> Float[Array, ""]:
        """The mesh period $T = 2\\pi/\\nu$."""
        return 2 * jnp.pi / self.nu

    @property
    def exact(self) -> bool:
        """True for the exact piecewise model, False for the smoothed one."""
        return self.smoothing is None

    @property
    @abc.abstractmethod
    def n_state(self) -> int:
        """The dimension of the state `y` (static): 2 for the one-mesh gear models."""

    @property
    def excitation_periods(self) -> int:
        """Mesh periods after which the excitation repeats (1, or `z` for per-tooth errors)."""
        return 1

    @property
    @abc.abstractmethod
    def n_events(self) -> int:
        """Number of event conditions per mode (static)."""

    @abc.abstractmethod
    def piece_offsets(self) -> Float[Array, " pieces_plus_one"]:
        """Time offsets `0 = o_0 < ... < o_P = T` of the smooth pieces of one mesh period."""

    @abc.abstractmethod
    def initial_mode(self, t, y) -> Int[Array, "..."]:
        """The contact mode of state `y` at time `t`."""

    @abc.abstractmethod
    def segment_vector_field(self, t, y, mode, piece, t_period) -> Float[Array, " n_state"]:
        """The smooth vector field of one segment (contact mode `mode`, piece `piece` of the
        period starting at `t_period`)."""

    @abc.abstractmethod
    def event_conditions(self, t, y, mode, piece, t_period) -> Float[Array, " events"]:
        """Conditions positive inside `mode`; a downward zero crossing ends the segment."""

    @abc.abstractmethod
    def next_mode(self, mode, event_mask) -> Int[Array, "..."]:
        """The mode after the events flagged in `event_mask` (one True entry) crossed."""

    @abc.abstractmethod
    def enter_piece(self, t, y, mode, piece, t_period) -> Int[Array, "..."]:
        """The mode at the start of time piece `piece` (of the period starting at `t_period`).

        Called whenever a segment ends on a time breakpoint. Models whose contacts are fixed
        (Sato) return `mode`; models where tooth pairs enter or leave mesh at breakpoints
        (Müller) update the entering pair's contact state here.
        """

    @abc.abstractmethod
    def switching_functions(self, t, y) -> Float[Array, "... switches"]:
        r"""The contact switching functions at `(t, y)`, by value, broadcasting over `t` and `y`.

        Each is positive on one side of a contact boundary (e.g. while a pair of flanks is in
        contact) and zero on it; an orbit *grazes* a boundary where the minimum over its period
        of one of them is zero (`gearjax.continuation`, `gearjax.bifurcation_curve`).
        `switching_names` names them.
        """

    @property
    def switching_names(self) -> tuple[str, ...]:
        """Names of the switching functions, one per entry of `switching_functions`."""
        return ("separation", "back_flank")

    @abc.abstractmethod
    def vector_field(self, t, y, args=None) -> Float[Array, " n_state"]:
        """The full vector field $f(t, y)$ evaluated by value (kinks included), `f(t, y, args)`."""


class AbstractGearModel(AbstractPiecewiseModel):
    r"""A forced one-degree-of-freedom gear-mesh model
    $x'' + 2\zeta x' + F(t, x) = B_0 + B\cos(\nu t + \theta)$, state $y = (x, x')$.

    The interface of `AbstractPiecewiseModel` (segments, pieces, modes, events) with the
    single mesh's fields and the concrete `vector_field`, `forcing` and
    `switching_functions` of a one-mesh model; `SatoModel` and `MullerModel` implement it.
    """

    zeta: eqx.AbstractVar[Float[Array, ""]]
    nu: eqx.AbstractVar[Float[Array, ""]]
    B: eqx.AbstractVar[Float[Array, ""]]
    B0: eqx.AbstractVar[Float[Array, ""]]
    eta: eqx.AbstractVar[Float[Array, ""]]
    theta: eqx.AbstractVar[Float[Array, ""]]
    smoothing: eqx.AbstractVar[Float[Array, ""] | None]

    @property
    def n_state(self) -> int:
        """The state's dimension: 2, `(x, x')`."""
        return 2

    def forcing(self, c):
        """External excitation $B_0 + B\\cos(\\nu c + \\theta)$ at time `c` since a period start."""
        return self.B0 + self.B * jnp.cos(self.nu * c + self.theta)

    @abc.abstractmethod
    def mesh_force(self, t, y) -> Float[Array, "..."]:
        """The mesh force $F(t, x)$ (the paper's dynamic load), by value, broadcasting over t, y."""

    def switching_functions(self, t, y) -> Float[Array, "... 2"]:
        r"""The two contact switching functions $(h_s, h_b)$ at `(t, y)`, by value.

        $h_s$ (tooth separation) is positive while the drive flanks are in contact and
        $h_b$ (back-flank contact) positive while the back flanks are apart; an orbit *grazes*
        a contact boundary where the minimum over its period of one of them is zero (see
        `gearjax.continuation` and `gearjax.bifurcation_curve`). The default is the single
        mesh's, $h_s = x$ and $h_b = x + \eta$; the Müller model overrides it with the tooth
        pairs in mesh. Broadcasts over `t` and `y` (`y` of shape `(..., 2)`).
        """
        del t
        x = jnp.asarray(y)[..., 0]
        return jnp.stack([x, x + self.eta], axis=-1)

    def vector_field(self, t, y, args=None) -> Float[Array, " 2"]:
        """The full vector field $f(t, y)$ evaluated by value (kinks included), `f(t, y, args)`."""
        del args
        v = y[..., 1]
        c = jnp.mod(t, self.period)
        a = self.forcing(c) - 2 * self.zeta * v - self.mesh_force(t, y)
        return jnp.stack([v, a], axis=-1)


def dynamic_load(model: AbstractGearModel, t, y):
    """The dynamic load $P(t) = F(t, x)$ (for the Sato model $k(t)\\,g(x, \\eta)$).

    Negative values mean contact on the back flank (the second line of action).

    **Arguments:**

    - `model`: any gearjax model.
    - `t`: times, shape `(n,)` or scalar.
    - `y`: states, shape `(n, 2)` or `(2,)`.

    **Returns:** the load at each time, shape `(n,)` or scalar.
    """
    return model.mesh_force(jnp.asarray(t), jnp.asarray(y))
