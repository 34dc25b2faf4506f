r"""Dynamic factor curves: the peak dynamic mesh load over the static load, swept up and down in
speed with the state carried from one speed to the next.

For each speed the steady state is reached by integrating `n_transient` mesh periods, then the
dynamic load $P(t)$ (`gearjax.dynamic_load`: for the Sato model $k(t)\,g(x, \eta)$) is measured
over `n_record` periods by `gearjax.load_measures`:

$$K_v = \frac{\max_t P(t)}{P_{st}}, \qquad
  K_{rms} = \frac{\sqrt{\overline{P^2}}}{P_{st}}, \qquad
  K_{min} = \frac{\min_t P(t)}{P_{st}},$$

$P_{st} = B_0$ (the dimensionless static load; for a `SpurGearPair` $B_0 = 1$, the static load
$F_{bt}$). $K_{min} \le 0$ means tooth separation ($P = 0$ in the dead zone), $K_{min} < 0$
back-flank contact. This $K_v$ is the quantity ISO 6336-1 estimates ("the ratio of the maximum
tooth load to the static load"): the static part is included, so $K_v = 1$ without dynamics.

**Up and down.** The up sweep starts from `y0` at the lowest speed and each later speed starts
from the Poincaré state ($t \equiv 0 \bmod T$) the previous speed ended on; the down sweep does
the same from the highest speed down. Where two attractors coexist the two sweeps follow
different ones: the band where their responses differ is the hysteresis loop, and its edges
are where a sweep jumps. `refine_jumps=True` locates each edge by bisection in speed (see
`dynamic_factor`), which for a fold pair of the softening backlash nonlinearity gives the fold
parameters that `gearjax.continuation` locates (tested to 1e-4).

**Flags.** Each member's recorded Poincaré points are classified by `gearjax.classify`
(periodic with its period, quasi-periodic, chaotic, or non-stationary: `Regime.TRANSIENT`, a
response still settling at the end of `n_transient`); a failed integration is reported per
member (`status`) and its measures are NaN, never plotted as values.
"""

import dataclasses
import json
import math
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._classify import classify, regime_label
from ._integrate import FlowState, advance
from ._loads import load_measures
from ._models._base import AbstractPiecewiseModel, checked_model
from ._options import IntegrationOptions, check_count, merge_options
from ._provenance import provenance
from ._status import Status

__all__ = ["DynamicFactorCurve", "dynamic_factor"]

_UNITS_MODEL = ("nu",)
_UNITS_PAIR = ("rpm", "N", "nu")
_DIRECTIONS = ("up", "down")
_KINDS = ("sato", "muller", "bearing")


@dataclasses.dataclass
class DynamicFactorCurve:
    r"""The result of `dynamic_factor`: host (numpy) arrays, one column per speed.

    **Fields** (`(2, k)` arrays have the up sweep in row 0, the down sweep in row 1, both in
    increasing speed order):

    - `speeds`: `(k,)` the speeds in `unit`, increasing.
    - `unit`: `"nu"` (dimensionless mesh frequency), `"rpm"` (min⁻¹ of gear 1) or `"N"` (the
      resonance ratio $n_1/n_{E1}$ of ISO 6336-1).
    - `nu`: `(k,)` the dimensionless mesh frequency of each speed.
    - `rpm`, `N`: `(k,)` speed of gear 1 and resonance ratio, for a `SpurGearPair` (else None).
    - `peak`, `rms`, `minimum`: `(2, k)` $K_v$, $K_{rms}$, $K_{min}$ over the recorded window.
    - `te_rms`: `(2, k)` RMS transmission error about its mean (the first state, in the
      model's length unit; for a pair, multiply by `delta_ref` for metres).
    - `regime`, `period`: `(2, k)` `gearjax.Regime` codes and periods of the recorded
      Poincaré points.
    - `status`: `(2, k)` integration status (`gearjax.Status`); failed members have NaN
      measures.
    - `ys`: `(2, k, n_record, n_state)` the recorded Poincaré points.
    - `iso`: `(k,)` ISO 6336-1 method B $K_v$ of the pair at the same speeds (else None).
    - `jumps`: list of dicts, one per edge of a hysteresis band (speeds where the two sweeps
      part or meet): `direction` (the sweep that jumps there), `speed` and `nu` (refined when
      `refine_jumps`, else the midpoint of the bracketing grid speeds), `bracket` (the final
      interval in `unit`) and `refined`.
    - `provenance`: the settings, the base model's fields, versions (JSON-serialisable).
    """

    speeds: np.ndarray
    unit: str
    nu: np.ndarray
    peak: np.ndarray
    rms: np.ndarray
    minimum: np.ndarray
    te_rms: np.ndarray
    regime: np.ndarray
    period: np.ndarray
    status: np.ndarray
    ys: np.ndarray
    rpm: np.ndarray | None = None
    N: np.ndarray | None = None
    iso: np.ndarray | None = None
    jumps: list = dataclasses.field(default_factory=list)
    provenance: dict | None = None

    directions = _DIRECTIONS

    @property
    def ok(self) -> np.ndarray:
        """`(2, k)` booleans: the member's integration succeeded."""
        return self.status == Status.SUCCESS

    @property
    def hysteresis(self) -> np.ndarray:
        """`(k,)` booleans: the up and down sweeps settled on different responses (their
        $K_v$ differ by more than 1e-3 relative, or their periods differ)."""
        both = self.ok[0] & self.ok[1]
        differ = ~np.isclose(self.peak[0], self.peak[1], rtol=1e-3, atol=1e-6) | (
            self.period[0] != self.period[1])
        return both & differ

    def labels(self, direction: str = "up") -> list[str]:
        """The regime of each speed of one sweep as text (`"period 1"`, `"chaotic"`, ...)."""
        i = _direction_index(direction)
        return [regime_label(c, p) for c, p in zip(self.regime[i], self.period[i])]

    def to_xarray(self):
        """The curve as a labelled `xarray.Dataset`: dimensions `direction` (`"up"`,
        `"down"`) and `speed` (the speeds in `unit`, with `nu`, `rpm`, `N`, `iso` as
        coordinates along it), `record` and `state` for the Poincaré points; attributes
        `unit`, `jumps` and `provenance` (JSON text)."""
        import xarray as xr

        coords = {"direction": list(_DIRECTIONS), "speed": self.speeds, "nu": ("speed", self.nu)}
        for name in ("rpm", "N", "iso"):
            value = getattr(self, name)
            if value is not None:
                coords[name] = ("speed", value)
        n_state = self.ys.shape[-1]
        coords["state"] = ["x", "v"] if n_state == 2 else np.arange(n_state)
        dims = ("direction", "speed")
        data = {name: (dims, getattr(self, name)) for name in
                ("peak", "rms", "minimum", "te_rms", "regime", "period", "status")}
        data["points"] = (dims + ("record", "state"), self.ys)
        attrs = dict(title="gearjax dynamic factor", unit=self.unit,
                     jumps=json.dumps(self.jumps), provenance=json.dumps(self.provenance))
        return xr.Dataset(data, coords=coords, attrs=attrs)


def _direction_index(direction):
    if direction not in _DIRECTIONS:
        raise ValueError(f"direction = {direction!r} is not one of {_DIRECTIONS}")
    return _DIRECTIONS.index(direction)


# ---------------------------------------------------------------------------------------------
# The models along the speed axis


_BUILDERS = {"sato": "to_sato_model", "muller": "to_muller_model", "bearing": "to_bearing_model"}


def _pair_model(pair, n1, kind, model_options, quiet=True):
    """The pair's `kind` model at the speed `n1` [min⁻¹] (checked)."""
    with warnings.catch_warnings():
        if quiet:
            # The pair's own warnings (helical pair, shift range) are the same at every
            # speed: the first model keeps them.
            warnings.simplefilter("ignore")
        at_speed = pair if n1 is None else dataclasses.replace(pair, n1=float(n1))
        return checked_model(getattr(at_speed, _BUILDERS[kind])(**model_options))


def _speeds_array(speeds, unit):
    arr = np.asarray(speeds, dtype=float)
    if arr.ndim != 1 or arr.size < 2:
        raise ValueError(f"speeds must be a 1-D array of at least 2 values; got shape "
                         f"{arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        bad = arr[~(np.isfinite(arr) & (arr > 0))][0]
        raise ValueError(f"speeds contains {bad!r}; allowed: finite speeds > 0 (in {unit})")
    if np.any(np.diff(arr) <= 0):
        raise ValueError("speeds must be strictly increasing (the up sweep runs along them, "
                         "the down sweep back)")
    return arr


# ---------------------------------------------------------------------------------------------
# One sweep: a scan over the speeds, the state carried


@eqx.filter_jit
def _measure_speed(model, y, n_transient: int, n_record: int, samples: int, opts):
    """Settle at one speed from the section state `y`, then measure `n_record` periods.

    One compilation per (`n_transient`, `n_record`, `samples`, options, model structure): the
    speed and the model's values are arguments. The transient and the recorded periods are one
    scan (one copy of the flow in the compiled program); `load_measures` then integrates the
    recorded window again from its first state, sampling the load.
    """
    T = model.period
    state = FlowState.start(model, jnp.zeros((), y.dtype), y)

    def period(s, i):
        return advance(model, s, (i + 1) * T, opts), s

    end, states = jax.lax.scan(period, state,
                               jnp.arange(n_transient + n_record).astype(y.dtype))
    window = jax.tree_util.tree_map(lambda a: a[n_transient], states)
    ys = states.y[n_transient:]
    m, _ = load_measures(model, window, n_record, opts, samples=samples)
    meas = jnp.stack([m.peak, m.rms, m.minimum, m.te_rms])
    ok = end.status == Status.SUCCESS
    return jnp.where(ok, end.y, y), ys, jnp.where(ok, meas, jnp.nan), end.status


def _sweep_direction(models, y0, n_transient, n_record, samples, opts, reverse):
    """One sweep: the speeds in order (or reversed), each starting from the previous one's end
    state (a failed speed does not poison the next: it starts from the last good state)."""
    order = range(len(models) - 1, -1, -1) if reverse else range(len(models))
    out = [None] * len(models)
    y = y0
    for i in order:
        y, ys, meas, status = _measure_speed(models[i], y, n_transient, n_record, samples, opts)
        out[i] = (np.asarray(ys), np.asarray(meas), int(status))
    return (np.stack([o[0] for o in out]), np.stack([o[1] for o in out]),
            np.array([o[2] for o in out], dtype=np.int32))


@eqx.filter_jit
def _settle(model, y, n_periods, opts):
    T = model.period
    state = FlowState.start(model, jnp.zeros((), y.dtype), y)
    state = jax.lax.fori_loop(0, n_periods, lambda i, s: advance(model, s, (i + 1) * T, opts),
                              state)
    return state.y, state.status


# ---------------------------------------------------------------------------------------------
# The public entry point


def dynamic_factor(system, speeds, *, unit: str | None = None, kind: str = "sato",
                   model_options: dict | None = None, y0=None, n_transient: int = 200,
                   n_record: int = 32, samples: int = 32, options: IntegrationOptions | None = None,
                   rtol=None, atol=None, solver=None, max_period: int = 8,
                   period_tol: float = 1e-6, iso: bool = True, refine_jumps: bool = False,
                   jump_tol: float = 1e-5, settle: int = 2000) -> DynamicFactorCurve:
    r"""The dynamic factor $K_v$ (peak dynamic load over static load) across a speed range,
    swept up and down with the state carried from speed to speed.

    See the module documentation for the quantities and `docs/dynamic_factor.md` for their
    formulas and the comparison with ISO 6336-1.

    **Arguments:**

    - `system`: a gearjax model (any `AbstractPiecewiseModel` with `mesh_force` and `B0`: the
      speeds are then values of its `nu`, every other field kept) or a `gearjax.SpurGearPair`
      (each speed builds the pair's model at that speed, so the transmission-error excitation
      $B$, which grows with speed, follows it).
    - `speeds`: strictly increasing 1-D array of speeds in `unit`.
    - `unit`: for a model `"nu"` (the default and only choice); for a pair `"rpm"` (default;
      min⁻¹ of gear 1), `"N"` (the resonance ratio $N = n_1/n_{E1}$ of ISO 6336-1) or
      `"nu"`.
    - `kind`: for a pair, the model: `"sato"` (default, `to_sato_model`), `"muller"`
      (`to_muller_model`) or `"bearing"` (`to_bearing_model`); `model_options` are passed to
      that method (e.g. `{"stiffness": "rectangular"}` or `{"a": 0.2, "b": 0.0}`).
    - `y0`: the initial state of both sweeps (default: the static deflection $(B_0, 0)$ of a
      one-mesh model; zeros otherwise).
    - `n_transient`: mesh periods discarded at each speed (the state carried in from the
      previous speed is usually close, so this can be far below a cold start's transient).
    - `n_record`: mesh periods measured at each speed (also the Poincaré points classified).
    - `samples`: load samples per stiffness piece and period (`load_measures`).
    - `options`, `rtol`, `atol`, `solver`: the integration (default Tsit5 at 1e-9).
    - `max_period`, `period_tol`: the period detection of `gearjax.classify`.
    - `iso`: for a pair, compute ISO 6336-1 method B's $K_v$ at the same speeds
      (`SpurGearPair.iso_dynamic_factor`).
    - `refine_jumps`: locate each edge of a hysteresis band by bisection: at a trial speed
      between the last grid speed where the two sweeps differ and the next one where they
      agree, both sweeps' states are settled `settle` periods; if they end on the same
      response the band has ended below the trial speed, else above. It stops when the
      bracket is below `jump_tol` (in `unit`) and reports its midpoint. At a fold the surviving
      and the ghost response converge like $1/\sqrt{\delta}$ periods at a distance $\delta$,
      so `settle` bounds the accuracy: about $(\pi/\text{settle})^2/a$ for the fold's normal
      form coefficient $a$ (tested: the folds of `continuation` to 1e-4 with the defaults).
    - `jump_tol`, `settle`: as just said.

    **Returns:** a `DynamicFactorCurve`. Needs float64 (`jax_enable_x64`) for tolerances
    below ~1e-6.
    """
    from ._physical import SpurGearPair

    is_pair = isinstance(system, SpurGearPair)
    allowed = _UNITS_PAIR if is_pair else _UNITS_MODEL
    unit = (allowed[0] if unit is None else unit)
    if unit not in allowed:
        raise ValueError(f"unit = {unit!r} is not allowed for a "
                         f"{'SpurGearPair' if is_pair else 'model'}; allowed: {allowed}")
    if kind not in _KINDS:
        raise ValueError(f"kind = {kind!r} is not one of {_KINDS}")
    if model_options is not None and not is_pair:
        raise ValueError("model_options is for a SpurGearPair (passed to its to_*_model); "
                         "for a model, set its fields with equinox.tree_at or its constructor")
    model_options = dict(model_options or {})
    speeds = _speeds_array(speeds, unit)
    for name, val, lo in (("n_transient", n_transient, 0), ("n_record", n_record, 2),
                          ("samples", samples, 3), ("settle", settle, 1)):
        check_count(name, val, lo)
    if not (isinstance(jump_tol, (int, float)) and math.isfinite(jump_tol) and jump_tol > 0):
        raise ValueError(f"jump_tol = {jump_tol!r} is out of range; allowed: jump_tol > 0")
    opts = merge_options(options, solver=solver, rtol=rtol, atol=atol)
    opts1 = opts.for_span(1)

    rpm = N = iso_kv = None
    if is_pair:
        pair = system
        base = _pair_model(pair, None, kind, model_options, quiet=False)
        if unit == "rpm":
            rpm = speeds
        elif unit == "N":
            rpm = speeds * pair.resonance_speed
        else:
            # nu = omega_mesh/omega_ref grows linearly with n1 (the same scales at every speed).
            rpm = speeds * pair.n1 / float(base.nu)
        N = rpm / pair.resonance_speed
        models = [_pair_model(pair, n, kind, model_options) for n in rpm]
        if iso:
            iso_kv = np.asarray(pair.iso_dynamic_factor(rpm), dtype=float)
    else:
        base = checked_model(system)
        if not isinstance(base, AbstractPiecewiseModel):
            raise ValueError(f"system = {system!r} is neither a gearjax model nor a "
                             "SpurGearPair")
        dtype = jnp.result_type(base.nu)
        models = [eqx.tree_at(lambda m: m.nu, base, jnp.asarray(s, dtype)) for s in speeds]
    models = [checked_model(m) for m in models]
    nus = np.array([float(m.nu) for m in models])
    dtype = jnp.result_type(base.nu)
    n_state = base.n_state
    if y0 is None:
        y0 = np.zeros(n_state)
        if n_state == 2:
            y0[0] = float(base.B0)
    y0 = np.asarray(y0, dtype=float)
    if y0.shape != (n_state,) or not np.all(np.isfinite(y0)):
        raise ValueError(f"y0 = {y0.tolist()} must be a finite state of shape ({n_state},)")
    y0 = jnp.asarray(y0, dtype)

    rows = [_sweep_direction(models, y0, int(n_transient), int(n_record), int(samples), opts1,
                             reverse) for reverse in (False, True)]
    ys = np.stack([r[0] for r in rows])          # (2, k, n_record, n)
    meas = np.stack([r[1] for r in rows])        # (2, k, 4)
    status = np.stack([r[2] for r in rows])
    k = speeds.size
    cls = classify(ys.reshape(2 * k, n_record, n_state), status=status.reshape(-1),
                   max_period=min(int(max_period), n_record // 2), tol=period_tol)
    regime = np.asarray(cls.code).reshape(2, k)
    period = np.asarray(cls.period).reshape(2, k)
    curve = DynamicFactorCurve(
        speeds=speeds, unit=unit, nu=nus, peak=meas[..., 0], rms=meas[..., 1],
        minimum=meas[..., 2], te_rms=meas[..., 3], regime=regime, period=period,
        status=status, ys=ys, rpm=rpm, N=N, iso=iso_kv)
    n_failed = int(np.sum(~curve.ok))
    if n_failed:
        warnings.warn(f"dynamic_factor: {n_failed} of {2 * k} speed members failed to "
                      "integrate; their measures are NaN (see `status`)", stacklevel=2)
    curve.jumps = _jumps(curve, rows, opts1, refine_jumps, jump_tol,
                         int(settle), is_pair, pair if is_pair else None, kind, model_options,
                         base)
    curve.provenance = provenance(
        base, opts, entry="dynamic_factor", speeds=speeds, unit=unit,
        system=type(system).__name__, kind=kind if is_pair else None,
        model_options=model_options, y0=np.asarray(y0), n_transient=n_transient,
        n_record=n_record, samples=samples, max_period=max_period, period_tol=period_tol,
        refine_jumps=refine_jumps, jump_tol=jump_tol, settle=settle)
    return curve


# ---------------------------------------------------------------------------------------------
# Hysteresis bands and their edges


def _bands(mask):
    """Index ranges `(first, last)` of the runs of True in `mask`."""
    out, start = [], None
    for i, v in enumerate(mask):
        if v and start is None:
            start = i
        if not v and start is not None:
            out.append((start, i - 1))
            start = None
    if start is not None:
        out.append((start, len(mask) - 1))
    return out


def _jumps(curve, rows, opts, refine, tol, settle, is_pair, pair, kind,
           model_options, base):
    k = curve.speeds.size
    band_mask = curve.hysteresis
    final_states = [r[0][:, -1] for r in rows]   # (k, n) last recorded points
    out = []
    for first, last in _bands(band_mask):
        # Lower edge: the down sweep jumps there (it leaves its branch going down), between
        # first - 1 (agree) and first (differ). Upper edge: the up sweep jumps between last
        # (differ) and last + 1 (agree).
        for edge, (i_in, i_out), sweep in (("lower", (first, first - 1), "down"),
                                           ("upper", (last, last + 1), "up")):
            if i_out < 0 or i_out >= k:
                continue   # the band reaches the end of the range: no edge inside it
            lo, hi = sorted((curve.speeds[i_in], curve.speeds[i_out]))
            entry = dict(direction=sweep, edge=edge, speed=0.5 * (lo + hi), bracket=[lo, hi],
                         refined=False)
            if refine:
                entry.update(_bisect(curve, i_in, i_out, final_states, opts, tol, settle,
                                     is_pair, pair, kind, model_options, base))
            entry["nu"] = _nu_at(curve, entry["speed"])
            out.append(entry)
    return out


def _nu_at(curve, speed):
    # nu is linear in the speed for every unit (nu itself, rpm, N).
    return float(np.interp(speed, curve.speeds, curve.nu))


def _model_at(speed, curve, is_pair, pair, kind, model_options, base):
    if is_pair:
        return _pair_model(pair, float(np.interp(speed, curve.speeds, curve.rpm)), kind,
                           model_options)
    return eqx.tree_at(lambda m: m.nu, base, jnp.asarray(speed, jnp.result_type(base.nu)))


def _bisect(curve, i_in, i_out, final_states, opts, tol, settle, is_pair, pair, kind,
            model_options, base):
    """Bisection of a band edge: inside (`i_in`) the sweeps differ, outside (`i_out`) they
    agree. At a trial speed both sweeps' states from the inside speed are settled; distinct
    end states mean the band still holds there."""
    s_in, s_out = curve.speeds[i_in], curve.speeds[i_out]
    ya, yb = final_states[0][i_in], final_states[1][i_in]
    scale = max(np.max(np.abs(ya - yb)), 1e-12)
    while abs(s_out - s_in) > tol:
        s = 0.5 * (s_in + s_out)
        model = _model_at(s, curve, is_pair, pair, kind, model_options, base)
        ra, st_a = _settle(model, jnp.asarray(ya), settle, opts)
        rb, st_b = _settle(model, jnp.asarray(yb), settle, opts)
        if int(st_a) != Status.SUCCESS or int(st_b) != Status.SUCCESS:
            return dict(speed=0.5 * (s_in + s_out), bracket=sorted([s_in, s_out]),
                        refined=False)
        ra, rb = np.asarray(ra), np.asarray(rb)
        if np.max(np.abs(ra - rb)) > 0.1 * scale:
            s_in, ya, yb = s, ra, rb        # still two responses: the edge lies further out
            scale = max(np.max(np.abs(ya - yb)), 1e-12)
        else:
            s_out = s
    lo, hi = sorted([s_in, s_out])
    return dict(speed=0.5 * (lo + hi), bracket=[lo, hi], refined=True)

