"""The gear pair on flexible bearings tends to the Sato model as the bearings become rigid.

    python experiments/bearing_limit.py [--out docs]

`gj.GearBearingModel` with equal bearings (kappa_p = kappa_g = kappa, mu = 1, zeta_b = 0.05) and
no clearances (eta_p = eta_g = 0), against `gj.SatoModel` with the same mesh: a mesh that visits
drive, free and back-flank contact (nu = 1.5, B = 3.5, B0 = 1, zeta = 0.08, eta = 1, trapezoidal
stiffness; the Sato model settles on a period-2 orbit). Both start from rest, run 60 transient
mesh periods (the bearing modes decay like exp(-(zeta_b + zeta) t / mu), e^-27 by then) and
record 4 Poincaré points (the default Tsit5, at rtol = atol = 1e-10). The
difference is the largest |x_bearing - x_Sato| over the recorded points, for kappa from 10 to
10^4; docs/models.md §3 predicts it falls like 1/kappa (u_p, u_g = O(w/kappa)).

Writes OUT/bearing_limit.png (difference against kappa, log-log, with the 1/kappa line through
the stiffest point) and OUT/bearing_limit.json (the values, the fitted log-log slope over
kappa >= 100 and over all, kappa times the difference).
"""

import argparse
import json
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gearjax as gj  # noqa: E402

MESH = dict(nu=1.5, B=3.5, B0=1.0, zeta=0.08, eta=1.0)
KAPPAS = (10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, 10000.0)
TOL = dict(rtol=1e-10, atol=1e-10)


def measure(kappas=KAPPAS, n_transient=60, n_record=4):
    """The differences in x (and in x') on the recorded Poincaré points, one per kappa."""
    sato = gj.SatoModel(**MESH)
    ref = np.asarray(gj.poincare(sato, jnp.zeros(2), n_transient, n_record, **TOL).ys)
    dx, dv = [], []
    for kappa in kappas:
        m = gj.GearBearingModel(**MESH, kappa_p=kappa, kappa_g=kappa)
        ys = np.asarray(gj.poincare(m, jnp.zeros(6), n_transient, n_record, **TOL).ys)
        dx.append(float(np.max(np.abs(ys[:, 0] - ref[:, 0]))))
        dv.append(float(np.max(np.abs(ys[:, 1] - ref[:, 1]))))
    return ref, np.array(dx), np.array(dv)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs")
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    start = time.time()
    kappas = np.array(KAPPAS)
    ref, dx, dv = measure(kappas)
    stiff = kappas >= 100
    slope_stiff = float(np.polyfit(np.log(kappas[stiff]), np.log(dx[stiff]), 1)[0])
    slope_all = float(np.polyfit(np.log(kappas), np.log(dx), 1)[0])
    report = dict(mesh=MESH, bearings=dict(mu_p=1.0, mu_g=1.0, zeta_p=0.05, zeta_g=0.05,
                                           eta_p=0.0, eta_g=0.0),
                  n_transient=60, n_record=4, tolerances=TOL, sato_points=ref.tolist(),
                  kappa=kappas.tolist(), diff_x=dx.tolist(), diff_v=dv.tolist(),
                  kappa_times_diff_x=(kappas * dx).tolist(), slope_kappa_ge_100=slope_stiff,
                  slope_all=slope_all, seconds=round(time.time() - start, 1))
    with open(os.path.join(args.out, "bearing_limit.json"), "w") as f:
        json.dump(report, f, indent=1)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog(kappas, dx, "o-", label=r"$\max|x - x_{\mathrm{Sato}}|$ on the section")
    ax.loglog(kappas, dv, "s--", ms=4, label=r"$\max|x' - x'_{\mathrm{Sato}}|$")
    ax.loglog(kappas, dx[-1] * kappas[-1] / kappas, "k:", label=r"$\propto 1/\kappa$")
    ax.set_xlabel(r"bearing stiffness $\kappa_p = \kappa_g = \kappa$")
    ax.set_ylabel("difference to the Sato model")
    ax.set_title(f"rigid-bearing limit (slope {slope_stiff:.3f} for $\\kappa \\geq 100$)",
                 fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, "bearing_limit.png"), dpi=120)
    print(json.dumps({k: report[k] for k in ("kappa", "diff_x", "diff_v", "slope_kappa_ge_100",
                                             "slope_all", "seconds")}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
