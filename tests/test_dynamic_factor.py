"""Dynamic factor curves: closed forms, hysteresis against continuation's folds, flags, pairs.

References (never the package against itself):
- constant stiffness, no contact loss: the linear oscillator's closed-form steady state
  x = B0 + A cos(nu t - phi), A = B / sqrt((1 - nu^2)^2 + (2 zeta nu)^2), gives
  K_v = 1 + A/B0, K_rms = sqrt(1 + A^2/(2 B0^2)), te_rms = A/sqrt(2);
- the fold pair of the softening backlash (zeta = 0.05, B = 0.2, eta = 50, trapezoidal): the
  edges of the up/down hysteresis band, located by bisection on simulations, against the two
  folds `continuation` locates by its det(M - I) test (tests/test_continuation.py confirms
  those with the scipy reference);
- the paper's chaotic set (nu = 1.5, zeta = 0.08, B = 3.5, eta = 7): Lyapunov-confirmed chaos
  (docs/paper_claims.md), which must not be reported as periodic.
"""

import dataclasses

import diffrax
import numpy as np
import pytest

import gearjax as gj

OPTIONS = gj.IntegrationOptions(solver=diffrax.Tsit5(), rtol=1e-10, atol=1e-10)
FOLD_SET = dict(zeta=0.05, B=0.2, B0=1.0, eta=50.0, stiffness="trapezoidal")
# One setting for the default-run tests: one compilation of the per-speed program per worker.
RUN = dict(n_transient=150, n_record=16, options=OPTIONS)
LINEAR = dict(RUN, samples=64)  # the constant-stiffness tests share one compilation


def test_linear_oscillator_closed_form():
    zeta, B, B0 = 0.1, 0.05, 1.0
    nus = np.array([0.4, 0.8, 0.95, 1.3, 2.0])
    model = gj.SatoModel(zeta=zeta, nu=1.0, B=B, B0=B0, eta=50.0, stiffness=1.0)
    curve = gj.dynamic_factor(model, nus, **LINEAR)
    A = B / np.sqrt((1 - nus ** 2) ** 2 + (2 * zeta * nus) ** 2)
    for row in range(2):   # up and down agree: one attractor
        np.testing.assert_allclose(curve.peak[row], 1 + A / B0, rtol=1e-7)
        np.testing.assert_allclose(curve.rms[row], np.sqrt(1 + A ** 2 / (2 * B0 ** 2)),
                                   rtol=1e-6)
        np.testing.assert_allclose(curve.minimum[row], 1 - A / B0, rtol=1e-7)
        # The RMS by composite Simpson over the 63 panels of a period (the constant law is one
        # piece): its error bound for cos^2 is 16 (2 pi/63)^4 / 180 = 8.8e-6 relative
        # (measured 2.3e-7; peak and minimum are refined extrema, exact to the flow's error).
        np.testing.assert_allclose(curve.te_rms[row], A / np.sqrt(2), rtol=8.8e-6)
    assert np.all(curve.regime == gj.Regime.PERIODIC) and np.all(curve.period == 1)
    assert not curve.hysteresis.any() and curve.jumps == []
    ds = curve.to_xarray()
    assert ds["peak"].sel(direction="down").values.tolist() == curve.peak[1].tolist()
    assert ds.attrs["unit"] == "nu"


def test_no_dynamics_gives_one():
    # Constant stiffness, no excitation: the static deflection is the steady state, K_v = 1.
    model = gj.SatoModel(zeta=0.1, nu=1.0, B=0.0, B0=1.0, eta=5.0, stiffness=1.0)
    curve = gj.dynamic_factor(model, [0.5, 1.5], **LINEAR)
    np.testing.assert_allclose(curve.peak, 1.0, atol=1e-12)
    np.testing.assert_allclose(curve.te_rms, 0.0, atol=1e-12)


@pytest.fixture(scope="module")
def folds():
    """The two folds of the fold pair, located by continuation (both on one branch)."""
    model = gj.SatoModel(nu=0.55, **FOLD_SET)
    orbit = gj.find_periodic_orbit(model, [4.2, 2.5], options=OPTIONS)
    branch = gj.continuation(model, "nu", orbit, (0.45, 0.8), step=0.01, direction=-1,
                             options=OPTIONS)
    values = sorted(b.param_value for b in branch.bifurcations_of("fold"))
    assert len(values) == 2
    return values


# slow (~60 s: two sweeps of 36 speeds and 2 x 12 bisection steps of 2 x 2000 periods): the
# default run keeps the closed-form and flag tests
@pytest.mark.slow
def test_hysteresis_band_edges_are_the_folds(folds):
    nus = np.round(np.arange(0.45, 0.801, 0.01), 10)
    model = gj.SatoModel(nu=0.45, **FOLD_SET)
    curve = gj.dynamic_factor(model, nus, n_transient=300, n_record=8, options=OPTIONS,
                              refine_jumps=True, jump_tol=1e-5)
    band = nus[curve.hysteresis]
    # The band is the grid's part of (fold_low, fold_high) and nothing else.
    inside = (nus > folds[0]) & (nus < folds[1])
    assert np.array_equal(curve.hysteresis, inside), (band, folds)
    # Inside the band the down sweep (from high speed) rides the upper, resonant branch.
    assert np.all(curve.peak[1][inside] > curve.peak[0][inside] + 0.1)
    # The softening jump: the down sweep loses contact (x < 0) on its upper branch.
    assert np.all(curve.minimum[1][inside] <= 1e-12)
    edges = sorted(curve.jumps, key=lambda j: j["speed"])
    assert [j["direction"] for j in edges] == ["down", "up"]
    assert all(j["refined"] for j in edges)
    for j, fold in zip(edges, folds):
        assert abs(j["speed"] - fold) < 1e-4, (j, fold)


def test_chaotic_members_are_flagged():
    model = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    curve = gj.dynamic_factor(model, [0.5, 1.5], **RUN)
    # nu = 0.5: the period-1 response; nu = 1.5: the paper's chaotic attractor.
    assert curve.regime[0, 0] == gj.Regime.PERIODIC
    assert np.all(curve.regime[:, 1] != gj.Regime.PERIODIC)
    assert curve.labels("up")[1] != "period 1"


def test_a_pair_in_rpm_in_N_and_in_nu_is_one_curve():
    pair = gj.SpurGearPair(z1=20, z2=40, m_n=4.0, b=40.0, T1=200.0, n1=6000.0, I1=1.5e-3,
                           I2=2.0e-2, zeta=0.07, backlash=100.0, te_amplitude=5.0)
    N = np.array([0.5, 1.3])
    by_N = gj.dynamic_factor(pair, N, unit="N", **RUN)
    by_rpm = gj.dynamic_factor(pair, N * pair.resonance_speed, unit="rpm", **RUN)
    by_nu = gj.dynamic_factor(pair, by_N.nu, unit="nu", **RUN)
    for c in (by_rpm, by_nu):
        np.testing.assert_allclose(c.peak, by_N.peak, rtol=1e-9)
        np.testing.assert_allclose(c.rpm, by_N.rpm, rtol=1e-12)
    np.testing.assert_allclose(by_N.N, N, rtol=1e-12)
    # Each speed is the pair's own model at that speed: nu and the excitation B follow it.
    for n1, nu in zip(by_N.rpm, by_N.nu):
        at = dataclasses.replace(pair, n1=float(n1)).to_dimensionless()
        assert nu == pytest.approx(at["nu"], rel=1e-12)
    np.testing.assert_allclose(by_N.iso, pair.iso_dynamic_factor(by_N.rpm), rtol=1e-12)
    assert by_nu.iso is not None and by_N.provenance["unit"] == "N"


def test_bad_input_is_named():
    model = gj.SatoModel(**FOLD_SET, nu=0.5)
    with pytest.raises(ValueError, match="strictly increasing"):
        gj.dynamic_factor(model, [0.6, 0.5])
    with pytest.raises(ValueError, match="speeds contains"):
        gj.dynamic_factor(model, [0.0, 0.5])
    with pytest.raises(ValueError, match="unit = 'rpm'"):
        gj.dynamic_factor(model, [0.5, 0.6], unit="rpm")
    with pytest.raises(ValueError, match="n_record"):
        gj.dynamic_factor(model, [0.5, 0.6], n_record=1)
