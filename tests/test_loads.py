"""Load measures of a periodic orbit against the independent scipy reference (tests/reference.py).

The reference integrates the orbit's initial state with piecewise DOP853 at 1e-13 and samples
each stiffness piece at 20001 points of its dense output (ends included, the piece's own
stiffness formula at its ends); the peak and minimum are the extreme samples, mean and RMS a
trapezoid over them (error ~1e-9 here). gearjax samples far fewer points and refines.
"""

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest
import reference as R

import gearjax as gj
from gearjax._loads import load_measures, simpson_weights

OPTIONS = gj.IntegrationOptions(solver=diffrax.Tsit5(), rtol=1e-12, atol=1e-12)
N_REF = 20001


def reference_measures(p, law, y0):
    """Peak, minimum, mean, RMS load (ratios to B0) and the std of x over one mesh period."""
    nu = p["nu"]
    T = 2 * np.pi / nu
    offs = R.breakpoints(law, nu)
    loads, xs, ws, times = [], [], [], []
    for a, b in zip(offs[:-1], offs[1:], strict=True):
        ts = np.linspace(a, b, N_REF)
        grid = ts if a == 0 else np.concatenate([[0.0], ts])
        ys = R.sato_reference(p["zeta"], nu, p["B"], p["B0"], p["eta"], p.get("theta", 0.0),
                              law=law, y0=y0, ts=grid, dense=True, rtol=1e-13,
                              atol=1e-13)[-N_REF:]
        k = R.stiffness_piece(law, a, b, nu)
        loads.append(np.array([k(t) for t in ts]) * R.backlash(ys[:, 0], p["eta"]))
        w = np.full(N_REF, (b - a) / (N_REF - 1))
        w[[0, -1]] *= 0.5
        xs.append(ys[:, 0])
        ws.append(w)
        times.append(ts)
    load, x, w, t = (np.concatenate(v) for v in (loads, xs, ws, times))
    x_mean = w @ x / T
    return dict(peak=load.max() / p["B0"], minimum=load.min() / p["B0"],
                mean=w @ load / T / p["B0"], rms=np.sqrt(w @ load**2 / T) / p["B0"],
                te_rms=np.sqrt(w @ (x - x_mean) ** 2 / T), t_peak=t[np.argmax(load)])


def _orbit(p, law, guess):
    model = gj.SatoModel(stiffness=law, **p)
    orbit = gj.find_periodic_orbit(model, guess, options=OPTIONS, newton_tol=1e-10)
    return model, orbit


def test_simpson_weights_integrate_cubics():
    for n in (3, 4, 5, 6, 32, 33):
        w = simpson_weights(n)
        x = np.linspace(0.0, 1.0, n)
        for k in range(4):
            assert abs(w @ x**k - 1 / (k + 1)) < 1e-15, (n, k)


@pytest.mark.slow  # ~70 s; the default run keeps test_peak_at_a_stiffness_jump (~40 s)
def test_orbit_with_contact_loss_against_reference():
    """Fig. 1 set (trapezoidal): the period-1 orbit leaves contact (minimum load 0)."""
    p = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    model, orbit = _orbit(p, "trapezoidal", [-1.0, 0.5])
    ref = reference_measures(p, "trapezoidal", np.asarray(orbit.y0))
    assert ref["minimum"] == 0.0  # contact loss
    state = gj.FlowState.start(model, 0.0, orbit.y0)
    # The default 32 samples per piece: the refined extrema are exact; the quadrature is not.
    m, end = load_measures(model, state, 1, OPTIONS)
    np.testing.assert_allclose(np.asarray(end.y), np.asarray(orbit.y0), atol=1e-9)
    assert abs(float(m.peak) / ref["peak"] - 1) < 1e-6
    assert float(m.minimum) == 0.0
    # 257 samples: the quadrature error of the kinks at the contact switches below 1e-6.
    m, _ = load_measures(model, state, 1, OPTIONS, samples=257)
    for name in ("peak", "rms", "te_rms"):
        assert abs(float(getattr(m, name)) / ref[name] - 1) < 1e-6, (name, m, ref)
    assert float(m.minimum) == 0.0
    # The mean: Simpson is O(h^2) in the two panels with a contact switch (a kink of P);
    # measured 2.9e-6 at 257 samples.
    assert abs(float(m.mean) / ref["mean"] - 1) < 1e-5


def test_peak_at_a_stiffness_jump():
    """Rectangular law, quasi-static and decreasing at the period start: the load jumps up by
    1/0.6 at t = 0 and decreases after it, so the peak is the right limit at the jump."""
    p = dict(zeta=0.3, nu=0.5, B=0.3, B0=1.0, eta=7.0, theta=np.pi / 2)
    model, orbit = _orbit(p, "rectangular", [2.0, -0.3])
    y0 = np.asarray(orbit.y0)
    ref = reference_measures(p, "rectangular", y0)
    assert ref["t_peak"] == 0.0 and y0[1] < 0  # the reference's peak is the jump's right side
    assert abs(ref["peak"] - y0[0]) < 1e-12  # k = 1 there
    m, _ = load_measures(model, gj.FlowState.start(model, 0.0, orbit.y0), 1, OPTIONS,
                         samples=65)
    for name in ("peak", "rms", "minimum", "te_rms", "mean"):
        assert abs(float(getattr(m, name)) / ref[name] - 1) < 1e-6, (name, m, ref)
    assert float(m.t_peak) == 0.0
    # The piece's one-sided limits at the jump, exactly: 1 and 0.6 times x.
    y = jnp.asarray(y0)
    T = model.period
    np.testing.assert_allclose(float(model.mesh_force_in_piece(T, y, 1, 0.0)), 0.6 * y0[0],
                               rtol=1e-15)
    np.testing.assert_allclose(float(model.mesh_force_in_piece(T, y, 0, T)), y0[0],
                               rtol=1e-15)


@pytest.mark.slow  # ~50 s; the default run keeps test_peak_at_a_stiffness_jump
def test_muller_peak_is_a_local_maximum_of_the_reference():
    """Müller model with profile relief: the refined peak is the reference's load at t_peak
    (tests/reference_muller.py, state integrated to t_peak) and beats its neighbours."""
    import reference_muller as RM

    p = dict(zeta=0.1, nu=1.2, B=0.5, B0=1.0, eta=5.0, a=2.0, b=0.2)
    model = gj.MullerModel(**p)
    orbit = gj.find_periodic_orbit(model, [1.0, 0.0], options=OPTIONS, newton_tol=1e-10)
    m, _ = load_measures(model, gj.FlowState.start(model, 0.0, orbit.y0), 1, OPTIONS)
    t_peak = float(m.t_peak)
    rp = RM.MullerParams(**p)
    d = 1e-3
    ys, _ = RM.muller_reference(rp, np.asarray(orbit.y0), [t_peak - d, t_peak, t_peak + d])
    loads = [RM.mesh_force(rp, t, y[0]) for t, y in zip((t_peak - d, t_peak, t_peak + d), ys,
                                                       strict=True)]
    assert abs(loads[1] / float(m.peak) - 1) < 1e-8
    assert loads[1] > max(loads[0], loads[2])
    assert float(m.minimum) < float(m.mean) < float(m.peak)
