"""What bearing clearances do to the paper's chaos: regime maps of the gear pair on bearings.

    python experiments/bearing_regime_map.py                      # 41 nu x 9 clearances
    python experiments/bearing_regime_map.py --n-nu 21 --n-c 4    # a small run (~1 min)
    python experiments/bearing_regime_map.py --checkpoint ck/     # resumable (its time then
    #                                                              covers only new chunks)

The Fig. 1 mesh parameters of the paper (zeta 0.08, B 3.5, B0 1, eta 7, trapezoidal law,
contact ratio 1.5) on flexible bearings (`gearjax.GearBearingModel`, docs/models.md §3:
mu_p = mu_g = 1, kappa_p = kappa_g = `--kappa`, zeta_p = zeta_g = 0.05) with the same radial
clearance `c = eta_p = eta_g` in both bearings, over nu in [1, 3]. Every member starts at rest
and runs 300 transient mesh periods, then 300 periods with tangents: the six Lyapunov exponents
and the classification of the Poincare points (`gearjax.sweep(..., lyapunov=True,
classify=True)`, lane engine, Tsit5 at rtol = atol = 1e-9). The same nu line of the Sato model
(rigid bearings, the paper's model) is run alongside, and so is the bearing model with stiff
bearings (kappa = 100, no clearance), which should mostly agree with it.

Writes docs/bearing_regime_map.png (the regime map and the largest exponent over (nu, c), with
the Sato line above), docs/bearing_bifurcation.png (the Poincare points against nu),
docs/bearing_regime_map.json (every member's regime, period and lambda_1)
and docs/bearing_regime_map.md (the measured fractions).
"""

import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402

MESH = dict(zeta=0.08, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal", contact_ratio=1.5)
BEARINGS = dict(mu_p=1.0, mu_g=1.0, zeta_p=0.05, zeta_g=0.05)
DOCS = os.path.join(os.path.dirname(__file__), "..", "docs")


def run(model, params, n_state, args, checkpoint=None):
    return gj.sweep(model, params, np.zeros(n_state), args.transient, args.periods,
                    solver=diffrax.Tsit5(), rtol=1e-9, atol=1e-9, lyapunov=True,
                    classify=True, max_period=16, progress=False, warn_failed=False,
                    checkpoint=checkpoint)


def regime_names(res):
    out = []
    for code, period in zip(res.regime, res.period):
        name = gj.Regime(int(code)).name.lower()
        out.append(f"{name} {int(period)}" if period else name)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n-nu", type=int, default=41, help="values of nu in [1, 3]")
    ap.add_argument("--n-c", type=int, default=9, help="clearances in [0, --c-max]")
    ap.add_argument("--c-max", type=float, default=2.0, help="largest bearing clearance")
    ap.add_argument("--kappa", type=float, default=5.0, help="bearing stiffness ratio")
    ap.add_argument("--transient", type=int, default=300)
    ap.add_argument("--periods", type=int, default=300)
    ap.add_argument("--checkpoint", default=None, help="directory for resumable chunks")
    ap.add_argument("--out", default=DOCS, help="where the PNG, JSON and MD go")
    ap.add_argument("--md-only", action="store_true",
                    help="rewrite the MD from the JSON already in --out (no integration)")
    args = ap.parse_args(argv)
    if args.md_only:
        with open(os.path.join(args.out, "bearing_regime_map.json")) as f:
            s = json.load(f)
        args.kappa, args.c_max = s["case"]["kappa"], s["case"]["clearances"][-1]
        args.transient, args.periods = s["case"]["transient"], s["case"]["periods"]
        write_md(s, args, os.path.join(args.out, "bearing_regime_map.md"))
        return

    nus = np.linspace(1.0, 3.0, args.n_nu)
    cs = np.linspace(0.0, args.c_max, args.n_c)
    NU, C = np.meshgrid(nus, cs, indexing="ij")
    t = time.perf_counter()
    sato = run(gj.SatoModel(nu=1.5, **MESH), {"nu": nus}, 2, args)
    t_sato = time.perf_counter() - t
    stiff = run(gj.GearBearingModel(nu=1.5, **MESH, **BEARINGS, kappa_p=1e2, kappa_g=1e2),
                {"nu": nus}, 6, args)
    base = gj.GearBearingModel(nu=1.5, **MESH, **BEARINGS, kappa_p=args.kappa,
                               kappa_g=args.kappa)
    t = time.perf_counter()
    ck = None if args.checkpoint is None else os.path.join(args.checkpoint, "map")
    res = run(base, {"nu": NU.ravel(), "eta_p": C.ravel(), "eta_g": C.ravel()}, 6, args, ck)
    t_map = time.perf_counter() - t

    chaotic = gj.Regime.CHAOTIC
    reg = res.regime.reshape(NU.shape)
    lam = res.exponents[:, 0].reshape(NU.shape)
    rows = []
    for j, c in enumerate(cs):
        col = reg[:, j]
        rows.append(dict(
            clearance=float(c), chaotic=int((col == chaotic).sum()),
            periodic=int((col == gj.Regime.PERIODIC).sum()),
            same_as_sato=int((col == sato.regime).sum()),
            failed=int((col == gj.Regime.FAILED).sum()),
            max_lambda1=float(np.nanmax(lam[:, j]))))
    # The Lyapunov sum is the damping trace (docs/models.md §3): a check on every member.
    trace = -2 * MESH["zeta"] - 2 * (BEARINGS["zeta_p"] + MESH["zeta"]) / BEARINGS["mu_p"] \
        - 2 * (BEARINGS["zeta_g"] + MESH["zeta"]) / BEARINGS["mu_g"]
    ok = res.status == 0
    sum_err = float(np.max(np.abs(res.exponents[ok].sum(axis=1) - trace)))
    stiff_same = int((stiff.regime == sato.regime).sum())
    summary = dict(
        case=dict(mesh=MESH, bearings=BEARINGS, kappa=args.kappa, nu=[1.0, 3.0],
                  n_nu=args.n_nu, clearances=cs.tolist(), transient=args.transient,
                  periods=args.periods, solver="Tsit5", tol=1e-9),
        sato=dict(chaotic=int((sato.regime == chaotic).sum()),
                  periodic=int((sato.regime == gj.Regime.PERIODIC).sum()),
                  regimes=regime_names(sato), lambda1=sato.exponents[:, 0].tolist()),
        stiff_bearings=dict(kappa=1e2, same_as_sato=stiff_same,
                            chaotic=int((stiff.regime == chaotic).sum())),
        rows=rows, lyapunov_sum_max_error=sum_err, damping_trace=trace,
        members=int(res.status.size), failed=int((~ok).sum()),
        seconds=dict(sato_line=t_sato, map=t_map),
        regimes=regime_names(res), lambda1=res.exponents[:, 0].tolist(),
        provenance=res.provenance)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "bearing_regime_map.json"), "w") as f:
        json.dump(summary, f, indent=1, default=float)
    draw(nus, cs, sato, res, args, os.path.join(args.out, "bearing_regime_map.png"))
    draw_bifurcation(nus, cs, sato, res, args, os.path.join(args.out,
                                                             "bearing_bifurcation.png"))
    write_md(summary, args, os.path.join(args.out, "bearing_regime_map.md"))
    print(json.dumps({k: summary[k] for k in ("rows", "sato", "stiff_bearings",
                                              "lyapunov_sum_max_error", "seconds")},
                     default=float)[:3000])


def draw(nus, cs, sato, res, args, path):
    import jax.numpy as jnp
    from matplotlib.figure import Figure

    from gearjax._classify import RegimeMap

    fig = Figure(figsize=(15, 7.5), layout="constrained")
    axes = fig.subplots(2, 2, height_ratios=[1, 5], sharex="col")
    ext = np.concatenate([[cs[0] - 0.5 * (cs[1] - cs[0])], 0.5 * (cs[1:] + cs[:-1]),
                          [cs[-1] + 0.5 * (cs[-1] - cs[-2])]])
    dn = 0.5 * (nus[1] - nus[0])
    rm = RegimeMap({"nu": jnp.asarray(res.params["nu"]), "eta_p": jnp.asarray(
        res.params["eta_p"])}, jnp.asarray(res.regime), jnp.asarray(res.period),
        jnp.zeros(res.regime.shape), jnp.asarray(res.exponents), jnp.asarray(res.spread),
        jnp.asarray(res.status), jnp.asarray(res.ys), ("nu", "eta_p"))
    gj.plot_regime_map(rm, ax=axes[1, 0], title=None)
    axes[1, 0].set_ylabel(r"bearing clearance $\eta_p = \eta_g$")
    srm = RegimeMap({"nu": jnp.asarray(nus)}, jnp.asarray(sato.regime),
                    jnp.asarray(sato.period), jnp.zeros(sato.regime.shape),
                    jnp.asarray(sato.exponents), jnp.asarray(sato.spread),
                    jnp.asarray(sato.status), jnp.asarray(sato.ys), ("nu",))
    gj.plot_regime_map(srm, ax=axes[0, 0], title="Sato model (rigid bearings): regime over ν",
                       legend=False)
    lam = res.exponents[:, 0].reshape(len(nus), len(cs))
    im = axes[1, 1].pcolormesh(np.append(nus - dn, nus[-1] + dn), ext, lam.T, cmap="coolwarm",
                               vmin=-0.12, vmax=0.12)
    fig.colorbar(im, ax=axes[1, 1], label=r"largest Lyapunov exponent $\lambda_1$")
    axes[1, 1].set_xlabel(r"$\nu$")
    axes[1, 1].set_ylabel(r"bearing clearance $\eta_p = \eta_g$")
    axes[0, 1].plot(nus, sato.exponents[:, 0], "k.-", ms=3)
    axes[0, 1].axhline(0, color="grey", lw=0.5)
    axes[0, 1].set_ylabel(r"Sato $\lambda_1$")
    fig.suptitle(f"Gear pair on bearings (κ = {args.kappa:g}, μ = 1, ζ_b = 0.05) at the Fig. 1 "
                 f"mesh set: {args.transient} + {args.periods} periods, Tsit5 at 1e-9")
    fig.savefig(path, dpi=80)


def _intervals(nus, mask):
    """The nu intervals where `mask` holds, as text ("1.6-1.9, 2.2")."""
    out, i = [], 0
    while i < len(nus):
        if mask[i]:
            j = i
            while j + 1 < len(nus) and mask[j + 1]:
                j += 1
            out.append(f"{nus[i]:.2f}" if i == j else f"{nus[i]:.2f}-{nus[j]:.2f}")
            i = j + 1
        else:
            i += 1
    return ", ".join(out) or "none"


def draw_bifurcation(nus, cs, sato, res, args, path):
    """Bifurcation diagrams in nu (the transmission error x on the Poincare section) of the
    Sato model and of the bearing model at three clearances."""
    from matplotlib.figure import Figure

    picks = sorted({0, len(cs) // 4, len(cs) - 1})
    fig = Figure(figsize=(11, 2.4 * (len(picks) + 1)), layout="constrained")
    axes = fig.subplots(len(picks) + 1, 1, sharex=True)
    ys = res.ys.reshape(len(nus), len(cs), res.ys.shape[1], -1)
    rows = [("Sato model (rigid bearings)", sato.ys)] + [
        (f"bearings, clearance c = {cs[j]:.3g}", ys[:, j]) for j in picks]
    for ax, (label, pts) in zip(axes, rows):
        for i, nu in enumerate(nus):
            ax.plot(np.full(pts.shape[1], nu), pts[i, :, 0], ",", color="k")
        ax.set_ylabel("x on the section")
        ax.set_title(label, fontsize=10)
    axes[-1].set_xlabel(r"$\nu$")
    fig.suptitle(f"Poincaré points of the last {args.periods} periods, Fig. 1 mesh set, "
                 f"κ = {args.kappa:g}")
    fig.savefig(path, dpi=80)


def write_md(s, args, path):
    n_nu, cs = s["case"]["n_nu"], s["case"]["clearances"]
    nus = np.linspace(s["case"]["nu"][0], s["case"]["nu"][1], n_nu)
    reg = np.array(s["regimes"]).reshape(n_nu, len(cs))
    sato_chaos = np.array([r == "chaotic" for r in s["sato"]["regimes"]])
    sato_p1 = np.array([r == "periodic 1" for r in s["sato"]["regimes"]])
    most = max(s["rows"], key=lambda r: r["chaotic"])
    change = [
        "**What the bearing clearances change, measured.** The Sato model is chaotic at "
        f"{s['sato']['chaotic']} of {n_nu} values of ν (ν = {_intervals(nus, sato_chaos)}). "
        f"On bearings without clearance (c = 0) the bearing model is chaotic at "
        f"{s['rows'][0]['chaotic']} (ν = {_intervals(nus, reg[:, 0] == 'chaotic')}). "
        f"With a clearance the chaotic set grows: {s['rows'][1]['chaotic']} values at "
        f"c = {cs[1]:.3g}, and {most['chaotic']} of {n_nu} at c = {most['clearance']:.3g} "
        f"(ν = {_intervals(nus, reg[:, cs.index(most['clearance'])] == 'chaotic')}), "
        f"{int(np.sum((reg[:, cs.index(most['clearance'])] == 'chaotic') & sato_p1))} of them "
        "where the Sato model has a period-1 orbit; the largest exponent rises from "
        f"{s['rows'][0]['max_lambda1']:.3f} to {max(r['max_lambda1'] for r in s['rows']):.3f}. "
        "So at this mesh set clearances in the bearings open a second, wider chaotic region "
        "at higher mesh frequency: a gear pair whose rigid-bearing model is periodic there "
        "is chaotic once its bearings have clearance.",
        "",
    ]
    lines = [
        "# Bearing clearances and the paper's chaos (`experiments/bearing_regime_map.py`)",
        "",
        "The Fig. 1 mesh set (ζ 0.08, B 3.5, B0 1, η 7, trapezoidal, ε 1.5) on flexible "
        f"bearings (`gearjax.GearBearingModel`, docs/models.md §3): κ_p = κ_g = {args.kappa:g}, "
        "μ_p = μ_g = 1, ζ_p = ζ_g = 0.05, the same radial clearance c in both bearings; "
        f"{s['case']['n_nu']} values of ν in [1, 3] × {len(s['case']['clearances'])} "
        f"clearances in [0, {args.c_max:g}]; from rest, {args.transient} transient + "
        f"{args.periods} periods with the six Lyapunov exponents and `classify`; Tsit5 at 1e-9 "
        f"on the lane engine. {s['members']} members, {s['failed']} failed; "
        f"{s['seconds']['map']:.0f} s for the map on this machine.",
        "",
        "![regime map](bearing_regime_map.png)",
        "",
        "![bifurcation diagrams](bearing_bifurcation.png)",
        "",
        "(The bifurcation diagrams draw x, the rotation coordinate: x = δ − u_p + u_g holds the "
        "bearings' static offsets, B0/κ + c each, so the diagrams of larger clearances sit "
        "higher.)",
        "",
        "| clearance c | chaotic | periodic | regime as the Sato model's at the same ν | "
        "max λ1 |",
        "|---:|---:|---:|---:|---:|",
    ]
    for r in s["rows"]:
        lines.append(f"| {r['clearance']:.3g} | {r['chaotic']} | {r['periodic']} | "
                     f"{r['same_as_sato']} of {s['case']['n_nu']} | {r['max_lambda1']:.3g} |")
    lines += [
        "",
        f"The Sato model on the same ν line: {s['sato']['chaotic']} chaotic, "
        f"{s['sato']['periodic']} periodic of {s['case']['n_nu']}. With stiff bearings "
        f"(κ = 100, no clearance) the bearing model's regime equals the Sato model's at "
        f"{s['stiff_bearings']['same_as_sato']} of {s['case']['n_nu']} values of ν. The six "
        f"exponents of every member sum to the damping trace {s['damping_trace']:.3f} within "
        f"{s['lyapunov_sum_max_error']:.1e}.",
        "",
    ] + change
    with open(path, "w") as f:
        f.write("\n".join(lines))


if __name__ == "__main__":
    main()
