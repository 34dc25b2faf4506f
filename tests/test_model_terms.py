"""Each term of the models against the reference, on sets where that term matters.

The paper's sets all have theta = 0, the default contact ratio, and exact contact; a term that
none of them exercises can be wrong without any paper-set test noticing (the mutation check,
`tests/mutation/run.py`, showed the forcing phase was such a term). Here every comparison is
built from one literal dictionary (`tests/paper_params.py`) and checks the package by value and
along short trajectories against `tests/reference.py`:

- the forcing phase theta (trajectory, theta = 0.7 and -1.1);
- the dynamic load P = k(t) g(x, eta) by value over both flanks and the dead zone, for every law;
- the smoothed backlash g_delta of MODELS.md section 2, written out here with numpy;
- a contact ratio other than the default, which moves the breakpoints of (2.4)-(2.5).
"""

import jax.numpy as jnp
import numpy as np
import pytest
from paper_params import sato_ref, section_times
from reference import backlash, stiffness

import gearjax as gj

BASE = dict(nu=1.5, B=3.5, B0=1.0, zeta=0.08, eta=7.0, stiffness="trapezoidal")


@pytest.mark.parametrize("theta", [0.7, -1.1])
def test_forcing_phase_against_reference(theta):
    d = dict(BASE, theta=theta)
    ts = section_times(d, 4)
    sol = gj.simulate(gj.SatoModel(**d), jnp.array([0.5, 0.0]), ts[-1], ts=ts,
                      rtol=1e-11, atol=1e-11)
    expected = sato_ref(d, (0.5, 0.0), ts)
    assert sol.status == gj.Status.SUCCESS
    np.testing.assert_allclose(np.asarray(sol.ys), expected, atol=1e-8, rtol=0)
    # The comparison can fail: the opposite phase is far off.
    other = sato_ref(dict(d, theta=-theta), (0.5, 0.0), ts)
    assert np.max(np.abs(other - expected)) > 1e-2


@pytest.mark.parametrize("law", ["trapezoidal", "rectangular", "sinusoidal", 1.3])
def test_dynamic_load_by_value(law):
    d = dict(BASE, stiffness=law, eta=2.0)
    model = gj.SatoModel(**d)
    rng = np.random.default_rng(0)
    t = rng.uniform(0.0, 3 * 2 * np.pi / d["nu"], 400)
    x = rng.uniform(-4.0, 3.0, 400)  # drive flank, dead zone and back flank
    y = np.stack([x, rng.normal(size=400)], axis=-1)
    got = np.asarray(gj.dynamic_load(model, jnp.asarray(t), jnp.asarray(y)))
    expected = stiffness(law, t, d["nu"], 1.5) * backlash(x, d["eta"])
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-13)
    assert np.any(expected < 0) and np.any(expected > 0) and np.any(expected == 0)


def _softplus(z):
    return np.logaddexp(0.0, z)


def test_smoothed_backlash_is_the_formula_of_models_md():
    """MODELS.md section 2: g_delta = delta softplus(x/delta) - delta softplus(-(x+eta)/delta)."""
    delta, eta = 0.05, 2.0
    d = dict(BASE, stiffness=1.0, eta=eta)  # constant k = 1: the load is g_delta itself
    model = gj.SatoModel(**d, smoothing=delta)
    x = np.linspace(-eta - 0.5, 0.5, 2001)
    y = np.stack([x, np.zeros_like(x)], axis=-1)
    got = np.asarray(gj.dynamic_load(model, jnp.zeros_like(jnp.asarray(x)), jnp.asarray(y)))
    expected = delta * _softplus(x / delta) - delta * _softplus(-(x + eta) / delta)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)
    # It tends to the exact law within delta ln 2, on both flanks.
    assert np.max(np.abs(expected - backlash(x, eta))) <= delta * np.log(2) + 1e-15


@pytest.mark.parametrize("law", ["trapezoidal", "rectangular"])
def test_contact_ratio_other_than_default_against_reference(law):
    d = dict(BASE, stiffness=law, contact_ratio=1.35, zeta=0.05)
    ts = section_times(d, 4)
    sol = gj.simulate(gj.SatoModel(**d), jnp.zeros(2), ts[-1], ts=ts, rtol=1e-11, atol=1e-11)
    expected = sato_ref(d, (0.0, 0.0), ts)
    np.testing.assert_allclose(np.asarray(sol.ys), expected, atol=1e-8, rtol=0)
