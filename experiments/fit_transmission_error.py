"""Fit the Sato model to synthetic transmission error: data -> fit -> JSON + PNG.

    python experiments/fit_transmission_error.py --out out/fit [--case chaotic]

Makes a measured-like record (1 % noise) from known parameters, fits four of them from guesses
20-50 % off with the loss printed at each step, and writes `<out>/fit.json` (fitted values,
standard errors, true values) and `<out>/fit.png` (data against the fit). Public API only
(`gearjax.fit`, `gearjax.synthetic_transmission_error`, `gearjax.write_fit_report`).

The record is made by another integrator than the fit's (Dopri8 at rtol = atol = 1e-11; the fit
uses the defaults, `gearjax.IntegrationOptions()`: Tsit5 at 1e-9), so the fit is not checked
against its own integration error.
"""

import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402

import gearjax  # noqa: E402

CASES = {
    # Tooth separation every period; eta is not seen (no back-flank contact), so the contact
    # ratio is fitted instead.
    "separation": dict(
        true=dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, contact_ratio=1.5),
        guess=dict(zeta=0.11, contact_ratio=1.3, B=2.6, B0=1.3), periods=3, n=61, segments=1),
    # Chaotic over the record, impacts on both flanks: multiple shooting.
    "chaotic": dict(
        true=dict(zeta=0.02, nu=1.5, B=3.5, B0=1.0, eta=7.0),
        guess=dict(zeta=0.028, eta=5.0, B=2.8, B0=1.3), periods=15, n=301, segments=15),
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--case", choices=sorted(CASES), default="chaotic")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--noise", type=float, default=0.01,
                        help="noise std as a fraction of the TE range")
    args = parser.parse_args(argv)
    case = CASES[args.case]

    true = gearjax.SatoModel(**case["true"])
    data = gearjax.synthetic_transmission_error(
        true, (0.5, 0.0), case["periods"] * float(true.period), n_samples=case["n"],
        noise=args.noise, key=jax.random.key(args.seed),
        solver=diffrax.Dopri8(), rtol=1e-11, atol=1e-11)   # not the fit's integrator
    guess = gearjax.SatoModel(**{**case["true"], **case["guess"]})

    start = time.perf_counter()
    result = gearjax.fit(guess, data.t, data.te, tuple(case["guess"]),
                         segments=case["segments"], progress=True)
    elapsed = time.perf_counter() - start
    print(f"fit: {result.n_steps} steps, {elapsed:.1f} s (compilation included), "
          f"converged {result.converged}")
    for name in result.names:
        print(f"  {name:14s} true {case['true'][name]:8.4f}  guess {case['guess'][name]:8.4f}  "
              f"fit {result.params[name]:8.4f} ± {result.stderr[name]:.4f}")

    json_path, png_path = gearjax.write_fit_report(result, args.out, data.t, data.te)
    with open(json_path) as handle:
        report = json.load(handle)
    report.update(case=args.case, true=case["true"], guess=case["guess"],
                  noise_std=data.noise_std, seed=args.seed)
    with open(json_path, "w") as handle:
        json.dump(report, handle, indent=2)
    print(f"wrote {os.path.abspath(json_path)} and {os.path.abspath(png_path)}")


if __name__ == "__main__":
    main()
