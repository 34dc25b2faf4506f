r"""A spur gear pair on flexible bearings with radial clearances (after Kahraman & Singh 1991).

The Sato mesh (time-varying stiffness, backlash, static load, transmission-error excitation) of
`SatoModel`, with the pinion's and the gear's centres also moving along the line of action on
bearings of stiffness $\kappa_{p,g}$, viscous damping $\zeta_{p,g}$ and radial clearance
$\eta_{p,g}$ (a symmetric dead zone). Equations, their derivation from Newton's laws and the
non-dimensionalisation: `docs/models.md` §3.

**Modes.** The contact state is an int32 array of shape `(3,)`: the regions of the mesh, the
pinion bearing and the gear bearing, each 0 (the negative side: back flank, or a bearing in
contact at $u \le -\eta_b$), 1 (inside the dead zone) or 2 (the positive side: drive flank, or
$u \ge \eta_b$), as `_contact`'s convention. 27 modes; the vector field is continuous across
every switch.

**Events.** Six conditions, two per dead zone in the order (mesh, pinion bearing, gear
bearing), each positive inside the mode (as `SatoModel.event_conditions` for its one dead
zone). Each is offset by $h = 10^{-7}$ (`_HYSTERESIS`, as `MullerModel`'s): a switch is located
when the gap has passed its boundary by $h$, so that the reverse condition of the new mode
starts near $+2h$ instead of at a rounding-sized value of either sign. Without it, a reverse
condition starting slightly negative hides every other crossing during the first step of the
segment (diffrax triggers on a positive to non-positive change of the one scalar condition, the
minimum of the six), and with three dead zones a second switch right after the first is not
rare. The vector field is continuous at a switch, so a switch late by $h$ changes the state by
$O(h^2/|\dot s|)$ ($|\dot s|$ the gap's speed; grazing: $O(h^{3/2})$), below the integration
tolerance.

**Closed dead zones.** A dead zone of width 0 (`eta = 0`, or a bearing with no clearance) is
linear, $g(s, 0) = s$ on both sides: its two conditions are switched off and its region is never
"inside" (`initial_mode` gives 2 on its boundary), so a zero-clearance bearing costs no events.
"""

import equinox as eqx
import jax.numpy as jnp

from .. import _contact, _stiffness
from .._custom_types import Array, Float
from ._base import AbstractPiecewiseModel, as_float_array, check_fields, common_checks
from .sato import set_mesh_fields, stiffness_checks

BACK, INSIDE, DRIVE = _contact.BACK, _contact.SEPARATED, _contact.DRIVE

# Event conditions are offset by this much (in units of the coordinates): see the module
# documentation.
_HYSTERESIS = 1e-7

_SWITCHING_NAMES = ("separation", "back_flank", "pinion_bearing_lift", "pinion_bearing_opposite",
                    "gear_bearing_lift", "gear_bearing_opposite")


def bearing_dead_zone(s, clearance):
    r"""The symmetric dead zone $g_c(s, c_r)$: $s - c_r$ ($s \ge c_r$), 0 ($|s| < c_r$),
    $s + c_r$ ($s \le -c_r$), by value. Equal to the backlash law `g(s - c_r, 2 c_r)`."""
    return _contact.backlash(s - clearance, 2 * clearance)


def smooth_bearing_dead_zone(s, clearance, delta):
    r"""The smoothed symmetric dead zone
    $\delta\,\mathrm{softplus}((s - c_r)/\delta) - \delta\,\mathrm{softplus}(-(s + c_r)/\delta)$:
    `_contact.smooth_backlash(s - c_r, 2 c_r, delta)`, the construction of the smoothed backlash.
    It is $C^\infty$, within $\delta\ln 2$ of $g_c$, and exactly $s$ for $c_r = 0$."""
    return _contact.smooth_backlash(s - clearance, 2 * clearance, delta)


class GearBearingModel(AbstractPiecewiseModel):
    r"""A spur pair whose pinion and gear move along the line of action on flexible bearings with
    radial clearances: 3 coordinates, 6 states, 3 dead zones (`docs/models.md` §3).

    $$x'' + w = B_0 + B\cos(\nu\tau + \theta),$$
    $$\mu_p u_p'' + 2\zeta_p u_p' + \kappa_p\, g_c(u_p, \eta_p) + w = 0,$$
    $$\mu_g u_g'' + 2\zeta_g u_g' + \kappa_g\, g_c(u_g, \eta_g) - w = 0,$$
    $$w = k(\tau)\, g(\delta, \eta) + 2\zeta\delta', \qquad \delta = x + u_p - u_g,$$

    with $g$ the mesh backlash of `SatoModel`, $g_c$ the symmetric bearing dead zone
    ($s - \eta_b$ for $s \ge \eta_b$, 0 inside, $s + \eta_b$ for $s \le -\eta_b$) and $k(\tau)$
    the Sato stiffness law. $x$ is the transmission error of rigid shafts (the Sato model's
    coordinate), $u_p, u_g$ the bearing displacements, $\delta$ the mesh deflection. State
    $y = (x, x', u_p, u_p', u_g, u_g')$. A static load $B_0 > 0$ pushes the pinion to
    $u_p \le -\eta_p$ and the gear to $u_g \ge \eta_g$. As $\kappa_p, \kappa_g \to \infty$ with
    $\eta_p = \eta_g = 0$ the model tends to `SatoModel` (error $O(1/\kappa)$).

    **Arguments:**

    - `zeta`, `nu`, `B`, `B0`, `eta`, `theta`, `stiffness`, `contact_ratio`: the mesh, as
      `SatoModel` (mesh damping $\zeta \ge 0$ acting on $\delta'$, mesh frequency $\nu > 0$,
      excitation $B$, static load $B_0$, backlash $\eta \ge 0$, phase, stiffness law,
      $1 < \varepsilon < 2$).
    - `mu_p`, `mu_g`: bearing masses over the equivalent mass of the mesh, $> 0$.
    - `kappa_p`, `kappa_g`: bearing stiffnesses over the mesh stiffness scale, $> 0$.
    - `zeta_p`, `zeta_g`: bearing damping (scaled like $\zeta$), $\ge 0$.
    - `eta_p`, `eta_g`: radial bearing clearances (in units of the length scale), $\ge 0$.
    - `smoothing`: `None` for the exact piecewise model, or $\delta > 0$: softplus dead zones
      for the mesh and both bearings (`smooth_bearing_dead_zone`), one mode, no events.

    **Defaults** (a choice, stated here): $\mu_p = \mu_g = 1$ (each body as heavy as the
    equivalent mass: for equal wheels $m_e = m/2$ of a ring-like body, $m$ a solid disc's, so 1
    lies between); $\kappa_p = \kappa_g = 5$ (bearings five times stiffer than the mesh, the
    order of rolling-element bearings on a short shaft: soft enough that the bearing modes,
    $\sqrt{\kappa/\mu} \approx 2.2$, lie near the paper's $\nu$ range); $\zeta_p = \zeta_g =
    0.05$; no clearances ($\eta_p = \eta_g = 0$), so the default model only adds flexibility.

    All numeric parameters are scalar array fields (vmappable, swept, differentiated), checked
    by `check` here and at every entry point of gearjax, as for `SatoModel`.
    """

    zeta: Float[Array, ""]
    nu: Float[Array, ""]
    B: Float[Array, ""]
    B0: Float[Array, ""]
    eta: Float[Array, ""]
    theta: Float[Array, ""]
    contact_ratio: Float[Array, ""]
    k0: Float[Array, ""]
    mu_p: Float[Array, ""]
    mu_g: Float[Array, ""]
    kappa_p: Float[Array, ""]
    kappa_g: Float[Array, ""]
    zeta_p: Float[Array, ""]
    zeta_g: Float[Array, ""]
    eta_p: Float[Array, ""]
    eta_g: Float[Array, ""]
    smoothing: Float[Array, ""] | None
    stiffness: str = eqx.field(static=True)

    def __init__(self, zeta, nu, B, B0, eta, theta=0.0, stiffness="trapezoidal",
                 contact_ratio=1.5, *, mu_p=1.0, mu_g=1.0, kappa_p=5.0, kappa_g=5.0,
                 zeta_p=0.05, zeta_g=0.05, eta_p=0.0, eta_g=0.0, smoothing=None):
        set_mesh_fields(self, zeta, nu, B, B0, eta, theta, stiffness, contact_ratio, smoothing)
        self.mu_p = as_float_array(mu_p, "mu_p")
        self.mu_g = as_float_array(mu_g, "mu_g")
        self.kappa_p = as_float_array(kappa_p, "kappa_p")
        self.kappa_g = as_float_array(kappa_g, "kappa_g")
        self.zeta_p = as_float_array(zeta_p, "zeta_p")
        self.zeta_g = as_float_array(zeta_g, "zeta_g")
        self.eta_p = as_float_array(eta_p, "eta_p")
        self.eta_g = as_float_array(eta_g, "eta_g")

    def check(self) -> "GearBearingModel":
        """Check every parameter against its allowed range; returns the model.

        Run by the constructor and by every entry point of gearjax (see
        `AbstractPiecewiseModel.check`): a model changed with `eqx.tree_at` is refused with the
        constructor's message. Traced fields are checked at run time (`equinox.error_if`).
        """
        extra = stiffness_checks(self)
        for name in ("mu_p", "mu_g", "kappa_p", "kappa_g"):
            extra.append((name, name, dict(low=0.0, low_open=True, allowed=f"{name} > 0")))
        for name in ("zeta_p", "zeta_g", "eta_p", "eta_g"):
            extra.append((name, name, dict(low=0.0, allowed=f"{name} >= 0")))
        return check_fields(self, common_checks(self, extra))

    # -- the excitation and the mesh ---------------------------------------------------------

    @property
    def n_state(self) -> int:
        """The state's dimension: 6, `(x, x', u_p, u_p', u_g, u_g')`."""
        return 6

    @property
    def t_double(self) -> Float[Array, ""]:
        r"""Double-contact time $t_{II} = (\varepsilon - 1) T$."""
        return (self.contact_ratio - 1) * self.period

    def forcing(self, c):
        """External excitation $B_0 + B\\cos(\\nu c + \\theta)$ at time `c` since a period start."""
        return self.B0 + self.B * jnp.cos(self.nu * c + self.theta)

    def mesh_stiffness(self, t):
        """The mesh stiffness $k(t)$ by value (smoothed law for the smoothed model)."""
        return _stiffness.stiffness(self.stiffness, not self.exact, jnp.asarray(t), self.nu,
                                    self.t_double, self.k0, self.smoothing)

    @staticmethod
    def mesh_deflection(y):
        r"""The mesh deflection $\delta = x + u_p - u_g$ and its rate, broadcasting over `y`."""
        y = jnp.asarray(y)
        return (y[..., 0] + y[..., 2] - y[..., 4], y[..., 1] + y[..., 3] - y[..., 5])

    def mesh_force(self, t, y) -> Float[Array, "..."]:
        r"""The elastic mesh load $k(t)\,g(\delta, \eta)$ (as `SatoModel.mesh_force`, of the mesh
        deflection $\delta$; without the damping term $2\zeta\delta'$), by value, broadcasting
        over `t` and `y` (shape `(..., 6)`). Negative: contact on the back flank."""
        return self._load(self.mesh_stiffness(t), self.mesh_deflection(y)[0])

    def mesh_force_in_piece(self, t, y, piece, t_period):
        """`mesh_force` with the stiffness of time piece `piece` (of the period starting at
        `t_period`): the piece's own one-sided limit at its ends (see
        `SatoModel.mesh_force_in_piece`). Broadcasts over `t` and `y`."""
        k = _stiffness.stiffness_in_piece(self.stiffness, not self.exact,
                                          jnp.asarray(t) - t_period, piece, self.nu,
                                          self.t_double, self.k0, self.smoothing)
        return self._load(k, self.mesh_deflection(y)[0])

    def _load(self, k, delta):
        r"""$k\,g(\delta, \eta)$ by value (exact or smoothed backlash) of the mesh deflection:
        `mesh_force` and `mesh_force_in_piece` differ only in how they take the stiffness."""
        if self.exact:
            g = _contact.backlash(delta, self.eta)
        else:
            g = _contact.smooth_backlash(delta, self.eta, self.smoothing)
        return k * g

    def _accelerations(self, c, y, k, g_mesh, g_p, g_g):
        """$(x'', u_p'', u_g'')$ from the three dead-zone values and the stiffness."""
        v, vp, vg = y[..., 1], y[..., 3], y[..., 5]
        _, ddelta = self.mesh_deflection(y)
        w = k * g_mesh + 2 * self.zeta * ddelta
        ax = self.forcing(c) - w
        ap = (-2 * self.zeta_p * vp - self.kappa_p * g_p - w) / self.mu_p
        ag = (-2 * self.zeta_g * vg - self.kappa_g * g_g + w) / self.mu_g
        return jnp.stack([v, ax, vp, ap, vg, ag], axis=-1)

    def _by_value(self, t, y):
        """The vector field by value at absolute time `t` (kinks included)."""
        y = jnp.asarray(y)
        c = jnp.mod(t, self.period)
        delta, _ = self.mesh_deflection(y)
        up, ug = y[..., 2], y[..., 4]
        if self.exact:
            g = _contact.backlash(delta, self.eta)
            gp = bearing_dead_zone(up, self.eta_p)
            gg = bearing_dead_zone(ug, self.eta_g)
        else:
            g = _contact.smooth_backlash(delta, self.eta, self.smoothing)
            gp = smooth_bearing_dead_zone(up, self.eta_p, self.smoothing)
            gg = smooth_bearing_dead_zone(ug, self.eta_g, self.smoothing)
        return self._accelerations(c, y, self.mesh_stiffness(t), g, gp, gg)

    def vector_field(self, t, y, args=None) -> Float[Array, " 6"]:
        """The full vector field $f(t, y)$ evaluated by value (kinks included), `f(t, y, args)`;
        broadcasts over `t` and `y` (shape `(..., 6)`)."""
        del args
        return self._by_value(t, y)

    # -- the AbstractPiecewiseModel interface ------------------------------------------------

    @property
    def n_events(self) -> int:
        return 0 if self.smoothing is not None else 6

    def piece_offsets(self):
        return _stiffness.piece_offsets(self.stiffness, not self.exact, self.period,
                                        self.t_double)

    def _gaps(self, y):
        """The three dead zones as backlash laws `g(s, width)`: `(s, width)` per dead zone."""
        delta, _ = self.mesh_deflection(y)
        return ((delta, self.eta), (y[..., 2] - self.eta_p, 2 * self.eta_p),
                (y[..., 4] - self.eta_g, 2 * self.eta_g))

    def initial_mode(self, t, y):
        r"""The regions of the three dead zones at `(t, y)`, robust on their boundaries as
        `_contact.region_of`: within a small band of a boundary the gap's rate decides, and at
        rest there its acceleration (the vector field by value, which is continuous: the dead
        zone's own force is zero on its boundary)."""
        if not self.exact:
            return jnp.zeros((3,), jnp.int32)
        y = jnp.asarray(y)
        f = self._by_value(jnp.asarray(t, jnp.result_type(y)), y)
        rates = (y[1] + y[3] - y[5], y[3], y[5])
        accels = (f[1] + f[3] - f[5], f[3], f[5])
        regions = []
        for (s, width), rate, acc in zip(self._gaps(y), rates, accels):
            band = 1e-9 * (1.0 + jnp.abs(width))
            region = _contact.region_of(s, rate, width, band, acc)
            # A closed dead zone is linear (g(s, 0) = s on both sides): never inside it.
            regions.append(jnp.where((width == 0) & (region == INSIDE), DRIVE, region))
        return jnp.stack(regions).astype(jnp.int32)

    def segment_vector_field(self, t, y, mode, piece, t_period):
        c = t - t_period
        k = _stiffness.stiffness_in_piece(self.stiffness, not self.exact, c, piece, self.nu,
                                          self.t_double, self.k0, self.smoothing)
        (sm, wm), (sp, wp), (sg, wg) = self._gaps(y)
        if self.exact:
            g = _contact.backlash_in_region(sm, wm, mode[0])
            gp = _contact.backlash_in_region(sp, wp, mode[1])
            gg = _contact.backlash_in_region(sg, wg, mode[2])
        else:
            g = _contact.smooth_backlash(sm, wm, self.smoothing)
            gp = _contact.smooth_backlash(sp, wp, self.smoothing)
            gg = _contact.smooth_backlash(sg, wg, self.smoothing)
        return self._accelerations(c, y, k, g, gp, gg)

    def event_conditions(self, t, y, mode, piece, t_period):
        del t, piece, t_period
        conds = []
        for j, (s, width) in enumerate(self._gaps(y)):
            state = mode[j]
            one = jnp.ones_like(s)
            lower = jnp.where(state == DRIVE, s, s + width)
            upper = jnp.where(state == INSIDE, -s, -(s + width))
            # A closed dead zone (width 0) is linear: its law is s on both sides, no events.
            closed = width == 0
            conds.append(jnp.where((state > BACK) & ~closed, lower + _HYSTERESIS, one))
            conds.append(jnp.where((state < DRIVE) & ~closed, upper + _HYSTERESIS, one))
        return jnp.stack(conds)

    def next_mode(self, mode, event_mask):
        step = jnp.where(event_mask[0::2], -1, jnp.where(event_mask[1::2], 1, 0))
        return (mode + step.astype(mode.dtype)).astype(jnp.int32)

    def enter_piece(self, t, y, mode, piece, t_period):
        del t, y, piece, t_period
        return mode

    # -- switching functions --------------------------------------------------------------------

    @property
    def switching_names(self) -> tuple[str, ...]:
        """`("separation", "back_flank", "pinion_bearing_lift", "pinion_bearing_opposite",
        "gear_bearing_lift", "gear_bearing_opposite")`."""
        return _SWITCHING_NAMES

    def switching_functions(self, t, y) -> Float[Array, "... 6"]:
        r"""The six switching functions at `(t, y)` by value, broadcasting over `y` (shape
        `(..., 6)`), each positive on the side its name says:

        - `separation` $\delta$ (drive flanks in contact), `back_flank` $\delta + \eta$ (back
          flanks apart), as `SatoModel`'s $(h_s, h_b)$ of the mesh deflection;
        - `pinion_bearing_lift` $-u_p - \eta_p$ (the pinion bearing in contact on its statically
          loaded side, $u_p \le -\eta_p$ under $B_0 > 0$), `pinion_bearing_opposite`
          $\eta_p - u_p$ (apart from the opposite side);
        - `gear_bearing_lift` $u_g - \eta_g$ (the gear bearing in contact on its loaded side,
          $u_g \ge \eta_g$), `gear_bearing_opposite` $u_g + \eta_g$ (apart from the opposite
          side).
        """
        del t
        y = jnp.asarray(y)
        delta, _ = self.mesh_deflection(y)
        up, ug = y[..., 2], y[..., 4]
        return jnp.stack([delta, delta + self.eta, -up - self.eta_p, self.eta_p - up,
                          ug - self.eta_g, ug + self.eta_g], axis=-1)

    @property
    def damping_trace(self) -> Float[Array, ""]:
        r"""The divergence of the vector field, $-2\zeta - 2(\zeta_p + \zeta)/\mu_p
        - 2(\zeta_g + \zeta)/\mu_g$, the same in every contact mode and stiffness piece: the
        exact sum of the six Lyapunov exponents (`docs/models.md` §3)."""
        return (-2 * self.zeta - 2 * (self.zeta_p + self.zeta) / self.mu_p
                - 2 * (self.zeta_g + self.zeta) / self.mu_g)

    def static_equilibrium(self) -> Float[Array, " 6"]:
        r"""The static equilibrium for $B = 0$ and a constant stiffness $k_0$, all flanks and
        bearings loaded ($B_0 > 0$; `docs/models.md` §3): $\delta = B_0/k_0$,
        $u_p = -(B_0/\kappa_p + \eta_p)$, $u_g = B_0/\kappa_g + \eta_g$,
        $x = \delta - u_p + u_g$, velocities zero. For the other stiffness laws $k_0$ is the
        law's value 1 in double contact (the state is then not an equilibrium)."""
        delta = self.B0 / self.k0
        up = -(self.B0 / self.kappa_p + self.eta_p)
        ug = self.B0 / self.kappa_g + self.eta_g
        zero = jnp.zeros_like(delta)
        return jnp.stack([delta - up + ug, zero, up, zero, ug, zero])

