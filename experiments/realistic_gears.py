"""The paper's conclusion tested: do spur gears built to ISO 6336 / ISO 1328 show chaos?

Dyk, Krupa and Osiński (1994) conclude that chaos needs parameters unlike real constructions
(damping, manufacturing errors, backlash, speed, excitation), so that gears designed to ISO or
DIN should show none. This experiment measures it. It takes two spur pairs,

- `small`: z = 20/40, m_n = 4 mm, b = 40 mm (the worked example of `docs/physical.md`);
- `large`: z = 17/103, m_n = 8 mm, b = 100 mm, x1 = 0.145 (the ISO/TR 6336-30 pair, spur),

and samples, for each, `--members` points (fixed seed) uniformly over the ranges a designer
meets:

- speed ratio N = n1/n_E1 in 0.1 - 2.0 (ISO 6336-1 §6.5: subcritical < 0.85, main
  resonance 0.85 - 1.15, supercritical > 1.5);
- line load F_t/b in 50 - 500 N/mm, log-uniform (light to heavy industrial spur gears);
- normal backlash j_bn in 0.5 - 3 x j_bn,min, ISO/TR 10064-2:
  j_bn,min = (2/3)(0.06 + 0.0005 a_w + 0.03 m_n) mm;
- damping ratio ζ in 0.03 - 0.17 (the brief's realistic range);
- accuracy grade Q in 3 - 10 (ISO 1328-1:1995); the TE amplitude is f_pb = f_pt cos α_t.

Each point is mapped to the dimensionless Sato model (trapezoidal law, `SpurGearPair.
to_sato_model`), and `gearjax.sweep(..., lyapunov=True, classify=True)` gives its Lyapunov
spectrum over the recorded periods, its regime, and its contact switches. Members with contact
switches are then simulated over 20 mesh periods to see whether the teeth separate (x < 0) and
whether the back flanks touch (x <= -η). For contrast the same pipeline runs the paper's own
chaotic set (Sato's Fig. 6c: ζ = 0.02, ν = 1.5, B = 3.5, η = 7) and reports which physical
values it would need for the small pair.

Writes `docs/realistic_gears.md`, `docs/realistic_gears.json` (read by
`experiments/paper_claims.py`) and `realistic_gears.png` (regimes over N and grade) to `--out`.

    python experiments/realistic_gears.py                      # full size (~20-30 min, 2 cores)
    python experiments/realistic_gears.py --members 16 --transient 20 --record 40 --out /tmp/rg
"""

import argparse
import dataclasses
import json
import math
import os
import pathlib
import sys
import time
import warnings

# One host device per core: `gearjax.sweep` shards the batch over them.
os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count()}")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
PAIRS = {
    "small": dict(z1=20, z2=40, m_n=4.0, b=40.0),
    "large": dict(z1=17, z2=103, m_n=8.0, b=100.0, x1=0.145),
}
RANGES = dict(N=(0.1, 2.0), line_load=(50.0, 500.0), backlash_factor=(0.5, 3.0),
              zeta=(0.03, 0.17), quality=(3, 10))
TOL = 1e-9


def backlash_min(pair) -> float:
    """ISO/TR 10064-2 minimum normal backlash [µm] for the pair's centre distance and module."""
    return (2.0 / 3.0) * (0.06 + 0.0005 * pair.working_centre_distance + 0.03 * pair.m_n) * 1e3


def sample(name, n, rng):
    """`n` physical pairs of geometry `name` drawn over RANGES; returns (pairs, table)."""
    geo = PAIRS[name]
    ref = gj.SpurGearPair(**geo, T1=100.0, n1=1000.0)
    d1 = ref.reference_diameters[0]
    N = rng.uniform(*RANGES["N"], n)
    w = np.exp(rng.uniform(*np.log(RANGES["line_load"]), n))
    jf = rng.uniform(*RANGES["backlash_factor"], n)
    zeta = rng.uniform(*RANGES["zeta"], n)
    q = rng.integers(RANGES["quality"][0], RANGES["quality"][1] + 1, n)
    jmin = backlash_min(ref)
    pairs, rows = [], []
    for i in range(n):
        T1 = w[i] * geo["b"] * d1 / 2000.0
        loaded = gj.SpurGearPair(**geo, T1=T1, n1=1000.0, zeta=float(zeta[i]),
                                 backlash=float(jf[i] * jmin), quality=int(q[i]))
        # ISO 6336-1's resonance speed n_E1: the mesh frequency equals the natural frequency
        pair = dataclasses.replace(loaded, n1=float(N[i] * loaded.resonance_speed))
        v = math.pi * d1 * 1e-3 * pair.n1 / 60.0
        pairs.append(pair)
        rows.append(dict(N=float(N[i]), line_load=float(w[i]), backlash=float(jf[i] * jmin),
                         zeta_phys=float(zeta[i]), quality=int(q[i]), n1=pair.n1, v=v,
                         delta_st_um=pair.delta_st * 1e6, te_um=pair.transmission_error))
    return pairs, rows


def check_contacts(model, y0, t0, n_periods=20, spp=64):
    """Whether the teeth separate (zero mesh force: free flight in the backlash) and whether the
    back flanks touch (negative dynamic load) over a run of `n_periods` mesh periods."""
    T = float(model.period)
    ts = t0 + np.arange(n_periods * spp + 1) * (T / spp)
    sol = gj.simulate(model, y0, float(ts[-1]), ts=ts, t0=t0, rtol=TOL, atol=TOL,
                      solver=diffrax.Tsit5(), throw=False)
    if not bool(sol.ok):
        return None, None
    load = np.asarray(gj.dynamic_load(model, sol.ts, sol.ys))
    return bool(np.any(load == 0.0)), bool(np.any(load < 0.0))


def _models_of(pairs, kind, seed):
    """(base model, swept params, member builder, sections every) for one pair geometry."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # helical warnings do not apply: spur pairs
        if kind == "sato":
            dims = [p.to_dimensionless("trapezoidal") for p in pairs]
            models = None
        else:
            # Per-tooth pitch errors on the pinion from the grade (one fixed random pattern,
            # scaled by each point's f_pb / delta_ref), no harmonic excitation.
            key = jax.random.key(seed)
            models = [p.to_muller_model(key=key, teeth=p.z1) for p in pairs]
            dims = [p.to_dimensionless("rectangular") for p in pairs]
    eps = dims[0]["contact_ratio"]
    names = ("zeta", "nu", "B", "eta")
    params = {k: np.array([d[k] for d in dims]) for k in names}
    if kind == "sato":
        base = gj.SatoModel(zeta=0.05, nu=1.0, B=0.0, B0=1.0, eta=10.0, contact_ratio=eps,
                            stiffness="trapezoidal")

        def member(i):
            return gj.SatoModel(**{k: float(params[k][i]) for k in names}, B0=1.0,
                                contact_ratio=eps, stiffness="trapezoidal")
        return base, params, member, 1, eps
    params["B"] = np.zeros(len(pairs))
    params["pitch_errors"] = np.stack([np.asarray(m.pitch_errors) for m in models])
    return models[0], params, lambda i: models[i], models[0].error_period, eps


def run_pairs(name, pairs, rows, args, kind="sato"):
    base, params, member_model, every, eps = _models_of(pairs, kind, args.seed)
    # Sections every `every` mesh periods (the Müller model's pitch errors repeat every z1
    # periods); about the same number of mesh periods as the Sato runs.
    n_tr = -(-args.transient // every)
    n_rec = max(-(-args.record // every), 8)
    # Members sorted by nu (the step count per period grows like 1/nu) so that each vmapped
    # chunk holds members of similar cost; results are put back in sampling order.
    order = np.argsort(params["nu"])
    t0 = time.perf_counter()
    res = gj.sweep(base, {k: v[order] for k, v in params.items()}, np.zeros(2), n_tr, n_rec,
                   every=every, rtol=TOL, atol=TOL, solver=diffrax.Tsit5(), lyapunov=True,
                   n_blocks=args.blocks, classify=True, max_period=min(16, n_rec // 2),
                   progress=args.progress, max_steps=400_000, warn_failed=False,
                   chunk_size=32 * len(jax.devices()))
    seconds = time.perf_counter() - t0
    inverse = np.argsort(order)
    for field in ("ts", "ys", "status", "num_steps", "num_events", "exponents", "spread",
                  "regime", "period"):
        setattr(res, field, getattr(res, field)[inverse])
    separated = np.zeros(len(pairs), dtype=object)
    back = np.zeros(len(pairs), dtype=object)
    for i in range(len(pairs)):
        if not res.ok[i]:
            separated[i] = back[i] = None
        elif res.num_events[i] == 0:
            separated[i] = back[i] = False
        else:
            separated[i], back[i] = check_contacts(member_model(i), res.ys[i, -1],
                                                   float(res.ts[i, -1]))
    members = []
    for i, row in enumerate(rows):
        members.append(dict(
            row, **{k: float(params[k][i]) for k in ("zeta", "nu", "B", "eta")},
            ok=bool(res.ok[i]),
            lambda1=float(res.exponents[i, 0]), spread1=float(res.spread[i, 0]),
            regime=gj.Regime(int(res.regime[i])).name.lower(), period=int(res.period[i]),
            contact_switches=int(res.num_events[i]), separation=separated[i],
            back_flank=back[i],
        ))
    return dict(pair=name, model=kind, geometry=PAIRS[name], contact_ratio=eps,
                members=members, every=int(every), seconds=seconds,
                sum_error=float(np.nanmax(np.abs(res.exponents.sum(axis=1)
                                                 + 2 * params["zeta"]))))


def paper_set_in_physical_terms():
    """The paper's chaotic set (Sato Fig. 6c) expressed for the small pair."""
    pair = gj.SpurGearPair(**PAIRS["small"], T1=200.0, n1=6000.0, zeta=0.07)
    s = pair.scales("trapezoidal")
    zeta_dl, nu, B, eta = 0.02, 1.5, 3.5, 7.0
    zeta_phys = zeta_dl / math.sqrt(s["mean_stiffness"])
    n1 = nu * s["omega_ref"] * 60 / (2 * math.pi * pair.z1)
    d1 = pair.reference_diameters[0]
    te = B / (nu * math.sqrt(nu * nu + 4 * zeta_dl ** 2)) * s["delta_ref"] * 1e6
    return dict(zeta_phys=zeta_phys, n1=n1, v=math.pi * d1 * 1e-3 * n1 / 60,
                N=n1 / (pair.omega_n * 60 / (2 * math.pi * pair.z1)), te_um=te,
                te_over_delta_st=te / (pair.delta_st * 1e6),
                backlash_um=eta * s["delta_ref"] * 1e6 * math.cos(pair.beta_b),
                line_load=pair.line_load, delta_ref_um=s["delta_ref"] * 1e6)


def paper_set_measured(args):
    model = gj.SatoModel(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0, stiffness="trapezoidal")
    res = gj.sweep(model, {"zeta": np.array([0.02])}, np.zeros(2), args.transient, args.record,
                   rtol=TOL, atol=TOL, solver=diffrax.Tsit5(), lyapunov=True,
                   n_blocks=args.blocks, classify=True, max_period=min(16, args.record // 2),
                   progress=False, warn_failed=False)
    return dict(lambda1=float(res.exponents[0, 0]), spread1=float(res.spread[0, 0]),
                regime=gj.Regime(int(res.regime[0])).name.lower())


def plot(results, path):
    cols = len({r["pair"] for r in results})
    rows = -(-len(results) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, 5 * rows), squeeze=False)
    style = {"periodic": ("o", "C0"), "chaotic": ("*", "C3"), "quasiperiodic": ("s", "C2"),
             "unresolved": ("^", "0.5"), "failed": ("x", "k")}
    for ax, r in zip(axes.reshape(-1), results):
        for regime, (marker, colour) in style.items():
            ms = [m for m in r["members"] if m["regime"] == regime]
            if not ms:
                continue
            ax.scatter([m["N"] for m in ms], [m["quality"] + 0.25 * (m["zeta_phys"] - 0.1) / 0.07
                                              for m in ms],
                       marker=marker, color=colour, s=60 if regime == "chaotic" else 14,
                       label=f"{regime} ({len(ms)})", alpha=0.8)
        bf = [m for m in r["members"] if m["back_flank"]]
        if bf:
            ax.scatter([m["N"] for m in bf], [m["quality"] for m in bf], facecolors="none",
                       edgecolors="k", s=90, label=f"back-flank contact ({len(bf)})")
        ax.axvspan(0.85, 1.15, color="0.9", zorder=0, label="ISO main resonance")
        ax.set(xlabel="speed ratio N = n1 / n_E1", ylabel="accuracy grade Q (jittered by ζ)",
               title=f"{r['model']}, {r['pair']} pair (ε = {r['contact_ratio']:.3f}): regimes")
        ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


MODEL_LABELS = {
    "sato": "Sato model (trapezoidal law), the grade as a harmonic TE at mesh frequency",
    "muller": "Müller model (palisade, rectangular stiffness), the grade as per-tooth pitch "
              "errors on the pinion (no harmonic)",
}
V_BINS = ((0, 20), (20, 40), (40, 80), (80, 1e9))


def _v_label(lo, hi):
    return f"v >= {lo} m/s" if hi > 1e8 else f"{lo} <= v < {hi} m/s"


def summarise_model(results, kind, args):
    ms = [m for r in results if r["model"] == kind for m in r["members"]]
    if not ms:
        return []
    chaotic = [m for m in ms if m["regime"] == "chaotic"]
    back = [m for m in ms if m["back_flank"]]
    sep = [m for m in ms if m["separation"]]
    failed = [m for m in ms if not m["ok"]]
    lines = [f"**{MODEL_LABELS[kind]}.** Of {len(ms)} realistic operating points "
             f"({len({r['pair'] for r in results if r['model'] == kind})} pairs, about "
             f"{args.transient} transient + {args.record} measured mesh periods each, tol "
             f"{TOL:g}), **{len(chaotic)} are chaotic** (λ1 above max(3 s.e., 1e-3)), "
             f"{len(sep)} show tooth separation and {len(back)} back-flank contact; "
             f"{len(failed)} solves failed."]
    if chaotic:
        parts = []
        for lo, hi in V_BINS:
            inside = [m for m in ms if lo <= m["v"] < hi]
            parts.append(f"{_v_label(lo, hi)}: {sum(m in chaotic for m in inside)} of "
                         f"{len(inside)}")
        outside = sum(not 0.85 <= m["N"] <= 1.15 for m in chaotic)
        lines.append(
            f"The chaotic points lie at N = {min(m['N'] for m in chaotic):.2f}-"
            f"{max(m['N'] for m in chaotic):.2f} ({outside} outside ISO 6336's main resonance "
            f"range 0.85-1.15), grades {sorted({m['quality'] for m in chaotic})}, damping "
            f"{min(m['zeta_phys'] for m in chaotic):.3f}-"
            f"{max(m['zeta_phys'] for m in chaotic):.3f}. By pitch-line velocity: "
            f"{'; '.join(parts)}; the slowest chaotic point runs at "
            f"v = {min(m['v'] for m in chaotic):.1f} m/s.")
    else:
        lines.append("No sampled point is chaotic.")
    if sep:
        lines.append(
            f"Tooth separation appears at N = {min(m['N'] for m in sep):.2f}-"
            f"{max(m['N'] for m in sep):.2f}, v >= {min(m['v'] for m in sep):.1f} m/s.")
    return lines


def summarise(results, paper_phys, paper_meas, args):
    lines = []
    for kind in MODEL_LABELS:
        part = summarise_model(results, kind, args)
        if part:
            lines += [" ".join(part), ""]
    lines.append(
        "Speed and grade were sampled independently: a designer would not pair the highest "
        "speeds with the coarsest grades; the tables below let the reader apply such a rule. "
        "The paper's conclusion is for spur gears at 'relatively small tangential velocities'.")
    lines.append("")
    lines.append(
        f"For contrast, the paper's chaotic set (ζ = 0.02, ν = 1.5, B = 3.5, η = 7) measures "
        f"λ1 = {paper_meas['lambda1']:+.4f} ± {paper_meas['spread1']:.4f} "
        f"({paper_meas['regime']}); on the small pair it would need ζ = "
        f"{paper_phys['zeta_phys']:.3f} (below the 0.03-0.17 range), N = {paper_phys['N']:.2f} "
        f"(v = {paper_phys['v']:.0f} m/s at the pitch circle), a transmission error of "
        f"{paper_phys['te_um']:.1f} µm = {paper_phys['te_over_delta_st']:.2f} static deflections "
        f"at {paper_phys['line_load']:.0f} N/mm, and a normal backlash of "
        f"{paper_phys['backlash_um']:.0f} µm.")
    return lines


def write_markdown(results, paper_phys, paper_meas, summary, args, path):
    lines = ["# Realistic spur gears: chaos and back-flank impacts measured", "",
             "Written by `python experiments/realistic_gears.py` "
             f"(seed {args.seed}, {args.members} points per pair). Every number was measured by "
             "that run.", "", "## Result", "", *summary, "",
             "![regimes over speed ratio and grade](realistic_gears.png)", "", "## Ranges", "",
             "| quantity | range |", "|---|---|",
             f"| speed ratio N = n1/n_E1 | {RANGES['N'][0]} - {RANGES['N'][1]} |",
             f"| line load F_t/b [N/mm] | {RANGES['line_load'][0]:g} - "
             f"{RANGES['line_load'][1]:g} (log-uniform) |",
             f"| normal backlash / j_bn,min (ISO/TR 10064-2) | {RANGES['backlash_factor'][0]} - "
             f"{RANGES['backlash_factor'][1]} |",
             f"| damping ratio ζ | {RANGES['zeta'][0]} - {RANGES['zeta'][1]} |",
             f"| ISO 1328-1 grade Q | {RANGES['quality'][0]} - {RANGES['quality'][1]} |",
             "", "## Per pair", "",
             "| model | pair | ε | points | periodic | chaotic | quasi-periodic | unresolved | "
             "failed | separation | back flank | max λ1 | sweep time [s] | max sum error |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        ms = r["members"]
        count = {k: sum(m["regime"] == k for m in ms) for k in
                 ("periodic", "chaotic", "quasiperiodic", "unresolved", "failed")}
        lam = max((m["lambda1"] for m in ms if m["ok"]), default=float("nan"))
        lines.append(
            f"| {r['model']} | {r['pair']} | {r['contact_ratio']:.3f} | {len(ms)} | "
            f"{count['periodic']} | "
            f"{count['chaotic']} | {count['quasiperiodic']} | {count['unresolved']} | "
            f"{count['failed']} | {sum(bool(m['separation']) for m in ms)} | "
            f"{sum(bool(m['back_flank']) for m in ms)} | {lam:+.4f} | {r['seconds']:.0f} | "
            f"{r['sum_error']:.1e} |")
    for kind in MODEL_LABELS:
        every = [m for r in results if r["model"] == kind for m in r["members"]]
        if not every:
            continue
        lines += ["", f"## {kind}: chaotic points / all points, by grade and pitch-line velocity",
                  "", "| grade Q | " + " | ".join(_v_label(lo, hi) for lo, hi in V_BINS) + " |",
                  "|---|" + "---|" * len(V_BINS)]
        for q in range(RANGES["quality"][0], RANGES["quality"][1] + 1):
            cells = []
            for lo, hi in V_BINS:
                inside = [m for m in every if m["quality"] == q and lo <= m["v"] < hi]
                cells.append(f"{sum(m['regime'] == 'chaotic' for m in inside)} / {len(inside)}")
            lines.append(f"| {q} | " + " | ".join(cells) + " |")
    flagged = [(f"{r['model']}, {r['pair']}", m) for r in results for m in r["members"]
               if m["regime"] in ("chaotic", "quasiperiodic") or m["back_flank"]]
    if flagged:
        lines += ["", "## Points that are chaotic, quasi-periodic or touch the back flank", "",
                  "| model, pair | N | v [m/s] | F_t/b [N/mm] | Q | TE [µm] | δ_st [µm] | ζ | "
                  "j_bn [µm] | ν | B | η | λ1 ± s.e. | regime | back flank |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for pair, m in sorted(flagged, key=lambda pm: -pm[1]["lambda1"]):
            lines.append(
                f"| {pair} | {m['N']:.3f} | {m['v']:.1f} | {m['line_load']:.0f} | "
                f"{m['quality']} | {m['te_um']:.1f} | {m['delta_st_um']:.1f} | "
                f"{m['zeta_phys']:.3f} | {m['backlash']:.0f} | {m['nu']:.3f} | {m['B']:.3f} | "
                f"{m['eta']:.1f} | {m['lambda1']:+.4f} ± {m['spread1']:.4f} | {m['regime']} | "
                f"{m['back_flank']} |")
    lines += ["", "## Method", "",
              "Each point: `SpurGearPair(...)` → `to_sato_model('trapezoidal')` and "
              "`to_muller_model(key, teeth=z1)` (ISO 6336-1 method B stiffness, "
              "`docs/physical.md`; the Müller runs take sections every z1 mesh periods, the "
              "period of the pitch errors), zero initial state, "
              f"{args.transient} transient and {args.record} recorded mesh periods with the "
              "Lyapunov spectrum (QR every period, "
              f"{args.blocks} blocks), Tsit5 at rtol = atol = {TOL:g}; regime by "
              "`gearjax.classify`. Separation and back-flank contact: a 20-period trajectory "
              "(64 samples per period) after the recorded window, for members with contact "
              "switches (separation: zero mesh force at a sample; back flank: negative load). In "
              "the Sato runs a harmonic transmission error at mesh frequency of amplitude f_pb "
              "stands for the grade (an upper estimate: real pitch deviations vary from tooth "
              "to tooth); in the Müller runs the same f_pb bounds per-tooth pitch errors (one "
              "fixed random pattern, uniform in ±f_pb). A periodic load fluctuation of the "
              "drive is not included (B0 = 1, no external harmonic).", ""]
    path.write_text("\n".join(lines) + "\n")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--members", type=int, default=256, help="sampled points per pair")
    p.add_argument("--transient", type=int, default=300)
    p.add_argument("--record", type=int, default=400)
    p.add_argument("--blocks", type=int, default=10)
    p.add_argument("--seed", type=int, default=1994)
    p.add_argument("--pairs", default="small,large")
    p.add_argument("--models", default="sato,muller", help="sato, muller or both")
    p.add_argument("--out", default=str(ROOT / "docs"), help="where the .md and .json go")
    p.add_argument("--figure", default=None,
                   help="PNG path (default: OUT/realistic_gears.png, beside the page)")
    p.add_argument("--progress", action="store_true")
    args = p.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    results = []
    kinds = args.models.split(",")
    for kind in kinds:
        if kind not in MODEL_LABELS:
            raise SystemExit(f"--models: unknown {kind!r}; allowed: {', '.join(MODEL_LABELS)}")
    for name in args.pairs.split(","):
        if name not in PAIRS:
            raise SystemExit(f"--pairs: unknown {name!r}; allowed: {', '.join(PAIRS)}")
        pairs, rows = sample(name, args.members, rng)  # the same points for both models
        for kind in kinds:
            r = run_pairs(name, pairs, rows, args, kind)
            results.append(r)
            n_chaos = sum(m["regime"] == "chaotic" for m in r["members"])
            print(f"{kind}, {name}: {len(pairs)} points, {n_chaos} chaotic, "
                  f"{sum(bool(m['back_flank']) for m in r['members'])} back-flank, "
                  f"{r['seconds']:.0f} s", flush=True)
    paper_phys = paper_set_in_physical_terms()
    paper_meas = paper_set_measured(args)
    summary = summarise(results, paper_phys, paper_meas, args)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "realistic_gears.json").write_text(json.dumps(dict(
        settings=dict(members=args.members, transient=args.transient, record=args.record,
                      blocks=args.blocks, seed=args.seed, tol=TOL, ranges=RANGES,
                      models=kinds),
        summary_lines=summary, paper_set=dict(physical=paper_phys, measured=paper_meas),
        results=results), indent=1))
    write_markdown(results, paper_phys, paper_meas, summary, args, out / "realistic_gears.md")
    plot(results, pathlib.Path(args.figure) if args.figure else out / "realistic_gears.png")
    print("\n".join(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
