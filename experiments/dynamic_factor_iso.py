"""The dynamic factor of the ISO/TR 6336-30 example pair: computed K_v curves beside ISO's.

ISO 6336-1 method B estimates K_v from the resonance ratio N = n1/n_E1 with an empirical
formula (subcritical, main resonance, intermediate and supercritical ranges). This experiment
computes K_v = max P(t)/P_st from the dynamics, `gearjax.dynamic_factor`, over the same N for
the ISO/TR 6336-30 example 1 pair in spur form (z = 17/103, m_n = 8 mm, b = 100 mm,
x1 = 0.145, profile D rack, T1 = 9 kN m; beta = 0, because the Sato stiffness laws describe a
spur mesh), accuracy grade 6 (the transmission error f_pb of ISO 1328-1), normal backlash
0.36 mm (j_bn,min of ISO/TR 10064-2 for this centre distance and module), damping ratio 0.07,
with two mesh-stiffness laws of the Sato model:

- `trapezoidal` (the paper's law: unrelieved teeth, the load passes between one and two pairs
  over a short ramp), refined hysteresis edges (bisection, `refine_jumps=True`);
- `sinusoidal` (the same mean and fluctuation with only the mesh harmonic: what a smooth load
  transfer, e.g. by profile relief, leaves).

Writes `dynamic_factor_iso.md`, `.json` and `.png` to `--out` (default `docs`).

    python experiments/dynamic_factor_iso.py               # full size (~3 min on 2 cores)
    python experiments/dynamic_factor_iso.py --n-speeds 12 --transient 40 --out /tmp/kv
"""

import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402

PAIR = dict(z1=17, z2=103, m_n=8.0, b=100.0, x1=0.145, T1=9000.0, n1=360.0, h_fP=1.4,
            rho_fP=0.39, quality=6, zeta=0.07, backlash=360.0)
HELICAL = dict(PAIR, beta=15.8, a_w=500.0)
LAWS = ("trapezoidal", "sinusoidal")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n-speeds", type=int, default=73, help="values of N in [0.2, 2.0]")
    ap.add_argument("--transient", type=int, default=200, help="mesh periods per speed")
    ap.add_argument("--record", type=int, default=16, help="mesh periods measured per speed")
    ap.add_argument("--settle", type=int, default=1500, help="periods per bisection trial")
    ap.add_argument("--out", default="docs")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    start = time.time()
    pair = gj.SpurGearPair(**PAIR)
    N = np.linspace(0.2, 2.0, args.n_speeds)
    curves, seconds = {}, {}
    for law in LAWS:
        t0 = time.time()
        curves[law] = gj.dynamic_factor(
            pair, N, unit="N", model_options={"stiffness": law}, n_transient=args.transient,
            n_record=args.record, refine_jumps=(law == "trapezoidal"), jump_tol=1e-4,
            settle=args.settle)
        seconds[law] = round(time.time() - t0, 1)
    iso = curves[LAWS[0]].iso
    _, ranges = pair.iso_dynamic_factor(curves[LAWS[0]].rpm, with_range=True)
    iso_limited = pair.iso_dynamic_factor(curves[LAWS[0]].rpm, design_limits=True)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # ISO's K_v of the helical original, for reference
        helical = gj.SpurGearPair(**HELICAL)
    iso_helical = helical.iso_dynamic_factor(N=N)
    report = _report(pair, N, curves, iso, iso_limited, np.asarray(ranges), iso_helical,
                     seconds, args)
    report["seconds"] = round(time.time() - start, 1)
    with open(os.path.join(args.out, "dynamic_factor_iso.json"), "w") as f:
        json.dump(report, f, indent=1)
    _figure(N, curves, iso, iso_limited, iso_helical, os.path.join(args.out,
                                                                   "dynamic_factor_iso.png"))
    with open(os.path.join(args.out, "dynamic_factor_iso.md"), "w") as f:
        f.write(_markdown(report))
    print(json.dumps({k: report[k] for k in ("pair", "ranges", "jumps", "seconds")}, indent=1))
    return 0


def _range_stats(N, kv, iso, mask):
    if not np.any(mask):
        return None
    ratio = kv[mask] / iso[mask]
    return dict(n=int(mask.sum()), computed_max=float(np.nanmax(kv[mask])),
                computed_mean=float(np.nanmean(kv[mask])), iso_mean=float(np.mean(iso[mask])),
                ratio_min=float(np.nanmin(ratio)), ratio_max=float(np.nanmax(ratio)),
                N_of_max=float(N[mask][np.nanargmax(kv[mask])]))


def _report(pair, N, curves, iso, iso_limited, ranges, iso_helical, seconds, args):
    out = dict(pair=dict(PAIR, n_E1=pair.resonance_speed, N_S=pair.N_S,
                         eps_alpha=pair.contact_ratio, delta_st_um=pair.delta_st * 1e6,
                         dimensionless=pair.to_dimensionless()),
               N=N.tolist(), iso=iso.tolist(), iso_design_limits=iso_limited.tolist(),
               iso_helical=np.asarray(iso_helical).tolist(), iso_range=ranges.tolist(),
               settings=dict(n_transient=args.transient, n_record=args.record,
                             settle=args.settle, n_speeds=args.n_speeds),
               seconds_per_law=seconds, curves={}, ranges={}, jumps={})
    for law, c in curves.items():
        out["curves"][law] = dict(up=c.peak[0].tolist(), down=c.peak[1].tolist(),
                                  rms_up=c.rms[0].tolist(), min_up=c.minimum[0].tolist(),
                                  min_down=c.minimum[1].tolist(),
                                  regime_up=c.labels("up"), regime_down=c.labels("down"),
                                  hysteresis=c.hysteresis.tolist(),
                                  failed=int(np.sum(~c.ok)))
        out["jumps"][law] = [dict(j, bracket=[float(b) for b in j["bracket"]],
                                  speed=float(j["speed"])) for j in c.jumps]
        kv = np.nanmax(c.peak, axis=0)   # the higher of the coexisting responses
        out["ranges"][law] = {
            name: _range_stats(N, kv, iso, ranges == name)
            for name in ("subcritical", "main resonance", "intermediate", "supercritical")}
        sep = (c.minimum <= 0).any(axis=0)
        out["curves"][law]["separation_N"] = [float(N[sep].min()), float(N[sep].max())] \
            if sep.any() else None
    return out


def _figure(N, curves, iso, iso_limited, iso_helical, path):
    fig, ax = plt.subplots(figsize=(8, 4.6))
    colours = {"trapezoidal": "C0", "sinusoidal": "C2"}
    for law, c in curves.items():
        ax.plot(N, c.peak[0], "-", color=colours[law], lw=1.4, label=f"computed, {law}, up")
        ax.plot(N, c.peak[1], "--", color=colours[law], lw=1.2, label=f"computed, {law}, down")
        for j in c.jumps:
            if j["refined"]:
                ax.axvline(j["speed"], color=colours[law], lw=0.6, ls=":")
    ax.plot(N, iso, "k-", lw=2, label="ISO 6336-1 method B (spur)")
    ax.plot(N, iso_limited, "k:", lw=1, label="ISO, design limits (K_v >= 1)")
    ax.plot(N, iso_helical, "-", color="0.55", lw=1, label="ISO, the helical TR pair")
    ax.axvspan(0.85, 1.15, color="0.92", zorder=0)
    ax.set(xlabel="resonance ratio N = n1 / n_E1", ylabel="dynamic factor K_v",
           title="ISO/TR 6336-30 example 1 pair (spur form), grade 6, ζ = 0.07")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _markdown(r):
    p = r["pair"]
    lines = [
        "# Computed K_v beside ISO 6336-1 method B: the ISO/TR 6336-30 example pair",
        "",
        "Written by `experiments/dynamic_factor_iso.py` (all numbers below are from that run; "
        "the quantities and formulas are in [dynamic_factor.md](dynamic_factor.md)).",
        "",
        f"The pair: z = {p['z1']}/{p['z2']}, m_n = {p['m_n']} mm, b = {p['b']} mm, x1 = "
        f"{p['x1']}, profile D rack, T1 = {p['T1']} N·m, spur (β = 0), grade {p['quality']}, "
        f"j_bn = {p['backlash']} µm, ζ = {p['zeta']}. ISO: n_E1 = {p['n_E1']:.0f} min⁻¹, "
        f"N_S = {p['N_S']:.3f}; ε_α = {p['eps_alpha']:.4f}; static deflection "
        f"{p['delta_st_um']:.1f} µm. Dimensionless (trapezoidal law): ζ = "
        f"{p['dimensionless']['zeta']:.4f}, η = {p['dimensionless']['eta']:.3f}.",
        "",
        f"{len(r['N'])} speeds N in [{r['N'][0]:.2f}, {r['N'][-1]:.2f}], "
        f"{r['settings']['n_transient']} mesh periods settled and "
        f"{r['settings']['n_record']} measured per speed, up and down. Wall time "
        f"{r['seconds']} s ({', '.join(f'{k}: {v} s' for k, v in r['seconds_per_law'].items())}"
        ", compilation included).",
        "",
        "![K_v curves](dynamic_factor_iso.png)",
        "",
        "## By range of N (the higher of the up and down responses)",
        "",
        "| law | ISO range | speeds | computed K_v max (at N) | computed mean | ISO mean | "
        "computed / ISO |",
        "|---|---|---|---|---|---|---|",
    ]
    for law, ranges in r["ranges"].items():
        for name, s in ranges.items():
            if s is None:
                continue
            lines.append(
                f"| {law} | {name} | {s['n']} | {s['computed_max']:.3f} ({s['N_of_max']:.2f})"
                f" | {s['computed_mean']:.3f} | {s['iso_mean']:.3f} | {s['ratio_min']:.2f} – "
                f"{s['ratio_max']:.2f} |")
    lines += ["", "## Jumps and hysteresis", ""]
    for law, jumps in r["jumps"].items():
        c = r["curves"][law]
        band = [n for n, h in zip(r["N"], c["hysteresis"]) if h]
        sep = c["separation_N"]
        lines.append(
            f"- **{law}**: the teeth separate (K_min ≤ 0) for N in "
            f"{'none' if sep is None else f'[{sep[0]:.2f}, {sep[1]:.2f}]'}; the up and down "
            f"sweeps differ at {len(band)} of {len(r['N'])} speeds"
            + (f" (N = {', '.join(f'{n:.3f}' for n in band)})" if band else "") + ".")
        for j in jumps:
            width = j["bracket"][1] - j["bracket"][0]
            how = f"refined by bisection to {width:.1e}" if j["refined"] else "grid bracket"
            lines.append(f"  - the {j['direction']} sweep jumps at N = {j['speed']:.5f} "
                         f"({how}, the {j['edge']} edge of a band)")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
