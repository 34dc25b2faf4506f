"""The gearjax command line: `python -m gearjax {paper,sweep,orbit,continue,lyapunov,fit}`."""

import argparse
import os
import sys

# Set by `main` from `--no-compile-cache`: JAX's persistent compilation cache is on by default
# on the command line (a second run loads the compiled engines instead of compiling them).
_COMPILE_CACHE = True


def _setup_jax(devices: int | None = None):
    """Float64 on, and one JAX CPU device per core, or `devices` of them (a real speed-up for
    sharded sweeps); a count already in `XLA_FLAGS` or `jax_num_cpu_devices` is kept
    (`gearjax._devices.use_all_cores`); the persistent compilation cache on (`GEARJAX_CACHE_DIR`
    or `~/.cache/gearjax/jax`) unless `--no-compile-cache`."""
    from ._devices import enable_compilation_cache, use_all_cores

    use_all_cores(devices or None)
    import jax

    jax.config.update("jax_enable_x64", True)
    if _COMPILE_CACHE:
        enable_compilation_cache()
    return jax


class _UsageError(SystemExit):
    """A user error on the command line (an unknown option value, a malformed one, a parameter
    out of range): exit status 2 as for argparse's own errors, and a one-line message, printed
    by `main` as `gearjax <command>: error: <message>`; `str()` of the exception is the message.
    """

    def __init__(self, message):
        super().__init__(" ".join(str(message).split()))
        self.code = 2


def _cmd_paper(args):
    _setup_jax()
    import json

    from ._paper import PAPER_CASES, paper_figures

    try:
        summary = paper_figures(args.out, n_transient=args.transient, n_record=args.record,
                                n_phase=args.phase, options=_integration(args, args.tol),
                                cases=args.cases or PAPER_CASES)
    except ValueError as e:
        raise _UsageError(e)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    for name, s in summary.items():
        print(f"{name:14s} load in [{s['min_load']:.2f}, {s['max_load']:.2f}]  "
              f"separation={s['separation']}  back-flank={s['back_contact']}  "
              f"distinct section points={s['distinct_section_points']}  {s['seconds']:.0f} s")
    print(f"wrote {len(summary)} figures to {args.out}")
    return 0


_SOLVERS = ("kvaerno5", "tsit5", "dopri5", "dopri8")
_SOLVER_HELP = ("diffrax solver: " + ", ".join(_SOLVERS) + " (default: that of "
                "gearjax.IntegrationOptions(), tsit5; kvaerno5 is implicit, with a Newton "
                "root finder)")
_TOL_DEFAULT = "that of gearjax.IntegrationOptions(), 1e-9"
_TOL_HELP = f"default: {_TOL_DEFAULT}"


def _solver(name):
    """The diffrax solver named on the command line (None: the default of the options)."""
    if name is None:
        return None
    import diffrax
    import optimistix as optx

    key = name.lower()
    if key not in _SOLVERS:
        raise _UsageError(f"--solver {name!r} is not known; allowed: {', '.join(_SOLVERS)}")
    if key == "kvaerno5":
        return diffrax.Kvaerno5(root_finder=diffrax.with_stepsize_controller_tols(optx.Newton)())
    return dict(tsit5=diffrax.Tsit5, dopri5=diffrax.Dopri5, dopri8=diffrax.Dopri8)[key]()


def _integration(args, atol=None):
    """The `IntegrationOptions` of a command: `--solver`, `--rtol` and the given `atol` (default
    `--rtol`) on top of the package's defaults (each one left out comes from
    `IntegrationOptions()`)."""
    from ._options import merge_options

    return merge_options(None, solver=_solver(args.solver), rtol=args.rtol,
                         atol=args.rtol if atol is None else atol)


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
        if not (eq and k.strip()):
            raise _UsageError(f"--set {text!r} is malformed; allowed: name=value")
        try:
            out[k.strip()] = float(v)
        except ValueError:
            out[k.strip()] = v.strip()
    return out


def _build_model(kind, settings):
    import inspect

    import gearjax as gj

    classes = dict(sato=gj.SatoModel, muller=gj.MullerModel)
    if kind not in classes:
        raise _UsageError(f"--model {kind!r} is not known; allowed: {', '.join(classes)}")
    # The scalar constructor arguments (a Müller model's arrays and key come from z, seed, f_pi).
    names = [n for n in inspect.signature(classes[kind]).parameters
             if n not in ("key", "pitch_errors", "pair_stiffness")]
    names += ["seed"] if kind == "muller" else []
    for name, value in settings.items():
        if name not in names:
            raise _UsageError(f"--set {name}={value}: {name!r} is not a parameter of the {kind} "
                              f"model; allowed: {', '.join(names)}")
        if isinstance(value, str) and name != "stiffness":
            raise _UsageError(f"--set {name}={value} is not a number; allowed: a number for "
                              f"{name}")
    defaults = dict(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0)
    params = {**defaults, **settings}
    if kind == "sato":
        return gj.SatoModel(**params)
    if kind == "muller":
        # Random pitch errors from the command line: --set f_pi=2 --set z=17 --set seed=0.
        for name in ("z", "seed"):
            if name in params:
                value = params[name]
                if not (isinstance(value, float) and value.is_integer()):
                    raise _UsageError(f"--set {name}={value}: allowed an integer")
                params[name] = int(value)
        if "seed" in params:
            import jax

            params["key"] = jax.random.key(params.pop("seed"))
        return gj.MullerModel(**params)


def _cmd_sweep(args):
    _setup_jax()
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    import gearjax as gj

    ranges = _parse_ranges(args.param)
    if len(ranges) > 1 and args.grid:
        params = gj.grid(**ranges)
    else:
        params = ranges
    try:
        model = _build_model(args.model, _parse_set(args.set))
        opts = _integration(args, args.atol)
        res = gj.sweep(model, params, np.zeros(2), args.transient, args.record, rtol=opts.rtol,
                       atol=opts.atol, solver=opts.solver, every=args.every,
                       checkpoint=args.checkpoint, progress=True, lyapunov=args.lyapunov,
                       classify=args.classify)
    except ValueError as e:
        raise _UsageError(e)
    os.makedirs(args.out, exist_ok=True)
    res.save(os.path.join(args.out, "sweep.npz"))
    names = list(params)
    if len(names) == 1 or not args.grid:
        lyap = res.exponents is not None
        fig, axes = plt.subplots(1, 3 if lyap else 2, figsize=(21 if lyap else 14, 5))
        for comp, ax in enumerate(axes[:2]):
            gj.plot_bifurcation(res, names[0], component=comp, ax=ax)
        if lyap:
            _plot_exponent(axes[2], res, names[0])
        fig.suptitle(f"{args.model} model: bifurcation diagram in {names[0]}")
    else:
        lyap = res.exponents is not None
        fig, axes = plt.subplots(1, 2 if lyap else 1, figsize=(16 if lyap else 8, 6),
                                 squeeze=False)
        gj.plot_map(res, _distinct_points(res.ys), names[0], names[1], ax=axes[0, 0],
                    label=f"distinct Poincaré points (of {args.record})")
        if lyap:
            gj.plot_map(res, res.exponents[:, 0], names[0], names[1], ax=axes[0, 1],
                        label="largest Lyapunov exponent λ1", cmap="coolwarm")
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "sweep.png"), dpi=120)
    summary = dict(n=len(res), failed=res.n_failed, params=names, info=res.info)
    if res.regime is not None:
        summary["regimes"] = {gj.Regime(c).name.lower(): int(np.sum(res.regime == c))
                              for c in np.unique(res.regime)}
        periods = res.period[res.regime == gj.Regime.PERIODIC]
        summary["periods"] = {int(p): int(np.sum(periods == p)) for p in np.unique(periods)}
    if res.exponents is not None:
        ok = res.ok
        summary["max_lambda1"] = float(np.max(res.exponents[ok, 0])) if ok.any() else None
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2, default=str)
    print(f"wrote {args.out}/sweep.npz and sweep.png ({res.n_failed} of {len(res)} failed)")
    return 0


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
    ax.set(xlabel=symbol(name), ylabel="largest Lyapunov exponent λ1 (per unit time)")
    ax.legend(loc="upper right", fontsize=8)


def _distinct_points(ys, tol=1e-5):
    import numpy as np

    from ._paper import distinct_points

    return np.array([distinct_points(pts, tol) if np.all(np.isfinite(pts)) else np.nan
                     for pts in ys])


def _initial_guess(model, args):
    """The orbit guess: --guess x,v, else the state after --transient periods of simulation."""
    import numpy as np

    import gearjax as gj

    if args.guess:
        return np.array(_parse_pair("--guess", args.guess, "x,v"))
    sec = gj.poincare(model, np.zeros(2), args.transient, 1, every=args.periods,
                      options=_integration(args))
    return np.asarray(sec.ys[0])


def _orbit(model, args):
    import gearjax as gj

    return gj.find_periodic_orbit(model, _initial_guess(model, args), periods=args.periods,
                                  segments=args.segments, options=_integration(args))


def _orbit_json(orbit):
    import numpy as np

    mu = np.asarray(orbit.multipliers)
    return dict(y0=np.asarray(orbit.y0).tolist(), periods=int(orbit.periods),
                multipliers=[[float(m.real), float(m.imag)] for m in mu],
                abs_multipliers=np.abs(mu).tolist(), stable=bool(orbit.stable),
                residual=float(orbit.residual), converged=bool(orbit.converged))


def _print_and_save(info, out_dir, filename):
    """Print a JSON summary, and write it to `out_dir/filename` when an output dir is given."""
    import json

    print(json.dumps(info, indent=2))
    if out_dir:
        os.makedirs(out_dir, exist_ok=True)
        with open(os.path.join(out_dir, filename), "w") as f:
            json.dump(info, f, indent=2)


def _cmd_orbit(args):
    _setup_jax()

    try:
        model = _build_model(args.model, _parse_set(args.set))
        orbit = _orbit(model, args)
    except ValueError as e:
        raise _UsageError(e)
    except RuntimeError as e:
        raise SystemExit(f"error: {e}")
    info = _orbit_json(orbit)
    _print_and_save(info, args.out, "orbit.json")
    return 0


def _cmd_continue(args):
    _setup_jax()
    import json

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    import gearjax as gj

    lo, hi = _parse_pair("--bounds", args.bounds, "lo,hi")
    try:
        model = _build_model(args.model, _parse_set(args.set))
        orbit = _orbit(model, args)
        branch = gj.continuation(model, args.param, orbit, (lo, hi), step=args.step,
                                 max_steps=args.max_steps, options=_integration(args),
                                 direction=args.direction)
    except ValueError as e:
        raise _UsageError(e)
    except RuntimeError as e:
        raise SystemExit(f"error: {e}")
    os.makedirs(args.out, exist_ok=True)
    np.savez(os.path.join(args.out, "branch.npz"), params=branch.params, states=branch.states,
             multipliers=branch.multipliers, stable=branch.stable)
    bifs = [dict(kind=b.kind, param=b.param, value=float(b.param_value),
                 y=np.asarray(b.y).tolist(), located=bool(b.located))
            for b in branch.bifurcations]
    with open(os.path.join(args.out, "bifurcations.json"), "w") as f:
        json.dump(dict(termination=branch.termination, points=len(branch),
                       bifurcations=bifs), f, indent=2)
    ax = gj.plot_branch(branch)
    ax.figure.savefig(os.path.join(args.out, "branch.png"), dpi=120)
    plt.close(ax.figure)
    for b in bifs:
        print(f"{b['kind']:16s} {b['param']} = {b['value']:.10g}")
    print(f"{len(branch)} branch points ({branch.termination}); wrote {args.out}")
    return 0


def _cmd_fit(args):
    _setup_jax()
    import gearjax as gj
    from gearjax._fit import fit, write_fit_report

    try:
        data = gj.load_transmission_error(args.data, time_scale=args.time_scale,
                                          te_scale=args.te_scale)
        model = _build_model(args.model, _parse_set(args.set))
        names = [n.strip() for n in args.params.split(",") if n.strip()]
        result = fit(model, data.t, data.te, names, segments=args.segments,
                     sigma=data.sigma, max_steps=args.max_steps, progress=True,
                     options=_integration(args))
    except ValueError as e:
        raise _UsageError(e)
    except RuntimeError as e:
        raise SystemExit(f"error: {e}")
    json_path, png_path = write_fit_report(result, args.out, data.t, data.te)
    for k, v in result.params.items():
        print(f"{k:>14s} = {v:.6g} ± {result.stderr[k]:.2g}")
    print(f"wrote {json_path} and {png_path}")
    return 0


def _cmd_lyapunov(args):
    _setup_jax()

    import numpy as np

    import gearjax as gj

    try:
        model = _build_model(args.model, _parse_set(args.set))
        opts = _integration(args)
        res = gj.lyapunov_spectrum(model, np.zeros(2), args.transient, args.periods,
                                   options=opts)
        # Sections every period of the excitation: z mesh periods for a Müller model with
        # pitch errors on z teeth, else one.
        every = int(getattr(model, "error_period", 1))
        sec = gj.poincare(model, np.zeros(2), -(-args.transient // every), 64, every=every,
                          options=opts)
        cls = gj.classify(np.asarray(sec.ys)[None], np.asarray(res.exponents)[None],
                          np.asarray(res.spread)[None])
    except ValueError as e:
        raise _UsageError(e)
    except RuntimeError as e:
        raise SystemExit(f"error: {e}")
    info = dict(exponents=np.asarray(res.exponents).tolist(),
                spread=np.asarray(res.spread).tolist(), sum=float(res.sum),
                minus_two_zeta=-2 * float(model.zeta),
                regime=gj.Regime(int(np.asarray(cls.code)[0])).name,
                period=int(np.asarray(cls.period)[0]) * every, section_every=every)
    _print_and_save(info, args.out, "lyapunov.json")
    return 0


def _add_orbit_options(p):
    p.add_argument("--model", default="sato")
    p.add_argument("--set", action="append", help="parameter name=value (repeatable)")
    p.add_argument("--periods", type=int, default=1, help="period of the orbit in mesh periods")
    p.add_argument("--segments", type=int, default=1, help="multiple-shooting segments")
    p.add_argument("--guess", default=None, help="initial guess x,v (default: simulate)")
    p.add_argument("--transient", type=int, default=200,
                   help="periods simulated for the default guess")
    p.add_argument("--solver", default=None, help=_SOLVER_HELP)
    p.add_argument("--rtol", type=float, default=None, help=f"rtol = atol ({_TOL_HELP})")


def build_parser():
    p = argparse.ArgumentParser(prog="gearjax", description=__doc__)
    p.add_argument("--no-compile-cache", action="store_true",
                   help="do not keep compiled programs on disk (default: JAX's persistent "
                        "compilation cache in $GEARJAX_CACHE_DIR or ~/.cache/gearjax/jax)")
    sub = p.add_subparsers(dest="command", required=True)
    pp = sub.add_parser("paper", help="reproduce the paper's figures (PNG + NPZ)")
    pp.add_argument("--out", default="figures", help="output directory")
    pp.add_argument("--transient", type=int, default=300, help="mesh periods of transient")
    pp.add_argument("--record", type=int, default=2000, help="Poincaré points per figure")
    pp.add_argument("--rtol", type=float, default=None, help=_TOL_HELP)
    pp.add_argument("--tol", "--atol", dest="tol", type=float, default=None,
                    help=f"atol (default: --rtol if given, else {_TOL_DEFAULT})")
    pp.add_argument("--phase", type=int, default=40,
                    help="mesh periods in the phase-plane and dynamic-load panels")
    pp.add_argument("--solver", default=None, help=_SOLVER_HELP)
    # Names only (importing gearjax here would start JAX before _setup_jax sets XLA_FLAGS).
    pp.add_argument("--cases", default=None,
                    help="comma-separated cases (default: all): fig1, fig2, fig3, fig4, sato6c, "
                         "constant_load (Sato); fig5, fig6, fig7, fig8, random_pitch (Müller)")
    pp.set_defaults(func=_cmd_paper)

    ps = sub.add_parser("sweep", help="Poincaré sections over a parameter range (NPZ + PNG)")
    ps.add_argument("--model", default="sato", help="sato or muller")
    ps.add_argument("--param", action="append", required=True,
                    help="swept parameter: name=start:stop:count or name=v1,v2,... (repeatable)")
    ps.add_argument("--set", action="append", help="fixed parameter name=value (repeatable)")
    ps.add_argument("--grid", action="store_true",
                    help="outer product of two --param ranges (a 2-D map) instead of pairs")
    ps.add_argument("--transient", type=int, default=300)
    ps.add_argument("--record", type=int, default=100)
    ps.add_argument("--every", type=int, default=1, help="mesh periods per section")
    ps.add_argument("--rtol", type=float, default=None, help=_TOL_HELP)
    ps.add_argument("--atol", type=float, default=None,
                    help=f"default: --rtol if given, else {_TOL_DEFAULT}")
    ps.add_argument("--solver", default=None, help=_SOLVER_HELP)
    ps.add_argument("--checkpoint", default=None, help="directory for resumable chunks")
    ps.add_argument("--lyapunov", action="store_true",
                    help="also compute each member's Lyapunov spectrum over the recorded periods")
    ps.add_argument("--classify", action="store_true",
                    help="classify each member (period p, quasi-periodic, chaotic)")
    ps.add_argument("--out", default="sweep_out")
    ps.set_defaults(func=_cmd_sweep)

    po = sub.add_parser("orbit", help="find a periodic orbit by shooting, with its multipliers")
    _add_orbit_options(po)
    po.add_argument("--out", default=None)
    po.set_defaults(func=_cmd_orbit)

    pc = sub.add_parser("continue", help="continue a periodic orbit in a parameter")
    _add_orbit_options(pc)
    pc.add_argument("--param", required=True, help="the continuation parameter, e.g. nu")
    pc.add_argument("--bounds", required=True, help="lo,hi")
    pc.add_argument("--step", type=float, default=0.01)
    pc.add_argument("--max-steps", type=int, default=200)
    pc.add_argument("--direction", type=int, default=1, choices=(-1, 1))
    pc.add_argument("--out", default="branch_out")
    pc.set_defaults(func=_cmd_continue)

    pf = sub.add_parser("fit", help="fit model parameters to a measured TE record (CSV t,te)")
    pf.add_argument("data", help="CSV with header and columns t, te (docs/data.md)")
    pf.add_argument("--model", default="sato")
    pf.add_argument("--set", action="append", help="fixed parameter / initial guess name=value")
    pf.add_argument("--params", default="zeta,eta", help="comma-separated fitted parameters")
    pf.add_argument("--segments", type=int, default=1, help="multiple-shooting segments")
    pf.add_argument("--time-scale", type=float, default=None,
                    help="seconds per dimensionless time unit (physical data)")
    pf.add_argument("--te-scale", type=float, default=None,
                    help="length scale of te (physical data)")
    pf.add_argument("--max-steps", type=int, default=100)
    pf.add_argument("--solver", default=None, help=_SOLVER_HELP)
    pf.add_argument("--rtol", type=float, default=None, help=f"rtol = atol ({_TOL_HELP})")
    pf.add_argument("--out", default="fit_out")
    pf.set_defaults(func=_cmd_fit)

    pl = sub.add_parser("lyapunov", help="Lyapunov spectrum and regime of one parameter set")
    pl.add_argument("--model", default="sato")
    pl.add_argument("--set", action="append", help="parameter name=value (repeatable)")
    pl.add_argument("--transient", type=int, default=300)
    pl.add_argument("--periods", type=int, default=2000)
    pl.add_argument("--solver", default=None, help=_SOLVER_HELP)
    pl.add_argument("--rtol", type=float, default=None, help=f"rtol = atol ({_TOL_HELP})")
    pl.add_argument("--out", default=None)
    pl.set_defaults(func=_cmd_lyapunov)
    return p


def main(argv=None):
    global _COMPILE_CACHE
    args = build_parser().parse_args(argv)
    _COMPILE_CACHE = not args.no_compile_cache
    try:
        return args.func(args)
    except _UsageError as e:
        print(f"gearjax {args.command}: error: {e}", file=sys.stderr)
        raise


if __name__ == "__main__":
    sys.exit(main())
