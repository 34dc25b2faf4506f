"""Write the notebooks of this folder from the cell lists below (keeps them reviewable as code),
and execute them with nbclient (the standard Jupyter executor) to store their outputs.

    python notebooks/make_notebooks.py --execute   # write, run at full size, store outputs
    python notebooks/make_notebooks.py             # write the sources only (outputs cleared)
    python notebooks/make_notebooks.py --execute sweeps_and_regime_maps.ipynb   # one notebook

The stored notebooks carry their outputs (figures as PNG), so they read as executed where the
repository is browsed and on the documentation site (mkdocs-jupyter renders them, it does not
re-execute them). Every notebook reads `GEARJAX_SMALL=1` (set by tests/test_notebooks.py, which
executes each one small with nbclient) to run at a small size.
"""

import argparse
import json
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))

SETUP = """import os
SMALL = os.environ.get("GEARJAX_SMALL") == "1"   # the test suite runs every notebook small
import matplotlib
matplotlib.rcParams["figure.dpi"] = 72   # stored PNG figures stay small
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np, diffrax, matplotlib.pyplot as plt
import gearjax as gj"""

NOTEBOOKS = {
    "orbits_and_continuation.ipynb": [
        ("md", "# Periodic orbits, stability and continuation\n\nShooting finds periodic "
               "orbits of the exact (event-located) Sato model, stable or not; continuation "
               "follows them through folds and period doublings."),
        ("code", SETUP),
        ("code", """model = gj.SatoModel(zeta=0.2, nu=1.5, B=3.5, B0=1.0, eta=7.0)
guess = gj.poincare(model, np.zeros(2), 100, 1, solver=diffrax.Tsit5()).ys[0]
orbit = gj.find_periodic_orbit(model, guess, solver=diffrax.Tsit5())
print(orbit.y0, orbit.multipliers, orbit.stable)
# Liouville: the product of the multipliers is exp(-2 zeta T)
print(abs(np.prod(orbit.multipliers)), np.exp(-2 * 0.2 * float(model.period)))"""),
        ("md", "Continue the orbit to lower damping: a multiplier leaves the unit circle "
               "through -1 (period doubling), located by a root solve."),
        ("code", """branch = gj.continuation(model, "zeta", orbit, (0.15 if SMALL else 0.09, 0.2),
                         step=0.01, max_steps=30 if SMALL else 200, direction=-1,
                         solver=diffrax.Tsit5())
for b in branch.bifurcations:
    print(b)
ax = gj.plot_branch(branch)
plt.show()"""),
        ("code", """pd = [b for b in branch.bifurcations if b.kind == "period_doubling"]
if pd:
    branch2 = gj.switch_branch(branch, pd[0], max_steps=10 if SMALL else 100)
    print(len(branch2), "points on the period-2 branch;", branch2.bifurcations[:1])"""),
    ],
    "gear_pair_to_model.ipynb": [
        ("md", "# From a real gear pair to the model\n\nISO 6336-1 (method B) mesh stiffness "
               "of a spur pair, its dimensionless Sato parameters, and its response."),
        ("code", SETUP),
        ("code", """pair = gj.SpurGearPair(z1=20, z2=40, m_n=4.0, b=40.0, T1=200.0, n1=6000.0, I1=1.5e-3, I2=2.0e-2,
                    zeta=0.07, backlash=100.0, te_amplitude=5.0)
print(f"c' = {pair.c_prime:.3f}, c_gamma_alpha = {pair.c_gamma_alpha:.3f} N/(mm um), "
      f"contact ratio {pair.contact_ratio:.3f}")
params = pair.to_dimensionless()
params"""),  # noqa: E501 (a long line in this notebook's code)
        ("code", """model = pair.to_sato_model()
T = float(model.period)
n = 20 if SMALL else 200
sec = gj.poincare(model, np.zeros(2), n, 20 if SMALL else 200, solver=diffrax.Tsit5())
ts = np.linspace(n * T, (n + 5) * T, 501)
traj = gj.simulate(model, sec.ys[0], ts[-1], ts=ts, t0=ts[0], solver=diffrax.Tsit5())
load = gj.dynamic_load(model, traj.ts, traj.ys)
fig, ax = plt.subplots(1, 2, figsize=(11, 4))
ax[0].plot(sec.ys[:, 0], sec.ys[:, 1], "k."); ax[0].set(xlabel="x", ylabel="v", title="Poincaré")
ax[1].plot(traj.ts, load); ax[1].set(xlabel="t", ylabel="k g(x, η)", title="dynamic load")
print("separation:", bool(np.any(np.asarray(traj.ys[:, 0]) < 0)),
      "back flank:", bool(np.any(np.asarray(load) < 0)))"""),
    ],
    "sweeps_and_regime_maps.ipynb": [
        ("md", "# Sweeps, bifurcation diagrams and regime maps\n\n`gj.sweep` integrates the "
               "Poincaré section of every member of a parameter batch on the lane engine (one "
               "batched integrator per device, every core by default, checkpointed by chunks; "
               "`engine=\"diffrax\"` is the reference path); `gj.regime_map` adds Lyapunov "
               "exponents and classifies each member as periodic (with its period), "
               "quasi-periodic or chaotic. The exact (event-located) Sato model at the paper's "
               "Fig. 1 set."),
        ("code", SETUP + """
import collections, glob, tempfile"""),
        ("code", """model = gj.SatoModel(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0)  # trapezoidal k
n_transient, n_record = (150, 32) if SMALL else (300, 100)
# nu swept at B = 3.5. Sweeps with the same swept names share one compilation (batch sizes
# within one power of two per device), so B is a one-value axis here like in the 2-D map below
# ({"nu": nus} alone works as well).
params = gj.grid(nu=np.linspace(0.5, 3.0, 32 if SMALL else 1000), B=[3.5])
opts = dict(chunk_size=16 if SMALL else 256)  # Tsit5, tol 1e-9 by default
ckpt = tempfile.mkdtemp(prefix="gearjax_sweep_")
res = gj.sweep(model, params, np.zeros(2), n_transient, n_record, checkpoint=ckpt, **opts)
codes, counts = np.unique(res.status, return_counts=True)
print(f"{len(res)} members, {res.n_failed} failed;",
      {gj.Status(int(c)).name: int(k) for c, k in zip(codes, counts)})
print(f"solver steps per member: mean {res.num_steps.mean():.0f}, min {res.num_steps.min()}, "
      f"max {res.num_steps.max()}; contact switches: mean {res.num_events.mean():.0f}")
assert res.n_failed == 0 and np.all(res.ok)
fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
for component in (0, 1):
    gj.plot_bifurcation(res, "nu", component=component, ax=ax[component],
                        s=3 if SMALL else 0.3)
ax[0].set_title(f"ζ = 0.08, B = 3.5, B₀ = 1, η = 7: {n_record} section points after "
                f"{n_transient} periods")
plt.show()"""),
        ("md", "Failed members (a nonzero `status`: step budget, root finder) would be NaN, "
               "named in a warning and drawn as red crosses on the axis, never as data.\n\n"
               "**Resume.** The checkpoint directory holds one file per finished chunk and a "
               "manifest that fingerprints the sweep. Delete the last chunk (as if the run had "
               "been interrupted) and rerun: the finished chunks are loaded, only the missing "
               "one is integrated (same shapes: no recompilation), bit-identical. Another "
               "sweep in the same directory is refused."),
        ("code", """print(sorted(os.listdir(ckpt)))
os.remove(sorted(glob.glob(os.path.join(ckpt, "chunk_*.npz")))[-1])
resumed = gj.sweep(model, params, np.zeros(2), n_transient, n_record, checkpoint=ckpt, **opts)
assert np.array_equal(resumed.ys, res.ys) and np.array_equal(resumed.status, res.status)
try:
    gj.sweep(model, params | {"B": params["B"] + 0.1}, np.zeros(2), n_transient, n_record,
             checkpoint=ckpt, **opts)
except ValueError as e:
    print("refused:", e)"""),
        ("md", "`gj.classify` labels the section points of each member. Without Lyapunov "
               "exponents an aperiodic sequence stays *unresolved* (chaos cannot be told from a "
               "slow transient by the points alone); the regime map below adds the exponents."),
        ("code", """cls = gj.classify(res.ys, status=res.status, max_period=n_record // 2)
labels = [f"period {p}" if c == gj.Regime.PERIODIC else gj.Regime(int(c)).name.lower()
          for c, p in zip(np.asarray(cls.code), np.asarray(cls.period))]
print(collections.Counter(labels).most_common())
# ν = 0.5, far below the main resonance: the period-1 response.
assert labels[0] == "period 1"
assert not any(label == "failed" for label in labels)"""),
        ("md", "**A 2-D map.** `gj.grid` is the outer product of parameter axes (the first "
               "varies slowest), swept like any batch; `gj.plot_map` draws one number per "
               "member: here the contact switches per mesh period, averaged over the whole run "
               "(0: the teeth never separate; separation and back-flank impacts make them)."),
        ("code", """side = 6 if SMALL else 60
grid = gj.grid(nu=np.linspace(1.0, 3.0, side), B=np.linspace(0.5, 5.0, side))
res2 = gj.sweep(model, grid, np.zeros(2), n_transient, n_record, **opts)
assert res2.n_failed == 0
switches = res2.num_events / (n_transient + n_record)
ax = gj.plot_map(res2, switches, label="contact switches per mesh period")
plt.show()"""),
        ("md", "**Regime map.** Per member: a transient, then the Lyapunov spectrum (tangent "
               "maps by forward-mode AD of the exact flow, riding in the engine's lanes) and the "
               "section points of the same "
               "run; a member is chaotic when $\\lambda_1$ exceeds a threshold set by its "
               "convergence estimate. The exponents of a gear model sum to $-2\\zeta$ exactly "
               "(the flow contracts areas by $e^{-2\\zeta t}$), a check of every member."),
        ("code", """side = 3 if SMALL else 30   # 30 x 30: several minutes on 2 CPU cores
n_record_rm, n_lyap = (32, 64) if SMALL else (64, 300)
rm = gj.regime_map(model, gj.grid(nu=np.linspace(1.0, 3.0, side), B=np.linspace(0.5, 5.0, side)),
                   np.zeros(2), n_transient, n_record_rm, n_lyap, max_period=n_record_rm // 2)
labels = [f"period {p}" if c == gj.Regime.PERIODIC else gj.Regime(int(c)).name.lower()
          for c, p in zip(np.asarray(rm.code), np.asarray(rm.period))]
print(collections.Counter(labels).most_common())
assert np.all(np.asarray(rm.status) == gj.Status.SUCCESS)
np.testing.assert_allclose(np.sum(np.asarray(rm.exponents), axis=1), -2 * 0.08, atol=1e-4)
lam1, chaotic = np.asarray(rm.exponents)[:, 0], np.asarray(rm.code) == gj.Regime.CHAOTIC
for kind, mask in (("chaotic", chaotic), ("not chaotic", ~chaotic)):
    if mask.any():
        print(f"{kind}: {mask.sum()} members, λ1 in [{lam1[mask].min():.4f}, "
              f"{lam1[mask].max():.4f}]")
ax = gj.plot_regime_map(rm, title="ζ = 0.08, B₀ = 1, η = 7")
plt.show()"""),
    ],
    "fitting_transmission_error.ipynb": [
        ("md", "# Fitting the model to a transmission-error record\n\nA measured-like record "
               "made from known parameters (with noise), written to CSV and read back as a "
               "real measurement would be, then `gj.fit` (Levenberg–Marquardt on the exact, "
               "event-located model, forward-mode derivatives) from a guess 13-38 % off, with "
               "Gauss–Newton standard errors. The maths: `docs/fit.md`; the CSV format: "
               "`docs/data.md`."),
        ("code", SETUP + """
import json, tempfile"""),
        ("md", "Tooth separation every mesh period, no back-flank contact (so the backlash "
               "$\\eta$ leaves no trace in the record and is not fitted); three mesh periods, "
               "Gaussian noise of 1 % of the TE range. The record is integrated by Dopri8 at "
               "rtol = atol = 1e-11, not by the fit's integrator (the defaults, "
               "`gj.IntegrationOptions()`: Tsit5 at 1e-9), so the fit is not checked against "
               "its own integration error."),
        ("code", """true = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, eta=7.0, contact_ratio=1.5)
model = gj.SatoModel(**true)
data = gj.synthetic_transmission_error(model, (0.5, 0.0), 3 * float(model.period),
                                       n_samples=61 if SMALL else 301, noise=0.01,
                                       key=jax.random.key(1), solver=diffrax.Dopri8(),
                                       rtol=1e-11, atol=1e-11)   # not the fit's integrator
print(f"{len(data)} samples, noise std {data.noise_std:.4f}")
out = tempfile.mkdtemp(prefix="gearjax_fit_")
path = os.path.join(out, "te.csv")
np.savetxt(path, np.column_stack([data.t, data.te, data.sigma]), delimiter=",",
           header="t,te,sigma", comments="", fmt="%.17g")
record = gj.load_transmission_error(path)   # time_scale=..., te_unit="um", ... for SI records
assert np.array_equal(record.te, data.te) and np.array_equal(record.sigma, data.sigma)
with open(path) as f:
    print("".join(f.readlines()[:3]))"""),
        ("code", """guess = dict(zeta=0.11, contact_ratio=1.3, B=2.6, B0=1.3)
result = gj.fit(gj.SatoModel(**(true | guess)), record.t, record.te, tuple(guess),
                sigma=record.sigma)
print(f"converged {result.converged} in {result.n_steps} steps ({result.wall_time:.1f} s, "
      f"compilation included); chi2/dof = {result.sigma2:.2f} with {result.dof} dof")
print(f"{'':15s}{'true':>8s}{'guess':>8s}{'fit':>9s}{'± stderr':>10s}{'(fit-true)/se':>15s}")
for name in result.names:
    z = (result.params[name] - true[name]) / result.stderr[name]
    print(f"{name:15s}{true[name]:8.3f}{guess[name]:8.3f}{result.params[name]:9.4f}"
          f"{result.stderr[name]:10.4f}{z:15.2f}")
    assert abs(z) < 4, name   # recovered within a few standard errors
print("fitted initial state", result.y0, "(true: 0.5, 0)")
assert result.converged
assert 0.4 < result.sigma2 < 2.0   # the residuals match the noise level given by sigma"""),
        ("code", """fig, ax = plt.subplots(2, 1, figsize=(9, 5), sharex=True,
                       gridspec_kw={"height_ratios": [3, 1]})
ax[0].plot(record.t, record.te, ".", ms=4, color="0.5", label="data")
ax[0].plot(data.t, data.clean, "k--", lw=1, label="truth (noise-free)")
ax[0].plot(result.ts, result.te_fit, "C0", lw=1.5, label="fit")
ax[0].set_ylabel("transmission error x"); ax[0].legend()
ax[1].plot(result.ts, result.residuals / record.sigma, ".", color="C3")
ax[1].set(xlabel="t (dimensionless)", ylabel="residual / σ")
plt.show()"""),
        ("md", "`gj.write_fit_report` writes the estimates, standard errors, covariance and fit "
               "statistics as JSON, and a PNG of data against fit."),
        ("code", """json_path, png_path = gj.write_fit_report(result, out, record.t, record.te)
with open(json_path) as f:
    report = json.load(f)
print(json_path, png_path)
print({k: report[k] for k in ("params", "stderr", "rss", "dof", "converged")})
assert report["params"] == result.params"""),
    ],
    "user_model_bilinear.ipynb": [
        ("md", "# Your own model: the bilinear oscillator\n\nA model of your own goes through "
               "every analysis of gearjax once it is a `gj.SwitchedModel`: its parameters, "
               "`n_state`, its switching surfaces and the smooth vector field of each region "
               "(`docs/user_models.md`). The example: the oscillator with one clearance of "
               "Shaw & Holmes (J. Sound Vib. 90(1), 1983), "
               "$x'' + 2\\zeta x' + x + \\alpha (x - g) H(x - g) = F\\cos\\nu t$, a stop of "
               "relative stiffness $\\alpha$ beyond the gap $g$. It is linear on each side, so "
               "its response below the gap, and the gap at which that response grazes the "
               "stop, are closed forms to compare with."),
        ("code", SETUP + """
import jax.numpy as jnp"""),
        ("code", """class Bilinear(gj.SwitchedModel):
    \"\"\"x'' + 2 zeta x' + x + alpha (x - g) H(x - g) = F cos(nu t): a stop beyond the gap g.\"\"\"

    zeta: float
    alpha: float
    gap: float
    F: float
    nu: float

    n_state = 2

    @property
    def switching_names(self):
        return ("clearance",)

    def switching_surfaces(self, t, y):
        return jnp.stack([self.gap - y[0]])          # the clearance, > 0 while free

    def region_vector_field(self, t, y, side, piece, t_period):
        x, v = y[0], y[1]
        k = jnp.where(side[0] < 0, self.alpha, 0.0)  # the stop's stiffness, where engaged
        a = self.F * jnp.cos(self.nu * t) - 2 * self.zeta * v - x - k * (x - self.gap)
        return jnp.stack([v, a])

    def check(self):
        return gj.check_fields(self, [
            ("zeta", "zeta", dict(low=0.0, allowed="zeta >= 0")),
            ("alpha", "alpha", dict(low=0.0, allowed="alpha >= 0")),
            ("gap", "gap", dict(allowed="any finite gap")),
            ("F", "F", dict(allowed="any finite amplitude")),
            ("nu", "nu", dict(low=0.0, low_open=True, allowed="nu > 0")),
        ])


P = dict(zeta=0.05, alpha=4.0, gap=1.0, F=0.5)
model = Bilinear(**P, nu=1.0)
# The one requirement: the field is continuous across the stop (no jump at x = g).
print("jumps on the stop:", gj.check_continuity(model, np.linspace(0, 6, 4),
                                                 jnp.array([[1.0, -2.0], [1.0, -0.5],
                                                            [1.0, 0.5], [1.0, 2.0]])).ravel())


def linear_amplitude(nu, zeta=P["zeta"], F=P["F"]):
    \"\"\"|A| of the free steady state x = Re(A e^{i nu t}); it grazes the stop at |A| = g.\"\"\"
    return np.abs(F / (1 - nu**2 + 2j * zeta * nu))"""),
        ("md", "**A trajectory.** Near resonance the response reaches beyond the gap every "
               "period; each switch is located as an event and the integration restarts there "
               "in the other region."),
        ("code", """T = float(model.period)
ts = np.linspace(0.0, 40 * T, 2001)
sol = gj.simulate(model, np.zeros(2), ts[-1], ts=ts)
print(f"{int(sol.stats.num_events)} switches, {int(sol.stats.num_accepted_steps)} steps")
fig, ax = plt.subplots(figsize=(9, 3))
ax.plot(sol.ts, sol.ys[:, 0], lw=0.8)
ax.axhline(P["gap"], color="k", ls="--", lw=0.8, label="gap g")
ax.set(xlabel="t", ylabel="x", title="from rest at ν = 1"); ax.legend()
plt.show()"""),
        ("md", "**A sweep in ν** on the lane engine, with the Lyapunov spectrum of every member "
               "and its classification. The response stays linear (period 1, below the gap) "
               "until $|A(\\nu)| = g$; the exponents sum to $-2\\zeta$ exactly (the divergence "
               "of the field is $-2\\zeta$ on both sides), a check of every member."),
        ("code", """nus = np.linspace(0.5, 2.0, 40 if SMALL else 300)
n_transient, n_record = (60, 16) if SMALL else (200, 32)
res = gj.sweep(model, {"nu": nus}, np.zeros(2), n_transient, n_record, lyapunov=True,
               classify=True)
assert res.n_failed == 0
print("max |sum of exponents + 2 zeta|:", np.max(np.abs(res.exponents.sum(axis=1) + 0.1)))
labels = [gj.regime_label(r, p) for r, p in zip(res.regime, res.period)]
print({k: labels.count(k) for k in sorted(set(labels))})
fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
gj.plot_bifurcation(res, "nu", ax=ax[0], s=3 if SMALL else 1)
ax[0].axhline(P["gap"], color="k", ls="--", lw=0.8)
ax[0].set_title("Poincaré points; dashed: the gap")
ax[1].plot(nus, res.exponents[:, 0], ".", ms=3)
ax[1].axhline(-P["zeta"], color="k", lw=0.5)
ax[1].set(xlabel="ν", ylabel="λ₁")
plt.show()"""),
        ("md", "**A periodic orbit** by shooting, its monodromy matrix by forward-mode AD "
               "through the event-located flow (no saltation term: the field is continuous), "
               "and the Floquet multipliers. Below the gap it is the linear oscillator's: "
               "multipliers $e^{(-\\zeta \\pm i\\sqrt{1-\\zeta^2})T}$."),
        ("code", """for nu in (1.8, 1.0):   # below the gap, then through the stop twice a period
    m = Bilinear(**P, nu=nu)
    guess = gj.poincare(m, np.zeros(2), 100, 1).ys[0]
    orbit = gj.find_periodic_orbit(m, guess)
    Tn = 2 * np.pi / nu
    print(f"nu = {nu}: y0 = {np.asarray(orbit.y0)}, multipliers {np.asarray(orbit.multipliers)}, "
          f"stable {bool(orbit.stable)}; det M / exp(-2 zeta T) = "
          f"{np.linalg.det(np.asarray(orbit.monodromy)) / np.exp(-2 * P['zeta'] * Tn):.9f}")
    if nu == 1.8:
        mu = np.exp((-P["zeta"] + 1j * np.sqrt(1 - P["zeta"] ** 2)) * Tn)
        print(f"   the linear oscillator's multipliers: {mu:.8f} and its conjugate")"""),
        ("md", "**Continuation** of the free orbit in ν up to the stop: the grazing (the "
               "orbit's minimum clearance $g - \\max x$ passes through zero) is located by a "
               "Newton solve on the grazing system and compared with the closed form "
               "$|A(\\nu)| = g$; a period doubling follows it closely (the multipliers move "
               "like $\\sqrt{\\nu - \\nu_g}$ past a grazing of a continuous piecewise-linear "
               "system)."),
        ("code", """from scipy.optimize import brentq

nu_graze = brentq(lambda nu: linear_amplitude(nu) - P["gap"], 0.6, 0.8, xtol=1e-15)
m0 = Bilinear(**P, nu=0.66)
orbit0 = gj.find_periodic_orbit(m0, gj.poincare(m0, np.zeros(2), 100, 1).ys[0])
branch = gj.continuation(m0, "nu", orbit0, (0.66, 0.76), step=0.004, max_step=0.004,
                         max_steps=60 if SMALL else 80)
for b in branch.bifurcations:
    print(b)
graze = next(b for b in branch.bifurcations if "grazing" in b.kind)
print(f"grazing at nu = {graze.param_value:.10f}; closed form {nu_graze:.10f}")
ax = gj.plot_branch(branch)
ax.axhline(P["gap"], color="k", ls="--", lw=0.8)
plt.show()"""),
        ("md", "**The grazing curve** in the plane (ν, g): where the free orbit just touches the "
               "stop, continued by `gj.bifurcation_curve`, against $g = |A(\\nu)|$."),
        ("code", """index = branch.bifurcations.index(graze)
curve = gj.bifurcation_curve(branch, index, "gap", bounds=(0.8, 1.3), branch_bounds=(0.5, 1.0),
                             step=0.02, max_steps=20 if SMALL else 60)
nu_c, gap_c = curve.values["nu"], curve.values["gap"]
print(f"{len(nu_c)} points; max |g - |A(nu)|| = "
      f"{np.max(np.abs(gap_c - linear_amplitude(nu_c))):.2e}")
fig, ax = plt.subplots(figsize=(6, 4))
grid_nu = np.linspace(0.5, 1.0, 200)
ax.plot(grid_nu, linear_amplitude(grid_nu), "k-", lw=0.8, label="|A(ν)| (closed form)")
ax.plot(nu_c, gap_c, "C1o", ms=3, label="bifurcation_curve")
ax.set(xlabel="ν", ylabel="gap g", ylim=(0.7, 1.4)); ax.legend()
plt.show()"""),
        ("md", "**Fitting** $\\zeta$ and $\\alpha$ (and the initial state) to a noisy record of "
               "$x$ over three periods of the response at ν = 1, made by Dopri8 at 1e-11 (not "
               "the fit's integrator), from a guess 60 % and 25 % off."),
        ("code", """m1 = Bilinear(**P, nu=1.0)
y_on = gj.poincare(m1, np.zeros(2), 100, 1).ys[0]          # on the attractor
ts = np.linspace(0.0, 3 * float(m1.period), 61 if SMALL else 121)
clean = gj.simulate(m1, y_on, ts[-1], ts=ts, solver=diffrax.Dopri8(), rtol=1e-11,
                    atol=1e-11).ys[:, 0]
sigma = 0.01
record = np.asarray(clean) + sigma * np.random.default_rng(0).standard_normal(ts.size)
result = gj.fit(Bilinear(**(P | dict(zeta=0.08, alpha=3.0)), nu=1.0), ts, record,
                ("zeta", "alpha"), sigma=sigma)
for name in result.names:
    z = (result.params[name] - P[name]) / result.stderr[name]
    print(f"{name}: true {P[name]}, fit {result.params[name]:.4f} ± {result.stderr[name]:.4f} "
          f"((fit - true) / stderr = {z:.2f})")
    assert abs(z) < 4, name   # recovered within a few standard errors
print(f"chi2/dof = {result.sigma2:.2f}")
assert result.converged
fig, ax = plt.subplots(figsize=(9, 3))
ax.plot(ts, record, ".", color="0.5", ms=4, label="record")
ax.plot(result.ts, result.te_fit, "C0", label="fit")
ax.axhline(P["gap"], color="k", ls="--", lw=0.8)
ax.set(xlabel="t", ylabel="x"); ax.legend()
plt.show()"""),
    ],
}


def cell(kind, src, index):
    lines = src.splitlines(keepends=True)
    # Cell ids (nbformat 4.5) fixed by position, so that a rewrite changes only what changed.
    if kind == "md":
        return {"cell_type": "markdown", "id": f"cell-{index}", "metadata": {}, "source": lines}
    return {"cell_type": "code", "execution_count": None, "id": f"cell-{index}", "metadata": {},
            "outputs": [], "source": lines}


def notebook(name):
    """The notebook `name` as a dict (nbformat 4.5), its sources from NOTEBOOKS, no outputs."""
    return {"cells": [cell(k, s, i) for i, (k, s) in enumerate(NOTEBOOKS[name])], "metadata": {
        "kernelspec": {"display_name": "Python 3", "language": "python", "name": "python3"},
        "language_info": {"name": "python"}}, "nbformat": 4, "nbformat_minor": 5}


def execute(nb, cwd, timeout=None):
    """Run every cell of `nb` (a dict) in a fresh python3 kernel with nbclient, started in
    `cwd`; returns the executed notebook (a dict), raising `nbclient.exceptions.CellExecutionError`
    on the first cell that fails. The kernel inherits this process's environment
    (`GEARJAX_SMALL=1` for the small run)."""
    import nbclient
    import nbformat

    node = nbformat.reads(json.dumps(nb), as_version=4)   # sources as strings
    client = nbclient.NotebookClient(node, timeout=timeout, kernel_name="python3",
                                     resources={"metadata": {"path": cwd}})
    client.execute()
    return json.loads(nbformat.writes(node))


def write(nb, path):
    with open(path, "w", encoding="utf-8") as f:
        json.dump(nb, f, indent=1, ensure_ascii=False)
        f.write("\n")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", metavar="NOTEBOOK",
                        help=f"notebooks to write (default: all): {', '.join(NOTEBOOKS)}")
    parser.add_argument("--execute", action="store_true",
                        help="execute each notebook (full size) and store its outputs")
    args = parser.parse_args(argv)
    unknown = [n for n in args.names if n not in NOTEBOOKS]
    if unknown:
        parser.error(f"unknown notebook {unknown[0]!r}; allowed: {', '.join(NOTEBOOKS)}")
    if args.execute and os.environ.get("GEARJAX_SMALL") == "1":
        parser.error("--execute stores full-size outputs: unset GEARJAX_SMALL")
    for name in args.names or NOTEBOOKS:
        nb = notebook(name)
        if args.execute:
            start = time.perf_counter()
            nb = execute(nb, HERE)
            for c in nb["cells"]:   # no per-run timings in the stored file
                c.get("metadata", {}).pop("execution", None)
            print(f"{name}: executed in {time.perf_counter() - start:.0f} s", file=sys.stderr)
        write(nb, os.path.join(HERE, name))


if __name__ == "__main__":
    main()
