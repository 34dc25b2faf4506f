"""Provenance: what made a result, attached to every result gearjax returns or writes.

`provenance(model, options, **extra)` gives a JSON-serialisable dict with

- `model`: the model's class and every field, numeric fields as numbers (or nested lists),
  the static ones (stiffness law, ...) as they are (`model_fields`);
- `options`: the integration options (solver by class name, tolerances, budgets);
- `versions`: gearjax, jax, jaxlib, diffrax, equinox, numpy, python;
- `backend`: JAX's default backend and device count; `x64`: whether float64 was on;
- `date`: the UTC time of the call (ISO 8601);
- any `extra` keyword (the entry point's own settings).

The dict round-trips through `json.dumps`/`json.loads` unchanged (results keep it as
`.provenance`; files store it as JSON text).
"""

import dataclasses
import datetime
import platform
from importlib import metadata

import jax
import numpy as np

__all__ = ["model_fields", "options_fields", "provenance", "versions"]


def _jsonable(value):
    """A JSON value for a model field or option: arrays become numbers or nested lists."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)):
        return value
    if isinstance(value, (np.integer, np.floating, np.bool_)):
        return value.item()
    if isinstance(value, (jax.Array, np.ndarray)):
        try:
            return np.asarray(value).tolist()
        except Exception:  # a tracer: only its shape and dtype are known
            return f"<traced {value.dtype}{list(value.shape)}>"
    if isinstance(value, (tuple, list)):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if dataclasses.is_dataclass(value):  # e.g. a diffrax solver or root finder
        return type(value).__name__
    return repr(value)


def model_fields(model) -> dict:
    """`{"type": class name, field: value, ...}` of a gearjax model (every dataclass field)."""
    out = {"type": type(model).__name__}
    for f in dataclasses.fields(model):
        out[f.name] = _jsonable(getattr(model, f.name))
    return out


def options_fields(options) -> dict:
    """The fields of an `IntegrationOptions` (solver by class name)."""
    out = {}
    for f in dataclasses.fields(options):
        value = getattr(options, f.name)
        out[f.name] = type(value).__name__ if f.name == "solver" else _jsonable(value)
    return out


def versions() -> dict:
    """The versions of the packages that fix a result (gearjax, jax, diffrax, ...)."""
    out = {}
    for name in ("gearjax", "jax", "jaxlib", "diffrax", "equinox", "optimistix", "lineax",
                 "numpy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["python"] = platform.python_version()
    return out


def provenance(model=None, options=None, **extra) -> dict:
    """The provenance dict of a result (see the module docstring).

    **Arguments:**

    - `model`: the gearjax model the result was computed with (the base model of a sweep), or
      None.
    - `options`: the `IntegrationOptions` used, or None.
    - `**extra`: further JSON-serialisable settings of the entry point (made JSON values).

    **Returns:** a dict with keys `model`, `options`, `versions`, `backend`, `x64`, `date` and
    those of `extra`.
    """
    out = {
        "model": None if model is None else model_fields(model),
        "options": None if options is None else options_fields(options),
        "versions": versions(),
        "backend": {"platform": jax.default_backend(), "devices": jax.device_count(),
                    "processes": jax.process_count()},
        "x64": bool(jax.config.jax_enable_x64),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    out.update({k: _jsonable(v) for k, v in extra.items()})
    return out
