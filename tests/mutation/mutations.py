"""Deliberate model errors that the default test run must catch (issue 12, item 5).

Each mutation is a list of exact `(old, new)` text replacements in one file of the package.
Every `old` must occur exactly once in that file: when the code is rewritten and a mutation no
longer applies, the runner stops with an error naming it, so that this list is kept up to date
with the code instead of silently testing nothing.

The list covers what a wrong reading of the paper, or a slip in a rewrite, would most likely
change: stiffness levels and breakpoints of Eqs. (2.4)-(2.6), a stored parameter off by 1 %, the
damping sign, the backlash boundary of Eq. (2.3), the forcing phase, and, in the Müller model
(§3), the sign of the pitch errors, the relief shape and the pair stiffness.
"""

from dataclasses import dataclass


@dataclass(frozen=True)
class Mutation:
    name: str
    file: str  # relative to the repository root
    replacements: tuple[tuple[str, str], ...]
    why: str
    # Test files to put at the head of the (whole) default suite, where this error shows first.
    first: tuple[str, ...] = ()


MUTATIONS = (
    Mutation(
        "sato-zeta-stored-1pct",
        "gearjax/_models/sato.py",
        # (In the one-mesh constructor that SatoModel and GearBearingModel share.)
        (('model.zeta = as_float_array(zeta, "zeta")',
          'model.zeta = as_float_array(zeta, "zeta") * 1.01'),),
        "a stored parameter scaled by 1 % (the review's example)",
    ),
    Mutation(
        "muller-B-stored-1pct",
        "gearjax/_models/muller.py",
        (('self.B = as_float_array(B, "B")', 'self.B = as_float_array(B, "B") * 1.01'),),
        "a stored Müller parameter scaled by 1 %",
        first=("tests/test_muller.py",),
    ),
    Mutation(
        "trapezoidal-single-contact-level",
        "gearjax/_stiffness.py",
        (("low = jnp.full_like(c, 0.6)", "low = jnp.full_like(c, 0.606)"),),
        "the single-contact stiffness of Eq. (2.4) 1 % high",
    ),
    Mutation(
        "trapezoidal-breakpoint-fraction",
        "gearjax/_stiffness.py",
        (("parts = [zero, 0.1 * t_double, 0.9 * t_double, t_double, period]",
          "parts = [zero, 0.11 * t_double, 0.9 * t_double, t_double, period]"),),
        "the first ramp of Eq. (2.4) ending at 0.11 t_II instead of 0.1 t_II",
    ),
    Mutation(
        "rectangular-single-contact-level",
        "gearjax/_stiffness.py",
        (("jnp.where(piece == 0, jnp.ones_like(c), jnp.full_like(c, 0.6))",
          "jnp.where(piece == 0, jnp.ones_like(c), jnp.full_like(c, 0.606))"),),
        "the single-contact stiffness of Eq. (2.5) 1 % high",
    ),
    Mutation(
        "sinusoidal-amplitude",
        "gearjax/_stiffness.py",
        (("return 0.8 + 0.2 * jnp.cos(nu * c)", "return 0.8 + 0.202 * jnp.cos(nu * c)"),),
        "the amplitude of Eq. (2.6) 1 % high",
    ),
    Mutation(
        "double-contact-time",
        "gearjax/_models/sato.py",
        (("return (self.contact_ratio - 1) * self.period",
          "return (self.contact_ratio - 1.01) * self.period"),),
        "t_II = (eps - 1.01) T instead of (eps - 1) T",
    ),
    Mutation(
        "damping-sign",
        "gearjax/_models/sato.py",
        (("a = self.forcing(c) - 2 * self.zeta * v - k * g",
          "a = self.forcing(c) + 2 * self.zeta * v - k * g"),),
        "negative damping",
    ),
    Mutation(
        "backlash-boundary",
        "gearjax/_models/sato.py",
        (("lower = jnp.where(mode == _contact.DRIVE, x, x + self.eta)",
          "lower = jnp.where(mode == _contact.DRIVE, x, x + 1.01 * self.eta)"),),
        "the back-flank contact of Eq. (2.3) located at x = -1.01 eta",
    ),
    Mutation(
        "forcing-phase-sign",
        "gearjax/_models/_base.py",
        (("self.B * jnp.cos(self.nu * c + self.theta)",
          "self.B * jnp.cos(self.nu * c - self.theta)"),),
        "the phase theta entering with the wrong sign",
        first=("tests/test_model_terms.py",),
    ),
    Mutation(
        "dynamic-load-by-value",
        "gearjax/_models/sato.py",
        (("        return k * g\n", "        return 1.01 * k * g\n"),),
        "the dynamic load P = k g (post-processing, mesh_force and mesh_force_in_piece) 1 % high",
        first=("tests/test_model_terms.py",),
    ),
    Mutation(
        "smoothed-backlash-width",
        "gearjax/_contact.py",
        (("return delta * jax.nn.softplus(x / delta) - delta * jax.nn.softplus(-(x + eta) / delta)",
          "return delta * jax.nn.softplus(x / delta) - delta * jax.nn.softplus(-(x + eta) / "
          "(1.5 * delta))"),),
        "the smoothed back-flank law with a width of 1.5 delta (still tends to the exact law)",
        first=("tests/test_model_terms.py",),
    ),
    Mutation(
        "muller-pitch-error-sign",
        "gearjax/_models/muller.py",
        (("y_new = self.pitch_errors[jnp.mod(m, self.z)]",
          "y_new = -self.pitch_errors[jnp.mod(m, self.z)]"),
         ("y_old = self.pitch_errors[jnp.mod(m - 1, self.z)]",
          "y_old = -self.pitch_errors[jnp.mod(m - 1, self.z)]")),
        "base-pitch errors entering the dynamics with the wrong sign",
        first=("tests/test_muller.py",),
    ),
    Mutation(
        "muller-relief-shape",
        "gearjax/_models/muller.py",
        # A cubic term rather than a power such as 2.2: exit_gap can be a rounding error below
        # zero, where a fractional power gives NaN and would "kill" the mutation for the wrong
        # reason (seen: a = 0 runs failing on NaN).
        (("relief_old = exit_gap**2", "relief_old = exit_gap**2 + 0.2 * exit_gap**3"),),
        "the exit relief a (xi^2 + 0.2 xi^3) instead of the parabola a xi^2",
        first=("tests/test_muller.py",),
    ),
    Mutation(
        "muller-pair-stiffness",
        "gearjax/_models/muller.py",
        (("pair_stiffness=(0.5, 0.6)", "pair_stiffness=(0.5, 0.606)"),),
        "the single-contact pair stiffness 1 % high",
        first=("tests/test_muller.py",),
    ),
    Mutation(
        "bearing-deflection-sign",
        "gearjax/_models/bearing.py",
        # The gear's centre entering the mesh deflection with the wrong sign (delta = x + u_p +
        # u_g): the pinion and gear bearings then push the mesh the same way.
        (("return (y[..., 0] + y[..., 2] - y[..., 4], y[..., 1] + y[..., 3] - y[..., 5])",
          "return (y[..., 0] + y[..., 2] + y[..., 4], y[..., 1] + y[..., 3] + y[..., 5])"),),
        "the gear bearing's displacement entering the mesh deflection with the wrong sign",
        first=("tests/test_bearing.py",),
    ),
    Mutation(
        "bearing-damping-1pct",
        "gearjax/_models/bearing.py",
        (("ap = (-2 * self.zeta_p * vp - self.kappa_p * g_p - w) / self.mu_p",
          "ap = (-2.02 * self.zeta_p * vp - self.kappa_p * g_p - w) / self.mu_p"),),
        "the pinion bearing's damping 1 % high",
        first=("tests/test_bearing.py",),
    ),
    Mutation(
        "bearing-clearance-boundary",
        "gearjax/_models/bearing.py",
        (("(y[..., 2] - self.eta_p, 2 * self.eta_p)",
          "(y[..., 2] - 1.01 * self.eta_p, 2.02 * self.eta_p)"),),
        "the pinion bearing's contact at 1.01 times its clearance (exact dynamics)",
        first=("tests/test_bearing.py",),
    ),
)
