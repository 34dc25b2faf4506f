"""Results you can keep and trust (issue 14): provenance on every result, labelled sweep
results (xarray, netCDF, `load_sweep`), checkpoints that cannot lie, 2-D parameter arrays."""

import dataclasses
import json
import os
import warnings

import diffrax
import equinox as eqx
import jax
import numpy as np
import pytest

import gearjax as gj

BASE = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)
FAST = dict(solver=diffrax.Tsit5(), progress=False)


def _check_provenance(prov, entry, model_fields, **settings):
    """The provenance of a result: the model with every field, the options, the versions, the
    entry point's settings; JSON round-trips unchanged."""
    assert json.loads(json.dumps(prov)) == prov
    assert prov["entry"] == entry
    for name, value in model_fields.items():
        assert prov["model"][name] == value, name
    assert {"zeta", "nu", "B", "B0", "eta", "theta", "contact_ratio", "smoothing",
            "stiffness"} <= set(prov["model"])
    assert prov["options"]["solver"] == "Tsit5" and "rtol" in prov["options"]
    for package in ("gearjax", "jax", "jaxlib", "diffrax", "equinox", "numpy"):
        assert prov["versions"][package], package
    assert prov["x64"] is True and prov["date"].startswith("20")
    for name, value in settings.items():
        assert prov[name] == value, name


@pytest.mark.slow  # ~20 s; the default run keeps the sweep provenance and netCDF tests
def test_provenance_of_poincare_lyapunov_and_their_use_under_jit():
    model = gj.SatoModel(**BASE)
    sec = gj.poincare(model, np.zeros(2), 5, 4, every=2, solver=diffrax.Tsit5())
    _check_provenance(sec.provenance, "poincare", dict(zeta=0.08, nu=1.5, B=3.5,
                                                       stiffness="trapezoidal"),
                      n_transient=5, n_record=4, every=2, y0=[0.0, 0.0], engine="diffrax")
    # A static field: jit and vmap take and give the section as before.
    assert np.array_equal(jax.jit(lambda s: s.ys * 2)(sec), 2 * np.asarray(sec.ys))
    assert eqx.filter_jit(lambda s: s)(sec).provenance == sec.provenance
    batch = gj.poincare(model, np.zeros((3, 2)), 5, 4, solver=diffrax.Tsit5(), rtol=1e-8,
                        atol=1e-8)
    assert batch.provenance["batch"] == 3 and batch.provenance["engine"] == "lanes"
    assert batch.provenance["options"]["rtol"] == 1e-8
    assert jax.vmap(lambda s: s.ys[0])(batch).shape == (3, 2)

    lyap = gj.lyapunov_spectrum(model, np.zeros(2), 5, 4, n_blocks=2, solver=diffrax.Tsit5())
    _check_provenance(lyap.provenance, "lyapunov_spectrum", dict(zeta=0.08), n_transient=5,
                      n_periods=4, n_blocks=2, system="SatoModel")
    ode = gj.lyapunov_spectrum(lambda t, y, args: -y, np.ones(2), 0, 3, period=1.0,
                               solver=diffrax.Tsit5())
    assert ode.provenance["model"] is None and ode.provenance["period"] == 1.0
    assert "<lambda>" in ode.provenance["system"]
    assert json.loads(json.dumps(ode.provenance)) == ode.provenance


# Slow: ~30 s (a continuation); the default run keeps the sweep and poincare provenance tests
@pytest.mark.slow
def test_provenance_of_orbit_and_branch():
    model = gj.SatoModel(**BASE)
    opts = gj.IntegrationOptions(solver=diffrax.Tsit5(), rtol=1e-10, atol=1e-10)
    orbit = gj.find_periodic_orbit(model, [-1.07, 0.6], options=opts)
    _check_provenance(orbit.provenance, "find_periodic_orbit", dict(zeta=0.08, eta=7.0),
                      periods=1, segments=1, y0_guess=[-1.07, 0.6])
    assert orbit.provenance["options"]["rtol"] == 1e-10
    branch = gj.continuation(model, "zeta", orbit, (0.08, 0.085), step=0.002, max_steps=3,
                             locate=False, options=opts)
    _check_provenance(branch.provenance, "continuation", dict(zeta=0.08), param="zeta",
                      periods=1, segments=1, bounds=[0.08, 0.085])
    assert branch.provenance["continuation"]["step"] == 0.002


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_provenance_of_fit():
    true = gj.SatoModel(**BASE)
    data = gj.synthetic_transmission_error(true, (0.5, 0.0), 8.0, n_samples=40, noise=0.0,
                                           solver=diffrax.Tsit5())
    start = gj.SatoModel(**dict(BASE, zeta=0.1))
    res = gj.fit(start, data.t, data.te, ("zeta",), y0=(0.5, 0.0), max_steps=3,
                 options=gj.IntegrationOptions(solver=diffrax.Tsit5()))
    # The starting model (what the fit was given), not the fitted one (in res.model).
    _check_provenance(res.provenance, "fit", dict(zeta=0.1), params=["zeta"], y0=[0.5, 0.0],
                      optimizer=res.optimizer, n_samples=40)
    assert res.optimizer.startswith("LevenbergMarquardt(")


def test_sweep_provenance_and_the_list_sweep_as_xarray(tmp_path):
    model = gj.SatoModel(**BASE)
    nus = np.array([1.5, 1.6, 1.7])
    res = gj.sweep(model, {"nu": nus}, np.zeros(2), 5, 4, **FAST)
    _check_provenance(res.provenance, "sweep", dict(zeta=0.08, B=3.5), y0=[0.0, 0.0],
                      grid=None)
    assert res.provenance["settings"] == res.info and res.axes is None
    ds = res.to_xarray()
    assert dict(ds.sizes) == dict(member=3, record=4, state=2)
    assert ds["points"].dims == ("member", "record", "state")
    assert list(ds["state"].values) == ["x", "v"]
    assert np.array_equal(ds["nu"].values, nus) and ds["nu"].dims == ("member",)
    assert np.array_equal(ds["points"].sel(state="v").values, res.ys[:, :, 1])
    assert set(ds.data_vars) == {"points", "ts", "status", "num_steps", "num_events"}
    assert json.loads(ds.attrs["provenance"]) == res.provenance
    assert json.loads(ds.attrs["settings"]) == res.info


def _assert_same_result(a, b):
    assert type(b) is gj.SweepResult
    for field in ("ts", "ys", "status", "num_steps", "num_events", "exponents", "spread",
                  "regime", "period"):
        x, y = getattr(a, field), getattr(b, field)
        if x is None:
            assert y is None, field
            continue
        assert x.dtype == y.dtype and x.shape == y.shape, field
        assert x.tobytes() == y.tobytes(), field  # bit-equal (NaN of failed members too)
    assert list(a.params) == list(b.params)
    for k in a.params:
        x, y = np.asarray(a.params[k]), b.params[k]
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), k
    assert (a.axes is None) == (b.axes is None)
    for k in a.axes or {}:
        assert a.axes[k].tobytes() == b.axes[k].tobytes()
    assert a.info == b.info and a.provenance == b.provenance


def test_grid_sweep_keeps_its_shape_and_round_trips_through_netcdf(tmp_path):
    model = gj.SatoModel(**BASE)
    g = gj.grid(nu=[1.5, 1.6, 1.7], B=[1.0, 2.0])
    assert g.shape == (3, 2) and list(g.axes) == ["nu", "B"]
    with pytest.raises(TypeError, match="read-only"):
        g["zeta"] = np.ones(6)
    res = gj.sweep(model, g, np.zeros(2), 5, 4, **FAST)
    assert res.provenance["grid"] == ["nu", "B"]
    # The optional fields, labelled and stored like the rest (their values are not the point
    # here: made up, so that the test compiles no tangent engine).
    rng = np.random.default_rng(0)
    res = dataclasses.replace(res, exponents=rng.normal(size=(6, 2)), spread=np.full((6, 2),
                              np.nan), regime=np.arange(6, dtype=np.int32),
                              period=np.array([1, 2, 0, 1, 4, 0], np.int32))
    ds = res.to_xarray()
    assert ds["points"].dims == ("nu", "B", "record", "state")
    assert dict(ds.sizes) == dict(nu=3, B=2, record=4, state=2, exponent=2)
    assert np.array_equal(ds["nu"].values, [1.5, 1.6, 1.7])
    assert np.array_equal(ds["B"].values, [1.0, 2.0])
    # Member (nu = 1.7, B = 1.0) is row 4 of the flat result (first axis slowest).
    assert np.array_equal(ds["points"].sel(nu=1.7, B=1.0).values, res.ys[4])
    assert np.array_equal(ds["exponents"].sel(nu=1.6, B=2.0).values, res.exponents[3])
    assert {"exponents", "spread", "regime", "period"} <= set(ds.data_vars)

    path = tmp_path / "sweep.nc"
    old = os.umask(0o022)
    try:
        res.save(path)
    finally:
        os.umask(old)
    assert os.stat(path).st_mode & 0o777 == 0o644
    with open(path, "rb") as f:
        assert f.read(4) == b"\x89HDF"  # netCDF-4
    back = gj.load_sweep(path)
    _assert_same_result(res, back)
    assert np.array_equal(back.to_xarray()["points"].values, ds["points"].values)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]

    res.save(tmp_path / "sweep.npz")  # the flat numpy archive reads back equal as well
    _assert_same_result(res, gj.load_sweep(tmp_path / "sweep.npz"))
    # A failed member's NaN points are stored as they are (no fill values).
    failed = dataclasses.replace(res, ys=res.ys.copy(), status=res.status.copy())
    failed.ys[2] = np.nan
    failed.status[2] = int(gj.Status.MAX_STEPS)
    failed.save(tmp_path / "failed.nc")
    back = gj.load_sweep(tmp_path / "failed.nc")
    _assert_same_result(failed, back)
    assert np.isnan(back.ys[2]).all() and back.n_failed == 1


def test_non_scalar_swept_field_as_xarray_and_netcdf(tmp_path):
    # A Muller sweep over pitch_errors (batch, z) with nu: its arrays as sweep gives them (the
    # sweep itself is tested in test_sweep.py; here only the labels and the file).
    errors = np.array([[0.0, 0.1, -0.1], [0.2, 0.0, 0.0]])
    res = gj.SweepResult({"pitch_errors": errors, "nu": np.array([1.5, 1.4])},
                         np.arange(4.0).reshape(2, 2), np.arange(8.0).reshape(2, 2, 2),
                         np.zeros(2, np.int32), np.array([10, 12], np.int32),
                         np.array([3, 4], np.int32), {"names": ["pitch_errors", "nu"]},
                         provenance={"model": {"type": "MullerModel"}})
    ds = res.to_xarray()
    assert ds["pitch_errors"].dims == ("member", "pitch_errors_dim0")
    assert np.array_equal(ds["pitch_errors"].values, errors)
    assert ds["nu"].dims == ("member",) and ds["points"].dims == ("member", "record", "state")
    res.save(tmp_path / "m.nc")
    _assert_same_result(res, gj.load_sweep(tmp_path / "m.nc"))


def test_two_dimensional_array_for_a_scalar_field_is_refused_not_flattened():
    model = gj.SatoModel(**BASE)
    with pytest.raises(ValueError, match=r"params\['nu'\] has shape \(2, 3\).*gearjax\.grid"):
        gj.sweep(model, {"nu": np.full((2, 3), 1.5)}, np.zeros(2), 1, 1, **FAST)


def test_load_sweep_names_a_file_it_cannot_read(tmp_path):
    path = tmp_path / "x.nc"
    path.write_text("not a sweep")
    with pytest.raises(ValueError, match="x.nc"):
        gj.load_sweep(path)


# ---------------------------------------------------------------------------------------------
# Checkpoints


NUS = [1.5, 1.6, 1.7, 1.8]


def _sweep(zeta, checkpoint=None, n_record=4, **kw):
    return gj.sweep(gj.SatoModel(**dict(BASE, zeta=zeta)), {"nu": NUS}, np.zeros(2), 5,
                    n_record, chunk_size=2, checkpoint=checkpoint, **FAST, **kw)


def test_deleted_manifest_means_recompute_and_tampered_chunks_are_recomputed(tmp_path):
    ck = tmp_path / "ck"
    old = os.umask(0o022)
    try:
        first = _sweep(0.08, ck)
        # chunk files and manifest follow the umask (mkstemp used to make them 0600)
        assert {p.name: os.stat(p).st_mode & 0o777 for p in ck.iterdir()} == {
            "chunk_000000.npz": 0o644, "chunk_000001.npz": 0o644, "manifest.json": 0o644}
        with open(ck / "manifest.json") as f:
            manifest = json.load(f)
        assert sorted(manifest["chunks"]) == ["chunk_000000.npz", "chunk_000001.npz"]
        assert all(len(h) == 64 for h in manifest["chunks"].values())
        assert manifest["key"]["model"]["zeta"] == 0.08 and "nu" not in manifest["key"]["model"]

        # The case: the manifest deleted, another zeta into the same directory.
        os.remove(ck / "manifest.json")
        other = _sweep(0.3, ck)
    finally:
        os.umask(old)
    fresh = _sweep(0.3)
    assert np.array_equal(other.ys, fresh.ys) and np.array_equal(other.status, fresh.status)
    assert not np.allclose(other.ys, first.ys)
    again = _sweep(0.3, ck)  # resumed from the rewritten checkpoint
    assert np.array_equal(again.ys, fresh.ys)

    # A tampered chunk (its hash no longer matches): recomputed, with a warning.
    path = ck / "chunk_000001.npz"
    data = bytearray(path.read_bytes())
    data[-30] ^= 1
    path.write_bytes(bytes(data))
    with pytest.warns(UserWarning, match="chunk_000001.npz does not match the hash"):
        repaired = _sweep(0.3, ck)
    assert np.array_equal(repaired.ys, fresh.ys)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.array_equal(_sweep(0.3, ck).ys, fresh.ys)  # rewritten with a matching hash


def test_checkpoint_refusal_names_the_setting_with_both_values(tmp_path):
    _sweep(0.08, tmp_path)
    with pytest.raises(ValueError, match=r"model field zeta: 0\.08 in the checkpoint, 0\.3 in "
                                         r"this call"):
        _sweep(0.3, tmp_path)
    with pytest.raises(ValueError, match=r"setting n_record: 4 in the checkpoint, 3 in this "
                                         r"call"):
        _sweep(0.08, tmp_path, n_record=3)
    with pytest.raises(ValueError, match=r"setting chunk_size: 2 in the checkpoint, 4"):
        gj.sweep(gj.SatoModel(**BASE), {"nu": NUS}, np.zeros(2), 5, 4, chunk_size=4,
                 checkpoint=tmp_path, **FAST)
    with open(tmp_path / "manifest.json", "w") as f:  # the format of gearjax before issue 14
        json.dump({"fingerprint": "0" * 64, "settings": {}}, f)
    with pytest.raises(ValueError, match="older gearjax"):
        _sweep(0.08, tmp_path)


# slow (15-40 s; the default run must stay under 10 min on 2 cores): CI runs it with -m slow
@pytest.mark.slow
def test_lane_checkpoint_written_on_two_devices_resumes_on_one(tmp_path):
    if len(jax.devices()) < 2:
        pytest.skip("needs two CPU devices (import gearjax on a machine with 2+ cores)")
    model = gj.SatoModel(**BASE)
    nus = np.linspace(1.4, 2.0, 40)
    kw = dict(lanes=1, checkpoint=tmp_path, **FAST)
    # Default chunk size: 16 lanes' worth per device, 32 on two devices (two chunks here).
    two = gj.sweep(model, {"nu": nus}, np.zeros(2), 5, 4, **kw)
    with open(tmp_path / "manifest.json") as f:
        assert json.load(f)["key"]["settings"]["chunk_size"] == 32
    os.remove(tmp_path / "chunk_000001.npz")
    # On one device the default would be 16; the checkpoint's 32 is reused.
    one = gj.sweep(model, {"nu": nus}, np.zeros(2), 5, 4, devices=jax.devices()[:1], **kw)
    assert np.array_equal(one.ys, two.ys) and np.array_equal(one.num_steps, two.num_steps)
    assert sorted(os.listdir(tmp_path)) == ["chunk_000000.npz", "chunk_000001.npz",
                                            "manifest.json"]
