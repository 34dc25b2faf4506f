r"""The gearjax command line: `python -m gearjax COMMAND ...` (or the `gearjax` script).

Commands: `paper` (the paper's figures), `sweep` (Poincaré sections over parameter values:
bifurcation diagrams, 2-D maps, Lyapunov exponents, regimes), `orbit` (a periodic orbit by
shooting), `continue` (a branch of periodic orbits), `lyapunov` (the spectrum and regime of one
parameter set), `fit` (model parameters from a measured transmission-error record). Each
command calls the public Python API (`gearjax.paper_figures`, `gearjax.sweep`,
`gearjax.find_periodic_orbit`, `gearjax.continuation`, `gearjax.lyapunov_spectrum`,
`gearjax.poincare`, `gearjax.classify`, `gearjax.fit`), so that a command and the Python call
it names give the same numbers.

**Defaults: those of the Python API.** Integration: `gearjax.IntegrationOptions()` (the solver
and the tolerances of every entry point; `--help` prints them from it), with `--solver`,
`--rtol` and `--atol` each overriding one field and `--atol` never following `--rtol` (as
`rtol=` and `atol=` of the Python calls). Model: the paper's own parameter sets, so that a
command without `--set` reproduces a figure: `--model sato` is the set of the paper's Fig. 1
(`gearjax.SATO_CASES[0]`, the set of the README's examples, ζ = 0.08 with the trapezoidal
stiffness law), `--model muller` the set of its Fig. 8 (`gearjax.MULLER_CASES`, `fig8`: the
README's Müller model without its pitch errors, which `--set f_pi=2 --set z=17 --set seed=0`
adds). Until issue 14 the command line had a default ζ = 0.02 of its own, the set of no figure.
`--set name=value` changes one parameter of that set. `--model bearing` is the gear pair on
flexible bearings (`gearjax.GearBearingModel`, 6 states) with the Fig. 1 mesh and the class's
default bearings; `--set kappa_p=...`, `--set eta_g=...` etc. change them.

**Errors.** A user error (a malformed or out-of-range option, an unknown parameter, a missing
or unreadable data file, a value the model refuses) prints one line
`gearjax COMMAND: error: <the option, its value and the allowed form>` and exits with status 2,
with no traceback; a solve that does not converge exits with status 1. Ctrl-C exits with status
130: `sweep` keeps its finished chunks (in `<out>/checkpoint` unless told otherwise) and prints
the command that resumes from them.

**Files.** Every command writes its results under `--out` (`orbit` and `lyapunov` print them
and write them only when given `--out`), and every file carries its provenance
(`gearjax._provenance.provenance`: the model with all its fields, the integration options, the
versions of gearjax, jax and diffrax, the date, the command and its arguments): a `"provenance"`
key in JSON files, a `provenance` JSON string in `.npz` files, PNG text metadata in figures.
"""

import argparse
import inspect
import json
import os
import shlex
import sys

# Set by `main` from `--no-compile-cache`: JAX's persistent compilation cache is on by default
# on the command line (a second run loads the compiled engines instead of compiling them).
_COMPILE_CACHE = True

_MODELS = ("sato", "muller", "bearing")
_SOLVERS = ("kvaerno5", "tsit5", "dopri5", "dopri8")
# The paper's parameter set of each --model (a `gearjax.PaperCase` name).
# (bearing: the Fig. 1 mesh on the default bearings of `gearjax.GearBearingModel`.)
_DEFAULT_CASE = dict(sato="fig1", muller="fig8", bearing="fig1")


def _setup_jax(devices: int | None = None):
    """Float64 on, and one JAX CPU device per core, or `devices` of them (a real speed-up for
    sharded sweeps); a count already in `XLA_FLAGS` or `jax_num_cpu_devices` is kept
    (`gearjax._devices.use_all_cores`); the persistent compilation cache on (`GEARJAX_CACHE_DIR`
    or `~/.cache/gearjax/jax`) unless `--no-compile-cache`."""
    import gearjax as gj

    from ._devices import use_all_cores

    use_all_cores(devices or None)
    import jax

    jax.config.update("jax_enable_x64", True)
    if _COMPILE_CACHE:
        gj.enable_compilation_cache()
    return jax


class _UsageError(SystemExit):
    """A user error on the command line (an unknown option value, a malformed one, a parameter
    out of range): exit status 2 as for argparse's own errors, and a one-line message, printed
    by `main` as `gearjax <command>: error: <message>`; `str()` of the exception is the message.
    """

    def __init__(self, message, code=2):
        super().__init__(" ".join(str(message).split()))
        self.code = code


class _Parser(argparse.ArgumentParser):
    """An `ArgumentParser` whose errors are one line, `gearjax <command>: error: <message>`
    (see `gearjax <command> --help`), exit status 2, and whose help shows every default."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):
        # "argument --rtol: 'x' is not a number" -> "--rtol 'x' is not a number", the form of
        # the commands' own messages.
        message = " ".join(message.split())
        if message.startswith("argument ") and ": " in message:
            option, _, rest = message[len("argument "):].partition(": ")
            message = f"{option.split('/')[0]} {rest}"
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def _check_value(self, action, value):
        if action.choices is not None and value not in action.choices:
            allowed = ", ".join(map(str, action.choices))
            raise argparse.ArgumentError(action, f"{value!r} is not known; allowed: {allowed}")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Appends `(default: ...)` to every option's help unless the help states its default."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default:" in text or action.default is argparse.SUPPRESS:
            return text
        return super()._get_help_string(action)


# --------------------------------------------------------------------------------------------
# option values


def _count(low):
    """An argparse type: an integer >= `low`."""

    def count(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer; allowed: an "
                                             f"integer >= {low}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{text!r} is out of range; allowed: an integer "
                                             f">= {low}")
        return value

    return count


def _tolerance(text):
    """An argparse type: a tolerance, a number with 0 < value < 1."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number; allowed: a number with "
                                         "0 < value < 1") from None
    if not (0 < value < 1):
        raise argparse.ArgumentTypeError(f"{text!r} is out of range; allowed: a number with "
                                         "0 < value < 1")
    return value


def _positive(text):
    """An argparse type: a finite number > 0."""
    import math

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number; allowed: a number > 0") \
            from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is out of range; allowed: a number > 0")
    return value


def _solver(name):
    """The diffrax solver named on the command line (None: the default of the options)."""
    if name is None:
        return None
    import diffrax
    import optimistix as optx

    if name == "kvaerno5":
        return diffrax.Kvaerno5(root_finder=diffrax.with_stepsize_controller_tols(optx.Newton)())
    return dict(tsit5=diffrax.Tsit5, dopri5=diffrax.Dopri5, dopri8=diffrax.Dopri8)[name]()


_FIT_SOLVERS = ("levenberg-marquardt", "indirect-levenberg-marquardt", "dogleg", "gauss-newton")


def _fit_solver(name):
    """The optimistix solver of `fit --optimizer` (None: `gearjax.fit`'s default, which is
    `optx.LevenbergMarquardt` at `fit`'s default tol); the others at that tol too."""
    if name == "levenberg-marquardt":
        return None
    import optimistix as optx

    import gearjax as gj

    tol = _api_default(gj.fit, "tol")
    return dict(dogleg=optx.Dogleg, **{"indirect-levenberg-marquardt":
                                       optx.IndirectLevenbergMarquardt,
                                       "gauss-newton": optx.GaussNewton})[name](rtol=tol,
                                                                             atol=tol)


def _integration(args):
    """The `gearjax.IntegrationOptions` of a command: `--solver`, `--rtol`, `--atol`, each given
    one replacing that field of `IntegrationOptions()`."""
    import gearjax as gj

    given = dict(solver=_solver(args.solver), rtol=args.rtol, atol=args.atol)
    return gj.IntegrationOptions(**{k: v for k, v in given.items() if v is not None})


def _parse_range(text):
    """`name=start:stop:count` (linspace) or `name=v1,v2,...`."""
    import numpy as np

    expected = "allowed: name=start:stop:count (count >= 1) or name=v1,v2,..."
    name, _, spec = text.partition("=")
    if not name.strip() or not spec:
        raise _UsageError(f"--param {text!r} is malformed; {expected}")
    try:
        if ":" in spec:
            a, b, n = spec.split(":")
            a, b, n = float(a), float(b), int(n)
            if n < 1:
                raise ValueError
            values = np.linspace(a, b, n)
        else:
            values = np.array([float(v) for v in spec.split(",")])
    except ValueError:
        raise _UsageError(f"--param {text!r} is malformed; {expected}") from None
    return name.strip(), values


def _parse_ranges(items):
    out = {}
    for text in items:
        name, values = _parse_range(text)
        if name in out:
            raise _UsageError(f"--param {text!r} names {name!r} twice; allowed: each parameter "
                              "once")
        out[name] = values
    return out


def _parse_pair(option, text, what):
    """Two comma-separated numbers (`--bounds lo,hi`, `--guess x,v`)."""
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        raise _UsageError(f"{option} {text!r} is malformed; allowed: {what} (two numbers)") \
            from None
    return a, b


def _parse_set(items):
    out = {}
    for text in items or ():
        k, eq, v = text.partition("=")
        k = k.strip()
        if not (eq and k):
            raise _UsageError(f"--set {text!r} is malformed; allowed: name=value")
        if k in out:
            raise _UsageError(f"--set {text!r} sets {k!r} twice; allowed: each parameter once")
        try:
            out[k] = float(v)
        except ValueError:
            out[k] = v.strip()
    return out


def _default_case(kind):
    """The `gearjax.PaperCase` whose parameters are the default model of `--model kind`."""
    import gearjax as gj

    return {c.name: c for c in gj.SATO_CASES + gj.MULLER_CASES}[_DEFAULT_CASE[kind]]


def _parameter_names(kind):
    """The names `--set` accepts for `--model kind`: the scalar constructor arguments (a
    Müller model's per-tooth arrays and key come from `z`, `seed`, `f_pi`)."""
    import gearjax as gj

    cls = dict(sato=gj.SatoModel, muller=gj.MullerModel, bearing=gj.GearBearingModel)[kind]
    names = [n for n in inspect.signature(cls).parameters
             if n not in ("key", "pitch_errors", "pair_stiffness")]
    return names + (["seed"] if kind == "muller" else [])


def _default_model_text(kind):
    """`the paper's Fig. 1 set: zeta=0.08, ...` for the help of --model and --set."""
    case = _default_case(kind)
    model = _case_model(kind)
    # (`z` of a model without pitch errors is 1: no number of teeth to show.)
    names = [n for n in _parameter_names(kind) if hasattr(model, n) and n != "z"]
    shown = []
    for n in names:
        value = getattr(model, n)
        if value is None:
            continue
        try:
            value = float(value)
            value = f"{value:g}"
        except (TypeError, ValueError):
            pass
        shown.append(f"{n}={value}")
    if kind == "muller":
        shown.append("no pitch errors")
    if kind == "bearing":
        return (f"the paper's {case.title.split(' (')[0]} mesh on flexible bearings "
                f"({', '.join(shown)})")
    return f"the paper's {case.title.split(' (')[0]} set ({', '.join(shown)})"


def _case_model(kind, **params):
    """The default model of `--model kind` with `params` on top: the paper case's model, or
    for `bearing` a `gearjax.GearBearingModel` with the Fig. 1 case's mesh parameters (the
    paper's common values and the case's own) and the class's default bearings."""
    import gearjax as gj

    from ._paper import _COMMON

    case = _default_case(kind)
    if kind == "bearing":
        return gj.GearBearingModel(**{**_COMMON, **case.params, **params})
    return case.model(**params)


def _build_model(kind, settings):
    """The model of `--model kind` (the paper's set of `_DEFAULT_CASE`) with `--set` applied."""
    names = _parameter_names(kind)
    for name, value in settings.items():
        if name not in names:
            raise _UsageError(f"--set {name}={value}: {name!r} is not a parameter of the {kind} "
                              f"model; allowed: {', '.join(names)}")
        if isinstance(value, str) and name != "stiffness":
            raise _UsageError(f"--set {name}={value} is not a number; allowed: a number for "
                              f"{name}")
    params = dict(settings)
    # Random pitch errors from the command line: --set f_pi=2 --set z=17 --set seed=0.
    for name in ("z", "seed"):
        if name in params:
            value = params[name]
            if not (isinstance(value, float) and value.is_integer()):
                raise _UsageError(f"--set {name}={value}: allowed an integer for {name}")
            params[name] = int(value)
    try:
        return _case_model(kind, **params)
    except ValueError as e:
        if not settings:
            raise
        raise _UsageError(f"--set: {e}") from None


# --------------------------------------------------------------------------------------------
# provenance in every file


def _provenance(args, model=None, options=None, **extra):
    """The provenance dict of a command's files (`gearjax._provenance.provenance` with the
    command and its arguments)."""
    from ._provenance import provenance

    return provenance(model, options, command=args.command, argv=list(args.argv), **extra)


def _merge_provenance(existing, prov):
    """A result's own provenance (if any) with the command's `command` and `argv` added."""
    if isinstance(existing, str):
        existing = json.loads(existing)
    if not isinstance(existing, dict):
        return prov
    return {**prov, **existing, "command": prov["command"], "argv": prov["argv"]}


def _write_json(path, info, prov):
    """Write `info` with a `"provenance"` key to `path`."""
    with open(path, "w") as f:
        json.dump({**info, "provenance": _merge_provenance(info.get("provenance"), prov)}, f,
                  indent=2, default=str)


def _add_npz_provenance(path, prov):
    """Add (or complete) the `provenance` JSON string entry of an `.npz` file, atomically."""
    import numpy as np

    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    old = str(arrays["provenance"]) if "provenance" in arrays else None
    arrays["provenance"] = np.asarray(json.dumps(_merge_provenance(old, prov)))
    tmp = path + ".tmp"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


def _savefig(fig, path, prov):
    """Save a figure as PNG with the provenance JSON as its `Description` text chunk."""
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=120, metadata={"Description": json.dumps(prov)})
    plt.close(fig)


def _matplotlib():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# --------------------------------------------------------------------------------------------
# commands


def _cmd_paper(args):
    _setup_jax()
    import gearjax as gj

    opts = _integration(args)
    kwargs = dict(n_transient=args.transient, n_record=args.record, n_phase=args.phase,
                  options=opts)
    if args.cases:
        kwargs["cases"] = args.cases
    summary = gj.paper_figures(args.out, **kwargs)
    cases = {c.name: c for c in gj.SATO_CASES + gj.MULLER_CASES}
    from ._provenance import model_fields

    prov = _provenance(args, None, opts,
                       models={name: model_fields(cases[name].model()) for name in summary})
    _write_json(os.path.join(args.out, "summary.json"), summary, prov)
    for name in summary:
        path = os.path.join(args.out, f"{name}.npz")
        if os.path.exists(path):
            _add_npz_provenance(path, _provenance(args, cases[name].model(), opts))
    for name, s in summary.items():
        print(f"{name:14s} load in [{s['min_load']:.2f}, {s['max_load']:.2f}]  "
              f"separation={s['separation']}  back-flank={s['back_contact']}  "
              f"distinct section points={s['distinct_section_points']}  {s['seconds']:.0f} s")
    print(f"wrote {len(summary)} figures to {args.out}")
    return 0


def _checkpoint_dir(args):
    """The sweep's checkpoint directory: `--checkpoint`, else `<out>/checkpoint`, or None with
    `--no-checkpoint`."""
    if args.no_checkpoint:
        return None
    return args.checkpoint or os.path.join(args.out, "checkpoint")


def _resume_command(args):
    return shlex.join([sys.executable, "-m", "gearjax", *args.argv])


def _cmd_sweep(args):
    ranges = _parse_ranges(args.param)
    if args.grid and len(ranges) != 2:
        raise _UsageError(f"--grid with {len(ranges)} --param range(s) "
                          f"({', '.join(ranges)}); allowed: exactly two --param ranges (the "
                          "axes of a 2-D map)")
    lengths = {name: v.size for name, v in ranges.items()}
    if not args.grid and len(set(lengths.values())) > 1:
        raise _UsageError("--param ranges of "
                          + ", ".join(f"{k} ({n} values)" for k, n in lengths.items())
                          + "; allowed: ranges of equal length (paired member by member), or "
                          "two ranges with --grid (their outer product)")
    if args.classify and args.record < 2:
        raise _UsageError(f"--record {args.record} is out of range with --classify; allowed: "
                          "an integer >= 2 (a period needs two points)")
    if args.no_checkpoint and args.checkpoint:
        raise _UsageError(f"--no-checkpoint with --checkpoint {args.checkpoint!r}; allowed: "
                          "one of them")
    settings = _parse_set(args.set)
    _setup_jax()
    import numpy as np

    import gearjax as gj

    model = _build_model(args.model, settings)
    params = gj.grid(**ranges) if args.grid else ranges
    opts = _integration(args)
    checkpoint = _checkpoint_dir(args)
    try:
        res = gj.sweep(model, params, np.zeros(model.n_state), args.transient, args.record,
                       options=opts, every=args.every, chunk_size=args.chunk_size,
                       checkpoint=checkpoint, progress=True, lyapunov=args.lyapunov,
                       classify=args.classify)
    except KeyboardInterrupt:
        sys.stderr.write("\n")  # off the progress bar's line
        if checkpoint is None:
            kept = "nothing was kept (--no-checkpoint)"
        else:
            chunks = [f for f in (os.listdir(checkpoint) if os.path.isdir(checkpoint) else ())
                      if f.startswith("chunk_")]
            kept = f"{len(chunks)} finished chunk(s) kept in {checkpoint}"
        raise _UsageError(f"interrupted; {kept}; resume with: {_resume_command(args)}",
                          code=130) from None
    except ValueError as e:
        if checkpoint is not None and "checkpoint" in str(e):
            raise _UsageError(f"{e} (the checkpoint of an interrupted sweep: delete {checkpoint}"
                              ", or give another --out or --checkpoint)") from None
        raise
    os.makedirs(args.out, exist_ok=True)
    prov = _provenance(args, model, opts)
    npz = os.path.join(args.out, "sweep.npz")
    res.save(npz)
    _add_npz_provenance(npz, prov)
    res.save(os.path.join(args.out, "sweep.nc"))
    written = ["sweep.npz", "sweep.nc", "sweep.png"]
    _savefig(_sweep_figure(res, args), os.path.join(args.out, "sweep.png"), prov)
    if res.regime is not None:
        _savefig(_regime_figure(res, args), os.path.join(args.out, "regime_map.png"), prov)
        written.append("regime_map.png")
    summary = dict(n=len(res), failed=res.n_failed, params=list(params), info=res.info)
    if res.regime is not None:
        summary["regimes"] = {gj.Regime(c).name.lower(): int(np.sum(res.regime == c))
                              for c in np.unique(res.regime)}
        periods = res.period[res.regime == gj.Regime.PERIODIC]
        summary["periods"] = {int(p): int(np.sum(periods == p)) for p in np.unique(periods)}
    if res.exponents is not None:
        ok = res.ok
        summary["max_lambda1"] = float(np.max(res.exponents[ok, 0])) if ok.any() else None
    _write_json(os.path.join(args.out, "summary.json"), summary, prov)
    written.append("summary.json")
    if checkpoint is not None and not args.checkpoint:
        # The default checkpoint served its purpose (resuming an interrupted run); the results
        # are in sweep.npz and sweep.nc.
        import shutil

        shutil.rmtree(checkpoint, ignore_errors=True)
    print(f"wrote {', '.join(written)} to {args.out} ({res.n_failed} of {len(res)} failed)")
    return 0


def _sweep_figure(res, args):
    """Bifurcation diagrams in the first parameter (a list sweep) or the map of distinct
    Poincaré points (a grid), with λ1 beside them when computed."""
    plt = _matplotlib()
    import gearjax as gj
    from gearjax.plot import symbol

    names = list(res.params)
    lyap = res.exponents is not None
    if not args.grid:
        fig, axes = plt.subplots(1, 3 if lyap else 2, figsize=(21 if lyap else 14, 5))
        for comp, ax in enumerate(axes[:2]):
            gj.plot_bifurcation(res, names[0], component=comp, ax=ax)
        if lyap:
            _plot_exponent(axes[2], res, names[0])
        fig.suptitle(f"{args.model} model: bifurcation diagram in {symbol(names[0])}")
    else:
        fig, axes = plt.subplots(1, 2 if lyap else 1, figsize=(16 if lyap else 8, 6),
                                 squeeze=False)
        gj.plot_map(res, _distinct_points(res.ys), names[0], names[1], ax=axes[0, 0],
                    label=f"distinct Poincaré points (of {args.record})")
        if lyap:
            gj.plot_map(res, res.exponents[:, 0], names[0], names[1], ax=axes[0, 1],
                        label="largest Lyapunov exponent λ₁", cmap="coolwarm")
    fig.tight_layout()
    return fig


def _regime_figure(res, args):
    """The regime map of a classified sweep (`gearjax.plot_regime_map`): a 2-D map for a grid
    of two parameters, one row of cells over the parameter for a 1-parameter sweep, a scatter
    over the first two parameters for a list of pairs."""
    plt = _matplotlib()
    import numpy as np

    import gearjax as gj

    n = len(res)
    nans = np.full((n, np.shape(res.ys)[-1]), np.nan)
    rmap = gj.RegimeMap(
        params=dict(res.params), code=np.asarray(res.regime), period=np.asarray(res.period),
        threshold=np.full(n, np.nan),
        exponents=nans if res.exponents is None else res.exponents,
        spread=nans if res.spread is None else res.spread, status=res.status, points=res.ys,
        names=tuple(res.params))
    fig, ax = plt.subplots(figsize=(9, 6 if len(res.params) > 1 else 2.5),
                           layout="constrained")
    gj.plot_regime_map(rmap, ax=ax, title=f"{args.model} model: regimes"
                       + (" (with λ₁)" if res.exponents is not None else " (from the points)"))
    return fig


def _plot_exponent(ax, res, name):
    """λ1 against the swept parameter with its block standard error (failed members left out)."""
    import numpy as np

    from .plot import symbol

    p, ok = np.asarray(res.params[name]), res.ok
    order = np.argsort(p[ok])
    lam, err = res.exponents[ok, 0][order], res.spread[ok, 0][order]
    ax.plot(p[ok][order], lam, "-", color="C3", lw=0.8)
    ax.fill_between(p[ok][order], lam - 3 * err, lam + 3 * err, color="C3", alpha=0.25, lw=0,
                    label="± 3 block standard errors")
    ax.axhline(0.0, color="0.4", lw=0.8)
    ax.set(xlabel=symbol(name), ylabel="largest Lyapunov exponent λ₁ (per unit time)")
    ax.legend(loc="best", fontsize=8)


def _distinct_points(ys, tol=1e-5):
    import numpy as np

    from ._paper import distinct_points

    return np.array([distinct_points(pts, tol) if np.all(np.isfinite(pts)) else np.nan
                     for pts in ys])


def _parse_guess(text, n=None):
    """`--guess`: comma-separated numbers, `n` of them (the model's `n_state`) when given."""
    what = "x,v" if n in (None, 2) else f"{n} numbers (the model's state, x,v,u_p,u_p',...)"
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise _UsageError(f"--guess {text!r} is malformed; allowed: {what}") from None
    if n is not None and len(values) != n:
        raise _UsageError(f"--guess {text!r} has {len(values)} numbers; allowed: {what}")
    return values


def _initial_guess(model, args, opts):
    """The orbit guess: --guess (the model's state), else the state after --transient periods
    of simulation from rest."""
    import numpy as np

    import gearjax as gj

    if args.guess:
        return np.array(_parse_guess(args.guess, model.n_state))
    sec = gj.poincare(model, np.zeros(model.n_state), args.transient, 1, every=args.periods,
                      options=opts)
    return np.asarray(sec.ys[0])


def _orbit(model, args, opts):
    import gearjax as gj

    return gj.find_periodic_orbit(model, _initial_guess(model, args, opts),
                                  periods=args.periods, segments=args.segments, options=opts)


def _orbit_json(orbit):
    import numpy as np

    mu = np.asarray(orbit.multipliers)
    return dict(y0=np.asarray(orbit.y0).tolist(), periods=int(orbit.periods),
                multipliers=[[float(m.real), float(m.imag)] for m in mu],
                abs_multipliers=np.abs(mu).tolist(), stable=bool(orbit.stable),
                residual=float(orbit.residual), converged=bool(orbit.converged))


def _print_and_save(info, args, filename, prov):
    """Print a JSON summary, and write it with its provenance to `--out/filename` when an
    output directory is given."""
    print(json.dumps(info, indent=2))
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        _write_json(os.path.join(args.out, filename), info, prov)


def _cmd_orbit(args):
    if args.guess:
        _parse_guess(args.guess)
    settings = _parse_set(args.set)
    _setup_jax()
    model = _build_model(args.model, settings)
    opts = _integration(args)
    orbit = _orbit(model, args, opts)
    _print_and_save(_orbit_json(orbit), args, "orbit.json", _provenance(args, model, opts))
    return 0


def _cmd_continue(args):
    lo, hi = _parse_pair("--bounds", args.bounds, "lo,hi")
    if args.guess:
        _parse_guess(args.guess)
    settings = _parse_set(args.set)
    _setup_jax()
    model = _build_model(args.model, settings)
    import numpy as np

    import gearjax as gj

    opts = _integration(args)
    orbit = _orbit(model, args, opts)
    branch = gj.continuation(model, args.param, orbit, (lo, hi), step=args.step,
                             max_steps=args.max_steps, options=opts, direction=args.direction)
    os.makedirs(args.out, exist_ok=True)
    prov = _provenance(args, model, opts)
    npz = os.path.join(args.out, "branch.npz")
    np.savez(npz, params=branch.params, states=branch.states, multipliers=branch.multipliers,
             stable=branch.stable, provenance=np.asarray(json.dumps(prov)))
    bifs = [dict(kind=b.kind, param=b.param, value=float(b.param_value),
                 y=np.asarray(b.y).tolist(), located=bool(b.located))
            for b in branch.bifurcations]
    _write_json(os.path.join(args.out, "bifurcations.json"),
                dict(termination=branch.termination, points=len(branch), bifurcations=bifs),
                prov)
    ax = gj.plot_branch(branch)
    _savefig(ax.figure, os.path.join(args.out, "branch.png"), prov)
    for b in bifs:
        print(f"{b['kind']:16s} {b['param']} = {b['value']:.10g}")
    print(f"{len(branch)} branch points ({branch.termination}); wrote branch.npz, "
          f"bifurcations.json, branch.png to {args.out}")
    return 0


def _load_data(args):
    """The fit's data file, with the loader's errors as one-line usage errors naming it."""
    import gearjax as gj

    try:
        return gj.load_transmission_error(args.data, time_scale=args.time_scale,
                                          te_scale=args.te_scale)
    except UnicodeDecodeError as e:
        raise _UsageError(f"data file {args.data!r} is not UTF-8 text (byte {e.start}: "
                          f"{e.reason}); allowed: a CSV text file with a header t,te") from None
    except OSError as e:
        raise _UsageError(f"data file {args.data!r} cannot be read: "
                          f"{e.strerror or e}") from None


def _cmd_fit(args):
    names = [n.strip() for n in args.params.split(",") if n.strip()]
    if not names:
        raise _UsageError(f"--params {args.params!r} names no parameter; allowed: "
                          "comma-separated parameter names, e.g. zeta,eta")
    settings = _parse_set(args.set)
    _setup_jax()
    model = _build_model(args.model, settings)
    import gearjax as gj

    data = _load_data(args)
    opts = _integration(args)
    result = gj.fit(model, data.t, data.te, names, segments=args.segments, sigma=data.sigma,
                    optimizer=_fit_solver(args.optimizer), max_steps=args.max_steps,
                    progress=True, options=opts)
    json_path, png_path = gj.write_fit_report(result, args.out, data.t, data.te)
    with open(json_path) as f:
        report = json.load(f)
    _write_json(json_path, report, _provenance(args, result.model, opts, initial_model=model,
                                               data=os.path.abspath(args.data)))
    for k, v in result.params.items():
        print(f"{k:>14s} = {v:.6g} ± {result.stderr[k]:.2g}")
    print(f"wrote {json_path} and {png_path}")
    return 0


def _cmd_lyapunov(args):
    settings = _parse_set(args.set)
    _setup_jax()
    model = _build_model(args.model, settings)
    import numpy as np

    import gearjax as gj

    opts = _integration(args)
    res = gj.lyapunov_spectrum(model, np.zeros(model.n_state), args.transient, args.periods,
                               options=opts)
    # Sections every period of the excitation: z mesh periods for a Müller model with pitch
    # errors on z teeth, else one.
    every = int(getattr(model, "error_period", 1))
    sec = gj.poincare(model, np.zeros(model.n_state), -(-args.transient // every), args.record,
                      every=every, options=opts)
    cls = gj.classify(np.asarray(sec.ys)[None], np.asarray(res.exponents)[None],
                      np.asarray(res.spread)[None],
                      max_period=min(16, args.record // 2))
    info = dict(exponents=np.asarray(res.exponents).tolist(),
                spread=np.asarray(res.spread).tolist(), sum=float(res.sum),
                # The divergence of the vector field, the exponents' exact sum (-2 zeta for
                # the one-mesh models).
                damping_trace=float(getattr(model, "damping_trace", -2 * model.zeta)))
    if isinstance(model, gj.AbstractGearModel):
        # The one-mesh identity: the spectrum sums to the trace of the linear part, -2 zeta.
        info["minus_two_zeta"] = -2 * float(model.zeta)
    info.update(regime=gj.Regime(int(np.asarray(cls.code)[0])).name,
                period=int(np.asarray(cls.period)[0]) * every, section_every=every)
    _print_and_save(info, args, "lyapunov.json", _provenance(args, model, opts))
    return 0


# --------------------------------------------------------------------------------------------
# the parser


def _api_default(function, name):
    """The default of `function`'s argument `name` (the command line takes the API's)."""
    return inspect.signature(function).parameters[name].default


def _add_model_options(p, what="model parameter"):
    p.add_argument("--model", default="sato", choices=_MODELS,
                   help="the gear model, on the paper's parameters: sato: "
                        f"{_default_model_text('sato')}; muller: {_default_model_text('muller')}; "
                        f"bearing (gearjax.GearBearingModel, 6 states): "
                        f"{_default_model_text('bearing')}")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help=f"{what} on top of --model's set (repeatable, each name once; a "
                        "number, or for sato's stiffness trapezoidal, rectangular, sinusoidal); "
                        f"names: sato: {', '.join(_parameter_names('sato'))}; muller: "
                        f"{', '.join(_parameter_names('muller'))}; bearing: "
                        f"{', '.join(_parameter_names('bearing'))} (default: none, the paper's "
                        "set as it is)")


def _add_integration_options(p):
    import gearjax as gj

    opts = gj.IntegrationOptions()
    p.add_argument("--solver", default=None, type=str.lower, choices=_SOLVERS,
                   help="diffrax solver (kvaerno5 is implicit, with a Newton root finder) "
                        f"(default: {type(opts.solver).__name__.lower()}, that of "
                        "gearjax.IntegrationOptions())")
    p.add_argument("--rtol", type=_tolerance, default=None,
                   help=f"relative tolerance (default: {opts.rtol:g}, that of "
                        "gearjax.IntegrationOptions())")
    p.add_argument("--atol", type=_tolerance, default=None,
                   help=f"absolute tolerance, independent of --rtol (default: {opts.atol:g}, "
                        "that of gearjax.IntegrationOptions())")


def _add_orbit_options(p):
    import gearjax as gj

    _add_model_options(p)
    p.add_argument("--periods", type=_count(1),
                   default=_api_default(gj.find_periodic_orbit, "periods"),
                   help="period of the orbit in mesh periods")
    p.add_argument("--segments", type=_count(1),
                   default=_api_default(gj.find_periodic_orbit, "segments"),
                   help="multiple-shooting segments")
    p.add_argument("--guess", default=None, metavar="X,V",
                   help="initial guess of the orbit's state at t = 0, the model's n_state "
                        "numbers (x,v; six for --model bearing) (default: the state after "
                        "--transient periods of simulation from rest)")
    p.add_argument("--transient", type=_count(0), default=200,
                   help="orbit periods (of --periods mesh periods) simulated from rest for "
                        "the default guess")
    _add_integration_options(p)


def build_parser():
    """The `gearjax` argument parser (every option with its help and default). Its help builds
    the default models: call it with float64 on (`main` does)."""
    import gearjax as gj

    p = _Parser(prog="gearjax", description=__doc__.split("\n\n")[0] + " See the commands' "
                "--help.")
    p.add_argument("--no-compile-cache", action="store_true",
                   help="do not keep compiled programs on disk (default: JAX's persistent "
                        "compilation cache in $GEARJAX_CACHE_DIR or ~/.cache/gearjax/jax)")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    paper = gj.paper_figures
    pp = sub.add_parser("paper", help="reproduce the paper's figures (PNG, NPZ, summary.json)",
                        description="The paper's figures (gearjax.paper_figures): one PNG per "
                        "parameter set with the Poincaré map, phase plane and dynamic load, "
                        "the numbers behind it as NPZ, and summary.json.")
    pp.add_argument("--out", default="figures", help="output directory")
    pp.add_argument("--transient", type=_count(0), default=_api_default(paper, "n_transient"),
                    help="mesh periods of transient")
    pp.add_argument("--record", type=_count(1), default=_api_default(paper, "n_record"),
                    help="Poincaré points per figure")
    pp.add_argument("--phase", type=_count(1), default=_api_default(paper, "n_phase"),
                    help="mesh periods in the phase-plane and dynamic-load panels")
    _add_integration_options(pp)
    sato = ", ".join(c.name for c in gj.SATO_CASES)
    muller = ", ".join(c.name for c in gj.MULLER_CASES)
    pp.add_argument("--cases", default=None,
                    help=f"comma-separated cases: {sato} (Sato); {muller} (Müller) "
                         "(default: all)")
    pp.set_defaults(func=_cmd_paper)

    ps = sub.add_parser("sweep", help="Poincaré sections over parameter values (NPZ, netCDF, "
                        "PNG)", description="Poincaré sections of a model over parameter values "
                        "(gearjax.sweep): bifurcation diagrams (one --param), 2-D maps (two "
                        "--param with --grid), Lyapunov exponents and regimes. Writes "
                        "sweep.npz, sweep.nc, sweep.png (regime_map.png with --classify) and "
                        "summary.json into --out. Ctrl-C keeps the finished chunks and prints "
                        "the command that resumes.")
    _add_model_options(ps, "fixed parameter")
    ps.add_argument("--param", action="append", required=True, metavar="NAME=RANGE",
                    help="swept parameter: name=start:stop:count or name=v1,v2,... "
                         "(repeatable, each name once; without --grid the ranges are paired "
                         "member by member and must have equal lengths) (default: required)")
    ps.add_argument("--grid", action="store_true",
                    help="the outer product of exactly two --param ranges (a 2-D map) instead "
                         "of pairs")
    ps.add_argument("--transient", type=_count(0), default=300,
                    help="section periods discarded")
    ps.add_argument("--record", type=_count(1), default=100,
                    help="Poincaré points recorded per member")
    ps.add_argument("--every", type=_count(1), default=_api_default(gj.sweep, "every"),
                    help="mesh periods per section period")
    _add_integration_options(ps)
    ps.add_argument("--chunk-size", type=_count(1), default=None,
                    help="members per compiled call: the unit of progress and of the "
                         "checkpoint (results do not depend on it) (default: that of "
                         "gearjax.sweep, 16 lanes' worth of members per device)")
    ps.add_argument("--checkpoint", default=None, metavar="DIR",
                    help="directory of resumable chunks, kept after the sweep (default: "
                         "<out>/checkpoint, removed once the sweep has finished)")
    ps.add_argument("--no-checkpoint", action="store_true",
                    help="keep no chunks (Ctrl-C then loses the work done)")
    ps.add_argument("--lyapunov", action="store_true",
                    help="also compute each member's Lyapunov spectrum over the recorded periods")
    ps.add_argument("--classify", action="store_true",
                    help="classify each member (period p, quasi-periodic, chaotic; with λ1 if "
                         "--lyapunov) and draw regime_map.png")
    ps.add_argument("--out", default="sweep_out", help="output directory")
    ps.set_defaults(func=_cmd_sweep)

    po = sub.add_parser("orbit", help="a periodic orbit by shooting, with its multipliers",
                        description="A periodic orbit by shooting (gearjax.find_periodic_orbit) "
                        "and its Floquet multipliers, printed as JSON (orbit.json in --out).")
    _add_orbit_options(po)
    po.add_argument("--out", default=None,
                    help="directory to write orbit.json into (default: print only)")
    po.set_defaults(func=_cmd_orbit)

    cont = gj.continuation
    pc = sub.add_parser("continue", help="continue a periodic orbit in a parameter",
                        description="A branch of periodic orbits (gearjax.continuation) from "
                        "the orbit found as by `orbit`: branch.npz, bifurcations.json and "
                        "branch.png in --out.")
    _add_orbit_options(pc)
    pc.add_argument("--param", required=True,
                    help="the continuation parameter, e.g. nu (default: required)")
    pc.add_argument("--bounds", required=True, metavar="LO,HI",
                    help="the parameter interval of the branch (default: required)")
    pc.add_argument("--step", type=_positive, default=_api_default(cont, "step"),
                    help="initial arclength step")
    pc.add_argument("--max-steps", type=_count(1), default=_api_default(cont, "max_steps"),
                    help="most continuation steps")
    pc.add_argument("--direction", type=int, default=_api_default(cont, "direction"),
                    choices=(-1, 1), help="initial direction in the parameter")
    pc.add_argument("--out", default="branch_out", help="output directory")
    pc.set_defaults(func=_cmd_continue)

    fit = gj.fit
    pf = sub.add_parser("fit", help="fit model parameters to a measured TE record (CSV t,te)",
                        description="Model parameters from a transmission-error record "
                        "(gearjax.fit): fit.json and fit.png in --out.")
    pf.add_argument("data", help="CSV with a header and columns t, te (docs/data.md)")
    _add_model_options(pf, "fixed parameter or initial guess")
    pf.add_argument("--params", default=",".join(_api_default(fit, "params")),
                    help="comma-separated fitted parameters")
    pf.add_argument("--segments", type=_count(1), default=_api_default(fit, "segments"),
                    help="multiple-shooting segments")
    pf.add_argument("--time-scale", type=_positive, default=None,
                    help="seconds per dimensionless time unit, for physical data (default: "
                         "none, t is dimensionless)")
    pf.add_argument("--te-scale", type=_positive, default=None,
                    help="length scale of te, for physical data (default: none, te is "
                         "dimensionless)")
    pf.add_argument("--max-steps", type=_count(1), default=_api_default(fit, "max_steps"),
                    help="most optimiser steps")
    pf.add_argument("--optimizer", default="levenberg-marquardt", choices=_FIT_SOLVERS,
                    help="the optimistix least-squares solver (gearjax.fit's optimizer=): "
                         "levenberg-marquardt (default: fit's default, "
                         "optimistix.LevenbergMarquardt), indirect-levenberg-marquardt, dogleg "
                         "or gauss-newton (optimistix.IndirectLevenbergMarquardt, .Dogleg, "
                         ".GaussNewton at fit's default tol); --solver is the integrator")
    _add_integration_options(pf)
    pf.add_argument("--out", default="fit_out", help="output directory")
    pf.set_defaults(func=_cmd_fit)

    pl = sub.add_parser("lyapunov", help="Lyapunov spectrum and regime of one parameter set",
                        description="The Lyapunov spectrum (gearjax.lyapunov_spectrum) and the "
                        "regime (gearjax.classify of the exponents and of a Poincaré section, "
                        "gearjax.poincare) of one parameter set, printed as JSON "
                        "(lyapunov.json in --out).")
    _add_model_options(pl)
    pl.add_argument("--transient", type=_count(0), default=300,
                    help="mesh periods discarded")
    pl.add_argument("--periods", type=_count(1), default=2000,
                    help="mesh periods of the exponents' average")
    pl.add_argument("--record", type=_count(2), default=64,
                    help="Poincaré points classified (every period of the excitation)")
    _add_integration_options(pl)
    pl.add_argument("--out", default=None,
                    help="directory to write lyapunov.json into (default: print only)")
    pl.set_defaults(func=_cmd_lyapunov)
    return p


def main(argv=None):
    """Run the command line on `argv` (default `sys.argv[1:]`); returns the exit status, or
    raises `SystemExit` (status 2 for a user error, 1 for a solve that failed, 130 for
    Ctrl-C) after printing one line to stderr."""
    global _COMPILE_CACHE
    import jax

    # Float64 before the first array (the parser's help shows the default models, built here).
    jax.config.update("jax_enable_x64", True)
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    _COMPILE_CACHE = not args.no_compile_cache
    import gearjax as gj

    try:
        try:
            return args.func(args)
        except _UsageError:
            raise
        except KeyboardInterrupt:
            raise _UsageError("interrupted", code=130) from None
        except (gj.ConvergenceError, gj.SolveFailedError) as e:
            raise _UsageError(e, code=1) from None
        except (ValueError, OSError) as e:
            raise _UsageError(e) from None
    except _UsageError as e:
        print(f"gearjax {args.command}: error: {e}", file=sys.stderr)
        raise


if __name__ == "__main__":
    sys.exit(main())
