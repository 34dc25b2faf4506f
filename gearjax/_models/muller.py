r"""The Müller spring-palisade gear model, as read in Dyk, Krupa, Osiński (1994) §3.

The mesh is unrolled onto the line of action: the teeth of one wheel become a row ("palisade")
of one-sided springs at the base pitch, moving at constant speed, so that one contact cycle lasts
one mesh period $T = 2\pi/\nu$. A tooth pair is in mesh for $\varepsilon T$ ($1 < \varepsilon <
2$): it enters at the start of a mesh period, shares the load with the previous pair during the
double-contact zone $[0, (\varepsilon - 1)T)$, carries it alone for the single-contact zone, and
shares it again with the next pair during the first $(\varepsilon - 1)T$ of the following period,
after which it leaves. Per pair, the deviation from the ideal mesh is its tooth's base-pitch
error plus a tip-relief parabola and a linear term along the path (the paper's Eq. 3.2; the
reading and the mapping of its terms are in `docs/models.md`).

**Pieces.** Each mesh period is split at `[0, t_II, T]`: the double-contact zone `[0, t_II)`
(piece 0) and the single-contact zone (piece 1). The pair stiffness jumps at $t_{II}$ and at
the period start, where pairs enter and leave.

**Modes.** The contact state of the mesh is an int32 array of shape `(3,)`:
`(new, old, tied)`. `new` is the state of the pair that entered at the start of the
current period, `old` that of the pair that entered one period earlier (in mesh until
$t_{II}$), each 0 (back flank), 1 (free) or 2 (drive), as in `_contact`. At a period start the
new pair becomes the old one and the entering tooth gets its state from its gap and relative
velocity (`enter_piece`, robust on the boundary like `_contact.region_of`); at $t_{II}$ the old
pair leaves.

- `tied = 1` marks a piece where the two pairs in mesh have identical deviations (profile terms
  off, equal pitch errors: the Sato-equivalent case). Their switches then happen at the same
  instant, and diffrax stops only once there: the old pair's conditions are switched off and
  `next_mode` moves both pairs together. (Otherwise the second switch is missed whenever the
  located time lies just past the root.)

Both integrators step onto every breakpoint, also one that coincides (within rounding) with
the end `t1` of a flow call (`simulate` or `poincare` sampling at $t = nT$), and call
`enter_piece` there, so a call never ends a period with the previous period's mode. (Earlier
versions carried a period-parity bit and a short first piece `[0, 1e-6 T)` to recover from
such stale modes; the tests that needed them, sampling on period starts, pass without.)

**Event hysteresis.** Each event condition is offset by $h = 10^{-7}$ (`_HYSTERESIS`): a switch
is located when the gap has passed its boundary by $h$. The located state lies a rounding error
(for the polished implicit solvers up to ~1e-7) to either side of the root, and a reverse
condition that starts a segment on the wrong side would mask every other crossing in the first
step (diffrax triggers only on a strictly positive to non-positive change of the one scalar
condition): with two pairs whose boundaries are close, such missed switches made trajectories
blow up. With the offset the reverse condition starts near $+2h$. The vector field is
continuous at a switch, so a switch late by $h$ changes the state by $O(h^2/|\dot{x} - \dot{e}|)$
(grazing: $O(h^{3/2})$), below the integration tolerance.
"""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _contact
from .._custom_types import Array, Float, Int
from ._base import (
    _FINITE,
    AbstractGearModel,
    as_float_array,
    check_fields,
    check_parameter,
    common_checks,
    period_and_piece,
)

BACK, FREE, DRIVE = _contact.BACK, _contact.SEPARATED, _contact.DRIVE

# Event conditions are offset by this much (in units of x): a switch is located when the gap has
# passed its boundary by _HYSTERESIS, so that right after it the reverse condition starts at
# about +2 _HYSTERESIS rather than at a rounding-sized value of either sign (see the module
# documentation). Measured effect on the Sato-equivalent case: differences 1e-13.
_HYSTERESIS = 1e-7


def torques_to_excitation(P, delta_P, i):
    r"""Dimensionless excitation $(B, B_0)$ from the loads of Eqs. (3.3)-(3.4) of the paper.

    With input torque $T_D = P r_1$ and output torque $T_L = -P r_2 - \Delta P\, r_2 \cos\nu t$
    (Eq. 3.3; $P$ the force along the line of action, $\Delta P$ the additional load, $r_{1,2}$
    the base radii), the paper gives (Eq. 3.4, as printed)

    $$B_0 = 1, \qquad B = \frac{\Delta P}{P\,\dfrac{i^2}{i^2 + 1}}, \qquad \theta = 0.$$

    $B_0 = 1$ because lengths are scaled by the static deflection under $P$. The factor
    $i^2/(i^2+1)$ comes from reducing the two wheels to one degree of freedom along the line of
    action; the paper does not define $i$. Reducing the two wheels, loaded by $T_D$ and $T_L$, to
    the mesh deflection $y = r_1\varphi_1 - r_2\varphi_2$ gives
    $m_e\ddot y = P + \kappa\,\Delta P\cos\nu t - F$ with
    $\kappa = (r_2^2/I_2)/(r_1^2/I_1 + r_2^2/I_2)$, i.e. $B = \kappa\,\Delta P/P$; $\kappa$
    equals $i^2/(i^2+1)$ for $i^2 = I_1 r_2^2/(I_2 r_1^2)$, where it multiplies instead of
    dividing. We implement the formula as printed (see `docs/models.md`); pass your own $B$ to
    `MullerModel` for the other reading.

    **Arguments:**

    - `P`: the static force along the line of action, $P > 0$.
    - `delta_P`: the amplitude of the additional (harmonic) load $\Delta P$ (any real).
    - `i`: the ratio $i > 0$ of Eq. (3.4).

    **Returns:** `(B, B0)`, floats, in the order of `MullerModel`'s arguments ($\theta = 0$).
    """
    for name, value in (("P", P), ("i", i)):
        if not (isinstance(value, (int, float, np.floating, np.integer)) and math.isfinite(value)
                and value > 0):
            raise ValueError(f"{name} = {value!r} is out of range; allowed: {name} > 0")
    if not (isinstance(delta_P, (int, float, np.floating, np.integer))
            and math.isfinite(delta_P)):
        raise ValueError(f"delta_P = {delta_P!r} is out of range; allowed: any finite number")
    ratio = i**2 / (i**2 + 1.0)
    return float(delta_P) / (float(P) * ratio), 1.0


def _min_profile(contact_ratio, a, b, xp=np):
    """Smallest profile deviation $a\\,r(\\xi) + b\\,\\xi$ over the path $\\xi \\in [0, 1]$.

    Broadcasts over equal-shaped `contact_ratio`, `a`, `b` (a batch of models); `xp` is `np`
    for concrete values or `jnp` for traced ones.
    """
    eps = xp.asarray(contact_ratio)[..., None]
    a = xp.asarray(a)[..., None]
    b = xp.asarray(b)[..., None]
    entry, exit_ = (eps - 1) / eps, 1 / eps
    # The deviation is quadratic on the entry and exit zones and linear between: its minimum
    # lies on a zone's end or on a parabola's vertex (clipped into [0, 1]; a clipped vertex is
    # an end, a vertex in another zone is just one more point of the function).
    ends = xp.broadcast_to(xp.asarray([0.0, 1.0], dtype=eps.dtype), eps.shape[:-1] + (2,))
    shift = b / (2 * xp.where(a != 0, a, 1.0))
    vertices = xp.where(a != 0, xp.clip(xp.concatenate([entry - shift, exit_ - shift], -1),
                                         0.0, 1.0), 0.0)
    xi = xp.concatenate([ends, entry, exit_, vertices], axis=-1)
    relief = xp.where(xi < entry, (entry - xi) ** 2,
                      xp.where(xi > exit_, (xi - exit_) ** 2, 0.0))
    return xp.min(a * relief + b * xi, axis=-1)


class MullerModel(AbstractGearModel):
    r"""Müller's spring-palisade gear model: tooth pairs in mesh as one-sided springs.

    $$x'' + 2\zeta x' + \sum_{j \in \text{mesh}} F_j(t, x) = B_0 + B\cos(\nu t + \theta)$$

    $$F_j = c(s_j)\,\max(0,\ x - e_j(s_j)) - c(s_j)\,\max(0,\ -x - \eta - e_j^b(s_j))$$

    with $s_j \in [0, \varepsilon T)$ the time since pair $j$ entered mesh,
    $\xi_j = s_j / (\varepsilon T) \in [0, 1)$ its position along the path of contact, and

    $$e_j = -y_{p,j} + a\,r(\xi_j) + b\,\xi_j, \qquad
    e_j^b = +y_{p,j} + a\,r(\xi_j) + b\,\xi_j,$$

    $$r(\xi) = (\xi_e - \xi)^2 \ (\xi < \xi_e), \quad 0 \ (\xi_e \le \xi < \xi_x), \quad
    (\xi - \xi_x)^2 \ (\xi \ge \xi_x), \qquad \xi_e = \tfrac{\varepsilon - 1}{\varepsilon},\
    \xi_x = \tfrac{1}{\varepsilon}.$$

    $y_{p,j}$ is the base-pitch error of the tooth of pair $j$ (positive: the tooth stands
    proud and touches earlier; it shifts the pair's dead zone rigidly), $r$ the tip relief
    (zero over the single-contact zone, growing quadratically towards the entry and the exit
    points: with $a > 0$ delayed entry and premature exit under light load), $b\,\xi$ the
    linear "bottom shape" term. The argument $x - e_j$ is the bracket of the paper's Eq. (3.2).
    The pair stiffness $c$ is `pair_stiffness[0]` in the double-contact zones and
    `pair_stiffness[1]` in the single-contact zone; the default $(0.5, 0.6)$ gives a total of
    $1$ in double and $0.6$ in single contact, so that with $a = b = 0$ and no pitch errors the
    model is the Sato model with the rectangular law (2.5) and $t_{II} = (\varepsilon - 1)T$.

    Tooth $n \bmod z$ of the wheel enters mesh at the start of mesh period $n$ (at $t = nT$),
    so the excitation repeats every $z$ periods (`error_period`).

    Reference: Dyk, Krupa, Osiński (1994) Eqs. (3.1), (3.2), (3.5); Müller (1986). The reading
    of the garbled Eq. (3.2) is fixed in `docs/models.md`.

    **Arguments:**

    - `zeta`: damping ratio $\zeta \ge 0$.
    - `nu`: mesh frequency $\nu > 0$.
    - `B`: amplitude of the harmonic excitation (any real).
    - `B0`: static component of the excitation (any real).
    - `eta`: dimensionless backlash $\eta \ge 0$ (back-flank contact at $x \le -\eta - e^b_j$).
    - `contact_ratio`: $\varepsilon \in (1, 2)$.
    - `a`: tip-relief parabola coefficient (relief $a\,\xi_e^2 = a(\varepsilon-1)^2/\varepsilon^2$
      at the entry and the exit points).
    - `b`: linear-term coefficient (deviation $b\,\xi$, from 0 at entry to $b$ at exit).
    - `pitch_errors`: base-pitch errors $y_p$ of the $z$ teeth of the wheel, shape `(z,)`; or
      `None`.
    - `z`: number of teeth of the wheel (with `f_pi` and `key`, or to check `pitch_errors`).
    - `f_pi`: with `pitch_errors=None`, draw $y_p \sim U(-f_{pi}, f_{pi})$ for `z` teeth from
      `key` (a `jax.random` key): reproducible, and a different key gives other errors.
    - `key`: the `jax.random` key for `f_pi`.
    - `pair_stiffness`: $(c_{double}, c_{single}) > 0$, the stiffness of one pair in the
      double- and the single-contact zones.
    - `theta`: phase of the excitation.
    - `smoothing`: `None` for the exact model, or $\delta > 0$: $\max(0, \cdot)$ replaced by
      $\delta\,\mathrm{softplus}(\cdot/\delta)$ (one mode, no events). The pairs still enter
      and leave at the period's time breakpoints, where the integrator restarts: those jumps in
      $t$ are exact, not smoothed.

    All numeric parameters are array fields (vmappable, differentiable); the dimensions
    ($z$) are static through the shape of `pitch_errors`. The scalar ones take one value each:
    an array-valued argument is refused (a batch of models comes from `gearjax.sweep`, or from
    `jax.vmap` over a function that builds one model). The values are checked by `check`, here
    and again at every entry point of gearjax, so a model changed with `eqx.tree_at` is refused
    like a bad argument.
    """

    zeta: Float[Array, ""]
    nu: Float[Array, ""]
    B: Float[Array, ""]
    B0: Float[Array, ""]
    eta: Float[Array, ""]
    theta: Float[Array, ""]
    contact_ratio: Float[Array, ""]
    a: Float[Array, ""]
    b: Float[Array, ""]
    pitch_errors: Float[Array, " z"]
    pair_stiffness: Float[Array, " 2"]
    smoothing: Float[Array, ""] | None

    def __init__(self, zeta, nu, B, B0, eta, contact_ratio=1.5, a=0.0, b=0.0,
                 pitch_errors=None, *, z=None, f_pi=None, key=None, pair_stiffness=(0.5, 0.6),
                 theta=0.0, smoothing=None):
        self.zeta = as_float_array(zeta, "zeta")
        self.nu = as_float_array(nu, "nu")
        self.B = as_float_array(B, "B")
        self.B0 = as_float_array(B0, "B0")
        self.eta = as_float_array(eta, "eta")
        self.theta = as_float_array(theta, "theta")
        self.contact_ratio = as_float_array(contact_ratio, "contact_ratio")
        self.a = as_float_array(a, "a")
        self.b = as_float_array(b, "b")
        dtype = self.nu.dtype
        if z is not None and not (isinstance(z, (int, np.integer)) and not isinstance(z, bool)
                                  and z >= 1):
            raise ValueError(f"z = {z!r} is out of range; allowed: integer z >= 1")
        if pitch_errors is not None:
            if f_pi is not None or key is not None:
                raise ValueError(
                    "pitch_errors and f_pi/key are exclusive; allowed: either pitch_errors, or "
                    "f_pi with key and z"
                )
            errors = jnp.asarray(pitch_errors)
            if not jnp.issubdtype(errors.dtype, jnp.floating):
                errors = errors.astype(dtype)
            if errors.ndim != 1 or errors.shape[0] < 1:
                raise ValueError(
                    f"pitch_errors has shape {errors.shape}; allowed: a 1-D array of length "
                    "z >= 1 (one error per tooth)"
                )
            if z is not None and errors.shape[0] != z:
                raise ValueError(
                    f"pitch_errors has length {errors.shape[0]}; allowed: length z = {z}"
                )
        elif f_pi is not None:
            if z is None:
                raise ValueError("z = None with f_pi given; allowed: integer z >= 1 (teeth)")
            if key is None:
                raise ValueError("key = None with f_pi given; allowed: a jax.random key")
            f = as_float_array(f_pi, "f_pi")
            check_parameter("f_pi", f, low=0.0, allowed="f_pi >= 0")
            errors = jax.random.uniform(key, (z,), dtype=f.dtype, minval=-f, maxval=f)
        else:
            if key is not None:
                raise ValueError("key given with f_pi = None; allowed: f_pi >= 0 with the key")
            errors = jnp.zeros((1 if z is None else z,), dtype)
        self.pitch_errors = errors
        stiff = jnp.asarray(pair_stiffness)
        if not jnp.issubdtype(stiff.dtype, jnp.floating):
            stiff = stiff.astype(dtype)
        if stiff.shape != (2,):
            raise ValueError(
                f"pair_stiffness has shape {stiff.shape}; allowed: shape (2,) = (double-contact "
                "zone, single-contact zone)"
            )
        self.pair_stiffness = stiff
        self.smoothing = None if smoothing is None else as_float_array(smoothing, "smoothing")

    def check(self) -> "MullerModel":
        """Check every parameter against its allowed range; returns the model.

        Run by the constructor and by every entry point of gearjax (see
        `AbstractGearModel.check`): a model changed with `eqx.tree_at` is refused with the
        constructor's message. Traced fields are checked at run time (`equinox.error_if`).
        """
        checks = common_checks(self, [
            ("a", "a", _FINITE),
            ("b", "b", _FINITE),
            ("pitch_errors", "pitch_errors", dict(allowed="finite numbers")),
            ("pair_stiffness", "pair_stiffness",
             dict(low=0.0, low_open=True,
                  allowed="two positive numbers (double zone, single zone)")),
        ])
        model = check_fields(self, checks)
        fields = (model.contact_ratio, model.a, model.b, model.eta)
        allowed = ("the drive- and back-flank zones of a pair overlap; allowed: "
                   "eta + 2 min_xi(a r(xi) + b xi) >= 0")
        if any(isinstance(f, jax.core.Tracer) for f in fields):
            eps, a, b, eta = jnp.broadcast_arrays(*fields)
            # After the range checks above (their error_if on the same values).
            overlap = eta + 2 * _min_profile(eps, a, b, jnp) < 0
            return eqx.tree_at(lambda m: m.eta, model,
                               eqx.error_if(model.eta, jnp.any(overlap), allowed))
        eps, a, b, eta = np.broadcast_arrays(*(np.asarray(f, float) for f in fields))
        margin = eta + 2 * _min_profile(eps, a, b, np)
        if np.any(margin < 0):
            i = np.unravel_index(np.argmin(margin), margin.shape)
            raise ValueError(
                f"eta + 2 min(a r(xi) + b xi) = {float(margin[i])!r} (a = {float(a[i])!r}, "
                f"b = {float(b[i])!r}, eta = {float(eta[i])!r}): {allowed}"
            )
        return model

    # -- geometry of the mesh ---------------------------------------------------------------

    @property
    def z(self) -> int:
        """Number of teeth of the wheel carrying the pitch errors (1 without errors)."""
        return self.pitch_errors.shape[0]

    @property
    def error_period(self) -> int:
        """Mesh periods after which the excitation repeats: `z` (the errors are per tooth)."""
        return self.z

    @property
    def t_double(self) -> Float[Array, ""]:
        r"""Double-contact time per period, $t_{II} = (\varepsilon - 1) T$."""
        return (self.contact_ratio - 1) * self.period

    def _pairs(self, c, piece, m):
        """Deviations and stiffnesses of the (new, old) pairs at time `c` into period `m`.

        `piece` selects the formulas (0: double contact; 1: single contact, where the old pair
        is out of mesh and gets stiffness 0). Returns `(e, e_back, e_rate, stiffness)`, each a
        tuple (new, old) shaped like `c`; `e_rate` is $de/dt$ (the same for both flanks).
        """
        eps = self.contact_ratio
        path = eps * self.period  # time a pair spends in mesh
        double = piece == 0
        # Path coordinates xi = s / (eps T) in [0, 1); entry zone xi < (eps-1)/eps, exit zone
        # xi >= 1/eps.
        xi_new = c / path
        xi_old = (c + self.period) / path
        entry_gap = (eps - 1.0) / eps - xi_new
        exit_gap = xi_old - 1.0 / eps
        zero = jnp.zeros_like(xi_new)
        relief_new = jnp.where(double, entry_gap**2, zero)
        relief_rate_new = jnp.where(double, -2.0 * entry_gap, zero)
        relief_old = exit_gap**2
        relief_rate_old = 2.0 * exit_gap
        y_new = self.pitch_errors[jnp.mod(m, self.z)]
        y_old = self.pitch_errors[jnp.mod(m - 1, self.z)]
        prof_new = self.a * relief_new + self.b * xi_new
        prof_old = self.a * relief_old + self.b * xi_old
        rate_new = (self.a * relief_rate_new + self.b) / path
        rate_old = (self.a * relief_rate_old + self.b) / path
        c_double, c_single = self.pair_stiffness[0], self.pair_stiffness[1]
        k_new = jnp.where(double, c_double, c_single) * jnp.ones_like(c)
        k_old = jnp.where(double, c_double, jnp.zeros_like(c_double)) * jnp.ones_like(c)
        return ((prof_new - y_new, prof_old - y_old), (prof_new + y_new, prof_old + y_old),
                (rate_new, rate_old), (k_new, k_old))

    def _period_piece(self, t):
        """Period index (float), time into the period and piece of time `t`, snapped onto the
        breakpoints within rounding (`period_and_piece`, the integrators' own rule)."""
        m, piece = period_and_piece(self, t)
        return m, t - m * self.period, piece

    def _region(self, x, v, e, e_back, e_rate):
        """Contact state of one pair, robust on its boundaries (cf. `_contact.region_of`).

        Within a small band of a boundary the relative velocity decides, so that a pair that
        enters mesh (or a trajectory restarted) exactly on a boundary takes the side it moves
        into.
        """
        band = 1e-9 * (1.0 + jnp.abs(self.eta))
        gap_drive = x - e
        gap_back = -x - self.eta - e_back
        plain = jnp.where(gap_drive >= 0, DRIVE, jnp.where(gap_back >= 0, BACK, FREE))
        on_drive = jnp.where(v - e_rate < 0, FREE, DRIVE)
        on_back = jnp.where(-v - e_rate < 0, FREE, BACK)
        region = jnp.where(jnp.abs(gap_drive) <= band, on_drive,
                           jnp.where(jnp.abs(gap_back) <= band, on_back, plain))
        return region.astype(jnp.int32)

    def _tied(self, m):
        """Whether both pairs of period `m`'s double zone have identical deviations throughout."""
        same_error = self.pitch_errors[jnp.mod(m, self.z)] == \
            self.pitch_errors[jnp.mod(m - 1, self.z)]
        return (self.a == 0) & (self.b == 0) & same_error

    def _period_index(self, t_period):
        return jnp.round(t_period / self.period).astype(jnp.int32)

    # -- the AbstractGearModel interface ------------------------------------------------------

    @property
    def n_events(self) -> int:
        return 0 if self.smoothing is not None else 4

    def piece_offsets(self):
        zero = jnp.zeros_like(self.period)
        return jnp.stack([zero, self.t_double, self.period])

    def initial_mode(self, t, y):
        if not self.exact:
            return jnp.zeros((3,), jnp.int32)
        m_float, c, piece = self._period_piece(jnp.asarray(t))
        m = m_float.astype(jnp.int32)
        x, v = y[0], y[1]
        e, e_back, rate, _ = self._pairs(c, piece, m)
        new = self._region(x, v, e[0], e_back[0], rate[0])
        old = jnp.where(piece == 0, self._region(x, v, e[1], e_back[1], rate[1]), FREE)
        tied = (piece == 0) & self._tied(m) & (new == old)
        return jnp.stack([new, old, tied.astype(jnp.int32)]).astype(jnp.int32)

    def segment_vector_field(self, t, y, mode, piece, t_period):
        x, v = y[0], y[1]
        c = t - t_period
        m = self._period_index(t_period)
        e, e_back, _, k = self._pairs(c, piece, m)
        force = jnp.zeros_like(x)
        for j in range(2):
            width = self.eta + e[j] + e_back[j]
            if self.exact:
                g = _contact.backlash_in_region(x - e[j], width, mode[j])
            else:
                g = _contact.smooth_backlash(x - e[j], width, self.smoothing)
            force = force + k[j] * g
        acc = self.forcing(c) - 2 * self.zeta * v - force
        return jnp.stack([v, acc])

    def event_conditions(self, t, y, mode, piece, t_period):
        x = y[0]
        c = t - t_period
        m = self._period_index(t_period)
        e, e_back, _, _ = self._pairs(c, piece, m)
        one = jnp.ones_like(x)
        active = (jnp.ones((), bool), (piece == 0) & (mode[2] == 0))
        conds = []
        for j in range(2):
            state = mode[j]
            lower = jnp.where(state == DRIVE, x - e[j], x + self.eta + e_back[j])
            upper = jnp.where(state == FREE, e[j] - x, -x - self.eta - e_back[j])
            lower = jnp.where((state > BACK) & active[j], lower + _HYSTERESIS, one)
            upper = jnp.where((state < DRIVE) & active[j], upper + _HYSTERESIS, one)
            conds += [lower, upper]
        return jnp.stack(conds)

    def next_mode(self, mode, event_mask):
        step = jnp.where(event_mask[0::2], -1, jnp.where(event_mask[1::2], 1, 0))
        step_old = jnp.where(mode[2] == 1, step[0], step[1])
        states = mode[:2] + jnp.stack([step[0], step_old]).astype(mode.dtype)
        return jnp.concatenate([states, mode[2:]]).astype(jnp.int32)

    def enter_piece(self, t, y, mode, piece, t_period):
        if not self.exact:
            return mode
        x, v = y[0], y[1]
        c = t - t_period
        m = self._period_index(t_period)
        e, e_back, rate, _ = self._pairs(c, piece, m)
        wrap = piece == 0
        # At a period start the previous period's new pair becomes the old one (its deviation
        # is continuous there, xi = 1/eps, so its state carries over) and the entering tooth
        # takes its state from its gaps; at t_II the old pair leaves.
        region_new = self._region(x, v, e[0], e_back[0], rate[0])
        new = jnp.where(wrap, region_new, mode[0])
        old = jnp.where(wrap, mode[0], FREE)
        tied = wrap & self._tied(m) & (new == old)
        return jnp.stack([new, old, tied.astype(jnp.int32)]).astype(jnp.int32)

    @staticmethod
    def _by_value_args(t, y):
        x = jnp.asarray(y)[..., 0]
        t = jnp.asarray(t)
        if not jnp.issubdtype(t.dtype, jnp.floating):
            t = t.astype(x.dtype)
        return jnp.broadcast_arrays(t, x)

    def mesh_force(self, t, y) -> Float[Array, "..."]:
        t, x = self._by_value_args(t, y)
        m_float, c, piece = self._period_piece(t)
        return self._palisade_force(x, c, piece, m_float.astype(jnp.int32))

    def _palisade_force(self, x, c, piece, period_index):
        r"""$\sum_j F_j$ of the pairs in mesh in `piece` at the time `c` into the period."""
        e, e_back, _, k = self._pairs(c, piece, period_index)
        force = jnp.zeros_like(x)
        for j in range(2):
            width = self.eta + e[j] + e_back[j]
            if self.exact:
                g = _contact.backlash(x - e[j], width)
            else:
                g = _contact.smooth_backlash(x - e[j], width, self.smoothing)
            force = force + k[j] * g
        return force

    def mesh_force_in_piece(self, t, y, piece, t_period) -> Float[Array, "..."]:
        """The palisade force of time piece `piece` of the period starting at `t_period` (the
        pairs in mesh and their stiffnesses of that piece): `mesh_force` inside the piece, and at
        its ends the piece's own one-sided limit (the pair stiffness jumps at $t_{II}$ and at the
        period start). By value in $x$; broadcasts over `t` and `y`."""
        t, x = self._by_value_args(t, y)
        return self._palisade_force(x, t - t_period, piece, self._period_index(t_period))

    def switching_functions(self, t, y) -> Float[Array, "... 2"]:
        r"""$(h_s, h_b)$ of the mesh: $h_s = \max_j (x - e_j)$ over the pairs in mesh (positive
        while some pair is in drive contact) and $h_b = \min_j (x + \eta + e^b_j)$ (positive
        while no pair touches its back flank), by value; see
        `AbstractGearModel.switching_functions`."""
        t, x = self._by_value_args(t, y)
        m_float, c, piece = self._period_piece(t)
        e, e_back, _, k = self._pairs(c, piece, m_float.astype(jnp.int32))
        inf = jnp.full_like(x, jnp.inf)
        sep = jnp.maximum(x - e[0], jnp.where(k[1] > 0, x - e[1], -inf))
        back = jnp.minimum(x + self.eta + e_back[0],
                           jnp.where(k[1] > 0, x + self.eta + e_back[1], inf))
        return jnp.stack([sep, back], axis=-1)

    def contact_states(self, t, y) -> Int[Array, "... 2"]:
        """Contact state (0 back, 1 free, 2 drive) of the (new, old) pairs by value.

        The old pair is reported free (1) in the single-contact zone, where it is out of mesh.
        """
        t, x = self._by_value_args(t, y)
        m_float, c, piece = self._period_piece(t)
        e, e_back, _, k = self._pairs(c, piece, m_float.astype(jnp.int32))
        out = []
        for j in range(2):
            state = jnp.where(x >= e[j], DRIVE,
                              jnp.where(x <= -self.eta - e_back[j], BACK, FREE))
            out.append(jnp.where(k[j] > 0, state, FREE))
        return jnp.stack(out, axis=-1).astype(jnp.int32)
