"""Sensitivities of a periodic steady state: implicit (forward and reverse mode) against central
finite differences of the orbit found again at perturbed parameters.

The finite differences use only `find_periodic_orbit` (Newton from the unperturbed orbit),
`load_measures` on the orbit found, and the orbit's own multipliers: no implicit derivative.
Tsit5 at rtol = atol = 1e-12 and newton_tol = 1e-10, so that the differences are accurate;
each is taken at two steps h and 2h, and their agreement shows the truncation error is below
the tolerance of the comparison.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference import linear_steady_state

import gearjax as gj
from gearjax._steady import orbit_sensitivities, steady_state

OPTIONS = gj.IntegrationOptions(solver=diffrax.Tsit5(), rtol=1e-12, atol=1e-12)
NEWTON_TOL = 1e-10
QUANTITIES = ("peak", "rms", "te_rms")


def _with(model, field, value):
    return eqx.tree_at(lambda m: getattr(m, field), model, jnp.asarray(value))


def _observe(model, guess, periods):
    orbit = gj.find_periodic_orbit(model, guess, periods, options=OPTIONS,
                                   newton_tol=NEWTON_TOL)
    m, _ = gj.load_measures(model, gj.FlowState.start(model, 0.0, orbit.y0), periods, OPTIONS)
    mu = np.asarray(orbit.multipliers)
    out = {q: float(getattr(m, q)) for q in QUANTITIES}
    out.update(abs_multipliers=np.abs(mu), re_multipliers=mu.real, im_multipliers=mu.imag)
    return out


def finite_differences(model, guess, fields, periods, rel_step):
    """Central differences at steps h and 2h (h = rel_step * |theta|) of every quantity."""
    out = {}
    for f in fields:
        theta = float(getattr(model, f))
        fd = []
        for h in (rel_step * abs(theta), 2 * rel_step * abs(theta)):
            plus = _observe(_with(model, f, theta + h), guess, periods)
            minus = _observe(_with(model, f, theta - h), guess, periods)
            fd.append({k: (np.asarray(plus[k]) - np.asarray(minus[k])) / (2 * h) for k in plus})
        out[f] = fd
    return out


def compare(ds, fd, fields):
    """Max relative difference per field: implicit against FD(h), and FD(h) against FD(2h).

    Relative to the largest |derivative| of the quantity over the fields (a derivative that
    is zero for one field, e.g. of the multipliers' modulus in a field they do not depend on,
    is compared on the scale of the others)."""
    impl = {q: ds[f"d_{q}"].values for q in QUANTITIES}
    impl["abs_multipliers"] = ds["d_abs_multipliers"].values
    impl["re_multipliers"] = ds["d_multipliers"].values.real
    impl["im_multipliers"] = ds["d_multipliers"].values.imag
    worst, fd_conv = {}, {}
    for k, v in impl.items():
        fd_h = np.stack([np.atleast_1d(fd[f][0][k]) for f in fields])
        fd_2h = np.stack([np.atleast_1d(fd[f][1][k]) for f in fields])
        v = v.reshape(fd_h.shape)
        scale = max(np.max(np.abs(fd_h)), 1e-300)
        for i, f in enumerate(fields):
            worst[(k, f)] = float(np.max(np.abs(v[i] - fd_h[i])) / scale)
            fd_conv[(k, f)] = float(np.max(np.abs(fd_h[i] - fd_2h[i])) / scale)
    return worst, fd_conv


def _check(model, guess, fields, periods=1, rel_step=1e-4):
    fwd = orbit_sensitivities(model, guess, fields, periods=periods, options=OPTIONS,
                              newton_tol=NEWTON_TOL, quantities=(*QUANTITIES, "multipliers"))
    rev = orbit_sensitivities(model, guess, fields, periods=periods, options=OPTIONS,
                              newton_tol=NEWTON_TOL, mode="reverse",
                              quantities=(*QUANTITIES, "multipliers"))
    assert fwd.attrs["converged"] == 1 and rev.attrs["converged"] == 1
    for name in fwd.data_vars:
        if name.startswith("d_"):
            a, b = fwd[name].values, rev[name].values
            assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(a))), name
    fd = finite_differences(model, guess, fields, periods,
                            rel_step)
    for ds in (fwd, rev):
        worst, fd_conv = compare(ds, fd, fields)
        print(ds.attrs["mode"], {k: f"{v:.1e}" for k, v in worst.items()})
        print("fd h vs 2h", {k: f"{v:.1e}" for k, v in fd_conv.items()})
        assert max(fd_conv.values()) < 1e-6, fd_conv  # the FD is converged
        assert max(worst.values()) < 1e-6, worst
    return fwd


@pytest.mark.slow  # ~5 min; the default run keeps test_bad_arguments
def test_sato_sensitivities_against_finite_differences():
    """Fig. 1 set with eta = 0.9: the period-1 orbit loses contact (35% of the period) and
    hits the back flank (15%); fields zeta, B and eta."""
    model = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=0.9)
    ds = _check(model, [-1.0776, 0.6218], ("zeta", "B", "eta"))
    assert np.all(np.abs(ds["d_peak"].values) > 1e-3)  # every field matters


@pytest.mark.slow  # ~5 min; the default run keeps test_bad_arguments
def test_muller_sensitivities_against_finite_differences():
    """Müller model with profile relief (a, b), no pitch errors (period one mesh period)."""
    model = gj.MullerModel(zeta=0.1, nu=1.2, B=0.5, B0=1.0, eta=5.0, a=2.0, b=0.2)
    _check(model, [0.738, 0.739], ("a", "b", "zeta"))


@pytest.mark.slow  # ~3 min (three compilations); the default run keeps test_bad_arguments
def test_linear_orbit_closed_form():
    """Constant stiffness, no contact loss: y*(B, zeta) is the linear steady state, whose
    derivatives are known in closed form (differences of the closed form, h = 1e-6)."""
    zeta, nu, B, B0, k = 0.05, 1.3, 0.3, 1.0, 1.0
    model = gj.SatoModel(zeta=zeta, nu=nu, B=B, B0=B0, eta=50.0, stiffness=k)
    fields = ("B", "zeta")

    def closed(B_, zeta_):
        return np.array([float(v) for v in linear_steady_state(zeta_, k, nu, B_, B0, 0.0, 0.0)])

    h = 1e-6
    expected = np.stack([(closed(B + h, zeta) - closed(B - h, zeta)) / (2 * h),
                         (closed(B, zeta + h) - closed(B, zeta - h)) / (2 * h)])
    for mode in ("forward", "reverse"):
        ds = orbit_sensitivities(model, [1.0, 0.0], fields, mode=mode, quantities=("y0",),
                                 options=OPTIONS, newton_tol=NEWTON_TOL)
        np.testing.assert_allclose(ds["y0"].values, closed(B, zeta), atol=1e-10)
        np.testing.assert_allclose(ds["d_y0"].values, expected, rtol=0, atol=1e-8)
    # steady_state under jit and grad (a scalar of the orbit).
    grad = jax.grad(lambda b: steady_state(_with(model, "B", b), jnp.asarray([1.0, 0.0]),
                                           options=OPTIONS, newton_tol=NEWTON_TOL).orbit.y0[0])
    np.testing.assert_allclose(float(jax.jit(grad)(jnp.asarray(B))), expected[0, 0], atol=1e-8)


def test_bad_arguments():
    """Refused before any integration, naming the argument and the allowed values."""
    model = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=0.9)
    with pytest.raises(ValueError, match="'nope' is not a scalar floating field"):
        orbit_sensitivities(model, [0.0, 0.0], ("nope",))
    with pytest.raises(ValueError, match="repeats"):
        orbit_sensitivities(model, [0.0, 0.0], ("B", "B"))
    with pytest.raises(ValueError, match="mode = 'sideways'"):
        orbit_sensitivities(model, [0.0, 0.0], ("B",), mode="sideways")
    with pytest.raises(ValueError, match="quantities"):
        orbit_sensitivities(model, [0.0, 0.0], ("B",), quantities=("peak", "kv"))
    with pytest.raises(ValueError, match="samples = 2"):
        steady_state(model, [0.0, 0.0], samples=2)
    with pytest.raises(ValueError, match="y0_guess must have shape"):
        steady_state(model, [0.0, 0.0, 0.0])
    state = gj.FlowState.start(model, 0.5, jnp.zeros(2))
    with pytest.raises(ValueError, match="not on a period start"):
        gj.load_measures(model, state, 1)
    with pytest.raises(ValueError, match="n_periods = 0"):
        gj.load_measures(model, gj.FlowState.start(model, 0.0, jnp.zeros(2)), 0)
    with pytest.raises(ValueError, match="B0 = 0"):
        zero = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=0.0, eta=0.9)
        gj.load_measures(zero, gj.FlowState.start(zero, 0.0, jnp.zeros(2)), 1)
