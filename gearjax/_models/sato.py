r"""The Sato et al. (1991) single-mesh gear model, as read in Dyk, Krupa, Osiński (1994) §2."""

import equinox as eqx
import jax.numpy as jnp

from .. import _contact, _stiffness
from .._custom_types import Array, Float
from ._base import AbstractGearModel, as_float_array, check_fields, common_checks


def set_mesh_fields(model, zeta, nu, B, B0, eta, theta, stiffness, contact_ratio, smoothing):
    """Set the single mesh's fields of `model` (called from its `__init__`): the parameters of
    `SatoModel`, shared by `GearBearingModel`. A string `stiffness` names a law, a number is
    the constant stiffness `k0`."""
    model.zeta = as_float_array(zeta, "zeta")
    model.nu = as_float_array(nu, "nu")
    model.B = as_float_array(B, "B")
    model.B0 = as_float_array(B0, "B0")
    model.eta = as_float_array(eta, "eta")
    model.theta = as_float_array(theta, "theta")
    model.contact_ratio = as_float_array(contact_ratio, "contact_ratio")
    if isinstance(stiffness, str):
        if stiffness not in _stiffness.LAWS[:3]:
            raise ValueError(
                f"stiffness = {stiffness!r} is not a known law; allowed: 'trapezoidal', "
                "'rectangular', 'sinusoidal', or a positive number (constant stiffness)"
            )
        model.stiffness = stiffness
        model.k0 = jnp.ones_like(model.nu)
    else:
        model.stiffness = "constant"
        model.k0 = as_float_array(stiffness, "stiffness", field="k0")
    model.smoothing = None if smoothing is None else as_float_array(smoothing, "smoothing")


def stiffness_checks(model) -> list:
    """The range check of a constant stiffness `k0` (none for a named law), for `check`."""
    if model.stiffness != "constant":
        return []
    return [("k0", "stiffness", dict(
        low=0.0, low_open=True, allowed="a positive constant, or one of 'trapezoidal', "
        "'rectangular', 'sinusoidal'"))]


class SatoModel(AbstractGearModel):
    r"""Single gear mesh with time-varying stiffness and dead-zone backlash.

    $$x'' + 2\zeta x' + k(t)\, g(x, \eta) = B\cos(\nu t + \theta) + B_0$$

    in dimensionless (natural-frequency) time $t$; mesh period $T = 2\pi/\nu$. Reference: Dyk,
    Krupa, Osiński (1994) Eqs. (2.2)-(2.6), after Sato et al. (1991); reading fixed in
    `docs/models.md`.

    **Arguments:**

    - `zeta`: damping ratio $\zeta \ge 0$.
    - `nu`: mesh frequency $\nu > 0$ (ratio to the natural frequency).
    - `B`: amplitude of the harmonic excitation (any real).
    - `B0`: static component of the excitation (any real).
    - `eta`: dimensionless backlash $\eta \ge 0$.
    - `theta`: phase of the excitation.
    - `stiffness`: `"trapezoidal"` (2.4), `"rectangular"` (2.5), `"sinusoidal"` (2.6), or a
      positive number $k_0$ for a constant stiffness.
    - `contact_ratio`: $\varepsilon \in (1, 2)$, giving $t_{II} = (\varepsilon - 1)T$ (used by
      the trapezoidal and rectangular laws).
    - `smoothing`: `None` for the exact piecewise model, or $\delta > 0$ for the smoothed model
      (softplus backlash; logistic steps of width $\delta$ for the rectangular law's jumps).

    All numeric parameters are scalar array fields: they can be batched with `jax.vmap`, swept
    and differentiated; an array-valued argument is refused (a batch of models comes from
    `gearjax.sweep`, or from `jax.vmap` over a function that builds one model). The values are
    checked by `check`, here and again at every entry point of gearjax, so a model changed with
    `eqx.tree_at` is refused like a bad argument. The model itself follows the input dtype;
    the paper's tolerances need float64 (`jax.config.update("jax_enable_x64", True)`).
    """

    zeta: Float[Array, ""]
    nu: Float[Array, ""]
    B: Float[Array, ""]
    B0: Float[Array, ""]
    eta: Float[Array, ""]
    theta: Float[Array, ""]
    contact_ratio: Float[Array, ""]
    k0: Float[Array, ""]
    smoothing: Float[Array, ""] | None
    stiffness: str = eqx.field(static=True)

    def __init__(self, zeta, nu, B, B0, eta, theta=0.0, stiffness="trapezoidal",
                 contact_ratio=1.5, smoothing=None):
        set_mesh_fields(self, zeta, nu, B, B0, eta, theta, stiffness, contact_ratio, smoothing)

    def check(self) -> "SatoModel":
        """Check every parameter against its allowed range; returns the model.

        Run by the constructor and by every entry point of gearjax (see
        `AbstractGearModel.check`): a model changed with `eqx.tree_at` is refused with the
        constructor's message. Traced fields are checked at run time (`equinox.error_if`).
        """
        return check_fields(self, common_checks(self, stiffness_checks(self)))

    # -- mesh stiffness -------------------------------------------------------------------

    @property
    def t_double(self) -> Float[Array, ""]:
        r"""Double-contact time $t_{II} = (\varepsilon - 1) T$."""
        return (self.contact_ratio - 1) * self.period

    def mesh_stiffness(self, t):
        """The mesh stiffness $k(t)$ by value (smoothed law for the smoothed model)."""
        return _stiffness.stiffness(self.stiffness, not self.exact, jnp.asarray(t), self.nu,
                                    self.t_double, self.k0, self.smoothing)

    # -- the AbstractGearModel interface ------------------------------------------------------

    @property
    def n_events(self) -> int:
        return 0 if self.smoothing is not None else 2

    def piece_offsets(self):
        return _stiffness.piece_offsets(self.stiffness, not self.exact, self.period,
                                        self.t_double)

    def initial_mode(self, t, y):
        if not self.exact:
            return jnp.zeros((), jnp.int32)
        band = 1e-9 * (1.0 + jnp.abs(self.eta))
        # At rest on a flank the acceleration decides (no backlash force on the boundary).
        a = self.forcing(jnp.asarray(t, jnp.result_type(y))) - 2 * self.zeta * y[1]
        return _contact.region_of(y[0], y[1], self.eta, band, a)

    def segment_vector_field(self, t, y, mode, piece, t_period):
        x, v = y[0], y[1]
        c = t - t_period
        k = _stiffness.stiffness_in_piece(self.stiffness, not self.exact, c, piece, self.nu,
                                          self.t_double, self.k0, self.smoothing)
        if self.exact:
            g = _contact.backlash_in_region(x, self.eta, mode)
        else:
            g = _contact.smooth_backlash(x, self.eta, self.smoothing)
        a = self.forcing(c) - 2 * self.zeta * v - k * g
        return jnp.stack([v, a])

    def event_conditions(self, t, y, mode, piece, t_period):
        del t, piece, t_period
        x = y[0]
        lower = jnp.where(mode == _contact.DRIVE, x, x + self.eta)
        upper = jnp.where(mode == _contact.SEPARATED, -x, -(x + self.eta))
        one = jnp.ones_like(x)
        lower = jnp.where(mode > _contact.BACK, lower, one)
        upper = jnp.where(mode < _contact.DRIVE, upper, one)
        return jnp.stack([lower, upper])

    def next_mode(self, mode, event_mask):
        step = jnp.where(event_mask[0], -1, jnp.where(event_mask[1], 1, 0))
        return (mode + step).astype(jnp.int32)

    def enter_piece(self, t, y, mode, piece, t_period):
        del t, y, piece, t_period
        return mode

    def mesh_force_in_piece(self, t, y, piece, t_period):
        """The mesh force $k(t)\\,g(x, \\eta)$ with the stiffness of time piece `piece` (of the
        period starting at `t_period`): `mesh_force` inside the piece, and at its ends the
        piece's own one-sided limit (the rectangular law's jumps are not resolved by comparing
        `t` with a breakpoint). By value in $x$; broadcasts over `t` and `y`."""
        k = _stiffness.stiffness_in_piece(self.stiffness, not self.exact,
                                          jnp.asarray(t) - t_period, piece, self.nu,
                                          self.t_double, self.k0, self.smoothing)
        return self._load(k, jnp.asarray(y)[..., 0])

    def mesh_force(self, t, y):
        return self._load(self.mesh_stiffness(t), y[..., 0])

    def _load(self, k, x):
        r"""$k\,g(x, \eta)$ by value (exact or smoothed backlash): `mesh_force` and
        `mesh_force_in_piece` differ only in how they take the stiffness $k$."""
        if self.exact:
            g = _contact.backlash(x, self.eta)
        else:
            g = _contact.smooth_backlash(x, self.eta, self.smoothing)
        return k * g
