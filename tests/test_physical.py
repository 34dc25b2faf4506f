"""SpurGearPair: ISO 6336-1 method B stiffness, geometry checks, and the dimensionless mapping."""

import importlib
import importlib.util
import math
import re
import warnings

import numpy as np
import pytest

_physical = importlib.import_module("gearjax._physical")
SpurGearPair = _physical.SpurGearPair
single_pitch_tolerance = _physical.single_pitch_tolerance


def _iso_tr_6336_30_example(**overrides):
    # ISO/TR 6336-30:2017, calculation example 1 (helical pair). The report's input data use basic
    # rack profile D of ISO 53 (h_fP = 1.4 m_n, rho_fP = 0.39 m_n), not profile A: with
    # h_fP = 1.25 m_n, C_B would be 0.975 and c' = 13.40, not the published 12.370.
    kwargs = dict(z1=17, z2=103, m_n=8.0, b=100.0, alpha_n=20.0, beta=15.8, x1=0.145, x2=0.0,
                  a_w=500.0, T1=9000.0, n1=360.0, h_fP=1.4, h_aP=1.0, rho_fP=0.39)
    kwargs.update(overrides)
    return SpurGearPair(**kwargs)


def test_iso_tr_6336_30_example_stiffness():
    pair = _iso_tr_6336_30_example()
    # The published figures (ISO/TR 6336-30 example 1), to 0.1 %.
    assert pair.c_th == pytest.approx(17.856, rel=1e-3)
    assert pair.c_prime == pytest.approx(12.370, rel=1e-3)
    assert pair.c_gamma_alpha == pytest.approx(17.465, rel=1e-3)
    # Intermediate published values: virtual teeth z/(cos^2 beta_b cos beta), nominal load.
    assert pair.virtual_teeth[0] == pytest.approx(18.905, rel=1e-4)
    assert pair.virtual_teeth[1] == pytest.approx(114.543, rel=1e-4)
    assert pair.F_t == pytest.approx(127352.0, rel=1e-4)
    assert pair.C_B == pytest.approx(0.9)
    assert pair.low_load_factor == 1.0  # 1273 N/mm, far above 100 N/mm
    assert pair.contact_ratio == pytest.approx(1.549, abs=1e-3)


def test_iso_example_with_profile_a_misses_the_published_single_stiffness():
    # Guards the reading documented above: the TR's c' needs C_B = 0.9.
    pair = _iso_tr_6336_30_example(h_fP=1.25, rho_fP=0.38)
    assert pair.c_th == pytest.approx(17.856, rel=1e-3)
    assert pair.c_prime == pytest.approx(12.370 * 0.975 / 0.9, rel=1e-3)


def test_centre_distance_from_shifts():
    given = _iso_tr_6336_30_example()
    computed = _iso_tr_6336_30_example(a_w=None)
    # x1 + x2 = 0.145 (rounded) gives a_w = 499.998 mm; the report states 500 mm.
    assert computed.working_centre_distance == pytest.approx(500.0, abs=0.01)
    assert computed.c_gamma_alpha == pytest.approx(given.c_gamma_alpha, rel=5e-4)
    spur = SpurGearPair(z1=20, z2=40, m_n=4.0, b=40.0, T1=200.0, n1=1500.0)
    assert spur.working_centre_distance == pytest.approx(120.0, abs=1e-9)
    assert spur.alpha_wt == pytest.approx(math.radians(20.0), abs=1e-12)


def _spur_example(**overrides):
    # The documented spur example of docs/physical.md.
    kwargs = dict(z1=20, z2=40, m_n=4.0, b=40.0, T1=200.0, n1=6000.0, I1=1.5e-3, I2=2.0e-2,
                  zeta=0.07, backlash=100.0, te_amplitude=5.0)
    kwargs.update(overrides)
    return SpurGearPair(**kwargs)


def test_spur_example_by_hand():
    pair = _spur_example()
    # Geometry: standard spur pair, alpha = 20 deg, x = 0, a_w = a = 120 mm.
    c20, s20 = math.cos(math.radians(20)), math.sin(math.radians(20))
    db1, db2 = 80.0 * c20, 160.0 * c20
    eps = (0.5 * math.sqrt(88.0**2 - db1**2) + 0.5 * math.sqrt(168.0**2 - db2**2)
           - 120.0 * s20) / (math.pi * 4.0 * c20)
    # ISO 6336-1 method B: z_n = z (spur), x = 0 leaves three terms of q'.
    q = 0.04723 + 0.15551 / 20 + 0.25791 / 40
    c_th = 1 / q
    c_b = 1 + 0.5 * (1.2 - 1.25)  # 0.975
    # F_t = 2000 * 200 / 80 = 5000 N, 125 N/mm: no low-load reduction.
    c_prime = c_th * 0.8 * c_b
    c_ga = c_prime * (0.75 * eps + 0.25)
    k_mean = c_ga * 40.0 * 1e6  # N/m
    rb1, rb2 = 0.040 * c20, 0.080 * c20
    m1, m2 = 1.5e-3 / rb1**2, 2.0e-2 / rb2**2
    m_red = m1 * m2 / (m1 + m2)
    f_bt = 200.0 / rb1
    omega_mesh = 2 * math.pi * 20 * 6000 / 60
    # The trapezoidal law's mean carries k_mean.
    k_bar = 0.6 + 0.36 * (eps - 1)
    k_ref = k_mean / k_bar
    omega_ref = math.sqrt(k_ref / m_red)
    delta_ref = f_bt / k_ref
    nu = omega_mesh / omega_ref
    zeta = 0.07 * math.sqrt(k_bar)
    eta = 100e-6 / delta_ref  # spur: normal backlash = transverse backlash
    B = 5e-6 / delta_ref * nu * math.sqrt(nu**2 + 4 * zeta**2)

    assert pair.contact_ratio == pytest.approx(eps, rel=1e-12)
    assert pair.c_th == pytest.approx(c_th, rel=1e-12)
    assert pair.c_prime == pytest.approx(c_prime, rel=1e-12)
    assert pair.c_gamma_alpha == pytest.approx(c_ga, rel=1e-12)
    assert pair.k_mean == pytest.approx(k_mean, rel=1e-12)
    assert pair.m_red == pytest.approx(m_red, rel=1e-12)
    assert pair.omega_n == pytest.approx(math.sqrt(k_mean / m_red), rel=1e-12)
    assert pair.delta_st == pytest.approx(f_bt / k_mean, rel=1e-12)
    assert pair.mesh_frequency == pytest.approx(2000.0)
    got = pair.to_dimensionless()
    assert set(got) == {"zeta", "nu", "B0", "B", "eta", "contact_ratio"}
    assert got["B0"] == 1.0
    assert got["zeta"] == pytest.approx(zeta, rel=1e-12)
    assert got["nu"] == pytest.approx(nu, rel=1e-12)
    assert got["eta"] == pytest.approx(eta, rel=1e-12)
    assert got["B"] == pytest.approx(B, rel=1e-12)
    assert got["contact_ratio"] == pytest.approx(eps, rel=1e-12)
    # Plausibility of the example's magnitudes (docs/physical.md quotes them).
    assert 1.60 < eps < 1.66
    assert 0.3 < nu < 0.6
    assert 10 < eta < 30


def test_mapping_other_laws_use_their_mean_stiffness():
    pair = _spur_example()
    eps = pair.contact_ratio
    for law, k_bar in [("rectangular", 0.6 + 0.4 * (eps - 1)), ("sinusoidal", 0.8),
                       ("constant", 1.0)]:
        s = pair.scales(law)
        assert s["mean_stiffness"] == pytest.approx(k_bar)
        assert s["k_ref"] == pytest.approx(pair.k_mean / k_bar)
        assert s["time_scale"] == pytest.approx(1 / math.sqrt(pair.k_mean / k_bar / pair.m_red))
        d = pair.to_dimensionless(law)
        assert d["nu"] == pytest.approx(pair.omega_mesh / s["omega_ref"])
    with pytest.raises(ValueError, match="stiffness"):
        pair.scales("parabolic")


def test_no_transmission_error_gives_zero_forcing():
    assert _spur_example(te_amplitude=None).to_dimensionless()["B"] == 0.0


def test_quality_grade_amplitude():
    pair = _spur_example(te_amplitude=None, quality=6)
    # ISO 1328-1:1995: f_pt = [0.3 (m + 0.4 sqrt(d)) + 4] 2^((Q-5)/2); the larger gear (d = 160)
    # governs; on the line of action f_pb = f_pt cos(alpha_t).
    f_pt = (0.3 * (4.0 + 0.4 * math.sqrt(160.0)) + 4.0) * math.sqrt(2.0)
    assert single_pitch_tolerance(6, 4.0, 160.0) == pytest.approx(f_pt)
    assert pair.transmission_error == pytest.approx(f_pt * math.cos(math.radians(20)))
    ref = _spur_example(te_amplitude=pair.transmission_error)
    assert pair.to_dimensionless()["B"] == pytest.approx(ref.to_dimensionless()["B"])


def test_backlash_conventions():
    normal = _iso_tr_6336_30_example(backlash=200.0)
    beta_b = math.asin(math.sin(math.radians(15.8)) * math.cos(math.radians(20)))
    assert normal.backlash_transverse == pytest.approx(200.0 / math.cos(beta_b))
    transverse = _iso_tr_6336_30_example(backlash=200.0, backlash_type="transverse")
    assert transverse.backlash_transverse == 200.0
    circ = _iso_tr_6336_30_example(backlash=200.0, backlash_type="circumferential")
    assert circ.backlash_transverse == pytest.approx(200.0 * math.cos(circ.alpha_wt))


def test_low_load_reduction():
    heavy = _spur_example()
    light = _spur_example(T1=40.0)  # F_t = 1000 N, 25 N/mm
    assert light.line_load == pytest.approx(25.0)
    assert light.c_prime == pytest.approx(heavy.c_prime * 0.25**0.25)


def test_material_factor():
    # ISO 6336-1: c' scales with E/E_st, E = 2 E1 E2/(E1 + E2).
    e2 = 118000.0
    pair = _spur_example(E2=e2)
    ratio = 2 * 206000.0 * e2 / (206000.0 + e2) / 206000.0
    assert pair.material_factor == pytest.approx(ratio, rel=1e-12)
    assert pair.c_prime == pytest.approx(_spur_example().c_prime * ratio, rel=1e-12)


def test_solid_blank_inertia():
    pair = _spur_example(I1=None, I2=None)
    for i, d_ref in enumerate((80.0, 160.0)):
        d_m = 0.5 * ((d_ref + 8.0) + (d_ref - 10.0)) * 1e-3
        assert pair.inertias[i] == pytest.approx(7830.0 * math.pi * 0.040 * d_m**4 / 32)


def test_pinion_is_the_smaller_gear_in_q_prime():
    forward = _spur_example(x1=0.2, x2=-0.1)
    reverse = _spur_example(z1=40, z2=20, x1=-0.1, x2=0.2)
    assert reverse.q_prime == pytest.approx(forward.q_prime, rel=1e-12)


def test_damping_is_warning_free_for_any_nonnegative_zeta():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for zeta in (0.0, 0.01, 0.5, 2.0):
            _spur_example(zeta=zeta).to_dimensionless()


def test_helical_mapping_warns():
    with pytest.warns(UserWarning, match="helical"):
        _iso_tr_6336_30_example().to_dimensionless()


def test_shift_sum_outside_iso_range_warns():
    with pytest.warns(UserWarning, match="x1 \\+ x2"):
        _spur_example(z1=40, z2=60, x1=-0.26, x2=-0.26)


def test_contact_ratio_two_or_more_cannot_map():
    # A high-contact-ratio spur pair (long addendum, small pressure angle).
    pair = _spur_example(z1=60, z2=60, alpha_n=16.0, h_aP=1.2, h_fP=1.45)
    assert pair.contact_ratio > 2
    with pytest.raises(ValueError, match="contact_ratio"):
        pair.to_dimensionless()


def test_to_sato_model():
    try:
        import gearjax
    except Exception as error:  # the package is under construction elsewhere
        pytest.skip(f"gearjax does not import: {error!r}")
    if not hasattr(gearjax, "SatoModel"):
        pytest.skip("gearjax.SatoModel does not exist yet")
    pair = _spur_example()
    params = pair.to_dimensionless("rectangular")
    model = pair.to_sato_model("rectangular", theta=0.25)
    for name, value in params.items():
        assert float(getattr(model, name)) == pytest.approx(value)
    assert float(model.theta) == 0.25
    assert model.stiffness == "rectangular"
    assert pair.to_sato_model("constant").stiffness == "constant"


_BASE = dict(z1=20, z2=40, m_n=4.0, b=40.0, T1=200.0, n1=1500.0)

_BAD = [
    ("z1", dict(z1=4)),
    ("z2", dict(z2=-60)),  # internal gear
    ("z1", dict(z1=20.5)),
    ("z1", dict(z1=10)),  # undercut: 10 unshifted teeth
    ("x1", dict(x1=-0.6)),  # undercut by the shift
    ("x1", dict(z1=14, z2=60)),  # involute interference: too few teeth for the mate
    ("x1", dict(x1=1.5)),  # pointed teeth
    ("da1", dict(da1=95.0)),  # pointed teeth
    ("x1", dict(x1=1.0, x2=1.0)),  # tip reaches below the mate's root circle
    ("m_n", dict(m_n=0.0)),
    ("m_n", dict(m_n=-2.0)),
    ("b", dict(b=0.0)),
    ("b", dict(b="40")),
    ("alpha_n", dict(alpha_n=0.0)),
    ("alpha_n", dict(alpha_n=45.0)),
    ("beta", dict(beta=45.0)),
    ("beta", dict(beta=-50.0)),
    ("contact_ratio", dict(da1=82.0, da2=162.0)),  # stub teeth: no continuous contact
    ("backlash", dict(backlash=-1.0)),
    ("backlash_type", dict(backlash_type="axial")),
    ("I1", dict(I1=0.0)),
    ("I2", dict(I2=-1.0)),
    ("T1", dict(T1=0.0)),
    ("T1", dict(T1=-5.0)),
    ("n1", dict(n1=0.0)),
    ("a_w", dict(a_w=121.0)),
    ("a_w", dict(a_w=119.9)),
    ("m_n", dict(m_n=float("nan"))),
    ("T1", dict(T1=float("inf"))),
    ("x1", dict(x1=float("nan"))),
    ("a_w", dict(a_w=float("nan"))),
    ("zeta", dict(zeta=-0.1)),
    ("quality", dict(quality=13)),
    ("quality", dict(quality=5, te_amplitude=1.0)),
    ("te_amplitude", dict(te_amplitude=-1.0)),
    ("h_fP", dict(h_fP=0.9)),
    ("E1", dict(E1=0.0)),
    ("poisson2", dict(poisson2=0.5)),
    ("C_R", dict(C_R=0.0)),
    ("K_A", dict(K_A=-1.0)),
    ("density", dict(density=0.0)),
]


@pytest.mark.parametrize("name, overrides", _BAD, ids=[f"{n}-{i}" for i, (n, _) in enumerate(_BAD)])
def test_bad_input(name, overrides):
    with pytest.raises(ValueError, match=rf"\b{re.escape(name)} = "):
        SpurGearPair(**{**_BASE, **overrides})


def test_to_muller_model_equals_sato_rectangular_without_errors():
    import diffrax
    import jax.numpy as jnp

    import gearjax

    # te_amplitude given: harmonic excitation, no pitch errors; at this light load and speed
    # near the main resonance the teeth separate.
    pair = _spur_example(T1=50.0, n1=15000.0, te_amplitude=8.0)
    muller = pair.to_muller_model()
    params = pair.to_dimensionless("rectangular")
    for name in ("zeta", "nu", "B", "B0", "eta", "contact_ratio"):
        assert float(getattr(muller, name)) == pytest.approx(params[name], rel=1e-12)
    assert np.all(np.asarray(muller.pitch_errors) == 0)
    sato = pair.to_sato_model("rectangular")
    T = float(sato.period)
    ts = T * (np.arange(10 * 4 + 1) + 0.3) / 4
    kw = dict(ts=ts, solver=diffrax.Tsit5(), rtol=1e-11, atol=1e-11)
    a = gearjax.simulate(muller, jnp.zeros(2), ts[-1], **kw)
    b = gearjax.simulate(sato, jnp.zeros(2), ts[-1], **kw)
    assert np.max(np.abs(np.asarray(a.ys) - np.asarray(b.ys))) < 1e-10
    assert int(a.stats.num_events) > 0  # the example separates: the contact logic is exercised


def test_to_muller_model_pitch_errors_from_the_quality_grade():
    import jax

    pair = _spur_example()
    graded = _spur_example(te_amplitude=None, quality=7)
    bound = graded.transmission_error / (graded.scales("rectangular")["delta_ref"] * 1e6)
    model = graded.to_muller_model(key=jax.random.key(3))
    errors = np.asarray(model.pitch_errors)
    assert errors.shape == (graded.z2,) and model.error_period == graded.z2
    assert np.max(np.abs(errors)) <= bound and np.max(np.abs(errors)) > 0.5 * bound
    assert float(model.B) == 0.0  # the grade enters as pitch errors, not as a harmonic
    again = graded.to_muller_model(key=jax.random.key(3))
    assert np.array_equal(np.asarray(again.pitch_errors), errors)
    other = graded.to_muller_model(key=jax.random.key(4), teeth=17)
    assert other.error_period == 17
    with pytest.raises(ValueError, match="key"):
        graded.to_muller_model()
    with pytest.raises(ValueError, match="key"):
        pair.to_muller_model(key=jax.random.key(0))  # no grade: no pitch errors to draw


# -- the pair on its bearings: to_bearing_model -----------------------------------------------


def test_bearing_model_by_hand():
    pair = _spur_example(bearing_stiffness1=2e9, bearing_stiffness2=3e9, bearing_damping1=4e3,
                         bearing_damping2=6e3, bearing_clearance1=10.0, bearing_clearance2=20.0,
                         mass1=2.5, mass2=9.0)
    model = pair.to_bearing_model()
    # The scales of the worked example, from the pair's own (tested) mesh quantities.
    eps, k_mean, m_red = pair.contact_ratio, pair.k_mean, pair.m_red
    k_bar = 0.6 + 0.36 * (eps - 1)
    k_ref = k_mean / k_bar
    omega_ref = math.sqrt(k_ref / m_red)
    delta_ref = 200.0 / (0.040 * math.cos(math.radians(20))) / k_ref
    nu = 2 * math.pi * 20 * 6000 / 60 / omega_ref
    want = dict(mu_p=2.5 / m_red, mu_g=9.0 / m_red, kappa_p=2e9 / k_ref, kappa_g=3e9 / k_ref,
                zeta_p=4e3 / (2 * m_red * omega_ref), zeta_g=6e3 / (2 * m_red * omega_ref),
                eta_p=10e-6 / delta_ref, eta_g=20e-6 / delta_ref, nu=nu, B0=1.0,
                zeta=0.07 * math.sqrt(k_bar), eta=100e-6 / delta_ref, contact_ratio=eps,
                B=5e-6 / delta_ref * nu**2)  # the damper acts on the mesh deflection (§3)
    for name, value in want.items():
        assert float(getattr(model, name)) == pytest.approx(value, rel=1e-12), name
    assert model.stiffness == "trapezoidal"
    # The mesh fields other than B are to_sato_model's.
    sato = pair.to_sato_model()
    for name in ("zeta", "nu", "B0", "eta", "contact_ratio"):
        assert float(getattr(model, name)) == float(getattr(sato, name))
    assert pair.to_bearing_model("constant", theta=0.3).stiffness == "constant"
    assert float(pair.to_bearing_model(eta_g=0.0).eta_g) == 0.0


def test_bearing_masses_default_to_solid_cylinders():
    pair = _spur_example(bearing_stiffness1=1e9, bearing_stiffness2=1e9)
    d_m1 = 0.5e-3 * (88.0 + 70.0)  # (d_a + d_f)/2 of z = 20, m = 4: 88 and 70 mm
    assert pair.masses[0] == pytest.approx(7830.0 * math.pi * 0.040 * d_m1**2 / 4, rel=1e-12)
    assert float(pair.to_bearing_model().mu_p) == pytest.approx(pair.masses[0] / pair.m_red)


@pytest.mark.parametrize("name, value, allowed", [
    ("bearing_stiffness1", 0.0, "bearing_stiffness1 > 0"),
    ("bearing_stiffness2", -1e9, "bearing_stiffness2 > 0"),
    ("bearing_damping1", -1.0, "bearing_damping1 >= 0"),
    ("bearing_clearance2", -5.0, "bearing_clearance2 >= 0"),
    ("mass1", 0.0, "mass1 > 0"), ("mass2", math.nan, "finite")])
def test_bad_bearing_inputs(name, value, allowed):
    with pytest.raises(ValueError, match=name) as e:
        _spur_example(**{name: value})
    assert allowed in str(e.value)


def test_bearing_model_needs_the_bearing_stiffness():
    with pytest.raises(ValueError, match="bearing_stiffness1"):
        _spur_example().to_bearing_model()
    with pytest.raises(ValueError, match="bearing_stiffness2"):
        _spur_example(bearing_stiffness1=1e9).to_bearing_model()


# -- ISO 6336-1 method B dynamic factor K_v ----------------------------------------------------


def _tr_example_kv(**overrides):
    # ISO/TR 6336-30 example 1 with the inputs its K_v needs: ISO 1328-1:1995 grade 5 and a tip
    # relief C_a = 70 um (as the drivetrain package's benchmark of this example enters them),
    # case-hardened steel (sigma_Hlim = 1500 N/mm^2, the default running-in class).
    return _iso_tr_6336_30_example(**{"quality": 5, "tip_relief": 70.0, **overrides})


def test_iso_tr_6336_30_example_dynamic_factor():
    pair = _tr_example_kv()
    # ISO/TR 6336-30:2022 Table 4 (as quoted by a third-party test of the example): eps_beta =
    # 1.08, eps_gamma = 2.63, K_v = 1.00, to the published digits.
    assert round(pair.overlap_ratio, 2) == 1.08
    assert round(pair.total_contact_ratio, 2) == 2.63
    k_v, where = pair.iso_dynamic_factor(with_range=True)
    assert where == "subcritical"  # 360 1/min, far below the resonance
    assert round(k_v, 2) == 1.00
    # Guards the tip-relief reading: without the 70 um relief (C_a = C_ay from running-in, about
    # 2 um for sigma_Hlim = 1500) the factor would round to 1.01, not the published 1.00.
    assert round(_tr_example_kv(tip_relief=None).iso_dynamic_factor(), 2) == 1.01


def test_resonance_speed_by_hand_from_published_values():
    # ISO/TR 6336-30 example 1: published diameters (Table 4: d, d_a, d_b) and c_gamma_alpha =
    # 17.465, solid steel blanks: J* = rho pi d_m^4/32 per mm of face width, m* = J*/r_b^2 (ISO
    # 6336-1 Formulae (7), (8)), n_E1 = 30000/(pi z1) sqrt(c_gamma_alpha/m_red) (Formula (6)).
    # The root diameters are the basic rack's, d - 2 m_n (h_fP - x) (the published 120.82 and
    # 833.52 mm come from the generating shifts x_E with the tooth thickness allowances; with
    # them m_red would be 0.6 % smaller).
    rho = 7830e-9  # kg/mm^3
    d_f1, d_f2 = 141.34 - 2 * 8 * (1.4 - 0.145), 856.35 - 2 * 8 * 1.4
    d_m1, d_m2 = (159.66 + d_f1) / 2, (872.35 + d_f2) / 2
    m1 = rho * math.pi * d_m1**4 / 32 / (132.20 / 2) ** 2  # kg/mm
    m2 = rho * math.pi * d_m2**4 / 32 / (800.97 / 2) ** 2
    m_red = m1 * m2 / (m1 + m2)
    n_e1 = 30000 / (math.pi * 17) * math.sqrt(17.465 / m_red)
    pair = _tr_example_kv()
    assert pair.reduced_mass_per_width == pytest.approx(m_red, rel=5e-4)
    assert pair.resonance_speed == pytest.approx(n_e1, rel=5e-4)
    assert pair.resonance_ratio() == pytest.approx(360.0 / n_e1, rel=5e-4)
    # ISO's approximate Formula (30) for solid blanks of one density (it puts d_m2 = u d_m1):
    # within 1 % of the exact reduced mass of this pair.
    u = 103 / 17
    approx = math.pi / 8 * (d_m1 / 132.20) ** 2 * d_m1**2 / (1 / rho + 1 / (rho * u**2))
    assert approx == pytest.approx(m_red, rel=1e-2)


def test_resonance_speed_of_the_spur_example_by_hand():
    # Given inertias (kg m^2), base radii (m), c_gamma_alpha by hand as in
    # test_spur_example_by_hand; per mm of face width m_red/b.
    c20 = math.cos(math.radians(20))
    eps = (0.5 * math.sqrt(88.0**2 - (80 * c20) ** 2) + 0.5 * math.sqrt(168.0**2 - (160 * c20) ** 2)
           - 120.0 * math.sin(math.radians(20))) / (math.pi * 4.0 * c20)
    c_ga = 0.8 * 0.975 / (0.04723 + 0.15551 / 20 + 0.25791 / 40) * (0.75 * eps + 0.25)
    m1, m2 = 1.5e-3 / (0.040 * c20) ** 2, 2.0e-2 / (0.080 * c20) ** 2
    m_red = m1 * m2 / (m1 + m2) / 40.0  # kg/mm
    n_e1 = 30000 / (math.pi * 20) * math.sqrt(c_ga / m_red)
    pair = _spur_example()
    assert pair.reduced_mass_per_width == pytest.approx(m_red, rel=1e-12)
    assert pair.resonance_speed == pytest.approx(n_e1, rel=1e-12)
    # The same resonance as the mesh-frequency/natural-frequency ratio of the dynamics.
    assert pair.resonance_ratio() == pytest.approx(pair.omega_mesh / pair.omega_n, rel=1e-12)
    for law in ("trapezoidal", "rectangular", "sinusoidal"):
        k_bar = pair.scales(law)["mean_stiffness"]
        assert pair.to_dimensionless(law)["nu"] == pytest.approx(
            pair.resonance_ratio() * math.sqrt(k_bar), rel=1e-12)


def test_dynamic_factor_of_a_spur_pair_by_hand():
    # The spur example with grade 6 and 10 um of tip relief, case-hardened: every input by
    # hand, the coefficients of ISO 6336-1 Table 8 for eps_gamma <= 2 written out.
    pair = _spur_example(te_amplitude=None, quality=6, tip_relief=10.0)
    c20 = math.cos(math.radians(20))
    eps = (0.5 * math.sqrt(88.0**2 - (80 * c20) ** 2) + 0.5 * math.sqrt(168.0**2 - (160 * c20) ** 2)
           - 120.0 * math.sin(math.radians(20))) / (math.pi * 4.0 * c20)
    c_prime = 0.8 * 0.975 / (0.04723 + 0.15551 / 20 + 0.25791 / 40)
    f_pb = (0.3 * (4 + 0.4 * math.sqrt(160)) + 4) * math.sqrt(2) * c20  # the larger gear
    f_fa = (2.5 * math.sqrt(4) + 0.17 * math.sqrt(160) + 0.5) * math.sqrt(2)
    f_pb_eff, f_fa_eff = 0.925 * f_pb, 0.925 * f_fa  # y = 0.075 f, below the 3 um limit
    w = 5000.0 / 40.0  # F_t K_A/b, N/mm
    b_p, b_f, b_k = c_prime * f_pb_eff / w, c_prime * f_fa_eff / w, abs(1 - c_prime * 10.0 / w)
    c_v7 = 0.125 * math.sin(math.pi * (eps - 2)) + 0.875
    n_e1 = pair.resonance_speed
    cases = {0.5: 0.5 * (0.32 * b_p + 0.34 * b_f + 0.23 * b_k) + 1,
             1.0: 0.32 * b_p + 0.34 * b_f + 0.90 * b_k + 1,
             2.0: 0.47 * b_p + 0.47 * b_f + c_v7}
    for ratio, want in cases.items():
        assert pair.iso_dynamic_factor(ratio * n_e1) == pytest.approx(want, rel=1e-12)
    p = pair.iso_dynamic_factor_parameters()
    assert (p["B_p"], p["B_f"], p["B_k"]) == pytest.approx((b_p, b_f, b_k), rel=1e-12)
    assert p["N_S"] == 0.85  # 125 N/mm


def test_dynamic_factor_ranges_behave_as_the_standard_says():
    pair = _spur_example(te_amplitude=None, quality=7)
    ratio = np.array([0.2, 0.4, 0.8, 0.86, 1.0, 1.15, 1.15 + 1e-12, 1.3, 1.5 - 1e-12, 1.5, 2.0,
                      5.0])
    k_v, where = pair.iso_dynamic_factor(N=ratio, with_range=True)
    assert isinstance(k_v, np.ndarray) and k_v.shape == ratio.shape
    assert list(where) == ["subcritical"] * 3 + ["main resonance"] * 3 + ["intermediate"] * 3 \
        + ["supercritical"] * 3
    # Subcritical: K_v - 1 proportional to N.
    assert (k_v[1] - 1) / (k_v[0] - 1) == pytest.approx(2.0, rel=1e-12)
    assert (k_v[2] - 1) / (k_v[0] - 1) == pytest.approx(4.0, rel=1e-12)
    # Main resonance and supercritical: independent of N.
    assert k_v[3] == pytest.approx(k_v[4], rel=1e-14) and k_v[4] == pytest.approx(k_v[5])
    assert k_v[9] == pytest.approx(k_v[10], rel=1e-14) and k_v[10] == pytest.approx(k_v[11])
    # Intermediate: continuous at both ends and linear between the end values.
    assert k_v[6] == pytest.approx(k_v[5], rel=1e-9)
    assert k_v[8] == pytest.approx(k_v[9], rel=1e-9)
    assert k_v[7] == pytest.approx(k_v[9] + (k_v[5] - k_v[9]) * (1.5 - 1.3) / 0.35, rel=1e-12)
    # At N_S the standard is not continuous: the main resonance value lies above the
    # subcritical one (C_v4 > C_v3 and N_S < 1).
    n_s = pair.N_S
    below, above = pair.iso_dynamic_factor(N=np.array([n_s, n_s * (1 + 1e-12)]))
    assert above > below + 0.05
    # The resonance peak: the main-resonance value is the largest of the curve.
    assert k_v[4] == k_v.max()


def test_dynamic_factor_scalars_arrays_and_the_resonance_ratio():
    pair = _spur_example()
    n1 = np.array([1000.0, 20000.0, 60000.0])
    by_speed = pair.iso_dynamic_factor(n1)
    by_ratio = pair.iso_dynamic_factor(N=n1 / pair.resonance_speed)
    np.testing.assert_allclose(by_speed, by_ratio, rtol=1e-12)
    assert isinstance(pair.iso_dynamic_factor(), float)
    assert pair.iso_dynamic_factor() == pytest.approx(pair.iso_dynamic_factor(6000.0))
    k, where = pair.iso_dynamic_factor(1000.0, with_range=True)
    assert isinstance(k, float) and where == "subcritical"
    assert pair.iso_dynamic_factor(n1.reshape(3, 1)).shape == (3, 1)
    assert isinstance(pair.resonance_ratio(), float)
    assert isinstance(pair.iso_dynamic_factor_parameters()["B_p"], float)


def test_low_load_limit_of_the_main_resonance():
    # Formula (11) below 100 N/mm, 0.85 above; continuous at 100 N/mm.
    assert _spur_example(T1=40.0).N_S == pytest.approx(0.5 + 0.35 * math.sqrt(0.25))  # 25 N/mm
    assert _spur_example().N_S == 0.85  # 125 N/mm
    assert _spur_example(T1=160.0 * (1 - 1e-9)).N_S == pytest.approx(0.85, abs=1e-9)


def test_table_8_coefficients():
    spur = _spur_example()  # eps_gamma = eps_alpha = 1.635 <= 2
    assert spur.total_contact_ratio == pytest.approx(spur.contact_ratio)
    c = spur.C_v
    assert [c[f"C_v{i}"] for i in range(1, 7)] == [0.32, 0.34, 0.23, 0.90, 0.47, 0.47]
    helical = _tr_example_kv()  # eps_gamma = 2.633 > 2.5
    e = helical.total_contact_ratio
    c = helical.C_v
    assert (c["C_v2"], c["C_v3"], c["C_v4"], c["C_v6"], c["C_v7"]) == pytest.approx(
        (0.57 / (e - 0.3), 0.096 / (e - 1.56), (0.57 - 0.05 * e) / (e - 1.44), 0.12 / (e - 1.74),
         1.0), rel=1e-12)
    # C_v7 is continuous at eps_gamma = 2.5, where its sine (of an angle in radians) peaks:
    # face widths either side (eps_gamma 2.5 -+ 1e-3 gives 1 - 0.125 (1e-3 pi)^2/2 below).
    eps_a, per_mm = helical.contact_ratio, helical.overlap_ratio / helical.b
    b_edge = (2.5 - eps_a) / per_mm
    lo = _tr_example_kv(b=b_edge - 1e-3 / per_mm).C_v["C_v7"]
    hi = _tr_example_kv(b=b_edge + 1e-3 / per_mm).C_v["C_v7"]
    assert hi == 1.0
    assert lo == pytest.approx(1 - 0.125 * (1e-3 * math.pi) ** 2 / 2, abs=1e-9)


def test_deviations_running_in_and_tip_relief_inputs():
    graded = _spur_example(te_amplitude=None, quality=6)
    d2 = 160.0
    assert _physical.profile_form_tolerance(6, 4.0, d2) == pytest.approx(
        (2.5 * 2 + 0.17 * math.sqrt(d2) + 0.5) * math.sqrt(2))
    assert graded.f_falpha == pytest.approx(_physical.profile_form_tolerance(6, 4.0, d2))
    assert graded.f_pb == graded.transmission_error
    harmonic = _spur_example(te_amplitude=5.0)  # Method C's f_falpha = f_pb
    assert harmonic.f_pb == 5.0 and harmonic.f_falpha == 5.0
    assert _spur_example(te_amplitude=None).f_falpha == 0.0
    assert _spur_example(profile_form_deviation=7.5).f_falpha == 7.5
    # Running-in tip relief, Table 8 note 1, for sigma_Hlim = 1500 and 700 N/mm^2.
    assert graded.C_ay == pytest.approx((1500 / 97 - 18.45) ** 2 / 18 + 1.5)
    assert _spur_example(sigma_Hlim=700.0).C_ay == pytest.approx(
        (700 / 97 - 18.45) ** 2 / 18 + 1.5)
    assert graded.C_a == graded.C_ay and _spur_example(tip_relief=12.0).C_a == 12.0
    assert _spur_example(running_in="none").C_a == 0.0


def test_running_in_allowances_by_class_and_speed():
    # Through-hardened, sigma_Hlim = 640: y = 160 f/640 = f/4, at most 20 um for 5 < v <= 10
    # m/s and 10 um above (12800/640, 6400/640). f_pb = f_falpha = 100 um (te_amplitude).
    pair = _spur_example(te_amplitude=100.0, running_in="through-hardened", sigma_Hlim=640.0)
    v = np.array([4.0, 8.0, 20.0])  # m/s at d1 = 80 mm
    n1 = v * 60000 / (math.pi * 80.0)
    np.testing.assert_allclose(pair.pitch_line_velocity(n1), v, rtol=1e-12)
    y_p, y_f = pair.running_in_allowances(n1)
    np.testing.assert_allclose(y_p, [25.0, 20.0, 10.0], rtol=1e-12)
    np.testing.assert_allclose(y_f, y_p, rtol=1e-12)
    cast = _spur_example(te_amplitude=100.0, running_in="cast-iron")
    np.testing.assert_allclose(cast.running_in_allowances(n1)[0], [27.5, 22.0, 11.0])
    hard = _spur_example(te_amplitude=100.0)  # case-hardened: 0.075 f, at most 3 um
    assert hard.running_in_allowances() == (3.0, 3.0)
    assert _spur_example(te_amplitude=20.0).running_in_allowances() == pytest.approx((1.5, 1.5))
    assert _spur_example(te_amplitude=20.0, running_in="none").running_in_allowances() == (0, 0)


def test_dynamic_factor_monotone_in_the_deviations_and_best_at_the_deflection():
    ratio = np.array([0.5, 1.0, 1.3, 2.0])  # one speed in each range
    coarse = [_spur_example(te_amplitude=None, quality=q).iso_dynamic_factor(N=ratio)
              for q in (4, 6, 8, 10)]
    assert np.all(np.diff(np.stack(coarse), axis=0) > 0)  # a coarser grade, a larger K_v
    # Running-in lowers the effective deviations, hence K_v (same tip relief).
    worn = _spur_example(te_amplitude=None, quality=7, tip_relief=0.0)
    fresh = _spur_example(te_amplitude=None, quality=7, tip_relief=0.0, running_in="none")
    assert np.all(worn.iso_dynamic_factor(N=ratio) < fresh.iso_dynamic_factor(N=ratio))
    # B_k vanishes where the tip relief equals the static deflection c' C_a = F_t K_A/b: the
    # main resonance K_v is smallest there.
    base = _spur_example(te_amplitude=None, quality=6)
    best = base.line_load / base.c_prime
    relief = np.linspace(0.0, 3 * best, 61)
    main = [_spur_example(te_amplitude=None, quality=6, tip_relief=float(c)).iso_dynamic_factor(
        N=1.0) for c in relief]
    assert abs(relief[int(np.argmin(main))] - best) <= relief[1] - relief[0]


def test_dynamic_factor_design_limits():
    # An accurate, heavily loaded spur pair in the supercritical range: C_v7 = 0.76 and small
    # B_p, B_f give K_v < 1; the rating value is 1.
    fine = _spur_example(te_amplitude=None, quality=3, tip_relief=0.0, T1=600.0)
    raw = fine.iso_dynamic_factor(N=3.0)
    assert raw < 1.0 and fine.iso_dynamic_factor(N=3.0, design_limits=True) == 1.0
    # A light, coarse pair: subcritical K_v above 2 is limited to 2, main resonance is not.
    light = _spur_example(T1=20.0, te_amplitude=None, quality=11)
    ratio = np.array([light.N_S, 1.0])
    raw = light.iso_dynamic_factor(N=ratio)
    limited = light.iso_dynamic_factor(N=ratio, design_limits=True)
    assert raw[0] > 2 and limited[0] == 2.0
    assert raw[1] > 2 and limited[1] == raw[1]


@pytest.mark.parametrize("kwargs, name, allowed", [
    (dict(tip_relief=-1.0), "tip_relief", "tip_relief >= 0"),
    (dict(tip_relief=math.inf), "tip_relief", "finite"),
    (dict(profile_form_deviation=-0.5), "profile_form_deviation", "profile_form_deviation >= 0"),
    (dict(sigma_Hlim=0.0), "sigma_Hlim", "sigma_Hlim > 0"),
    (dict(sigma_Hlim=math.nan), "sigma_Hlim", "sigma_Hlim > 0"),
    (dict(running_in="nitrided"), "running_in", "'case-hardened'"),
])
def test_bad_dynamic_factor_inputs(kwargs, name, allowed):
    with pytest.raises(ValueError, match=rf"\b{name} = ") as e:
        _spur_example(**kwargs)
    assert allowed in str(e.value)


@pytest.mark.parametrize("call, name, value", [
    (dict(n1=math.nan), "n1", "nan"), (dict(n1=math.inf), "n1", "inf"),
    (dict(n1=0.0), "n1", "0.0"), (dict(n1=-5.0), "n1", "-5.0"),
    (dict(n1=np.array([100.0, -1.0])), "n1", "-1.0"), (dict(n1="fast"), "n1", "'fast'"),
    (dict(N=np.array([0.5, np.nan])), "N", "nan"), (dict(n1=100.0, N=1.0), "N", "1.0"),
])
def test_bad_speeds(call, name, value):
    with pytest.raises(ValueError, match=rf"\b{name} = {re.escape(value)} ") as e:
        _spur_example().iso_dynamic_factor(**call)
    assert "allowed:" in str(e.value)
