"""The benchmark case of issue 13 and its compiled limit, shared by `bench_sweep.py` and
`bench_engine.py`.

Case: the exact Sato model, Fig. 1 set (zeta 0.08, B 3.5, B0 1, eta 7, trapezoidal law,
contact ratio 1.5), nu swept, zero initial state at t = 0, sections at the mesh periods.

The compiled limit (`numba_sections`): an adaptive Tsit5 written in numba, the members in
parallel over the cores (`prange`), with the lane engine's controller, breakpoint stepping and
event location (so the same steps per member and the same error), as the issue asks: "what a
hand-written compiled integrator of this case achieves on this machine".
"""

import functools
import math

import diffrax
import numpy as np

PARAMS = dict(zeta=0.08, B=3.5, B0=1.0, eta=7.0, theta=0.0)  # Fig. 1 set, nu swept
LAW = "trapezoidal"


def period_of(ys, tol=1e-6, max_period=8):
    """Smallest p <= max_period with |y_{i+p} - y_i| < tol over the recorded points, else 0."""
    ys = np.asarray(ys)
    if not np.all(np.isfinite(ys)):
        return 0
    for p in range(1, min(max_period, ys.shape[0] - 1) + 1):
        if np.max(np.abs(ys[p:] - ys[:-p])) < tol * (1 + np.max(np.abs(ys))):
            return p
    return 0


def _tsit5():
    """Tsit5 coefficients (diffrax's tableau), and its interpolation expanded into monomials."""
    tab = diffrax.Tsit5.tableau
    a = np.zeros((7, 7))
    for i, row in enumerate(tab.a_lower):
        a[i + 1, : len(row)] = row
    c = np.concatenate([[0.0], tab.c])
    from gearjax._engine._method import _TSIT5_W

    return a, c, np.asarray(tab.b_sol), np.asarray(tab.b_error), np.asarray(_TSIT5_W)


def numba_sections(nus, n_transient, n_record, rtol, atol):
    """The compiled limit on the benchmark case, all members in parallel (`prange`; the thread
    count is numba's, `numba.set_num_threads`).

    **Arguments:**

    - `nus`: `(batch,)` forcing frequencies (the other parameters are `PARAMS`, law `LAW`).
    - `n_transient`, `n_record`: mesh periods discarded, then recorded (from zero state at t=0).
    - `rtol`, `atol`: tolerances of the step-size controller (max norm).

    **Returns:** `(ys, steps)`: `(batch, n_record, 2)` states at the mesh periods
    `n_transient .. n_transient + n_record - 1` and `(batch,)` steps per member (accepted +
    rejected). The first call compiles (a few seconds)."""
    A, C, BS, BE, W = _tsit5()
    return _numba_kernel()(np.asarray(nus, float), n_transient, n_record, rtol, atol, A, C, BS,
                           BE, W)


@functools.lru_cache(maxsize=1)
def _numba_kernel():
    """Adaptive Tsit5 in numba over all members in parallel (`prange`): steps clipped onto the
    stiffness breakpoints, contact switches found by the sign of x (or x + eta) at the end of an
    accepted step and located by 4 safeguarded Newton iterations on the Tsit5 dense output,
    the state projected onto the boundary there; I controller (safety 0.9, factors in
    [0.2, 10]) on the max norm. Returns the section points and the steps per member."""
    import numba

    p = PARAMS
    zeta, Bf, B0, eta = p["zeta"], p["B"], p["B0"], p["eta"]

    @numba.njit(inline="always")
    def accel(c, x, v, region, piece, nu, tII):
        if piece == 0:
            k = 4.0 * c / tII + 0.6
        elif piece == 1:
            k = 1.0
        elif piece == 2:
            k = -4.0 * c / tII + 4.6
        else:
            k = 0.6
        if region == 2:
            g = x
        elif region == 0:
            g = x + eta
        else:
            g = 0.0
        return B0 + Bf * math.cos(nu * c) - 2.0 * zeta * v - k * g

    @numba.njit(inline="always")
    def cond(x, region, which):
        # which 0: the lower boundary of the region, 1: the upper; positive inside.
        if region == 2:
            return x if which == 0 else 1.0
        if region == 1:
            return x + eta if which == 0 else -x
        return 1.0 if which == 0 else -(x + eta)

    @numba.njit(parallel=True, fastmath=False)
    def run(nus, n_transient, n_record, rtol, atol, A, C, BS, BE, W):
        n = nus.shape[0]
        out = np.full((n, n_record, 2), np.nan)
        steps = np.zeros(n, np.int64)
        for i in numba.prange(n):
            nu = nus[i]
            T = 2.0 * np.pi / nu
            tII = 0.5 * T
            offs = np.array([0.0, 0.1 * tII, 0.9 * tII, tII, T])
            kx = np.empty(7)
            kv = np.empty(7)
            t, x, v = 0.0, 0.0, 0.0
            region = 2  # x = 0, v = 0, accelerating into contact
            piece, m = 0, 0
            h = 1e-3
            n_steps = 0
            while True:
                tp = m * T
                t_end = (m + 1) * T if piece == 3 else tp + offs[piece + 1]
                rem = t_end - t
                clip = h >= rem
                hh = rem if clip else h
                for s in range(7):
                    xs, vs = x, v
                    for j in range(s):
                        xs += hh * A[s, j] * kx[j]
                        vs += hh * A[s, j] * kv[j]
                    kx[s] = vs
                    kv[s] = accel(t + C[s] * hh - tp, xs, vs, region, piece, nu, tII)
                x1, v1, ex, ev = x, v, 0.0, 0.0
                for s in range(7):
                    x1 += hh * BS[s] * kx[s]
                    v1 += hh * BS[s] * kv[s]
                    ex += hh * BE[s] * kx[s]
                    ev += hh * BE[s] * kv[s]
                err = max(abs(ex) / (atol + rtol * max(abs(x), abs(x1))),
                          abs(ev) / (atol + rtol * max(abs(v), abs(v1))))
                n_steps += 1
                if not err < 1.0:
                    h = hh * max(0.2, min(0.9, 0.9 * err ** -0.2)) if err < 1e300 else hh * 0.2
                    continue
                fac = 10.0 if err == 0 else min(10.0, max(1.0, 0.9 * err ** -0.2))
                which = -1
                for w in range(2):
                    if cond(x1, region, w) < 0.0:
                        which = w
                if which >= 0:
                    # Dense output x(th) = x + sum_p cx[p] th^(p+1); Newton from regula falsi.
                    cx = np.zeros(4)
                    cv = np.zeros(4)
                    for q in range(4):
                        for s in range(7):
                            cx[q] += hh * W[s, q] * kx[s]
                            cv[q] += hh * W[s, q] * kv[s]
                    g0 = cond(x, region, which)
                    g1 = cond(x1, region, which)
                    lo, hi = 0.0, 1.0
                    th = g0 / (g0 - g1) if g0 - g1 > 0 else 0.5
                    sign = 1.0 if (region == 2 or (region == 1 and which == 0)) else -1.0
                    for _ in range(4):
                        xt = x + th * (cx[0] + th * (cx[1] + th * (cx[2] + th * cx[3])))
                        dxt = cx[0] + th * (2 * cx[1] + th * (3 * cx[2] + th * 4 * cx[3]))
                        gt = cond(xt, region, which)
                        dgt = sign * dxt
                        if gt > 0:
                            lo = th
                        else:
                            hi = th
                        tn = th - gt / dgt if dgt != 0 else 0.5 * (lo + hi)
                        th = tn if lo <= tn <= hi else 0.5 * (lo + hi)
                    v_e = v + th * (cv[0] + th * (cv[1] + th * (cv[2] + th * cv[3])))
                    boundary = 0.0 if (region == 2 or (region == 1 and which == 1)) else -eta
                    t, x, v = t + th * hh, boundary, v_e
                    region = region - 1 if which == 0 else region + 1
                    h = hh * fac
                    continue
                h = max(h, hh * fac) if clip else hh * fac
                if clip:
                    t, x, v = t_end, x1, v1
                    piece += 1
                    if piece == 4:
                        piece = 0
                        m += 1
                        rec = m - n_transient
                        if 0 <= rec < n_record:
                            out[i, rec, 0] = x
                            out[i, rec, 1] = v
                        if rec == n_record - 1:
                            break
                else:
                    t, x, v = t + hh, x1, v1
            steps[i] = n_steps
        return out, steps

    return run
