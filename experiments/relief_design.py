"""Profile relief by gradient: the tip relief of a spur pair that minimises the dynamic factor.

    python experiments/relief_design.py --out docs          # full size (measured in the page)
    python experiments/relief_design.py --quick --out /tmp/rd   # reduced sizes (the test)

**The pair.** The ISO/TR 6336-30 example 1 pair in spur form (z = 17/103, m_n = 8 mm,
b = 100 mm, x1 = 0.145, basic rack h_fP = 1.4 m_n, rho_fP = 0.39 m_n, T1 = 9000 N m,
beta = 0), with a mesh damping ratio zeta = 0.1, a normal backlash j_bn = 300 µm and a
harmonic transmission error of 5 µm at mesh frequency (`te_amplitude`; no per-tooth pitch
errors, so the excitation repeats every mesh period and the steady state is a period-1 orbit).
Its Müller (spring-palisade) model, `pair.to_muller_model(a=a, b=b)`: `a` the tip-relief
parabola, `b` the linear profile term, both in units of the length scale delta_ref.

**The objective.** J(a, b) = the mean over the speeds N = n1/n_E1 in `SPEEDS` (the main
resonance, where the unrelieved pair's K_v is highest) of the peak dynamic load over the static
load, K_v = max P(t)/P_st, of the stable period-1 orbit at that speed (`gj.load_measures` over
one mesh period from the orbit's state at t = 0).

**Gradient.** Through the periodic orbits: at each speed the orbit y*(a, b) is found by
shooting (`gj.find_periodic_orbit`, warm-started from the previous iterate's orbit) and its
derivative by the implicit function theorem, dy*/dtheta = -(M - I)^{-1} dphi/dtheta, with M the
monodromy matrix and dphi/dtheta by `jax.jacfwd` of the one-period flow `gj.flow` in the model's
fields (a, b); the peak's total derivative by `jax.jacfwd` of `gj.load_measures` from
`gj.FlowState.start(model, 0, y*)` along (theta, dy*/dtheta) (Danskin's theorem for the
refined maximum, `gearjax._loads`). With `--gradient steady_state` (the default when gearjax has
`steady_state`) the same derivative comes from `gj.steady_state` in reverse mode
(`jax.value_and_grad`): the orbit implicitly, through optimistix's implicit adjoint.

**Optimiser.** optax.adam on the box-normalised variables u = (theta - lower)/(upper - lower),
a cosine-decayed learning rate, the iterate projected onto the box [0, 1]^2 after each step
(`optax.projections.projection_box`); from the unrelieved pair a = b = 0. The optimum reported
is the best iterate.

**Brute force.** For each speed, `gj.sweep(model, gj.grid(a=..., b=...), ...)` from the static
deflection reaches each member's steady state; the peak load per member is then
`jax.vmap` of `gj.load_measures` from `gj.FlowState.start(member, 0, y_last)`. J over the grid,
its best node, and the check: the gradient optimum lies in the best node's cell or a
neighbouring one, and J(optimum) <= J(best node).

**Curves.** `gj.dynamic_factor(pair, N, unit="N", kind="muller", model_options=...)`, swept up
and down, for the start and the optimum over N = 0.2 - 2.0, beside ISO 6336-1 method B's K_v
(`pair.iso_dynamic_factor`) with `tip_relief` the physical relief of each design,
C_a = a xi_e^2 delta_ref (xi_e = (eps - 1)/eps; `MullerModel`: relief a xi_e^2 at the entry and
exit points).

Writes OUT/relief_design.md, OUT/relief_design.json and OUT/relief_design.png.
"""

import argparse
import dataclasses
import json
import os
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

import gearjax as gj  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent

# The ISO/TR 6336-30 example 1 pair (tests/test_physical.py), spur (beta = 0), and the choices
# of this study: damping, backlash, transmission error (no pitch errors: period 1).
PAIR = dict(z1=17, z2=103, m_n=8.0, b=100.0, alpha_n=20.0, beta=0.0, x1=0.145, x2=0.0,
            h_fP=1.4, h_aP=1.0, rho_fP=0.39, T1=9000.0, zeta=0.1, backlash=300.0,
            te_amplitude=5.0)
# Bounds of the design variables (units of delta_ref = 64.6 µm here). 0 <= a <= 30: a tip
# relief at the entry and exit points of up to 30 xi_e^2 = 4.5 delta_ref = 291 µm, 2.7 times the
# single-contact static deflection 1/0.6 delta_ref = 108 µm (3.8 times ISO's mean-stiffness
# delta_st = 76 µm); |b| <= 2: a linear deviation along the path of at most 2 delta_ref = 129 µm
# (1.2 single-contact static deflections). The backlash keeps the flanks apart over the whole
# box (eta + 2 min(a r + b xi) >= eta - 4 > 0).
BOUNDS = dict(a=(0.0, 30.0), b=(-2.0, 2.0))
START = (0.0, 0.0)
SIZES = dict(
    full=dict(speeds=(0.8, 0.9, 1.0, 1.1, 1.2), n_grid=(11, 11), steps=60, lr=0.05,
              curve=np.round(np.arange(0.2, 2.0001, 0.05), 4), transient=150, curve_transient=150),
    # The test's sizes: the same speeds and optimiser, a coarser grid, four curve speeds.
    quick=dict(speeds=(0.8, 0.9, 1.0, 1.1, 1.2), n_grid=(7, 7), steps=60, lr=0.05,
               curve=np.array([0.5, 0.9, 1.0, 1.5]), transient=100, curve_transient=60),
)
SETTLE = 300          # mesh periods integrated before re-shooting when an orbit is lost
SAMPLES = 32          # load samples per stiffness piece (gj.load_measures' default)


def make_pair(n1=1000.0, **overrides) -> gj.SpurGearPair:
    """The study's pair at the speed `n1` [min^-1]."""
    return gj.SpurGearPair(**{**PAIR, **overrides}, n1=float(n1))


def relief_scale(pair) -> dict:
    """The mapping of the dimensionless relief to microns: C_a = a xi_e^2 delta_ref."""
    eps = pair.contact_ratio
    xi_e = (eps - 1.0) / eps
    delta_um = pair.scales("rectangular")["delta_ref"] * 1e6
    return dict(contact_ratio=eps, xi_e=xi_e, delta_ref_um=delta_um,
                um_per_a=xi_e**2 * delta_um)


def speed_models(pair, speeds):
    """The unrelieved Müller model of the pair at each resonance ratio N in `speeds`."""
    n_E1 = pair.resonance_speed
    return [dataclasses.replace(pair, n1=float(N) * n_E1).to_muller_model() for N in speeds]


def with_ab(model, theta):
    """`model` with the profile terms (a, b) = theta (traced or not)."""
    theta = jnp.asarray(theta, jnp.result_type(model.a))
    return eqx.tree_at(lambda m: (m.a, m.b), model, (theta[0], theta[1]))


# ---------------------------------------------------------------------------------------------
# The peak load of the periodic orbit and its gradient in (a, b)


@eqx.filter_jit
def _peak_and_gradient_implicit(base, theta, y, monodromy):
    """K_v of the orbit through `y` and dK_v/dtheta: the orbit's derivative by the implicit
    function theorem, dy/dtheta = -(M - I)^{-1} dphi/dtheta (dphi/dtheta by jax.jacfwd of the
    one-period flow), the peak's by jax.jacfwd of load_measures along (theta, dy/dtheta)."""
    T = base.period

    def phi(th):
        return gj.flow(with_ab(base, th), 0.0, T, y)[0]

    dphi = jax.jacfwd(phi)(theta)                                 # (n_state, 2)
    n = y.shape[0]
    dy = jnp.linalg.solve(jnp.eye(n, dtype=y.dtype) - monodromy, dphi)
    dy = jax.lax.stop_gradient(dy)

    def peak(th):
        m = with_ab(base, th)
        meas, _ = gj.load_measures(m, gj.FlowState.start(m, 0.0, y + dy @ (th - theta)), 1,
                                   samples=SAMPLES)
        return meas.peak, (meas.peak, meas.minimum)

    g, (p, minimum) = jax.jacfwd(peak, has_aux=True)(theta)
    return p, g, minimum


@eqx.filter_jit
def _peak_and_gradient_steady(base, theta, guess):
    """K_v and its gradient by `gj.steady_state` in reverse mode."""

    def peak(th):
        ss = gj.steady_state(with_ab(base, th), guess, samples=SAMPLES)
        return ss.measures.peak, ss

    (p, ss), g = jax.value_and_grad(peak, has_aux=True)(theta)
    mu = jnp.max(jnp.abs(ss.multipliers))
    ok = ss.orbit.converged & (ss.orbit.status == 0) & (mu < 1)
    return p, g, ss.measures.minimum, ss.orbit.y0, ok, ss.orbit.n_iter


class Objective:
    """J(theta) = mean over the speeds of the orbits' K_v, with its gradient.

    Keeps one orbit guess per speed (the last orbit found there: warm starts). An orbit that is
    not found, or not stable, is searched again after integrating `SETTLE` periods from the
    guess (the attractor that the flow reaches).
    """

    def __init__(self, models, backend: str):
        self.models = models
        self.backend = backend
        self.guesses = [jnp.asarray([float(m.B0), 0.0]) for m in models]
        self.n_shoot = 0
        self.n_settle = 0
        self.newton_steps = 0

    def _settle(self, model, guess):
        self.n_settle += 1
        state = gj.advance(model, gj.FlowState.start(model, 0.0, guess), SETTLE * model.period)
        return state.y

    def _orbit(self, model, guess):
        for attempt in range(2):
            orbit = gj.find_periodic_orbit(model, guess, throw=False)
            self.n_shoot += 1
            self.newton_steps += int(orbit.n_iter)
            if bool(orbit.converged) and int(orbit.status) == 0 and bool(orbit.stable):
                return orbit
            guess = self._settle(model, guess)
        raise RuntimeError(f"no stable period-1 orbit found at nu = {float(model.nu)!r}, "
                           f"a = {float(model.a)!r}, b = {float(model.b)!r}")

    def at_speed(self, i, theta):
        """(K_v, dK_v/dtheta, K_min) at speed `i`; updates the speed's guess."""
        base = self.models[i]
        theta = jnp.asarray(theta, jnp.float64)
        if self.backend == "steady_state":
            for attempt in range(2):
                p, g, minimum, y0, ok, n_iter = _peak_and_gradient_steady(base, theta,
                                                                          self.guesses[i])
                self.n_shoot += 1
                self.newton_steps += int(n_iter)
                if bool(ok):
                    self.guesses[i] = y0
                    return float(p), np.asarray(g), float(minimum)
                self.guesses[i] = self._settle(with_ab(base, theta), self.guesses[i])
            raise RuntimeError(f"steady_state: no stable orbit at speed {i}, theta = {theta}")
        model = with_ab(base, theta)
        orbit = self._orbit(model, self.guesses[i])
        self.guesses[i] = orbit.y0
        p, g, minimum = _peak_and_gradient_implicit(base, theta, orbit.y0, orbit.monodromy)
        return float(p), np.asarray(g), float(minimum)

    def __call__(self, theta):
        """(J, dJ/dtheta, per-speed K_v, per-speed K_min)."""
        rows = [self.at_speed(i, theta) for i in range(len(self.models))]
        peaks = np.array([r[0] for r in rows])
        grads = np.stack([r[1] for r in rows])
        return float(peaks.mean()), grads.mean(axis=0), peaks, np.array([r[2] for r in rows])


# ---------------------------------------------------------------------------------------------
# The optimisation


def optimise(objective, steps: int, lr: float, start=START):
    """Projected Adam in the box-normalised variables; returns the iterates' record."""
    lo = np.array([BOUNDS["a"][0], BOUNDS["b"][0]])
    hi = np.array([BOUNDS["a"][1], BOUNDS["b"][1]])
    span = hi - lo
    u = jnp.asarray((np.asarray(start, float) - lo) / span)
    opt = optax.adam(optax.cosine_decay_schedule(lr, steps, alpha=0.05))
    state = opt.init(u)
    record = []
    for k in range(steps + 1):
        theta = lo + np.asarray(u) * span
        J, grad, peaks, minima = objective(theta)
        record.append(dict(iteration=k, a=float(theta[0]), b=float(theta[1]), J=J,
                           grad=[float(g) for g in grad], peaks=peaks.tolist(),
                           minima=minima.tolist()))
        if k == steps:
            break
        g_u = jnp.asarray(grad * span)      # dJ/du = dJ/dtheta * (hi - lo)
        # optax's bias correction raises a float to an int32 count: allowed under standard
        # promotion, refused under the strict promotion that the tests switch on.
        with jax.numpy_dtype_promotion("standard"):
            updates, state = opt.update(g_u, state, u)
        u = optax.projections.projection_box(optax.apply_updates(u, updates), 0.0, 1.0)
    return record


def finite_difference_check(objective, theta, h=(1e-3, 1e-4)):
    """Central differences of J at `theta` (orbits found again at the perturbed designs)
    against the implicit gradient."""
    J, grad, _, _ = objective(theta)
    fd = []
    for j, hj in enumerate(h):
        e = np.zeros(2)
        e[j] = hj
        fd.append((objective(theta + e)[0] - objective(theta - e)[0]) / (2 * hj))
    objective(theta)  # the guesses back at theta
    fd = np.array(fd)
    error = float(np.max(np.abs(grad - fd)) / np.max(np.abs(fd)))
    return dict(theta=list(map(float, theta)), gradient=grad.tolist(),
                finite_difference=fd.tolist(), steps=list(h), relative_error=error)


# ---------------------------------------------------------------------------------------------
# The brute-force grid


@eqx.filter_jit
def _grid_measures(base, a, b, ys):
    def one(a_, b_, y):
        m = with_ab(base, jnp.stack([a_, b_]))
        meas, end = gj.load_measures(m, gj.FlowState.start(m, 0.0, y), 1, samples=SAMPLES)
        return meas.peak, meas.minimum, jnp.max(jnp.abs(end.y - y)), end.status

    return jax.vmap(one)(a, b, ys)


def brute_force(models, a_axis, b_axis, n_transient):
    """K_v over the (a, b) grid at each speed: a sweep to the steady state, then the load
    measures over one period from each member's last section point."""
    peaks, minima, closure, seconds = [], [], [], []
    for model in models:
        t0 = time.time()
        res = gj.sweep(model, gj.grid(a=a_axis, b=b_axis), jnp.asarray([float(model.B0), 0.0]),
                       n_transient, 4, progress=False)
        if not np.all(res.ok):
            raise RuntimeError(f"{int(np.sum(~res.ok))} grid members failed to integrate")
        y_last = jnp.asarray(res.ys[:, -1])
        p, mn, cl, st = _grid_measures(model, jnp.asarray(res.params["a"]),
                                       jnp.asarray(res.params["b"]), y_last)
        if np.any(np.asarray(st) != 0):
            raise RuntimeError("load_measures failed on grid members")
        shape = (a_axis.size, b_axis.size)
        peaks.append(np.asarray(p).reshape(shape))
        minima.append(np.asarray(mn).reshape(shape))
        closure.append(float(np.max(np.asarray(cl))))
        seconds.append(time.time() - t0)
    return np.stack(peaks), np.stack(minima), closure, seconds


def grid_verdict(a_axis, b_axis, J_grid, a_opt, b_opt):
    """The best grid node, the node nearest the optimum (the cell it lies in) and whether the
    two are the same or neighbours (at most one index apart on each axis)."""
    best = np.unravel_index(np.argmin(J_grid), J_grid.shape)
    cell = (int(np.argmin(np.abs(a_axis - a_opt))), int(np.argmin(np.abs(b_axis - b_opt))))
    distance = max(abs(int(best[0]) - cell[0]), abs(int(best[1]) - cell[1]))
    return dict(best_index=[int(best[0]), int(best[1])], best_a=float(a_axis[best[0]]),
                best_b=float(b_axis[best[1]]), best_J=float(J_grid[best]),
                optimum_cell_index=list(cell), index_distance=distance,
                in_best_cell_or_neighbour=bool(distance <= 1))


# ---------------------------------------------------------------------------------------------
# K_v curves beside ISO 6336-1


def kv_curves(pair, N, designs, n_transient, scale):
    out = {}
    for name, (a, b) in designs.items():
        t0 = time.time()
        c = gj.dynamic_factor(pair, N, unit="N", kind="muller",
                              model_options={"a": float(a), "b": float(b)},
                              n_transient=n_transient, n_record=8, iso=False)
        C_a = float(a) * scale["um_per_a"]
        iso = make_pair(tip_relief=C_a).iso_dynamic_factor(N=N)
        out[name] = dict(a=float(a), b=float(b), C_a_um=C_a, up=c.peak[0].tolist(),
                         down=c.peak[1].tolist(), minimum_up=c.minimum[0].tolist(),
                         minimum_down=c.minimum[1].tolist(), labels_up=c.labels("up"),
                         labels_down=c.labels("down"), hysteresis=c.hysteresis.tolist(),
                         jumps=c.jumps, iso=np.asarray(iso).tolist(),
                         seconds=round(time.time() - t0, 1))
    return out


# ---------------------------------------------------------------------------------------------
# Report


def figure(path, r):
    """The figure from the report: K_v curves, the landscape with the path, the convergence."""
    N_curve = np.asarray(r["curves"]["N"])
    a_axis, b_axis = np.asarray(r["grid"]["a"]), np.asarray(r["grid"]["b"])
    J_grid = np.asarray(r["grid"]["J"])
    record, best, speeds = r["iterations"], r["verdict"], r["speeds"]
    optimum = (r["optimum"]["a"], r["optimum"]["b"])
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    ax = axes[0]
    styles = dict(start=("tab:red", "unrelieved (start)"), optimum=("tab:blue", "optimum"),
                  iso_relief=("tab:green", "ISO's $B_k = 0$ relief"))
    for name, (colour, label) in styles.items():
        c = r["curves"][name]
        ax.plot(N_curve, c["up"], "-", color=colour, label=f"{label}, up")
        ax.plot(N_curve, c["down"], "--", color=colour, label=f"{label}, down")
        ax.plot(N_curve, c["iso"], ":", color=colour, lw=2,
                label=f"ISO 6336-1 B, $C_a$ = {c['C_a_um']:.0f} µm")
    ax.axvspan(min(speeds), max(speeds), color="0.9", zorder=0, label="speeds of J")
    ax.set_xlabel(r"resonance ratio $N = n_1/n_{E1}$")
    ax.set_ylabel(r"$K_v$ = peak load / static load")
    ax.set_title("dynamic factor before and after (Müller model, ISO)", fontsize=10)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)

    ax = axes[1]
    A, Bm = np.meshgrid(a_axis, b_axis, indexing="ij")
    cs = ax.contourf(A, Bm, J_grid, levels=20, cmap="viridis")
    fig.colorbar(cs, ax=ax, label=r"$J$ on the grid (sweep)")
    path_a = [it["a"] for it in record]
    path_b = [it["b"] for it in record]
    ax.plot(path_a, path_b, ".-", color="w", ms=3, lw=0.8, label="Adam iterates")
    ax.plot(path_a[0], path_b[0], "o", color="tab:red", label="start")
    ax.plot(*optimum, "*", color="tab:orange", ms=14, label="gradient optimum")
    ax.plot(best["best_a"], best["best_b"], "s", mfc="none", mec="k", ms=10,
            label="best grid node")
    ax.plot(r["iso_relief"]["a"], 0.0, "^", color="tab:green", label="ISO's $B_k = 0$ relief")
    ax.set_xlabel(r"tip-relief parabola $a$ [$\delta_{ref}$]")
    ax.set_ylabel(r"linear term $b$ [$\delta_{ref}$]")
    ax.set_title("objective landscape and the optimiser's path", fontsize=10)
    ax.legend(fontsize=7, loc="upper right")

    ax = axes[2]
    ax.plot([it["J"] for it in record], ".-", label="Adam iterates")
    ax.axhline(best["best_J"], color="k", ls=":", label="best grid node")
    ax.set_xlabel("iteration")
    ax.set_ylabel(r"$J$ = mean $K_v$ over the speeds")
    ax.set_title("convergence", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(report, out):
    """relief_design.json, .png and .md in `out`."""
    with open(os.path.join(out, "relief_design.json"), "w") as f:
        json.dump(report, f, indent=1)
    figure(os.path.join(out, "relief_design.png"), report)
    with open(os.path.join(out, "relief_design.md"), "w") as f:
        f.write(page(report))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=str(ROOT / "docs"))
    p.add_argument("--quick", action="store_true", help="reduced sizes (the test)")
    p.add_argument("--gradient", default="auto", choices=("auto", "implicit", "steady_state"),
                   help="the gradient through the orbits: gj.steady_state (reverse mode) or "
                        "the implicit function theorem written out here (forward mode); auto: "
                        "steady_state when gearjax has it")
    p.add_argument("--steps", type=int, default=None, help="optimiser iterations")
    p.add_argument("--replot", action="store_true",
                   help="rewrite the page and the figure from OUT/relief_design.json")
    args = p.parse_args(argv)
    if args.replot:
        with open(os.path.join(args.out, "relief_design.json")) as f:
            write_outputs(json.load(f), args.out)
        return 0
    size = dict(SIZES["quick" if args.quick else "full"])
    if args.steps is not None:
        size["steps"] = args.steps
    backend = args.gradient
    if backend == "auto":
        backend = "steady_state" if hasattr(gj, "steady_state") else "implicit"
    os.makedirs(args.out, exist_ok=True)
    wall = {}
    t_all = time.time()
    pair = make_pair()
    scale = relief_scale(pair)
    speeds = np.asarray(size["speeds"], float)
    models = speed_models(pair, speeds)

    t0 = time.time()
    objective = Objective(models, backend)
    fd = finite_difference_check(objective, np.array(START, float))
    wall["finite_difference_check"] = time.time() - t0

    t0 = time.time()
    record = optimise(objective, size["steps"], size["lr"])
    wall["optimisation"] = time.time() - t0
    best_it = min(record, key=lambda r: r["J"])
    optimum = (best_it["a"], best_it["b"])

    cross = None
    if backend == "steady_state" and not args.quick:
        # The same gradients by the other route (the implicit function theorem written out).
        t0 = time.time()
        other = Objective(models, "implicit")
        cross = dict(designs=[], max_peak_difference=0.0, max_gradient_difference=0.0)
        for theta in (np.array(START, float), np.array(optimum)):
            rows_ss = [objective.at_speed(i, theta) for i in range(len(models))]
            rows_im = [other.at_speed(i, theta) for i in range(len(models))]
            dp = max(abs(x[0] - y[0]) for x, y in zip(rows_ss, rows_im))
            dg = max(float(np.max(np.abs(x[1] - y[1]))) for x, y in zip(rows_ss, rows_im))
            cross["designs"].append(dict(theta=theta.tolist(), peak_difference=dp,
                                         gradient_difference=dg))
            cross["max_peak_difference"] = max(cross["max_peak_difference"], dp)
            cross["max_gradient_difference"] = max(cross["max_gradient_difference"], dg)
        wall["backend_cross_check"] = time.time() - t0

    t0 = time.time()
    a_axis = np.linspace(*BOUNDS["a"], size["n_grid"][0])
    b_axis = np.linspace(*BOUNDS["b"], size["n_grid"][1])
    peaks_grid, minima_grid, closure, sweep_seconds = brute_force(models, a_axis, b_axis,
                                                                  size["transient"])
    J_grid = peaks_grid.mean(axis=0)
    wall["brute_force"] = time.time() - t0
    verdict = grid_verdict(a_axis, b_axis, J_grid, *optimum)
    # The best node again through the optimiser's own route (shooting): the two routes agree?
    J_best_shoot = objective(np.array([verdict["best_a"], verdict["best_b"]]))[0]
    verdict["best_J_by_shooting"] = J_best_shoot
    verdict["optimum_J"] = best_it["J"]
    verdict["optimum_no_worse"] = bool(best_it["J"] <= verdict["best_J"])
    verdict["optimum_no_worse_than_shooting"] = bool(best_it["J"] <= J_best_shoot)

    # ISO 6336-1's best relief for K_v: B_k = |1 - c' C_a / w| = 0, C_a = w / c' (linear term 0).
    iso_opt_C_a = pair.line_load / pair.c_prime
    iso_design = (iso_opt_C_a / scale["um_per_a"], 0.0)
    J_iso_design, _, peaks_iso_design, _ = objective(np.array(iso_design))

    t0 = time.time()
    curves = kv_curves(pair, size["curve"], dict(start=START, optimum=optimum,
                                                 iso_relief=iso_design),
                       size["curve_transient"], scale)
    wall["kv_curves"] = time.time() - t0
    wall["total"] = time.time() - t_all
    wall = {k: round(v, 1) for k, v in wall.items()}

    report = dict(
        pair=PAIR, bounds=BOUNDS, start=list(START), speeds=speeds.tolist(), sizes={
            k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in size.items()},
        gradient_backend=backend, quick=bool(args.quick), scale=scale,
        n_E1_rpm=pair.resonance_speed, iso_N_S=pair.N_S, line_load=pair.line_load,
        c_prime=pair.c_prime,
        iso_relief=dict(C_a_um=iso_opt_C_a, a=iso_design[0], b=0.0, J=J_iso_design,
                        peaks=peaks_iso_design.tolist()),
        finite_difference=fd, backend_cross_check=cross, iterations=record, optimum=dict(
            a=optimum[0], b=optimum[1], J=best_it["J"], iteration=best_it["iteration"],
            C_a_um=optimum[0] * scale["um_per_a"], peaks=best_it["peaks"],
            minima=best_it["minima"]),
        final=dict(a=record[-1]["a"], b=record[-1]["b"], J=record[-1]["J"]),
        start_J=record[0]["J"], start_peaks=record[0]["peaks"],
        grid=dict(a=a_axis.tolist(), b=b_axis.tolist(), J=J_grid.tolist(),
                  peaks=peaks_grid.tolist(), minima=minima_grid.tolist(),
                  closure_max=closure, sweep_seconds=[round(s, 1) for s in sweep_seconds]),
        verdict=verdict, curves=dict(N=np.asarray(size["curve"]).tolist(), **curves),
        counts=dict(shooting_solves=objective.n_shoot, newton_steps=objective.newton_steps,
                    settles=objective.n_settle),
        wall_seconds=wall, versions=dict(gearjax=gj.__version__, jax=jax.__version__,
                                         optax=optax.__version__))
    write_outputs(report, args.out)
    print(json.dumps(dict(start_J=report["start_J"], optimum=report["optimum"],
                          verdict=verdict, fd=fd, wall=wall, counts=report["counts"]),
                     indent=1))
    return 0


def _fmt(x, digits=3):
    return f"{x:.{digits}f}"


def _curve_at(r, name, N):
    """(up, down, ISO) of curve `name` at the curve speed nearest N."""
    Ns = np.asarray(r["curves"]["N"])
    i = int(np.argmin(np.abs(Ns - N)))
    c = r["curves"][name]
    return Ns[i], c["up"][i], c["down"][i], c["iso"][i]


def _range_means(r, name):
    """Mean |computed - ISO| and mean computed, ISO per ISO 6336-1 range of N (up sweep)."""
    Ns = np.asarray(r["curves"]["N"])
    c = r["curves"][name]
    up, iso = np.asarray(c["up"]), np.asarray(c["iso"])
    N_S = r["iso_N_S"]
    ranges = [("subcritical", Ns <= N_S), ("main resonance", (Ns > N_S) & (Ns <= 1.15)),
              ("intermediate", (Ns > 1.15) & (Ns < 1.5)), ("supercritical", Ns >= 1.5)]
    out = []
    for label, sel in ranges:
        if np.any(sel):
            out.append((label, float(up[sel].mean()), float(iso[sel].mean()),
                        float(np.max(up[sel])), float(np.max(iso[sel]))))
    return out


def page(r) -> str:
    """docs/relief_design.md from the report (every number from the run)."""
    sc, v, opt = r["scale"], r["verdict"], r["optimum"]
    fd, wall, cnt = r["finite_difference"], r["wall_seconds"], r["counts"]
    speeds = r["speeds"]
    sp = ", ".join(f"{x:g}" for x in speeds)
    n_it = len(r["iterations"]) - 1
    ga, gb = r["grid"]["a"], r["grid"]["b"]
    iso_r = r["iso_relief"]
    backend = dict(implicit="the implicit function theorem written out in the experiment "
                            "(forward mode: `jax.jacfwd` of `gj.flow` and of "
                            "`gj.load_measures`)",
                   steady_state="`gj.steady_state` in reverse mode (`jax.value_and_grad`; "
                                "the orbit through optimistix's implicit adjoint)")[
        r["gradient_backend"]]
    lines = [
        "# Profile relief by gradient: the dynamic factor through the periodic orbit",
        "",
        "Written by `experiments/relief_design.py` (`python experiments/relief_design.py "
        "--out docs`" + (", **quick sizes**" if r["quick"] else "") + "); every number below "
        "is from that run (`relief_design.json`).",
        "",
        "**The problem.** Find the profile modification of a heavily loaded spur pair that "
        "minimises the peak dynamic tooth load over a speed range around the main resonance, "
        "by gradient descent through the periodic steady states, and check the answer against "
        "a brute-force sweep over the design plane and against ISO 6336-1's dynamic factor.",
        "",
        "![K_v before and after, the objective landscape with the optimiser's path, "
        "convergence](relief_design.png)",
        "",
        "## The pair, the model, the design variables",
        "",
        "The ISO/TR 6336-30 example 1 pair in spur form (`tests/test_physical.py`): "
        "$z = 17/103$, $m_n = 8$ mm, $b = 100$ mm, $x_1 = 0.145$, basic rack $h_{fP} = 1.4\\,m_n$, "
        "$\\rho_{fP} = 0.39\\,m_n$, $T_1 = 9000$ N m, $\\beta = 0$; chosen here: damping ratio "
        f"$\\zeta = {r['pair']['zeta']}$ (relative to the mean mesh stiffness), normal backlash "
        f"$j_{{bn}} = {r['pair']['backlash']:g}$ µm, a harmonic transmission error of "
        f"{r['pair']['te_amplitude']:g} µm at mesh frequency (`te_amplitude`) and no per-tooth "
        "pitch errors, so the excitation repeats every mesh period and the steady state is a "
        "period-1 orbit. Derived (`SpurGearPair`): transverse contact ratio "
        f"$\\varepsilon = {sc['contact_ratio']:.4f}$, resonance speed $n_{{E1}} = "
        f"{r['n_E1_rpm']:.0f}$ min⁻¹, line load $w = F_t/b = {r['line_load']:.0f}$ N/mm, single "
        f"stiffness $c' = {r['c_prime']:.3f}$ N/(mm µm), length scale $\\delta_{{ref}} = "
        f"{sc['delta_ref_um']:.2f}$ µm (`scales('rectangular')`: the static load over the "
        "double-contact stiffness).",
        "",
        "The model is the Müller spring palisade, `pair.to_muller_model(a=a, b=b)`: each tooth "
        "pair in mesh is a one-sided spring (stiffness 0.5 in the double-contact zones, 0.6 "
        "alone, in units of $k_{ref}$) acting on the deflection minus the pair's profile "
        "deviation along the path of contact $\\xi \\in [0, 1)$,",
        "",
        "$$e(\\xi) = a\\,r(\\xi) + b\\,\\xi,\\qquad r(\\xi) = (\\xi_e - \\xi)^2\\ (\\xi < \\xi_e),"
        "\\ 0\\ (\\xi_e \\le \\xi < \\xi_x),\\ (\\xi - \\xi_x)^2\\ (\\xi \\ge \\xi_x),$$",
        "",
        "$\\xi_e = (\\varepsilon - 1)/\\varepsilon$, $\\xi_x = 1/\\varepsilon$ (`MullerModel`). "
        "$a$ is a parabolic *long* tip relief over the whole double-contact zone, "
        "$a\\,\\xi_e^2$ at the entry and the exit points; $b$ a linear deviation from 0 at "
        "entry to $b$ at exit (a profile slope deviation). Both are in units of "
        "$\\delta_{ref}$. **Physical relief:** "
        "at the entry point (the tip of the driven gear) and the exit point (the tip of the "
        "driving gear) the mesh deviation is the tip relief of that gear, so with the same "
        "relief on both gears and no root relief",
        "",
        f"$$C_a = a\\,\\xi_e^2\\,\\delta_{{ref}} = a \\times {sc['um_per_a']:.3f}"
        f"\\ \\mu\\mathrm{{m}}\\qquad (\\xi_e = {sc['xi_e']:.4f}),$$",
        "",
        "the value set as `tip_relief` for ISO's $K_v$ (checked against `MullerModel`'s "
        "docstring: relief $a(\\varepsilon-1)^2/\\varepsilon^2$ at the entry and exit points).",
        "",
        f"**Bounds:** $0 \\le a \\le {r['bounds']['a'][1]:g}$ (a relief up to "
        f"{r['bounds']['a'][1] * sc['um_per_a']:.0f} µm, "
        f"{r['bounds']['a'][1] * sc['xi_e']**2 * 0.6:.1f} times the single-contact static "
        f"deflection $\\delta_{{ref}}/0.6 = {sc['delta_ref_um'] / 0.6:.0f}$ µm) and "
        f"${r['bounds']['b'][0]:g} \\le b \\le {r['bounds']['b'][1]:g}$ (a slope deviation up to "
        f"{r['bounds']['b'][1] * sc['delta_ref_um']:.0f} µm over the path). The backlash keeps "
        "the drive and back flanks apart over the whole box.",
        "",
        "## The quantities",
        "",
        "- Dynamic load $P(t) = \\sum_j c_j \\max(0, x - e_j)$ (minus the back-flank term), the "
        "palisade force; static load $P_{st} = B_0 = 1$.",
        "- $K_v(N; a, b) = \\max_t P(t)/P_{st}$ over one mesh period of the **stable period-1 "
        "orbit** at the resonance ratio $N = n_1/n_{E1}$ (`gj.load_measures`: each stiffness "
        "piece sampled at 32 points with one-sided limits at the jumps, the maximum refined by "
        "Newton along the flow).",
        f"- The objective $J(a, b) = \\frac{{1}}{{{len(speeds)}}}\\sum_i K_v(N_i; a, b)$ over "
        f"$N_i \\in \\{{{sp}\\}}$, the main resonance, where the unrelieved pair's $K_v$ is "
        "highest (the curves below).",
        "- The gradient through the orbits: at each speed the orbit $y^*(\\theta)$, "
        "$\\theta = (a, b)$, solves $\\varphi_T(y^*, \\theta) = y^*$ (found by shooting, "
        "`gj.find_periodic_orbit`'s Newton, warm-started from the previous iterate's orbit), so "
        "$dy^*/d\\theta = -(M - I)^{-1}\\,\\partial\\varphi_T/\\partial\\theta$ with the "
        "monodromy matrix $M$, and $dK_v/d\\theta = \\partial K_v/\\partial\\theta + "
        "\\partial K_v/\\partial y\\; dy^*/d\\theta$. The peak is differentiated by Danskin's "
        "theorem: at the refined time of the maximum $\\dot P = 0$, so the derivative is the "
        "partial one at that fixed time (at a piece end, through the breakpoint); where two "
        "local maxima exchange, $K_v$ has a kink and the gradient is one of the one-sided ones. "
        f"This run used {backend}.",
        "- The optimiser: `optax.adam` on $u = (\\theta - \\theta_{lo})/(\\theta_{hi} - "
        f"\\theta_{{lo}}) \\in [0, 1]^2$, learning rate {r['sizes']['lr']:g} cosine-decayed to "
        f"5 % over {n_it} steps, the iterate projected onto the box after each step "
        "(`optax.projections.projection_box`), from the unrelieved pair $a = b = 0$. The optimum "
        "reported is the best iterate.",
        f"- The brute force: at each speed `gj.sweep(model, gj.grid(a=..., b=...), ...)` over "
        f"{len(ga)} x {len(gb)} nodes, $a$ step {ga[1] - ga[0]:g}, $b$ step {gb[1] - gb[0]:g}, "
        f"from the static deflection, {r['sizes']['transient']} transient periods; then "
        "`jax.vmap` of `gj.load_measures` from each member's last section point.",
        "- ISO 6336-1:2019 method B (`pair.iso_dynamic_factor`), with `tip_relief` = $C_a$ of the "
        "design: $K_v = N(C_{v1}B_p + C_{v2}B_f + C_{v3}B_k) + 1$ (subcritical), "
        "$C_{v1}B_p + C_{v2}B_f + C_{v4}B_k + 1$ (main resonance), the supercritical "
        "$C_{v5}B_p + C_{v6}B_f + C_{v7}$ and the interpolation between, with "
        "$B_k = |1 - c'C_a/w|$: ISO's $K_v$ is lowest at $C_a = w/c' = "
        f"{iso_r['C_a_um']:.1f}$ µm, i.e. $a = {iso_r['a']:.2f}$ (the third design below). "
        "ISO knows nothing of the linear term $b$.",
        "",
        "## Results",
        "",
        "| design | $a$ | $b$ | $C_a$ [µm] | $J$ | $K_v$ at " + sp + " |",
        "|---|---|---|---|---|---|",
    ]

    def row(label, a, b, J, peaks):
        return (f"| {label} | {a:.3f} | {b:.3f} | {a * sc['um_per_a']:.1f} | {J:.4f} | "
                + ", ".join(f"{x:.3f}" for x in peaks) + " |")

    it0 = r["iterations"][0]
    best_peaks = np.asarray(r["grid"]["peaks"])[:, v["best_index"][0], v["best_index"][1]]
    lines += [
        row("start (unrelieved)", it0["a"], it0["b"], it0["J"], it0["peaks"]),
        row(f"gradient optimum (iteration {opt['iteration']})", opt["a"], opt["b"], opt["J"],
            opt["peaks"]),
        row("last iterate", r["final"]["a"], r["final"]["b"], r["final"]["J"],
            r["iterations"][-1]["peaks"]),
        row("best grid node (sweep)", v["best_a"], v["best_b"], v["best_J"], best_peaks),
        row("ISO's $B_k = 0$ relief", iso_r["a"], 0.0, iso_r["J"], iso_r["peaks"]),
        "",
        f"- **J before / after:** {it0['J']:.4f} → {opt['J']:.4f} "
        f"({100 * (1 - opt['J'] / it0['J']):.1f} % lower); the best iterate is number "
        f"{opt['iteration']} of {n_it}. The whole run (checks included) took "
        f"{cnt['shooting_solves']} shooting solves, {cnt['newton_steps']} Newton steps, and "
        f"{cnt['settles']} orbits lost and re-settled.",
        f"- **Against the grid:** the best node is $(a, b) = ({v['best_a']:g}, {v['best_b']:g})$ "
        f"with $J = {v['best_J']:.4f}$ (the same node through shooting: "
        f"{v['best_J_by_shooting']:.6f}, a difference of "
        f"{abs(v['best_J'] - v['best_J_by_shooting']):.1e}, so the sweep's steady states are "
        "the shooting orbits). The optimum's nearest node is index "
        f"{tuple(v['optimum_cell_index'])}, the best node's {tuple(v['best_index'])}: "
        f"{v['index_distance']} step apart, "
        + ("**in the best cell or a neighbour**" if v["in_best_cell_or_neighbour"]
           else "**not** in the best cell or a neighbour")
        + f"; $J$(optimum) = {opt['J']:.4f} "
        + ("$\\le$" if v["optimum_no_worse"] else "$>$") + f" $J$(best node) = {v['best_J']:.4f}"
        + ". `tests/test_experiments.py` asserts both on a reduced run.",
        f"- **Gradient check** at the start: implicit gradient "
        f"({fd['gradient'][0]:.6f}, {fd['gradient'][1]:.6f}) against central differences "
        f"({fd['finite_difference'][0]:.6f}, {fd['finite_difference'][1]:.6f}) with steps "
        f"{fd['steps'][0]:g}, {fd['steps'][1]:g} (orbits found again): relative error "
        f"{fd['relative_error']:.1e}.",
    ]
    cross = r.get("backend_cross_check")
    if cross:
        lines.append(
            "- **Two routes to the gradient:** `gj.steady_state` (reverse mode) against the "
            "implicit function theorem written out in the experiment (forward mode, "
            "`--gradient implicit`), at the start and at the optimum, per speed: largest "
            f"difference {cross['max_peak_difference']:.1e} in $K_v$ and "
            f"{cross['max_gradient_difference']:.1e} in its gradient.")
    lines += [
        f"- **Steady states of the grid:** the largest one-period closure "
        f"$|\\varphi_T(y) - y|$ of a member's last point, over all speeds: "
        f"{max(r['grid']['closure_max']):.1e}.",
        "- **Wall times** (2-core CPU, compilation included): gradient check "
        f"{wall['finite_difference_check']:.0f} s (most of it compiling the gradient), "
        + (f"second route {wall['backend_cross_check']:.0f} s, "
           if "backend_cross_check" in wall else "") +
        f"optimisation {wall['optimisation']:.0f} s, brute force {wall['brute_force']:.0f} s "
        f"({len(speeds)} sweeps of {len(ga) * len(gb)} members), K_v curves "
        f"{wall['kv_curves']:.0f} s, total {wall['total']:.0f} s.",
        "",
        "## K_v across the speeds, beside ISO 6336-1",
        "",
        f"`gj.dynamic_factor(pair, N, unit='N', kind='muller', model_options=...)` over "
        f"{len(r['curves']['N'])} speeds $N$ = {r['curves']['N'][0]:g} - "
        f"{r['curves']['N'][-1]:g}, swept up and down (the state carried from speed to speed, "
        f"{r['sizes']['curve_transient']} transient and 8 recorded periods each).",
        "",
        "| $N$ | start up / down | ISO ($C_a$ = 0) | optimum up / down | ISO ($C_a$ = "
        f"{opt['C_a_um']:.0f} µm) | $B_k = 0$ relief up / down | ISO ($C_a$ = "
        f"{iso_r['C_a_um']:.0f} µm) |",
        "|---|---|---|---|---|---|---|",
    ]
    for N in (0.2, 0.5, 0.7, 0.85, 0.9, 1.0, 1.1, 1.15, 1.3, 1.5, 2.0):
        cells = []
        for name in ("start", "optimum", "iso_relief"):
            Nn, up, down, iso = _curve_at(r, name, N)
            cells += [f"{up:.3f} / {down:.3f}", f"{iso:.3f}"]
        lines.append(f"| {Nn:g} | " + " | ".join(cells) + " |")
    hyst = {name: int(np.sum(r["curves"][name]["hysteresis"]))
            for name in ("start", "optimum", "iso_relief")}
    lines += [
        "",
        "Hysteresis (speeds where the up and down sweeps settle on different responses): "
        + ", ".join(f"{name} {k}" for name, k in hyst.items()) + ".",
        "",
        "Means over ISO's ranges of $N$ (computed up sweep against ISO; and the largest of "
        "each):",
        "",
        "| design | range | mean computed | mean ISO | max computed | max ISO |",
        "|---|---|---|---|---|---|",
    ]
    for name in ("start", "optimum", "iso_relief"):
        for label, mc, mi, xc, xi in _range_means(r, name):
            lines.append(f"| {name} | {label} | {mc:.3f} | {mi:.3f} | {xc:.3f} | {xi:.3f} |")
    lines += ["", discussion(r), ""]
    return "\n".join(lines)


def discussion(r) -> str:
    """What agrees with ISO and what does not, and the limits (numbers from the report)."""
    opt, iso_r = r["optimum"], r["iso_relief"]
    sc = r["scale"]
    Ns = np.asarray(r["curves"]["N"])
    st, op, ir = (r["curves"][k] for k in ("start", "optimum", "iso_relief"))

    def peak_of(c, sel):
        up = np.asarray(c["up"])
        i = int(np.flatnonzero(sel)[np.argmax(up[sel])])
        return up[i], Ns[i]

    N_S = r["iso_N_S"]
    main = (Ns > N_S) & (Ns <= 1.15)
    sub = Ns <= N_S
    sup = Ns >= 1.5
    k_main, n_main = peak_of(st, main | (Ns >= 0.8) & (Ns <= 1.2))
    k_sub, n_sub = peak_of(st, sub & (Ns < 0.8))
    iso_main = float(np.max(np.asarray(st["iso"])[main]))
    sup_c = np.asarray(st["up"])[sup]
    sup_i = np.asarray(st["iso"])[sup]
    entry_um = opt["a"] * sc["um_per_a"]
    n_hyst = sum(int(np.sum(c["hysteresis"])) for c in (st, op, ir))
    op_iso_main = float(np.max(np.asarray(op["iso"])[main]))
    ir_iso_main = float(np.max(np.asarray(ir["iso"])[main]))
    ir_main, _ = peak_of(ir, main)
    op_main, _ = peak_of(op, main)
    op_sub, n_op_sub = peak_of(op, sub & (Ns < 0.8))
    st_sub_at = float(np.asarray(st["up"])[int(np.argmin(np.abs(Ns - n_op_sub)))])
    offset_um = -opt["b"] / sc["contact_ratio"] * sc["delta_ref_um"]
    n_lower = int(np.sum((np.asarray(op["up"]) < np.asarray(st["up"]))
                         & (np.asarray(op["down"]) < np.asarray(st["down"]))))
    sep = (np.asarray(st["minimum_up"]) <= 0) & (Ns >= 0.8) & (Ns <= 1.2)
    sep_text = ", ".join(f"{x:g}" for x in Ns[sep])
    return "\n".join([
        "## What agrees with ISO 6336-1 and what does not",
        "",
        f"- **Main resonance, unrelieved.** The computed $K_v$ peaks at {k_main:.2f} "
        f"($N$ = {n_main:g}; ISO's $N_S$ = {N_S:g}); ISO's main-resonance value is "
        f"{iso_main:.2f}, one value over $N_S < N \\le 1.15$. They differ by "
        f"{100 * abs(k_main / iso_main - 1):.0f} %: the unrelieved palisade's stiffness jumps "
        "between 1 and 0.6 at every change of the number of pairs in mesh, an excitation that "
        "ISO's method B carries only through $B_k$; "
        + (f"the teeth separate there ($K_{{min}}$ = 0 at $N$ = {sep_text})."
           if sep_text else "the teeth stay in contact."),
        f"- **Subcritical range.** ISO's $K_v$ grows linearly with $N$ from 1; the model shows "
        f"a superharmonic resonance at $N \\approx$ {n_sub:g} ($K_v$ = {k_sub:.2f}: twice the "
        "mesh frequency meets the natural frequency, excited by the second harmonic of the "
        "mesh excitation), which the formula does not have.",
        f"- **Supercritical range** ($N \\ge 1.5$): computed {sup_c.min():.2f} - "
        f"{sup_c.max():.2f}, ISO {sup_i.min():.2f} - {sup_i.max():.2f}. ISO's formula value "
        "falls below 1 here ($C_{v7} < 1$; the standard's rating limit $K_v \\ge 1$, "
        "`design_limits=True`, is not applied to the curve); the computed $K_v$ cannot fall "
        "below 1, since over a period of the orbit the mean load is the static load.",
        f"- **The relief.** Both say that a relief of the order of the single-contact "
        f"deflection ({sc['delta_ref_um'] / 0.6:.0f} µm) removes most of the dynamic load, but "
        f"not the same relief. ISO's $K_v$ is lowest at $C_a = w/c'$ = {iso_r['C_a_um']:.0f} "
        f"µm ($B_k = 0$; main resonance {ir_iso_main:.2f}), where the model gives "
        f"$J$ = {iso_r['J']:.3f} and a main-resonance peak of {ir_main:.2f}. The model's "
        f"optimum is a relief of $C_a$ = {entry_um:.0f} µm at both tips (relative to the "
        f"linear part of the profile) with $b$ = {opt['b']:.2f}: in mesh the linear term is an "
        f"offset $b/\\varepsilon$ between the leaving and the entering pair (they see it at "
        f"$\\xi + 1/\\varepsilon$ and $\\xi$), here {offset_um:.0f} µm that delays the "
        "entering pair further, the effect of a base-pitch difference between the gears or a "
        f"profile slope deviation. It gives $J$ = {opt['J']:.3f}, where ISO, given "
        f"$C_a$ = {entry_um:.0f} µm (ISO has no term for $b$), says {op_iso_main:.2f} in the "
        "main resonance. ISO's $B_k$ measures the mismatch between the relief and the "
        "single-pair deflection; in the palisade the whole transfer of the load from pair to "
        "pair counts, and the measured optimum relieves the entering pair more (it takes up "
        "load later along its path).",
        f"- **After the relief** the computed curve is flat through the main resonance "
        f"({op_main:.2f} at most there) and lower than the unrelieved one at {n_lower} of "
        f"{Ns.size} speeds; the relieved pair keeps a superharmonic peak at $N$ = "
        f"{n_op_sub:g} ($K_v$ = {op_sub:.2f}, against {st_sub_at:.2f} unrelieved at that "
        "speed), moved down from $N \\approx 0.5$ (the relieved teeth share the load over a "
        "shorter stretch of the path, so the mean mesh stiffness is lower); the objective "
        "covered only the main resonance.",
        "- **Up and down sweeps** "
        + ("coincide for all three designs: at $\\zeta$ = 0.1 the periodic orbit is unique "
           "over the range (no hysteresis band), so the objective has one value per design."
           if n_hyst == 0 else
           f"differ at {n_hyst} speeds (hysteresis bands; the jumps are in the JSON)."),
        "",
        "## Limits",
        "",
        "- One operating point: the relief is optimal at $T_1$ = 9000 N m and for $N$ in "
        "the window of $J$; at part load a relief this long leaves a larger loaded "
        "transmission error (not evaluated here).",
        "- The peak load is not smooth: where two local maxima of $P(t)$ exchange, $K_v$ has a "
        "kink, and the landscape has a narrow valley (the grid, figure). Adam with a decaying "
        "step settles in it; the reported optimum is the best iterate, a local optimum, "
        "checked against the grid but not proven global beyond it.",
        "- The model is one degree of freedom: the shafts, bearings and housing are rigid, the "
        "pair stiffness is constant within each contact zone (0.5 in double, 0.6 in single "
        "contact, the rectangular law's scale), the relief is a parabola over the whole "
        "double-contact zone (its length is not a design variable), the 5 µm harmonic "
        "transmission error is added independently of the relief, and the damping ratio is "
        "chosen, not measured.",
        "- The gradient: derivatives through the orbit by the implicit function theorem, "
        "exact for the converged orbit (the central-difference check above); the Jacobians "
        "inside are forward mode (two design fields), so reverse mode costs the same.",
    ])


if __name__ == "__main__":
    raise SystemExit(main())
