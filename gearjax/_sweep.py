r"""Vectorised parameter sweeps: Poincaré sections for batches of parameter values.

Design (measured in `benchmarks/bench_sweep.py`):

- one member = one Poincaré section (`poincare_points`), `jax.vmap`-ed over a *chunk* of the
  batch and compiled once per chunk shape;
- the chunk is split across all local (or, after `jax.distributed.initialize`, global) devices
  with `jax.shard_map` (on CPU, `--xla_force_host_platform_device_count` gives one device per
  core; the CLI sets it);
- a host loop over chunks bounds the vmap load imbalance (all members of a vmapped adaptive solve
  run until the slowest has finished, so smaller chunks waste fewer masked steps), reports
  progress, and writes each finished chunk atomically to `checkpoint` so an interrupted sweep
  resumes bit-identically;
- failed members (a nonzero status) are NaN, counted, named in a warning, and left out of plots;
- with `lyapunov=True` every member also carries its tangent map (forward-mode AD of the
  event-located flow, QR every mesh period, as `lyapunov_spectrum`) over the recorded window,
  giving the spectrum and its block spread on the same trajectory as the points; `classify=True`
  adds the regime (period p, quasi-periodic, chaotic) of `gearjax.classify`.
"""

import dataclasses
import functools
import hashlib
import io
import json
import os
import uuid
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding
from jax.sharding import PartitionSpec as P

from ._compat import shard_map_compatible
from ._engine import batch_models, run_sections
from ._engine._loop import _default_max_steps
from ._engine._method import method_of
from ._integrate import _check_state, check_count, poincare_points
from ._lyapunov import _finish, _gear_tangent_stage, _gear_transient
from ._models._base import AbstractPiecewiseModel, checked_model
from ._options import merge_options
from ._provenance import model_fields, provenance, versions
from ._status import Status


class Grid(dict):
    """The parameters of a `grid` sweep: a read-only dict name -> the flattened outer product
    of the axes (first name slowest), which also knows its axes, so that `sweep` keeps the
    grid's shape (`SweepResult.axes`, `SweepResult.to_xarray`).

    - `axes`: dict name -> the 1-D axis values, in order.
    - `shape`: the grid's shape, one length per axis.

    Read-only (items and arrays): `dict(grid)` gives a plain dict (a list sweep of the same
    members).
    """

    def __init__(self, axes: dict):
        axes = {name: np.asarray(v, dtype=float).reshape(-1) for name, v in axes.items()}
        mesh = np.meshgrid(*axes.values(), indexing="ij")
        flat = {name: m.reshape(-1) for name, m in zip(axes, mesh)}
        for arr in (*axes.values(), *flat.values()):
            arr.flags.writeable = False
        dict.__init__(self, flat)
        self._axes = axes

    @property
    def axes(self) -> dict:
        """name -> 1-D axis values (read-only arrays)."""
        return dict(self._axes)

    @property
    def shape(self) -> tuple:
        """The grid's shape: `tuple(len(axis) for axis in axes.values())`."""
        return tuple(a.size for a in self._axes.values())

    def _read_only(self, *args, **kwargs):
        raise TypeError("a gearjax grid is read-only; build another with gearjax.grid(...), "
                        "or use dict(grid) for a plain dict of the same members")

    __setitem__ = __delitem__ = __ior__ = _read_only
    update = pop = popitem = setdefault = clear = _read_only

    def __reduce__(self):
        return (Grid, (self._axes,))


def grid(**axes) -> Grid:
    """Outer product of parameter axes for 2-D (or n-D) maps.

    `grid(nu=np.linspace(1, 2, 200), B=np.linspace(0, 4, 200))` gives a dict of two arrays of
    40 000 values each, the first name varying slowest (`indexing="ij"`). The dict is a
    read-only `Grid` that carries its axes (`.axes`, `.shape`): a sweep over it keeps the
    grid's shape, so that `SweepResult.to_xarray()` has the swept parameters themselves as
    dimensions.
    """
    if not axes:
        raise ValueError("grid needs at least one axis, e.g. grid(nu=..., B=...)")
    for name, v in axes.items():
        if np.asarray(v).size == 0:
            raise ValueError(f"grid axis {name!r} is empty")
    return Grid(axes)


@dataclasses.dataclass
class SweepResult:
    """Result of `sweep`: host (numpy) arrays, one row per member.

    - `params`: dict name -> `(batch,)` swept values (`(batch, *shape)` for a non-scalar
      field).
    - `ts`: `(batch, n_record)` section times; `ys`: `(batch, n_record, n_state)` Poincaré points
      (NaN for failed members).
    - `status`: `(batch,)` `gearjax.Status` codes; `ok` is `status == 0`.
    - `num_steps`: `(batch,)` accepted + rejected solver steps; `num_events`: contact switches.
    - `info`: the sweep's settings.
    - `exponents`, `spread`: `(batch, n_state)` Lyapunov spectrum per unit time (descending) and its
      block standard error, with `lyapunov=True` (else None); NaN for failed members.
    - `regime`, `period`: `(batch,)` `gearjax.Regime` codes and periods (0 unless periodic),
      with `classify=True` (else None).
    - `axes`: for a sweep over a `gearjax.grid`, dict name -> the 1-D axis values (the members
      are the grid's points in C order, first axis slowest); None for a list sweep.
    - `provenance`: what made the result (the base model's fields, the integration options,
      the sweep's settings, package versions, backend, date; `gearjax._provenance`), a
      JSON-serialisable dict.

    `to_xarray()` labels the arrays (the grid's axes as dimensions), `save(path)` writes them
    to netCDF and `gearjax.load_sweep(path)` reads them back.
    """

    params: dict
    ts: np.ndarray
    ys: np.ndarray
    status: np.ndarray
    num_steps: np.ndarray
    num_events: np.ndarray
    info: dict
    exponents: np.ndarray | None = None
    spread: np.ndarray | None = None
    regime: np.ndarray | None = None
    period: np.ndarray | None = None
    axes: dict | None = None
    provenance: dict | None = None

    _OPTIONAL = ("exponents", "spread", "regime", "period")

    def __post_init__(self):
        if self.axes is None and isinstance(self.params, Grid):
            self.axes = self.params.axes

    @property
    def ok(self) -> np.ndarray:
        """`(batch,)` booleans: the member's integration succeeded (`status == 0`)."""
        return self.status == Status.SUCCESS

    @property
    def n_failed(self) -> int:
        """The number of failed members (nonzero `status`)."""
        return int(np.sum(~self.ok))

    def __len__(self):
        return self.status.shape[0]

    def to_xarray(self):
        r"""The result as a labelled `xarray.Dataset`.

        **Dimensions:** for a `grid` sweep the swept parameters themselves (shape kept, their
        axis values as coordinates); for a list sweep `member` (coordinate 0..batch-1), with
        each swept parameter a coordinate along it (a non-scalar field such as
        `pitch_errors`, `(batch, z)`, adds a dimension `pitch_errors_dim0`); then `record`
        (the recorded sections), `state` (coordinate `["x", "v"]`; for a model of another
        `n_state` the indices `0..n_state-1`) and, with exponents, `exponent` (coordinate
        `[1, ..., n_state]`: $\lambda_1$, $\lambda_2$, ...).

        **Data variables:** `points` (the Poincaré points, `ys`), `ts`, `status`,
        `num_steps`, `num_events`, and `exponents`, `spread`, `regime`, `period` where
        computed.

        **Attributes** (JSON text, as netCDF stores them): `provenance`, `settings` (`info`),
        `params` (the swept names in order), `grid` (the grid's axis names, or `null`).

        **Returns:** an `xarray.Dataset`.
        """
        import xarray as xr

        n = len(self)
        if self.axes is not None:
            dims = tuple(self.axes)
            shape = tuple(np.size(a) for a in self.axes.values())
            coords = {k: (k, np.asarray(v)) for k, v in self.axes.items()}
        else:
            dims, shape = ("member",), (n,)
            coords = {"member": np.arange(n)}
            for k, v in self.params.items():
                v = np.asarray(v)
                coords[k] = (dims + tuple(f"{k}_dim{i}" for i in range(v.ndim - 1)), v)

        def var(a, *extra):
            a = np.asarray(a)
            return dims + extra, a.reshape(shape + a.shape[1:])

        data = dict(points=var(self.ys, "record", "state"), ts=var(self.ts, "record"),
                    status=var(self.status), num_steps=var(self.num_steps),
                    num_events=var(self.num_events))
        # (x, v) for the one-mesh models; the state's index for other state dimensions (the
        # result does not hold the model, whose docstring names its states).
        n_state = np.shape(self.ys)[-1]
        coords["state"] = ["x", "v"] if n_state == 2 else np.arange(n_state)
        for k in self._OPTIONAL:
            value = getattr(self, k)
            if value is not None:
                data[k] = var(value, "exponent") if k in ("exponents", "spread") else var(value)
        if self.exponents is not None:
            coords["exponent"] = np.arange(1, np.shape(self.exponents)[1] + 1)
        attrs = dict(title="gearjax sweep", provenance=json.dumps(self.provenance),
                     settings=json.dumps(self.info), params=json.dumps(list(self.params)),
                     grid=json.dumps(None if self.axes is None else list(self.axes)))
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def save(self, path):
        """Write the result to `path` atomically, with the permissions the umask gives.

        A netCDF-4 file (`to_xarray()`, written with h5netcdf; use a `.nc` name), read back
        equal, field for field, by `gearjax.load_sweep`. A path ending in `.npz` instead
        gets a flat numpy archive of the same arrays (`param_<name>`, `ts`, `ys`, ...,
        `info` and `provenance` as JSON text) for readers without xarray; `load_sweep` reads
        it too.
        """
        path = os.fspath(path)
        if path.endswith(".npz"):
            arrays = {f"param_{k}": np.asarray(v) for k, v in self.params.items()}
            arrays.update(ts=self.ts, ys=self.ys, status=self.status, num_steps=self.num_steps,
                          num_events=self.num_events, info=np.asarray(json.dumps(self.info)),
                          provenance=np.asarray(json.dumps(self.provenance)),
                          names=np.asarray(json.dumps(list(self.params))),
                          grid=np.asarray(json.dumps(None if self.axes is None
                                                     else list(self.axes))))
            arrays.update({f"axis_{k}": np.asarray(v) for k, v in (self.axes or {}).items()})
            arrays.update({k: getattr(self, k) for k in self._OPTIONAL
                           if getattr(self, k) is not None})
            _atomic_savez(path, **arrays)
            return
        ds = self.to_xarray()
        # No fill values: every value (NaN of failed members included) is stored as it is.
        encoding = {k: {"_FillValue": None} for k in ds.variables
                    if ds[k].dtype.kind in "fiu"}
        _atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="h5netcdf",
                                                     encoding=encoding))


def load_sweep(path) -> SweepResult:
    """Read a `SweepResult` written by `SweepResult.save` (netCDF, or the `.npz` archive).

    **Arguments:**

    - `path`: the file.

    **Returns:** the `SweepResult`, equal field for field to the one saved (arrays bit-equal,
    `params`, `axes`, `info`, `provenance`).
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        magic = f.read(8)
    if magic.startswith(b"PK"):  # a zip archive: the .npz of `save`
        with np.load(path) as z:
            names = json.loads(str(z["names"]))
            grid_names = json.loads(str(z["grid"]))
            return SweepResult(
                {k: z[f"param_{k}"] for k in names}, z["ts"], z["ys"], z["status"],
                z["num_steps"], z["num_events"], json.loads(str(z["info"])),
                **{k: z[k] for k in SweepResult._OPTIONAL if k in z.files},
                axes=None if grid_names is None else {k: z[f"axis_{k}"] for k in grid_names},
                provenance=json.loads(str(z["provenance"])))
    if not magic.startswith(b"\x89HDF"):
        raise ValueError(f"{path!r} is neither a netCDF-4 nor an .npz file written by "
                         "SweepResult.save")
    import xarray as xr

    with xr.open_dataset(path, engine="h5netcdf", mask_and_scale=False,
                         decode_times=False) as ds:
        ds = ds.load()
    names = json.loads(ds.attrs["params"])
    grid_names = json.loads(ds.attrs["grid"])
    if grid_names is None:
        axes = None
        params = {k: ds[k].values for k in names}
        n = ds.sizes["member"]
    else:
        axes = {k: ds[k].values for k in grid_names}
        mesh = np.meshgrid(*axes.values(), indexing="ij")
        params = {k: m.reshape(-1) for k, m in zip(grid_names, mesh)}
        n = int(np.prod([a.size for a in axes.values()]))

    m = 1 if grid_names is None else len(grid_names)  # the member dimensions

    def flat(k):
        a = ds[k].values
        return a.reshape((n,) + a.shape[m:])

    return SweepResult(
        params, flat("ts"), flat("points"), flat("status"), flat("num_steps"),
        flat("num_events"), json.loads(ds.attrs["settings"]),
        **{k: flat(k) for k in SweepResult._OPTIONAL if k in ds.data_vars},
        axes=axes, provenance=json.loads(ds.attrs["provenance"]))


def _atomic_write(path, write):
    """Write `path` atomically: `write(tmp)` creates a temporary file beside it (named so
    that the permissions follow the umask, as `open` gives them), which is flushed to disk and
    renamed onto `path`."""
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    tmp = os.path.join(directory, f".{os.path.basename(path)}.{uuid.uuid4().hex}.tmp")
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def _write_bytes(path, data):
    with open(path, "xb") as f:  # mode 0o666 & ~umask
        f.write(data)


def _atomic_savez(path, **arrays) -> str:
    """`np.savez` to `path` atomically (`_atomic_write`); returns the sha256 of the file."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    data = buf.getvalue()
    _atomic_write(path, lambda tmp: _write_bytes(tmp, data))
    return hashlib.sha256(data).hexdigest()


def _swept_model(model, names, values):
    return eqx.tree_at(lambda m: tuple(getattr(m, n) for n in names), model, tuple(values))


def _check_params(model, params):
    allowed = "allowed: a non-empty dict of name -> array, e.g. {'nu': nus}"
    if not isinstance(params, dict):
        raise ValueError(f"params = {params!r} is not a dict; {allowed}")
    if not params:
        raise ValueError(f"params = {{}} is empty; {allowed}")
    names = tuple(params)
    fields = {f.name for f in dataclasses.fields(model)}
    values, n = [], None
    for name in names:
        current = getattr(model, name, None) if name in fields else None
        if not isinstance(current, jax.Array):
            numeric = sorted(f for f in fields if isinstance(getattr(model, f), jax.Array))
            raise ValueError(
                f"params has {name!r}, which is not a numeric field of {type(model).__name__}; "
                f"allowed: {', '.join(numeric)}"
            )
        arr = np.asarray(params[name], dtype=np.result_type(current.dtype, np.float64)
                         if jnp.issubdtype(current.dtype, jnp.floating) else float)
        arr = arr.astype(current.dtype)
        if current.ndim == 0:
            if arr.ndim > 1:
                raise ValueError(
                    f"params[{name!r}] has shape {arr.shape}; allowed: a 1-D array (one value "
                    f"per member) for the scalar field {name!r}, which is never flattened "
                    "silently: for a map over several parameters use gearjax.grid(nu=..., "
                    "B=...) (the result keeps the grid's shape), for a flat list of members "
                    "pass the values .reshape(-1)")
            arr = arr.reshape(-1)
        elif arr.shape[1:] != current.shape:
            # A non-scalar field (e.g. a Müller model's pitch_errors, shape (z,)): one value of
            # the field's shape per member.
            raise ValueError(
                f"params[{name!r}] has shape {arr.shape}; allowed: (batch, "
                f"{', '.join(map(str, current.shape))}), one value of the field's shape "
                f"{current.shape} per member"
            )
        if n is None:
            n = arr.shape[0]
        elif arr.shape[0] != n:
            raise ValueError(
                f"params arrays must have equal lengths; {names[0]!r} has {n}, {name!r} has "
                f"{arr.shape[0]}"
            )
        values.append(arr)
    if n == 0:
        raise ValueError(f"params[{names[0]!r}] has no values; allowed: at least one value per "
                         "member")
    # The model's range checks (`model.check()`, the constructor's), on the whole batch at once.
    checked_model(_swept_model(model, names, [jnp.asarray(v) for v in values]))
    return names, values, n


# ---------------------------------------------------------------------------------------------
# Checkpoints
#
# `<checkpoint>/manifest.json` holds the sweep's key (everything that changes its results, in a
# comparable JSON form: `_checkpoint_key`) and the sha256 of every finished chunk file. A chunk
# file is read only if the manifest lists it with the hash of its bytes; the manifest is
# updated after each chunk file is in place, so an interruption between the two recomputes
# that chunk.

_MANIFEST_FORMAT = "gearjax-sweep-checkpoint/2"


def _digest(a) -> dict:
    """A comparable summary of an array: shape, dtype, sha256 of the bytes, and its range (for
    the messages)."""
    a = np.ascontiguousarray(a)
    return dict(shape=list(a.shape), dtype=str(a.dtype),
                sha256=hashlib.sha256(a.tobytes()).hexdigest(),
                min=float(np.min(a)), max=float(np.max(a)))


def _checkpoint_key(model, names, values, y0, dtype, settings) -> dict:
    """What fixes a sweep's results, by section: the model's fields (the swept ones are
    replaced by the swept values, so their base values do not count), the swept values and
    the initial states (digests), the settings, and the environment (float type, backend
    platform, package versions). JSON values, compared after a JSON round trip."""
    fields = model_fields(model)
    env = {"dtype": str(jnp.dtype(dtype)), "platform": jax.default_backend()}
    env.update({f"{k} version": v for k, v in versions().items()
                if k in ("gearjax", "jax", "jaxlib", "diffrax", "equinox")})
    key = {
        "model": {k: v for k, v in fields.items() if k not in names},
        "params": {name: _digest(v) for name, v in zip(names, values)},
        "y0": {"y0": _digest(y0)},
        "settings": settings,
        "environment": env,
    }
    return json.loads(json.dumps(key))


def _describe(value) -> str:
    if isinstance(value, dict) and "sha256" in value:
        shape = "x".join(map(str, value["shape"])) or "scalar"
        return f"{shape} {value['dtype']} values in [{value['min']:.6g}, {value['max']:.6g}]"
    return json.dumps(value)


def _key_differences(old: dict, new: dict) -> list[str]:
    """The settings that differ between two checkpoint keys, each with both values."""
    labels = dict(model="model field", params="swept values of", y0="initial state",
                  settings="setting", environment="")
    out = []
    for section in labels:
        a, b = old.get(section, {}), new.get(section, {})
        for k in sorted(set(a) | set(b), key=lambda k: (k not in b, k)):
            if a.get(k, "<absent>") != b.get(k, "<absent>"):
                va, vb = (_describe(x.get(k, "<absent>")) for x in (a, b))
                if va == vb:  # same shape and range, other values
                    va, vb = va + " (other values)", vb
                out.append(f"{(labels[section] + ' ' + k).strip()}: {va} in the checkpoint, "
                           f"{vb} in this call")
    return out


def _read_manifest(checkpoint):
    """The manifest of a checkpoint directory, or None if it has none."""
    path = os.path.join(checkpoint, "manifest.json")
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            manifest = json.load(f)
    except (OSError, ValueError) as e:
        raise ValueError(f"checkpoint = {os.fspath(checkpoint)!r}: its manifest.json cannot be "
                         f"read ({e}); use a new directory, or delete this one") from e
    if not isinstance(manifest, dict) or manifest.get("format") != _MANIFEST_FORMAT:
        raise ValueError(
            f"checkpoint = {os.fspath(checkpoint)!r} was written by an older gearjax (no chunk "
            "hashes; its chunks cannot be checked); use a new directory, or delete this one")
    return manifest


def _open_checkpoint(checkpoint, key, prov):
    """Check (or start) the manifest of `checkpoint` for the sweep `key`; returns it. Refuses,
    naming each setting that differs, a directory holding another sweep."""
    manifest = _read_manifest(checkpoint)
    if manifest is not None:
        diffs = _key_differences(manifest["key"], key)
        if diffs:
            raise ValueError(
                f"checkpoint = {os.fspath(checkpoint)!r} holds a different sweep: "
                + "; ".join(diffs) + ". Use a new directory, or delete this one to recompute")
        return manifest
    manifest = dict(format=_MANIFEST_FORMAT, key=key, chunks={}, provenance=prov)
    if jax.process_index() == 0:
        _write_manifest(checkpoint, manifest)
    return manifest


def _write_manifest(checkpoint, manifest):
    data = json.dumps(manifest, indent=1).encode()
    _atomic_write(os.path.join(checkpoint, "manifest.json"), lambda tmp: _write_bytes(tmp, data))


def _record_chunk(checkpoint, manifest, name, digest):
    """Add a finished chunk file (already in place) with its sha256 to the manifest."""
    manifest["chunks"][name] = digest
    _write_manifest(checkpoint, manifest)


def _read_chunk(checkpoint, manifest, name):
    """The arrays of a chunk file if the manifest lists it with the hash of its bytes, else
    None (no file, no entry: not finished; a hash that differs: warned, recomputed)."""
    path = os.path.join(checkpoint, name)
    expected = manifest["chunks"].get(name)
    if expected is None or not os.path.exists(path):
        return None
    with open(path, "rb") as f:
        data = f.read()
    if hashlib.sha256(data).hexdigest() != expected:
        warnings.warn(f"sweep: checkpoint file {path} does not match the hash in its manifest "
                      "(changed or damaged); recomputing that chunk", stacklevel=3)
        return None
    with np.load(io.BytesIO(data)) as z:
        return {k: z[k] for k in z.files}


def _global_array(host, sharding):
    """A batch array laid out over the (possibly multi-process) mesh from identical host data."""
    return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])


def _to_host(x):
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return np.asarray(x)


def _lyapunov_section(model, cfg, y0, n_transient, n_record, every, t0, n_blocks):
    """Poincaré points as `poincare_points` and, over the recorded window of
    `n_record * every` mesh periods, the Lyapunov spectrum (the tangent stage of
    `lyapunov_spectrum`: `jax.jacfwd` of the event-located flow, QR every period). Returns
    `((ts, ys, status, stats), exponents, spread)`."""
    dtype = y0.dtype
    period = model.period
    t0 = jnp.asarray(t0, dtype)
    mode0 = model.initial_mode(t0, y0)
    y, mode, status, stats = _gear_transient(model, cfg, y0, mode0, n_transient * every, t0)
    logs, ys, (_, _, _, status, stats) = _gear_tangent_stage(
        model, cfg, y, mode, status, stats, n_transient * every, n_record * every, t0)
    lyap = _finish(logs, status, period, n_blocks)
    ts = t0 + (n_transient + jnp.arange(n_record)).astype(dtype) * (period * every)
    return (ts, ys[::every], status, stats), lyap.exponents, lyap.spread


@functools.lru_cache(maxsize=32)
def _make_runner(devices, cfg, n_record, every, vmap_size, n_blocks=None):
    """The compiled sharded runner for one configuration; cached, so that repeated sweeps
    (notebooks, chunks of a resumed sweep, parameter studies) compile once per shape.

    `devices` is a tuple; `cfg` (an equinox module of static settings) is hashable.
    """
    mesh = jax.make_mesh((len(devices),), ("b",), axis_types=(jax.sharding.AxisType.Auto,),
                         devices=devices)

    @eqx.filter_jit
    def run(model_arrays, model_static, names, values, y0, n_transient, t0):
        def member(vals, y):
            model = _swept_model(eqx.combine(model_arrays, model_static), names, vals)
            if n_blocks is None:
                sec = poincare_points(model, cfg, y, n_transient, n_record, every, t0)
                ts, ys, status, stats = sec.ts, sec.ys, sec.status, sec.stats
                nan = jnp.full((model.n_state,), jnp.nan, ys.dtype)
                exps = spread = nan
            else:
                (ts, ys, status, stats), exps, spread = _lyapunov_section(
                    model, cfg, y, n_transient, n_record, every, t0, n_blocks)
            steps = stats.num_accepted_steps + stats.num_rejected_steps
            return ts, ys, status, steps, stats.num_events, exps, spread

        if vmap_size is None:
            local = jax.vmap(member)
        else:
            def local(vals, y):
                return jax.lax.map(lambda a: member(*a), (vals, y), batch_size=vmap_size)

        sharded = jax.shard_map(
            local, mesh=mesh, in_specs=(P("b"), P("b")), out_specs=P("b"), check_vma=False,
        )
        return sharded(values, y0)

    return run, NamedSharding(mesh, P("b"))


def sweep(model: AbstractPiecewiseModel, params: dict, y0, n_transient: int, n_record: int, *,
          options=None, rtol=None, atol=None, solver=None, every: int = 1, t0: float = 0.0,
          engine: str = "lanes", lanes: int = 128, chunk_size: int | None = None,
          devices=None, checkpoint=None, progress: bool = True, max_steps: int | None = None,
          max_segments=None, refine_events=None, vmap_size: int | None = None,
          warn_failed: bool = True, lyapunov: bool = False, n_blocks: int = 10,
          lyapunov_periods: int | None = None, classify: bool = False, max_period: int = 16,
          period_tol: float = 1e-6) -> SweepResult:
    r"""Poincaré sections of a model for a batch of parameter values (bifurcation diagrams, maps).

    **Arguments:**

    - `model`: the base model (any gearjax model, exact or smoothed); every field not in
      `params` keeps its value.
    - `params`: dict of equal-length 1-D arrays naming numeric fields, e.g. `{"nu": nus}` (a
      list sweep), or `gearjax.grid(nu=..., B=...)` (a grid sweep: the result keeps the grid's
      axes, `SweepResult.axes`). A non-scalar field takes one value of its shape per
      member: `{"pitch_errors": errors}` with `errors` of shape `(batch, z)`. A 2-D array for
      a scalar field is refused (never flattened).
    - `y0`: initial state, `(n_state,)` for all members or `(batch, n_state)`.
    - `n_transient`, `n_record`: section periods discarded, then recorded.
    - `options`: a `gearjax.IntegrationOptions` (default `IntegrationOptions()`: Tsit5 at
      rtol = atol = 1e-9); `solver`, `rtol`, `atol`, `max_steps`, `max_segments`,
      `refine_events` override its fields. The lane engine takes any diffrax Runge-Kutta
      solver with a Butcher tableau (explicit, or ESDIRK such as Kvaerno5).
    - `engine`: `"lanes"` (default), the batched lane engine (`docs/engine.md`): the
      solver's own tableau fused by hand, contact switches located on the dense output
      (grazing contacts inside a step included), steps clipped onto every stiffness
      breakpoint; or `"diffrax"`, the reference engine (`diffeqsolve` per segment with
      `diffrax.Event`, vmapped and sharded), against which the lane engine is tested.
    - `every`: mesh periods per section period.
    - `lanes`: (lane engine) members integrated at once per device (128 measured best on a
      2-core CPU; fewer are used for small batches).
    - `chunk_size`: members per call, the unit of progress and of checkpoints; default
      16 lanes' worth per device for the lane engine (results do not depend on it), 64 per
      device for the diffrax engine (smaller chunks waste fewer masked steps of the slowest
      member there).
    - `devices`: devices to run on (default: all of `jax.devices()`, see "All cores" in the
      README). The lane engine runs one engine per device with the members interleaved; the
      diffrax engine shards each chunk with `jax.shard_map`. After
      `jax.distributed.initialize` each process runs its share of every chunk on its local
      devices and the results are gathered on every process.
    - `max_steps`: the step budget: per member in total for the lane engine (default
      `4096 * every * (n_transient + n_record) + 4096`), per segment for the diffrax engine
      (default 100 000).
    - `max_segments`, `refine_events`, `vmap_size`: diffrax engine only, as in `simulate`;
      `vmap_size = k` runs `jax.lax.map(..., batch_size=k)` over each shard.
    - `checkpoint`: a directory; each finished chunk is written there atomically and its
      sha256 recorded in `manifest.json` with the sweep's key (the model's fields, digests of
      the swept values and initial states, the settings that change results, float type,
      backend platform and package versions); a rerun with the same arguments resumes from
      it (bit-identical results). A chunk file is read only if the manifest lists it with
      the hash of its bytes: without a manifest everything is recomputed (and overwritten), a
      file whose hash differs is recomputed with a warning. A directory holding a different
      sweep raises, naming each setting that differs with both values. On the lane engine
      the device count does not count (a checkpoint written on two devices resumes on one)
      and, with `chunk_size=None`, the checkpoint's own chunk size is reused. Files follow
      the umask.
    - `progress`: show a tqdm progress bar.
    - `warn_failed`: warn, naming their count and parameter values, if members failed.
    - `lyapunov`: also compute each member's Lyapunov spectrum over the recorded window
      (`n_record * every` mesh periods, QR re-orthonormalisation every mesh period, on the same
      trajectory as the points; see `lyapunov_spectrum`) with its block spread over `n_blocks`
      blocks. On the lane engine the tangents ride in the lanes after the transient (a step
      of the window costs ~1.9x a plain one: measured ~240 against ~127 ns wall per
      member-step on 2 devices) and the points are the plain sweep's to rounding (XLA fuses
      the tangent program differently: a step can differ in its last bit, which a chaotic
      member amplifies; 1e-12 on damped members, tested). On the diffrax engine it costs about
      2-3x the plain sweep; with `every = 1` the points are those of the plain sweep, with
      `every > 1` the flow restarts at every mesh period instead of every section, which
      moves the points by rounding only (tested to 1e-12 on a damped set).
    - `lyapunov_periods`: (lane engine) the Lyapunov window in mesh periods, from the first
      point, instead of `n_record * every` (it may end before or after the last point).
    - `classify`: add `regime` and `period` from `gearjax.classify` (the points, and the
      exponents when `lyapunov=True`); `max_period` (capped at `n_record // 2`) and
      `period_tol` are its `max_period` and `tol`.

    **Returns:** a `SweepResult`.

    Needs float64 for the default tolerances.
    """
    names, values, n = _check_params(model, params)
    axes = None
    if isinstance(params, Grid):  # keep the grid's shape; its axes in the model's dtype
        shape = params.shape
        axes = {name: v.reshape(shape)[tuple(slice(None) if j == k else 0
                                             for j in range(len(shape)))].copy()
                for k, (name, v) in enumerate(zip(names, values))}
    for name, val, lo in (("n_transient", n_transient, 0), ("n_record", n_record, 1),
                          ("every", every, 1)):
        check_count(name, val, lo)
    if engine not in ("lanes", "diffrax"):
        raise ValueError(f"engine = {engine!r} is not an engine; allowed: 'lanes' (the batched "
                         "lane engine, default) or 'diffrax' (the reference engine)")
    y0 = np.asarray(y0, dtype=float)
    n_state = model.n_state
    _check_state(y0, n=n_state)
    if y0.ndim == 1:
        y0 = np.broadcast_to(y0, (n, n_state))
    elif y0.shape != (n, n_state):
        raise ValueError(f"y0 must have shape ({n_state},) or (batch, {n_state}) = ({n}, "
                         f"{n_state}); got {y0.shape}")
    if not (isinstance(t0, (int, float, np.floating, np.integer)) and not isinstance(t0, bool)
            and np.isfinite(t0)):
        raise ValueError(f"t0 = {t0!r} is out of range; allowed: a finite number")
    devices = list(jax.devices() if devices is None else devices)
    n_dev = len(devices)
    if n_dev == 0:
        raise ValueError("devices = [] is empty; allowed: a non-empty list of jax devices "
                         "(default None: all of jax.devices())")
    if vmap_size is not None and (isinstance(vmap_size, bool) or not (
            isinstance(vmap_size, (int, np.integer)) and vmap_size >= 1)):
        raise ValueError(f"vmap_size = {vmap_size!r} is out of range; allowed: None or an "
                         "integer >= 1")
    check_count("n_blocks", n_blocks)
    check_count("lanes", lanes)
    if lyapunov_periods is not None:
        check_count("lyapunov_periods", lyapunov_periods)
        if engine != "lanes":
            raise ValueError(f"lyapunov_periods = {lyapunov_periods!r} applies to "
                             "engine='lanes' only (the diffrax engine's window is n_record * "
                             "every)")
    if classify and n_record < 2:
        raise ValueError(f"n_record = {n_record!r} is out of range for classify=True; allowed: "
                         "integer >= 2")
    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol, max_steps=max_steps,
                         max_segments=max_segments, refine_events=refine_events)
    solver, rtol, atol, max_steps = opts.solver, opts.rtol, opts.atol, opts.max_steps
    max_segments, refine_events = opts.max_segments, opts.refine_events
    dtype = jnp.result_type(model.nu)
    common = dict(names=list(names), n=n, n_transient=int(n_transient),
                  n_record=int(n_record), every=int(every), t0=float(t0), rtol=rtol,
                  atol=atol, model=type(model).__name__, lyapunov=bool(lyapunov),
                  n_blocks=int(n_blocks) if lyapunov else None, engine=engine,
                  lyapunov_periods=None if lyapunov_periods is None else int(lyapunov_periods))
    if engine == "lanes":
        max_steps = _lane_budget(opts, n_transient, n_record, every, vmap_size=vmap_size)
        # The lane engine's results depend on neither the chunk size nor the device count:
        # a checkpoint written with one resumes with another; the chunk size fixes the files'
        # layout only, and by default a checkpoint's own is reused.
        old = None if checkpoint is None else _read_manifest(checkpoint)
        if chunk_size is None and old is not None:
            chunk_size = old["key"]["settings"].get("chunk_size")
        if chunk_size is None:
            chunk_size = 16 * lanes * n_dev
        check_count("chunk_size", chunk_size)
        chunk_size = min(int(chunk_size), n)
        settings = dict(common, solver=repr(solver), chunk_size=chunk_size,
                        max_steps=max_steps)
        local_devices = [d for d in devices if d.process_index == jax.process_index()]

        def run_chunk(idx):
            return _lanes_chunk(model, names, [v[idx] for v in values], y0[idx], t0, dtype,
                                n_transient, n_record, every, solver, rtol, atol,
                                max_steps, lanes, local_devices, lyapunov, n_blocks,
                                lyapunov_periods)
    else:
        if chunk_size is None:
            chunk_size = 64 * n_dev
        check_count("chunk_size", chunk_size)
        chunk_size = min(int(chunk_size), -(-n // n_dev) * n_dev)
        chunk_size = -(-chunk_size // n_dev) * n_dev
        cfg = opts.config(span_periods=every)
        settings = dict(common, solver=repr(cfg.solver), chunk_size=chunk_size,
                        n_devices=n_dev, max_steps=cfg.max_steps,
                        max_segments=cfg.max_segments, refine_events=cfg.refine_events,
                        vmap_size=vmap_size)
        arrays, static = eqx.partition(model, eqx.is_array)
        run, sharding = _make_runner(tuple(devices), cfg, int(n_record), int(every), vmap_size,
                                     int(n_blocks) if lyapunov else None)

        def run_chunk(idx):
            # Pad to the chunk size with the last member (one compiled shape).
            size = idx.size
            idx = np.concatenate([idx, np.full(chunk_size - size, idx[-1])])
            vals = tuple(_global_array(np.asarray(v[idx], dtype), sharding) for v in values)
            ys0 = _global_array(np.asarray(y0[idx], dtype), sharding)
            with shard_map_compatible():
                out = run(arrays, static, names, vals, ys0, jnp.asarray(n_transient),
                          jnp.asarray(t0, dtype))
            ts, ys, status, steps, events, exps, spread = (_to_host(o)[:size] for o in out)
            piece = dict(ts=ts, ys=ys, status=status, num_steps=steps, num_events=events)
            if lyapunov:
                piece.update(exponents=exps, spread=spread)
            return piece

    n_chunks = -(-n // chunk_size)
    names_of = [f"chunk_{i:06d}.npz" for i in range(n_chunks)]
    prov = provenance(model, opts, entry="sweep", settings=settings,
                      grid=None if axes is None else list(axes),
                      y0=y0[0] if np.all(y0 == y0[0]) else _digest(y0), classify=bool(classify),
                      max_period=int(max_period), period_tol=float(period_tol))
    done = {}
    if checkpoint is not None:
        os.makedirs(checkpoint, exist_ok=True)
        manifest = _open_checkpoint(
            checkpoint, _checkpoint_key(model, names, values, y0, dtype, settings), prov)
        for i, name in enumerate(names_of):
            piece = _read_chunk(checkpoint, manifest, name)
            if piece is not None:
                done[i] = piece

    from ._progress import progress_bar as tqdm

    bar = tqdm(total=n, desc="sweep", unit="member", disable=not progress)
    bar.update(sum(min(chunk_size, n - i * chunk_size) for i in done))
    pieces = []
    for i in range(n_chunks):
        lo, hi = i * chunk_size, min((i + 1) * chunk_size, n)
        if i in done:
            pieces.append(done[i])
            continue
        piece = run_chunk(np.arange(lo, hi))
        if checkpoint is not None and jax.process_index() == 0:
            digest = _atomic_savez(os.path.join(checkpoint, names_of[i]), **piece)
            _record_chunk(checkpoint, manifest, names_of[i], digest)
        pieces.append(piece)
        bar.update(hi - lo)
    bar.close()

    cat = {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
    result = SweepResult(
        params={name: v for name, v in zip(names, values)},
        ts=cat["ts"], ys=cat["ys"], status=cat["status"].astype(np.int32),
        num_steps=cat["num_steps"], num_events=cat["num_events"], info=settings,
        exponents=cat.get("exponents"), spread=cat.get("spread"), axes=axes, provenance=prov,
    )
    if classify:
        from ._classify import classify as classify_fn

        cls = classify_fn(result.ys, result.exponents, result.spread, status=result.status,
                          max_period=int(min(max_period, n_record // 2)), tol=period_tol)
        result.regime = np.asarray(cls.code)
        result.period = np.asarray(cls.period)
    if warn_failed and result.n_failed:
        bad = np.flatnonzero(~result.ok)
        shown = ", ".join(
            "(" + ", ".join(f"{k}={result.params[k][j]:.6g}" for k in names
                            if np.ndim(result.params[k][j]) == 0) + ")"
            for j in bad[:10]
        )
        codes = sorted({Status(int(c)).name for c in result.status[bad]})
        warnings.warn(
            f"sweep: {bad.size} of {n} members failed ({', '.join(codes)}); their points are "
            f"NaN and are not plotted. Failed parameter values: {shown}"
            + (" ..." if bad.size > 10 else ""),
            stacklevel=2,
        )
    return result


def _lane_budget(options, n_transient, n_record, every, **diffrax_only):
    """Checks of the lane engine's options before any work, and its step budget per member
    (`options.max_steps`, default `4096 * every * (n_transient + n_record) + 4096`): the
    diffrax engine's options (`max_segments`, `refine_events`, and any given in
    `diffrax_only`) must be None, and the solver must have a Butcher tableau."""
    diffrax_only = dict(max_segments=options.max_segments,
                        refine_events=options.refine_events, **diffrax_only)
    for name, val in diffrax_only.items():
        if val is not None:
            raise ValueError(f"{name} = {val!r} applies to engine='diffrax' only; the lane "
                             "engine has no segments, re-steps onto located switches where "
                             "the method needs it, and runs lanes, not vmapped groups (leave "
                             "it None)")
    max_steps = options.max_steps
    if max_steps is None:
        max_steps = _default_max_steps(n_transient, n_record, every)
    method_of(options.solver)  # a clear error for a solver without a tableau
    return check_count("max_steps", max_steps)


def _lanes_chunk(model, names, values, y0, t0, dtype, n_transient, n_record, every, solver,
                 rtol, atol, max_steps, lanes, devices, lyapunov, n_blocks, lyapunov_periods):
    """One chunk on the lane engine; after `jax.distributed.initialize`, member `j` of the
    chunk runs on process `j mod P` and the results are gathered on every process."""
    n_proc, rank = jax.process_count(), jax.process_index()
    size = y0.shape[0]
    mine = np.arange(rank, size, n_proc) if n_proc > 1 else np.arange(size)
    if mine.size == 0:  # more processes than members in this chunk: nothing to run here
        n_state = model.n_state
        empty = dict(ts=np.zeros((0, n_record), dtype),
                     ys=np.zeros((0, n_record, n_state), dtype),
                     status=np.zeros(0, np.int32), num_steps=np.zeros(0, np.int32),
                     num_events=np.zeros(0, np.int32))
        if lyapunov:
            empty.update(exponents=np.zeros((0, n_state), dtype),
                         spread=np.zeros((0, n_state), dtype))
        return _gather_strided(empty, size, n_proc)
    models = batch_models(model, dict(zip(names, [np.asarray(v[mine]) for v in values])),
                          mine.size)
    sec = run_sections(models, np.asarray(y0[mine], dtype), int(n_transient), int(n_record),
                       every=int(every), solver=solver, rtol=rtol, atol=atol,
                       max_steps=max_steps, lanes=lanes, devices=devices, t0=t0,
                       lyapunov=lyapunov, n_blocks=n_blocks, lyapunov_periods=lyapunov_periods)
    period = np.asarray(models.period, float).reshape(-1)
    ts = float(t0) + (n_transient + np.arange(n_record))[None, :] * (every * period[:, None])
    piece = dict(ts=ts.astype(dtype), ys=np.asarray(sec.ys), status=np.asarray(sec.status),
                 num_steps=np.asarray(sec.num_steps), num_events=np.asarray(sec.num_events))
    if lyapunov:
        piece.update(exponents=np.asarray(sec.exponents), spread=np.asarray(sec.spread))
    if n_proc > 1:
        piece = _gather_strided(piece, size, n_proc)
    return piece


def _gather_strided(piece, size, n_proc):
    """Every process's rows `rank::n_proc` of a chunk, gathered into the whole chunk on every
    process (rows padded to one length for the collective)."""
    from jax.experimental import multihost_utils

    per = -(-size // n_proc)
    out = {}
    for k, v in piece.items():
        pad = np.concatenate([v, np.zeros((per - v.shape[0],) + v.shape[1:], v.dtype)])
        allv = np.asarray(multihost_utils.process_allgather(pad))  # (n_proc, per, ...)
        whole = np.empty((size,) + v.shape[1:], v.dtype)
        for r in range(n_proc):
            rows = np.arange(r, size, n_proc)
            whole[rows] = allv[r, : rows.size]
        out[k] = whole
    return out


def batched_poincare(model, y0, n_transient, n_record, every, t0, options, engine):
    """`gearjax.poincare` for a batch of initial states `(batch, 2)` of one model: on the lane
    engine (one engine per device, every device by default), or on the diffrax path vmapped
    (`engine="diffrax"`). Returns a `PoincareSection` with a leading batch axis."""
    from ._integrate import FlowStats, PoincareSection, _poincare_jit

    y0 = np.asarray(y0, dtype=float)
    if y0.ndim != 2 or y0.shape[0] < 1 or y0.shape[1] != model.n_state:
        raise ValueError(f"y0 must have shape ({model.n_state},) or (batch, {model.n_state}); "
                         f"got shape {y0.shape}")
    n = y0.shape[0]
    dtype = jnp.result_type(model.nu)
    if engine == "diffrax":
        cfg = options.config(every)
        run = jax.vmap(lambda y: _poincare_jit(model, cfg, y, jnp.asarray(n_transient),
                                               n_record, every, jnp.asarray(t0, dtype)))
        return run(jnp.asarray(y0, dtype))
    max_steps = _lane_budget(options, n_transient, n_record, every)
    sec = run_sections(batch_models(model, {}, n), jnp.asarray(y0, dtype), n_transient,
                       n_record, every=every, solver=options.solver, rtol=options.rtol,
                       atol=options.atol, max_steps=max_steps, devices=jax.local_devices(),
                       t0=t0)
    period = float(np.asarray(model.period))
    ts = float(t0) + (n_transient + np.arange(n_record)) * (every * period)
    ts = np.broadcast_to(ts, (n, n_record)).astype(dtype)
    zeros = jnp.zeros_like(sec.num_events)
    return PoincareSection(jnp.asarray(ts), sec.ys, sec.status,
                           FlowStats(sec.num_accepted_steps, sec.num_rejected_steps, zeros,
                                     sec.num_events))
