"""The paper's statements put to the test: Lyapunov exponents, periods, sensitivity.

For every parameter set of the paper's Figs. 1-8 (Sato model: Figs. 1-4, Sato's Fig. 6c and the
constant-load set; Müller model: Figs. 5-8 and the random pitch-error case) this measures

- the Lyapunov spectrum (Benettin, QR every mesh period, forward-mode tangents of the exact
  event-located flow) with its block standard error, after a transient, from the zero initial
  state the paper used, at rtol = atol = 1e-10;
- the regime by `gearjax.classify` (period p, quasi-periodic, chaotic, unresolved, or
  "transient → period p" for a run that settles on a periodic orbit within the record);
- the sensitivity of both to the initial state (three further initial states) and to the
  tolerance (1e-8 and 1e-12 from the zero state);
- the dynamic-load range over 40 mesh periods after the transient (negative: back-flank contact),

and writes `docs/paper_claims.md` (the paper's statement beside the measurement, with a plain
verdict) and `docs/paper_claims.json` (all numbers). Where `docs/realistic_gears.json` exists
(written by `experiments/realistic_gears.py`) its result is summarised against the paper's
conclusion in the same page.

    python experiments/paper_claims.py                # full size (about 15 min on 2 cores)
    python experiments/paper_claims.py --quick --cases fig1 --out /tmp/claims   # seconds

Integration: Tsit5 (explicit; the models are not stiff, and at equal tolerance it is more
accurate than Kvaerno5 here: `benchmarks/RESULTS.md`), float64, exact model.
"""

import argparse
import json
import pathlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
# Initial states: the paper's zero state first, then three others (on and off the contact).
Y0S = np.array([[0.0, 0.0], [1.0, 0.0], [-3.0, 1.0], [4.0, -2.0]])
TOL = 1e-10
TOLS = (1e-8, 1e-12)

# What the paper claims of each set, and the regime that claim implies (None: no claim on the
# regime, only on the load or contact).
# What the paper claims of each set: (regime the claim implies or None, dynamic-load claim:
# "negative" (back-flank contact), "nonnegative" or None, the statement).
EXPECTED = {
    "fig1": (None, "nonnegative",
             "separation of the tooth mesh; no back-flank contact ('only in Fig. 2c')"),
    "fig2": (None, "negative",
             "separation and back-flank contact (negative load) despite the big backlash"),
    "fig3": ("chaotic", None,
             "chaos, arising from separation, with the rectangular stiffness (2.5)"),
    "fig4": ("chaotic", None, "chaos, as Fig. 3, with the sinusoidal stiffness (2.6)"),
    "fig4_text": ("chaotic", None,
                  "as Fig. 3 with the sinusoidal stiffness, under 'the conditions of Sato's "
                  "Fig. 6c' (ζ = 0.02; the caption says 0.08)"),
    "sato6c": ("chaotic", None, "a complicated stroboscopic portrait (Sato's chaotic case)"),
    "constant_load": ("periodic", None, "the steady-state response is periodic"),
    "fig5": ("chaotic", "nonnegative", "chaos in the Müller model (η = 100: no back flank)"),
    "fig6": ("chaotic", "nonnegative",
             "more damping changes the map, the characteristic features of chaos remain"),
    "fig7": ("chaotic", "nonnegative",
             "the profile terms a, b cause no significant change (chaos remains)"),
    "fig8": ("chaotic", "negative",
             "(chaos implied, as Figs. 5-7) with back-flank contact: negative load at η = 7"),
    "random_pitch": (None, None,
                     "random pitch errors ±2: the graphs look like Figs. 5 and 8; whether this "
                     "is chaos or the random excitation cannot be told"),
}
# A block standard error of lambda1 above this (per unit time) means the blocks disagree: the
# run is not stationary (typically a chaotic transient that ends on a periodic attractor).
NONSTATIONARY = 5e-3


def cases(names=None):
    """(name, title, model, every) for the Sato and Müller sets."""
    out = []
    for c in gj.SATO_CASES:
        out.append((c.name, c.title, c.model(), 1))
        if c.name == "fig4":
            # The caption of Fig. 4 gives zeta = 0.08 (MODELS.md follows it); the text says
            # Figs. 3 and 4 use "the conditions of Sato's Fig. 6c", i.e. zeta = 0.02.
            out.append(("fig4_text", "Fig. 4 read by the text (ζ = 0.02)",
                        c.model(zeta=0.02), 1))
    for c in getattr(gj, "MULLER_CASES", ()):
        model = c.model()
        out.append((c.name, c.title, model, int(getattr(model, "error_period", 1))))
    if names:
        known = {n for n, *_ in out}
        bad = sorted(set(names) - known)
        if bad:
            raise SystemExit(f"--cases: unknown {bad}; allowed: {sorted(known)}")
        out = [c for c in out if c[0] in names]
    return out


def measure(model, every, n_transient, n_record, n_blocks, tol, y0s):
    """One sweep over the initial states (a trivial parameter batch): exponents and regimes."""
    zeta = float(model.zeta)
    res = gj.sweep(model, {"zeta": np.full(len(y0s), zeta)}, y0s, n_transient, n_record,
                   every=every, rtol=tol, atol=tol, solver=diffrax.Tsit5(), lyapunov=True,
                   n_blocks=n_blocks, classify=True, max_period=min(16, n_record // 2),
                   progress=False, warn_failed=False)
    return res


def load_range(model, y0, n_transient, every, tol, n_phase=40, spp=64):
    T = float(model.period)
    sec = gj.poincare(model, y0, n_transient * every, 1, rtol=tol, atol=tol,
                      solver=diffrax.Tsit5(), throw=False)
    t0 = float(sec.ts[0])
    ts = t0 + np.arange(n_phase * spp + 1) * (T / spp)
    sol = gj.simulate(model, sec.ys[0], float(ts[-1]), ts=ts, t0=t0, rtol=tol, atol=tol,
                      solver=diffrax.Tsit5(), throw=False)
    load = np.asarray(gj.dynamic_load(model, sol.ts, sol.ys))
    return float(np.nanmin(load)), float(np.nanmax(load))


def run_case(name, title, model, every, args):
    t_start = time.perf_counter()
    n_tr, n_rec = args.transient, args.record
    if every > 1:  # sections every z periods: keep the number of mesh periods comparable
        n_tr, n_rec = max(n_tr // every, 4), max(n_rec // every, 2 * 4)
    base = measure(model, every, n_tr, n_rec, args.blocks, TOL, Y0S)
    tols = {tol: measure(model, every, n_tr, n_rec, args.blocks, tol, Y0S[:1]) for tol in TOLS}
    lo, hi = load_range(model, Y0S[0], n_tr, every, TOL)

    def entry(r, i, y0, tol):
        return dict(
            y0=list(y0), tol=tol, ok=bool(r.ok[i]),
            lambda1=float(r.exponents[i, 0]), lambda2=float(r.exponents[i, 1]),
            spread1=float(r.spread[i, 0]), sum=float(r.exponents[i].sum()),
            regime=gj.regime_label(r.regime[i], r.period[i]), code=int(r.regime[i]),
            period=int(r.period[i]),
        )

    members = [entry(base, i, y0.tolist(), TOL) for i, y0 in enumerate(Y0S)]
    members += [entry(r, 0, Y0S[0].tolist(), tol) for tol, r in tols.items()]
    expected, load_claim, says = EXPECTED.get(name, (None, None, ""))
    main = members[0]
    regimes = sorted({m["regime"] for m in members})
    parts = []
    if expected is not None:
        periodic = main["code"] == gj.Regime.PERIODIC
        settled = main["code"] == gj.Regime.TRANSIENT and main["period"] > 0
        if expected == "periodic":
            ok = periodic or settled
            parts.append("regime agrees" if ok else "regime DISAGREES")
        elif main["regime"] == expected:
            parts.append("regime agrees")
        elif periodic or settled:
            parts.append("regime DISAGREES" + (f" (settles to period {main['period']})"
                                               if settled else ""))
        else:
            parts.append("regime not resolved")
    if load_claim is not None:
        ok = (lo < 0) if load_claim == "negative" else (lo >= 0)
        parts.append("load agrees" if ok else "load DISAGREES")
    verdict = "; ".join(parts) if parts else "no claim to test"
    return dict(
        name=name, title=title, model=type(model).__name__, every=every,
        params={k: float(getattr(model, k)) for k in ("zeta", "nu", "B", "B0", "eta")},
        paper_says=says, paper_regime=expected, paper_load=load_claim, verdict=verdict,
        members=members,
        regimes_over_variants=regimes, sensitive=len(regimes) > 1, min_load=lo, max_load=hi,
        n_transient_periods=n_tr * every, n_lyapunov_periods=n_rec * every,
        seconds=time.perf_counter() - t_start,
    )


def fmt_lambda(m):
    if not m["ok"]:
        return "failed"
    mark = "†" if m["spread1"] > NONSTATIONARY else ""
    return f"{m['lambda1']:+.4f} ± {m['spread1']:.4f}{mark}"


def open_question_section(results):
    """The paper's open question (random pitch errors: chaos or random excitation?), answered
    from the random-pitch case's measurements."""
    r = next((r for r in results if r["name"] == "random_pitch"), None)
    if r is None:
        return []
    ms = [m for m in r["members"] if m["ok"]]
    lam = [m["lambda1"] for m in ms]
    chaotic = sum(m["regime"] == "chaotic" for m in ms)
    lines = ["", "## The paper's open question: chaos, or the random excitation?", "",
             "The paper adds random base-pitch errors f_pi = ±2 and cannot tell whether the "
             "random look of its graphs is chaos or the random excitation. With the errors "
             f"fixed per tooth of a wheel (z = {r['every']} teeth, one `jax.random` key) the "
             f"excitation repeats every {r['every']} mesh periods: the system is deterministic "
             "and periodically forced, and a positive Lyapunov exponent means chaos. Measured "
             f"over {r['n_lyapunov_periods']} mesh periods: λ1 from {min(lam):+.4f} to "
             f"{max(lam):+.4f} over {len(ms)} runs (4 initial states, 3 tolerances), "
             f"{chaotic} of {len(ms)} classified chaotic (λ1 above 3 block standard errors). "]
    if chaotic == len(ms):
        lines[-1] += ("**Answer: the response is chaotic**, not merely a copy of the random "
                      "excitation, for this draw of errors (other keys not tried). The "
                      "stroboscopic section every z periods, on which a response that only "
                      "followed the excitation would be a single point, is a scattered set.")
    else:
        lines[-1] += "The runs do not agree: the answer is not established by this run."
    lines.append("")
    return lines


def realistic_section(path):
    if not path.exists():
        return ["", "## Gears built to ISO 6336 / DIN 3990", "",
                "Not measured yet: run `python experiments/realistic_gears.py` (it writes "
                "`docs/realistic_gears.json`), then this script again.", ""]
    data = json.loads(path.read_text())
    return ["", "## Gears built to ISO 6336 / DIN 3990: the paper's conclusion", "",
            *data.get("summary_lines", []),
            "", "Details, ranges and per-member numbers: [realistic_gears.md](realistic_gears.md).",
            ""]


def write_markdown(results, args, path):
    sum_err = max((abs(m["sum"] + 2 * r["params"]["zeta"]) for r in results
                   for m in r["members"] if m["ok"]), default=float("nan"))
    lines = [
        "# The paper's claims, measured",
        "",
        "Written by `python experiments/paper_claims.py` "
        f"({'quick size' if args.quick else 'full size'}: {args.transient} transient and "
        f"{args.record} Lyapunov/section mesh periods; sections every z periods for the "
        "pitch-error case). Every number below was measured by that run; nothing is copied.",
        "",
        "Method: Lyapunov spectrum by Benettin's method on the tangent map of the exact, "
        "event-located one-period flow (forward-mode AD), QR every mesh period, "
        f"{args.blocks} blocks for the standard error; regime by `gearjax.classify` (chaotic: "
        "λ1 above max(3 standard errors, 1e-3)); Tsit5 at rtol = atol = 1e-10 from the zero "
        "initial state (the paper's), then three other initial states "
        f"({', '.join(str(tuple(y)) for y in Y0S[1:].tolist())}) and tolerances "
        f"{', '.join(f'{t:g}' for t in TOLS)} from the zero state. λ per unit of dimensionless "
        "time. The exponents of each run sum to −2ζ (checked below: worst error "
        f"{sum_err:.1e}).",
        "",
        "| set | model | paper says | λ1 ± s.e. (zero state, 1e-10) | regime | other initial "
        "states | tol 1e-8 / 1e-12 | load range | verdict |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        m = r["members"]
        others = "; ".join(f"{fmt_lambda(x)} {x['regime']}" for x in m[1:len(Y0S)])
        tols = "; ".join(f"{fmt_lambda(x)} {x['regime']}" for x in m[len(Y0S):])
        lines.append(
            f"| {r['title']} | {r['model'].replace('Model', '')} | {r['paper_says']} | "
            f"{fmt_lambda(m[0])} | {m[0]['regime']} | {others} | {tols} | "
            f"[{r['min_load']:.2f}, {r['max_load']:.2f}] | **{r['verdict']}** |"
        )
    lines += [
        "",
        f"† the block standard error exceeds {NONSTATIONARY:g}: the blocks disagree, the run is "
        "not stationary (typically a chaotic transient that ends on a periodic attractor, or "
        "the reverse); λ1 is then an average over two behaviours. \"transient → period p\" "
        "(`Regime.TRANSIENT`): the end of the recorded points, at least their last eighth, is "
        "periodic with period p although the whole window is not (\"periodic → aperiodic\": "
        "only the beginning is). The verdict is taken from the zero-state run at 1e-10; "
        "\"not resolved\" means neither chaos nor a period was established by it.",
        "",
        "## In words", ""]
    for r in results:
        m = r["members"][0]
        sens = ("the regime depends on the initial state or tolerance "
                f"({', '.join(r['regimes_over_variants'])})" if r["sensitive"]
                else "the same regime from every initial state and tolerance tried")
        back = ("back-flank contact (negative load)" if r["min_load"] < 0
                else "no back-flank contact")
        lines.append(f"- **{r['title']}** ({r['verdict']}): λ1 = {fmt_lambda(m)}, "
                     f"{m['regime']}; {sens}; {back}.")
    lines += open_question_section(results)
    lines += realistic_section(ROOT / "docs" / "realistic_gears.json")
    path.write_text("\n".join(lines) + "\n")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=str(ROOT / "docs"), help="where paper_claims.md/.json go")
    p.add_argument("--transient", type=int, default=500, help="mesh periods discarded")
    p.add_argument("--record", type=int, default=2000,
                   help="mesh periods of the Lyapunov run (and section points)")
    p.add_argument("--blocks", type=int, default=10, help="blocks of the standard error")
    p.add_argument("--cases", default=None, help="comma-separated subset, e.g. fig1,fig5")
    p.add_argument("--quick", action="store_true", help="tiny sizes (for the test suite)")
    p.add_argument("--fresh", action="store_true",
                   help="recompute every case (default: keep finished cases of an earlier run "
                        "with the same settings)")
    args = p.parse_args(argv)
    if args.quick:
        args.transient, args.record, args.blocks = 20, 40, 4
    selected = cases(args.cases.split(",") if args.cases else None)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    # `classify` names a run that settles "transient → period p" (Regime.TRANSIENT): results
    # stored before it are recomputed.
    settings = dict(transient=args.transient, record=args.record, blocks=args.blocks, tol=TOL,
                    tols=list(TOLS), y0s=Y0S.tolist(), version=gj.__version__,
                    regimes="with transient")
    # Finished cases of an earlier run with the same settings are kept (nothing is lost when a
    # long run stops); `--fresh` recomputes everything.
    done = {}
    store = out / "paper_claims.json"
    if store.exists() and not args.fresh:
        old = json.loads(store.read_text())
        if old.get("settings") == settings:
            done = {r["name"]: r for r in old["results"]}
    results = []
    for name, title, model, every in selected:
        if name in done:
            r = done[name]
        else:
            r = run_case(name, title, model, every, args)
            done[name] = r
            store.write_text(json.dumps(dict(settings=settings, results=list(done.values())),
                                        indent=1))
        results.append(r)
        m = r["members"][0]
        print(f"{name:14s} λ1 = {fmt_lambda(m):22s} {m['regime']:14s} {r['verdict']:22s} "
              f"({r['seconds']:.0f} s)", flush=True)
    write_markdown(results, args, out / "paper_claims.md")
    print(f"wrote {out / 'paper_claims.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
