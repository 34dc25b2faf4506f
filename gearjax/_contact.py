r"""Backlash (dead-zone) contact laws, exact and smoothed.

Reference: Dyk, Krupa, Osiński (1994), Eq. (2.3); Sato et al. (1991).

$$g(x, \eta) = \begin{cases} x & x \ge 0 \\ 0 & -\eta < x < 0 \\
  x + \eta & x \le -\eta \end{cases}$$

The exact integrator never evaluates `g` by the value of `x`: it carries the contact *region*
(0: back flank, `x <= -eta`; 1: separated; 2: drive flank, `x >= 0`) and uses the region's linear
law, switching regions at located events. The smoothed law

$$g_\delta(x,\eta) = \delta\,\mathrm{softplus}(x/\delta)
  - \delta\,\mathrm{softplus}(-(x+\eta)/\delta)$$

is $C^\infty$ and satisfies $|g_\delta - g| \le \delta \ln 2$.
"""

import jax
import jax.numpy as jnp

BACK, SEPARATED, DRIVE = 0, 1, 2


def backlash(x, eta):
    """Exact dead-zone backlash $g(x, \\eta)$ evaluated by value (for post-processing)."""
    return jnp.where(x >= 0, x, jnp.where(x <= -eta, x + eta, jnp.zeros_like(x)))


def backlash_in_region(x, eta, region):
    """The linear backlash law of one contact region (0 back, 1 separated, 2 drive)."""
    return jnp.where(region == DRIVE, x, jnp.where(region == BACK, x + eta, jnp.zeros_like(x)))


def smooth_backlash(x, eta, delta):
    r"""$g_\delta(x,\eta) = \delta\,\mathrm{softplus}(x/\delta)
    - \delta\,\mathrm{softplus}(-(x+\eta)/\delta)$."""
    return delta * jax.nn.softplus(x / delta) - delta * jax.nn.softplus(-(x + eta) / delta)


def region_of(x, v, eta, band):
    """Contact region of a state, robust on the boundaries.

    Within `band` of a boundary the direction of travel decides, so that a trajectory that was
    stopped on a boundary (at an event, or at a sampling time) restarts on the side it is moving
    into. With `v == 0` on the boundary the side of the dead zone wins only if the state is
    strictly inside it; the event machinery then corrects any wrong choice at the first crossing.
    """
    at_zero = jnp.abs(x) <= band
    at_eta = jnp.abs(x + eta) <= band
    plain = jnp.where(x >= 0, DRIVE, jnp.where(x <= -eta, BACK, SEPARATED))
    on_zero = jnp.where(v < 0, SEPARATED, DRIVE)
    on_eta = jnp.where(v > 0, SEPARATED, BACK)
    region = jnp.where(at_zero, on_zero, jnp.where(at_eta, on_eta, plain))
    return region.astype(jnp.int32)
