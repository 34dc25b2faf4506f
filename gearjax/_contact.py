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


def region_of(x, v, eta, band, a=None):
    """Contact region of a state, robust on the boundaries.

    Within `band` of a boundary the direction of travel decides, so that a trajectory that was
    stopped on a boundary (at an event, or at a sampling time) restarts on the side it is moving
    into. At rest on a boundary (`|v| <= band`) the acceleration `a` there decides (the same
    in both regions, the backlash force being zero on the boundary): a state at rest at
    `x = 0` whose forcing points into the dead zone starts separated. (Without `a`, or with
    `a == 0`, the flank wins; the reference engine cannot correct a wrong choice later, its
    event condition starting at zero: found when the lane engine, started at t0 = 2.0 with
    nu = 1.6 from rest, agreed with the scipy reference to 3e-10 and `gearjax.poincare` was
    off by 0.9.)
    """
    at_zero = jnp.abs(x) <= band
    at_eta = jnp.abs(x + eta) <= band
    plain = jnp.where(x >= 0, DRIVE, jnp.where(x <= -eta, BACK, SEPARATED))
    if a is None:
        a = jnp.zeros_like(v)
    rest = jnp.abs(v) <= band
    on_zero = jnp.where(rest, jnp.where(a < 0, SEPARATED, DRIVE),
                        jnp.where(v < 0, SEPARATED, DRIVE))
    on_eta = jnp.where(rest, jnp.where(a > 0, SEPARATED, BACK),
                       jnp.where(v > 0, SEPARATED, BACK))
    region = jnp.where(at_zero, on_zero, jnp.where(at_eta, on_eta, plain))
    return region.astype(jnp.int32)
