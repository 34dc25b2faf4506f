r"""A physical cylindrical gear pair, its ISO 6336-1 mesh stiffness, and its dimensionless Sato
parameters.

The pair is described by its geometry (ISO 21771), its load and speed, its inertias, damping,
backlash and transmission error. From these it computes the mesh stiffness of ISO 6336-1 method B
and maps the pair onto the dimensionless single-mesh model of Sato et al. (1991), as read in
Dyk, Krupa, Osiński (1994) §2 (`docs/models.md`, `docs/physical.md`):

$$x'' + 2\zeta x' + k(t)\, g(x, \eta) = B\cos(\nu t + \theta) + B_0 .$$

Units: lengths of the geometry in mm, backlash and transmission error in µm, ISO stiffnesses in
N/(mm·µm), torque in N·m, speed in min⁻¹, inertia in kg·m². The dynamic quantities
(`k_mean`, `m_red`, `omega_n`, `delta_st`, ...) are SI.

With bearing stiffnesses (and damping, clearances, masses) it also maps the pair onto the gear
pair on flexible bearings, `GearBearingModel` (`to_bearing_model`, `docs/models.md` §3).

It also gives the dynamic factor $K_v$ of ISO 6336-1:2019 method B (§6.5) for any speeds
(`iso_dynamic_factor`, `docs/physical.md`), the standard's curve beside the computed one.

This is plain Python (floats, not traced): a design-time conversion, not part of the model.
"""

import dataclasses
import functools
import math
import warnings

import numpy as np

# ISO 6336-1, method B: coefficients of q' (Table "constants for the theoretical single
# stiffness"), the correction factor C_M for solid gears, and the reference modulus of steel.
_Q_COEFFICIENTS = (0.04723, 0.15551, 0.25791, -0.00635, -0.11654, -0.00193, -0.24188, 0.00529,
                   0.00182)
_C_M = 0.8
_E_STEEL = 206000.0  # N/mm²
_POISSON_STEEL = 0.3

_BACKLASH_TYPES = ("normal", "transverse", "circumferential")
_STIFFNESS_LAWS = ("trapezoidal", "rectangular", "sinusoidal", "constant")
# Running-in classes of ISO 6336-1:2019 §8.3.6.2 (Formulae (77) to (79)), and no running-in.
_RUNNING_IN = ("case-hardened", "through-hardened", "cast-iron", "none")
# The speed ranges of ISO 6336-1:2019 §6.5.3, in the order of `iso_dynamic_factor`'s codes.
_KV_RANGES = ("subcritical", "main resonance", "intermediate", "supercritical")

# Centre distance tolerance (in units of m_n) between a given a_w and the one implied by the
# profile shifts: shifts quoted to two decimals change a_w by up to ~0.005 m_n.
_CENTRE_DISTANCE_TOLERANCE = 0.01


def _inv(alpha: float) -> float:
    r"""The involute function $\mathrm{inv}\,\alpha = \tan\alpha - \alpha$."""
    return math.tan(alpha) - alpha


def _inv_inverse(value: float) -> float:
    r"""Solve $\mathrm{inv}\,\alpha = v$ for $\alpha \in (0, \pi/2)$ (bisection, then Newton)."""
    lo, hi = 0.0, 0.5 * math.pi - 1e-12
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _inv(mid) < value:
            lo = mid
        else:
            hi = mid
    alpha = 0.5 * (lo + hi)
    for _ in range(3):
        alpha -= (_inv(alpha) - value) / math.tan(alpha) ** 2
    return alpha


def single_pitch_tolerance(quality: int, m_n: float, d: float) -> float:
    r"""Single pitch tolerance $f_{pt}$ [µm] of ISO 1328-1:1995.

    $$f_{pt} = \left[0.3\,(m_n + 0.4\sqrt{d}) + 4\right] 2^{(Q - 5)/2}$$

    (unrounded; the standard rounds the tabulated values). ISO 1328-1:2013 uses
    $f_{pT} = (0.001 d + 0.4 m_n + 5)\,2^{(A-5)/2}$ instead; ISO/TR 6336-30 keeps the 1995 grades.

    **Arguments:**

    - `quality`: accuracy grade $Q \in \{0, \dots, 12\}$.
    - `m_n`: normal module [mm].
    - `d`: reference diameter [mm].

    **Returns:** $f_{pt}$ in µm.
    """
    return (0.3 * (m_n + 0.4 * math.sqrt(d)) + 4.0) * 2.0 ** ((quality - 5) / 2)


def profile_form_tolerance(quality: int, m_n: float, d: float) -> float:
    r"""Profile form tolerance $f_{f\alpha}$ [µm] of ISO 1328-1:1995 (Annex B, informative).

    $$f_{f\alpha} = \left(2.5\sqrt{m_n} + 0.17\sqrt{d} + 0.5\right) 2^{(Q - 5)/2}$$

    (unrounded, at the gear's own $m_n$ and $d$, as `single_pitch_tolerance`). ISO 1328-1:2013
    uses $f_{f\alpha} = (0.55 m_n + 5)\,2^{(A-5)/2}$ instead.

    **Arguments:**

    - `quality`: accuracy grade $Q \in \{0, \dots, 12\}$.
    - `m_n`: normal module [mm].
    - `d`: reference diameter [mm].

    **Returns:** $f_{f\alpha}$ in µm.
    """
    return (2.5 * math.sqrt(m_n) + 0.17 * math.sqrt(d) + 0.5) * 2.0 ** ((quality - 5) / 2)


def _mean_law_stiffness(law: str, contact_ratio: float) -> float:
    r"""Time average $\bar k$ of a dimensionless Sato stiffness law over one mesh period.

    With $t_{II} = (\varepsilon - 1)T$: rectangular $0.6 + 0.4(\varepsilon - 1)$; trapezoidal
    $0.6 + 0.36(\varepsilon - 1)$ (the two ramps of $0.1\,t_{II}$ each average 0.8);
    sinusoidal 0.8; constant 1.
    """
    if law == "trapezoidal":
        return 0.6 + 0.36 * (contact_ratio - 1.0)
    if law == "rectangular":
        return 0.6 + 0.4 * (contact_ratio - 1.0)
    if law == "sinusoidal":
        return 0.8
    return 1.0


def _fail(name: str, value, allowed: str, why: str = "") -> None:
    detail = f" ({why})" if why else ""
    raise ValueError(f"{name} = {value!r} is not allowed{detail}; allowed: {allowed}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class SpurGearPair:
    r"""An external cylindrical gear pair (spur, or helical for the ISO stiffness), mapped to the
    dimensionless parameters of the Sato model.

    **ISO 6336-1 method B mesh stiffness.** With the virtual tooth numbers
    $z_n = z/(\cos^2\beta_b\cos\beta)$ (ISO 6336-1 §9.3.1; for spur gears $z_n = z$):

    $$q' = C_1 + \frac{C_2}{z_{n1}} + \frac{C_3}{z_{n2}} + C_4 x_1 + C_5\frac{x_1}{z_{n1}}
        + C_6 x_2 + C_7 \frac{x_2}{z_{n2}} + C_8 x_1^2 + C_9 x_2^2,\qquad c'_{th} = 1/q',$$

    $$c' = c'_{th}\, C_M C_R C_B \cos\beta \cdot \frac{E}{E_{st}}
        \cdot \min\!\left(1, \left[\frac{F_t K_A/b}{100\ \mathrm{N/mm}}\right]^{1/4}\right),
    \qquad c_{\gamma\alpha} = c'\,(0.75\,\varepsilon_\alpha + 0.25),$$

    $C_M = 0.8$, $C_B = [1 + 0.5(1.2 - h_{fP}/m_n)][1 - 0.02(20° - \alpha_n)]$, and gear 1 of
    the formula is the pinion (the gear with fewer teeth). $E/E_{st}$ is 1 for steel on steel.

    **Dynamics.** The coordinate is the relative displacement on the transverse line of action
    (the convention behind ISO 6336-1's reduced mass and resonance speed):
    $m_{red} = m_1 m_2/(m_1 + m_2)$ with $m_i = I_i/r_{bi}^2$, $k_{mean} = c_{\gamma\alpha} b$,
    $\omega_n = \sqrt{k_{mean}/m_{red}}$, $F_{bt} = T_1/r_{b1}$, $\delta_{st} = F_{bt}/k_{mean}$,
    $\omega_{mesh} = 2\pi z_1 n_1/60$. See `to_dimensionless` for the mapping to $(\zeta, \nu,
    B_0, B, \eta)$ and `docs/physical.md` for the choices made.

    **Dynamic factor.** `iso_dynamic_factor` is ISO 6336-1 method B's $K_v$ (resonance speed
    `resonance_speed`, ratio `resonance_ratio`, `N_S`, `C_v`, `iso_dynamic_factor_parameters`),
    with the inputs `tip_relief`, `profile_form_deviation`, `sigma_Hlim` and `running_in`.

    **Arguments:** (all keyword-only)

    - `z1`, `z2`: tooth numbers of the driving gear 1 and the driven gear 2 (integers ≥ 5;
      internal gears are not supported).
    - `m_n`: normal module [mm].
    - `b`: common face width [mm].
    - `T1`: torque on gear 1 [N·m].
    - `n1`: speed of gear 1 [min⁻¹].
    - `alpha_n`: normal pressure angle [deg], default 20.
    - `beta`: helix angle [deg], default 0 (spur).
    - `x1`, `x2`: profile shift coefficients.
    - `h_fP`, `h_aP`: dedendum and addendum of the basic rack, in units of $m_n$ (defaults 1.25
      and 1.0, ISO 53 profile A).
    - `rho_fP`: root fillet radius of the basic rack in units of $m_n$ (default 0.38, profile
      A); only used to locate the start of the involute (undercut and interference checks).
    - `a_w`: working centre distance [mm]; `None` computes it from the shifts. A given value
      must agree with the shifts to $0.01\,m_n$.
    - `da1`, `da2`: tip diameters [mm]; `None` gives $d + 2m_n(h_{aP} + x)$.
    - `E1`, `E2`: Young's moduli [N/mm²] (default steel, 206000).
    - `poisson1`, `poisson2`: Poisson ratios (default 0.3). ISO 6336-1 assumes 0.3; other
      values enter only through the plane-strain modulus of the material factor.
    - `C_R`: gear blank factor (1 for solid blanks).
    - `K_A`: application factor (only enters the low-load reduction of $c'$).
    - `I1`, `I2`: polar moments of inertia [kg·m²]; `None` uses a solid cylinder of diameter
      $d_m = (d_a + d_f)/2$, width $b$ and density `density`.
    - `density`: [kg/m³], default 7830 (steel); only used when `I1` or `I2` is `None`.
    - `zeta`: damping ratio of the mesh, relative to the mean mesh stiffness $k_{mean}$
      (any $\zeta \ge 0$; 0.03–0.17 is the realistic range).
    - `backlash`: backlash [µm], measured as `backlash_type` says.
    - `backlash_type`: `"normal"` (default; $j_{bn}$, normal to the flanks, what a feeler gauge
      measures), `"transverse"` ($j_{bt}$, along the transverse line of action, the model's
      coordinate) or `"circumferential"` ($j_{wt}$, arc of the working pitch circle). They
      convert as $j_{bt} = j_{bn}/\cos\beta_b = j_{wt}\cos\alpha_{wt}$.
    - `te_amplitude`: amplitude [µm] of the harmonic transmission error at mesh frequency, on
      the transverse line of action.
    - `quality`: ISO 1328-1:1995 accuracy grade (0–12), instead of `te_amplitude`: the
      amplitude is then the base pitch deviation $f_{pb} = f_{pt}\cos\alpha_t$ of the larger
      $f_{pt}$ of the two gears (the choice ISO 6336-1 makes for $K_v$). With neither, the
      transmission error is zero ($B = 0$).
    - `bearing_stiffness1`, `bearing_stiffness2`: stiffness [N/m] of the bearings of gear 1 (the
      driver, the pinion of `GearBearingModel`) and gear 2 along the line of action (the two
      bearings of a shaft together); only `to_bearing_model` needs them (default None).
    - `bearing_damping1`, `bearing_damping2`: viscous damping [N·s/m] of those bearings
      (default 0: the bearing modes then decay through the mesh damping alone).
    - `bearing_clearance1`, `bearing_clearance2`: radial clearance [µm] of those bearings, on
      the line of action (a dead zone of ± the clearance; in µm, as the backlash; default 0).
    - `mass1`, `mass2`: the masses [kg] that move with each gear's centre on its bearings;
      `None` uses the solid cylinder of `inertias` ($\rho\pi b d_m^2/4$).
    - `tip_relief`: the design tip relief $C_a$ [µm] of ISO 6336-1's $K_v$ (the same on both
      gears, no root relief); `None` (default) uses the tip relief produced by running-in,
      $C_{ay}$ (ISO 6336-1:2019 Table 8, note 1; 0 with `running_in="none"`), as the standard
      says for gears without a specified profile modification. Only `iso_dynamic_factor`
      uses it.
    - `profile_form_deviation`: the profile form deviation $f_{f\alpha}$ [µm] of the larger gear
      for $K_v$; `None` takes it from the `quality` grade (`profile_form_tolerance` of the
      larger gear), or, with `te_amplitude` and no grade, equal to the base pitch deviation
      (ISO 6336-1's Method C assumption $f_{f\alpha} = f_{pb}$), or 0 with neither.
    - `sigma_Hlim`: allowable contact stress number $\sigma_{H\lim}$ [N/mm²] of the material
      (both gears), for the running-in of $K_v$; default 1500, case-hardened steel (the ISO/TR
      6336-30 example 1 material).
    - `running_in`: the material class for the running-in allowances $y_p$, $y_f$ of $K_v$
      (ISO 6336-1:2019 §8.3.6.2): `"case-hardened"` (default; Eh, IF, NT, NV:
      $y = 0.075 f$, at most 3 µm), `"through-hardened"` (St, V, GGG perl./bai., GTS:
      $y = 160 f/\sigma_{H\lim}$, limited above 5 m/s), `"cast-iron"` (GG, GGG ferr.:
      $y = 0.275 f$, limited above 5 m/s), or `"none"` ($y_p = y_f = 0$ and $C_{ay} = 0$).
    """

    z1: int
    z2: int
    m_n: float
    b: float
    T1: float
    n1: float
    alpha_n: float = 20.0
    beta: float = 0.0
    x1: float = 0.0
    x2: float = 0.0
    h_fP: float = 1.25
    h_aP: float = 1.0
    rho_fP: float = 0.38
    a_w: float | None = None
    da1: float | None = None
    da2: float | None = None
    E1: float = _E_STEEL
    E2: float = _E_STEEL
    poisson1: float = _POISSON_STEEL
    poisson2: float = _POISSON_STEEL
    C_R: float = 1.0
    K_A: float = 1.0
    I1: float | None = None
    I2: float | None = None
    density: float = 7830.0
    zeta: float = 0.07
    backlash: float = 0.0
    backlash_type: str = "normal"
    te_amplitude: float | None = None
    quality: int | None = None
    bearing_stiffness1: float | None = None
    bearing_stiffness2: float | None = None
    bearing_damping1: float = 0.0
    bearing_damping2: float = 0.0
    bearing_clearance1: float = 0.0
    bearing_clearance2: float = 0.0
    mass1: float | None = None
    mass2: float | None = None
    tip_relief: float | None = None
    profile_form_deviation: float | None = None
    sigma_Hlim: float = 1500.0
    running_in: str = "case-hardened"

    # -- validation ---------------------------------------------------------------------------

    def __post_init__(self):
        self._check_inputs()
        self._check_geometry()
        if not -0.5 <= self.x1 + self.x2 <= 2.0:
            warnings.warn(
                f"x1 + x2 = {self.x1 + self.x2:g} lies outside -0.5 <= x1 + x2 <= 2, the range "
                "of the ISO 6336-1 method B stiffness formula", stacklevel=3)

    def _check_inputs(self):
        numeric = ["m_n", "b", "T1", "n1", "alpha_n", "beta", "x1", "x2", "h_fP", "h_aP",
                   "rho_fP", "E1", "E2", "poisson1", "poisson2", "C_R", "K_A", "density",
                   "zeta", "backlash"]
        optional = ["a_w", "da1", "da2", "I1", "I2", "te_amplitude"]
        for name in numeric + [n for n in optional if getattr(self, n) is not None]:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                _fail(name, value, "a finite real number")
            if not math.isfinite(value):
                _fail(name, value, "a finite real number")
        for name in ("z1", "z2"):
            z = getattr(self, name)
            if isinstance(z, bool) or not isinstance(z, (int, float)) or not math.isfinite(z) \
                    or z != int(z):
                _fail(name, z, "an integer >= 5")
            if z < 5:
                _fail(name, z, "an integer >= 5 (external gears; internal gears, z < 0, are "
                      "not supported)")
        positive = {"m_n": "m_n > 0 [mm]", "b": "b > 0 [mm]", "T1": "T1 > 0 [N m]",
                    "n1": "n1 > 0 [1/min]", "h_fP": "h_fP > 0 [m_n]", "h_aP": "h_aP > 0 [m_n]",
                    "E1": "E1 > 0 [N/mm^2]", "E2": "E2 > 0 [N/mm^2]", "C_R": "C_R > 0",
                    "K_A": "K_A > 0", "density": "density > 0 [kg/m^3]"}
        for name, allowed in positive.items():
            if getattr(self, name) <= 0:
                _fail(name, getattr(self, name), allowed)
        for name in ("I1", "I2"):
            value = getattr(self, name)
            if value is not None and value <= 0:
                _fail(name, value, f"{name} > 0 [kg m^2], or None for a solid blank")
        if not 0 < self.alpha_n < 45:
            _fail("alpha_n", self.alpha_n, "0 < alpha_n < 45 [deg]")
        if not abs(self.beta) < 45:
            _fail("beta", self.beta, "|beta| < 45 [deg]")
        if self.rho_fP < 0:
            _fail("rho_fP", self.rho_fP, "rho_fP >= 0 [m_n]")
        if self.h_fP < self.h_aP:
            _fail("h_fP", self.h_fP, f"h_fP >= h_aP = {self.h_aP} (a tip clearance >= 0)")
        for name in ("poisson1", "poisson2"):
            if not -1.0 < getattr(self, name) < 0.5:
                _fail(name, getattr(self, name), "-1 < Poisson ratio < 0.5")
        if self.zeta < 0:
            _fail("zeta", self.zeta, "zeta >= 0")
        if self.backlash < 0:
            _fail("backlash", self.backlash, "backlash >= 0 [um]")
        if self.backlash_type not in _BACKLASH_TYPES:
            _fail("backlash_type", self.backlash_type, ", ".join(map(repr, _BACKLASH_TYPES)))
        if self.te_amplitude is not None and self.te_amplitude < 0:
            _fail("te_amplitude", self.te_amplitude, "te_amplitude >= 0 [um]")
        if self.quality is not None:
            if self.te_amplitude is not None:
                _fail("quality", self.quality, "None when te_amplitude is given (give one of "
                      "te_amplitude, quality)")
            q = self.quality
            if isinstance(q, bool) or not isinstance(q, int) or not 0 <= q <= 12:
                _fail("quality", q, "an integer ISO 1328-1:1995 grade 0..12")
        for name in ("da1", "da2"):
            value = getattr(self, name)
            if value is not None and value <= 0:
                _fail(name, value, f"{name} > 0 [mm], or None")
        for i in (1, 2):
            checks = ((f"bearing_stiffness{i}", True, True, "[N/m], or None"),
                      (f"mass{i}", True, True, "[kg], or None for a solid blank"),
                      (f"bearing_damping{i}", False, False, "[N s/m]"),
                      (f"bearing_clearance{i}", False, False, "[um]"))
            for name, optional, positive, unit in checks:
                value = getattr(self, name)
                if value is None and optional:
                    continue
                if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                        not math.isfinite(value):
                    _fail(name, value, "a finite real number")
                if positive and value <= 0:
                    _fail(name, value, f"{name} > 0 {unit}")
                if not positive and value < 0:
                    _fail(name, value, f"{name} >= 0 {unit}")
        for name in ("tip_relief", "profile_form_deviation"):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value):
                _fail(name, value, f"a finite real number {name} >= 0 [um], or None")
            if value < 0:
                _fail(name, value, f"{name} >= 0 [um], or None")
        s_h = self.sigma_Hlim
        if isinstance(s_h, bool) or not isinstance(s_h, (int, float)) or not math.isfinite(s_h) \
                or s_h <= 0:
            _fail("sigma_Hlim", s_h, "a finite sigma_Hlim > 0 [N/mm^2]")
        if self.running_in not in _RUNNING_IN:
            _fail("running_in", self.running_in, ", ".join(map(repr, _RUNNING_IN)))

    def _check_geometry(self):
        # The centre distance, before anything that depends on the working pressure angle.
        aw0 = self.centre_distance_from_shifts
        if self.a_w is not None:
            tol = _CENTRE_DISTANCE_TOLERANCE * self.m_n
            if abs(self.a_w - aw0) > tol:
                _fail("a_w", self.a_w, f"{aw0 - tol:.4f} <= a_w <= {aw0 + tol:.4f} [mm]",
                      f"the profile shifts x1 + x2 = {self.x1 + self.x2:g} give a_w = "
                      f"{aw0:.4f} mm; pass a_w=None or adjust the shifts")
        for i, (z, x) in enumerate(((self.z1, self.x1), (self.z2, self.x2)), start=1):
            x_min = self._undercut_limit(z)
            if x < x_min:
                _fail(f"x{i}", x, f"x{i} >= {x_min:.4f}",
                      f"z{i} = {z} teeth are undercut beyond the practical limit for this shift")
        for i in (1, 2):
            s_at = self._tip_thickness(i)
            if s_at <= 0:
                name = f"da{i}" if getattr(self, f"da{i}") is not None else f"x{i}"
                _fail(name, getattr(self, name), "a smaller shift or tip diameter",
                      f"the teeth of gear {i} are pointed: transverse tip thickness "
                      f"{s_at:.4f} mm")
        # Tip of one gear against the root circle of the other.
        a_w = self.working_centre_distance
        for i, j in ((1, 2), (2, 1)):
            clearance = a_w - 0.5 * (self.tip_diameters[i - 1] + self.root_diameters[j - 1])
            if clearance < 0:
                name = f"da{i}" if getattr(self, f"da{i}") is not None else f"x{i}"
                _fail(name, getattr(self, name), f"a tip clearance >= 0 (shorten da{i} or "
                      f"reduce x{i})", f"the tip of gear {i} reaches {-clearance:.4f} mm below "
                      f"the root circle of gear {j} at a_w = {a_w:.4f} mm")
        # Contact must stay on the involutes: the mate's tip may not reach below the start of
        # the involute (involute interference; beyond the base tangent point at worst).
        roll_tips = self._roll_lengths_at_tips
        length = a_w * math.sin(self.alpha_wt)
        for i, j in ((1, 2), (2, 1)):
            start = length - roll_tips[j - 1]  # roll length on gear i where contact begins
            form = self._form_roll_length(i)
            if start < form - 1e-9:
                _fail(f"x{i}", getattr(self, f"x{i}"), f"a larger x{i}, a smaller da{j}, or "
                      f"fewer teeth on gear {j}", f"involute interference: the tip of gear {j} "
                      f"meets gear {i} at roll length {start:.4f} mm, below the start of its "
                      f"involute at {form:.4f} mm (z{i} = {getattr(self, f'z{i}')} teeth are too "
                      "few for this shift and mate)")
        eps = self.contact_ratio
        if eps <= 1.0:
            _fail("contact_ratio", round(eps, 6), "contact_ratio > 1",
                  "the transverse contact ratio from the geometry: the gears do not mesh "
                  "continuously")

    def _undercut_limit(self, z: int) -> float:
        # The slight undercut of practice is tolerated: z'_min = 0.8 z_min (about 13.7 teeth at
        # 20 deg, DIN 3960 quotes 14), i.e. the theoretical limit lowered by h*/5, with h* the
        # straight-flank addendum of the generating rack.
        h_star = self.h_fP - self.rho_fP * (1.0 - math.sin(math.radians(self.alpha_n)))
        theoretical = h_star - z * math.sin(self.alpha_t) ** 2 / (2.0 * self.cos_beta)
        return theoretical - 0.2 * h_star

    def _tip_thickness(self, i: int) -> float:
        z, x = (self.z1, self.x1) if i == 1 else (self.z2, self.x2)
        d_b = self.base_diameters[i - 1]
        d_a = self.tip_diameters[i - 1]
        alpha_at = math.acos(min(1.0, d_b / d_a))
        half = (0.5 * math.pi + 2.0 * x * math.tan(math.radians(self.alpha_n))) / z
        return d_a * (half + _inv(self.alpha_t) - _inv(alpha_at))

    def _form_roll_length(self, i: int) -> float:
        # Roll length (along the line of action, from the base tangent point) where the involute
        # generated by the rack's straight flank begins; 0 when undercut (approximate there).
        z, x = (self.z1, self.x1) if i == 1 else (self.z2, self.x2)
        r = 0.5 * self.reference_diameters[i - 1]
        h_star = self.h_fP - self.rho_fP * (1.0 - math.sin(math.radians(self.alpha_n)))
        s = math.sin(self.alpha_t)
        return max(0.0, r * s - self.m_n * (h_star - x) / s)

    # -- geometry (ISO 21771) -----------------------------------------------------------------

    @property
    def cos_beta(self) -> float:
        r"""$\cos\beta$ of the helix angle $\beta$ (1 for a spur pair)."""
        return math.cos(math.radians(self.beta))

    @property
    def alpha_t(self) -> float:
        r"""Transverse pressure angle [rad], $\tan\alpha_t = \tan\alpha_n/\cos\beta$."""
        return math.atan(math.tan(math.radians(self.alpha_n)) / self.cos_beta)

    @property
    def beta_b(self) -> float:
        r"""Base helix angle [rad], $\sin\beta_b = \sin\beta\cos\alpha_n$."""
        return math.asin(math.sin(math.radians(abs(self.beta)))
                         * math.cos(math.radians(self.alpha_n)))

    @property
    def reference_diameters(self) -> tuple[float, float]:
        r"""$d_i = z_i m_n/\cos\beta$ [mm]."""
        return (self.z1 * self.m_n / self.cos_beta, self.z2 * self.m_n / self.cos_beta)

    @property
    def base_diameters(self) -> tuple[float, float]:
        r"""$d_{bi} = d_i\cos\alpha_t$ [mm]."""
        c = math.cos(self.alpha_t)
        return tuple(d * c for d in self.reference_diameters)

    @property
    def tip_diameters(self) -> tuple[float, float]:
        r"""$d_{ai}$ [mm]: as given, or $d_i + 2 m_n (h_{aP} + x_i)$."""
        d1, d2 = self.reference_diameters
        da1 = self.da1 if self.da1 is not None else d1 + 2 * self.m_n * (self.h_aP + self.x1)
        da2 = self.da2 if self.da2 is not None else d2 + 2 * self.m_n * (self.h_aP + self.x2)
        return (da1, da2)

    @property
    def root_diameters(self) -> tuple[float, float]:
        r"""$d_{fi} = d_i - 2 m_n (h_{fP} - x_i)$ [mm]."""
        d1, d2 = self.reference_diameters
        return (d1 - 2 * self.m_n * (self.h_fP - self.x1),
                d2 - 2 * self.m_n * (self.h_fP - self.x2))

    @property
    def reference_centre_distance(self) -> float:
        r"""$a = (d_1 + d_2)/2$ [mm]."""
        return 0.5 * sum(self.reference_diameters)

    @functools.cached_property
    def centre_distance_from_shifts(self) -> float:
        r"""Backlash-free centre distance of the shifts [mm]: $a\cos\alpha_t/\cos\alpha_{wt}$ with
        $\mathrm{inv}\,\alpha_{wt} = \mathrm{inv}\,\alpha_t + 2\tan\alpha_n(x_1+x_2)/(z_1+z_2)$."""
        inv_wt = _inv(self.alpha_t) + 2 * math.tan(math.radians(self.alpha_n)) * (
            self.x1 + self.x2) / (self.z1 + self.z2)
        if inv_wt <= 0:
            _fail("x1", self.x1, "x1 + x2 > -(z1 + z2) inv(alpha_t) / (2 tan alpha_n)",
                  "the shifts give no working pressure angle")
        return self.reference_centre_distance * math.cos(self.alpha_t) / math.cos(
            _inv_inverse(inv_wt))

    @property
    def working_centre_distance(self) -> float:
        """$a_w$ [mm]: as given, or from the shifts."""
        return self.a_w if self.a_w is not None else self.centre_distance_from_shifts

    @property
    def alpha_wt(self) -> float:
        r"""Working transverse pressure angle [rad], $\cos\alpha_{wt} = a\cos\alpha_t/a_w$."""
        return math.acos(self.reference_centre_distance * math.cos(self.alpha_t)
                         / self.working_centre_distance)

    @property
    def base_radii_m(self) -> tuple[float, float]:
        """Base radii $r_{bi}$ [m]."""
        return tuple(0.5e-3 * d for d in self.base_diameters)

    @property
    def transverse_base_pitch(self) -> float:
        r"""$p_{bt} = \pi m_n\cos\alpha_t/\cos\beta$ [mm]."""
        return math.pi * self.m_n * math.cos(self.alpha_t) / self.cos_beta

    @property
    def _roll_lengths_at_tips(self) -> tuple[float, float]:
        return tuple(0.5 * math.sqrt(max(0.0, da * da - db * db))
                     for da, db in zip(self.tip_diameters, self.base_diameters))

    @property
    def contact_ratio(self) -> float:
        r"""Transverse contact ratio
        $\varepsilon_\alpha = \left[\tfrac12\sqrt{d_{a1}^2 - d_{b1}^2}
        + \tfrac12\sqrt{d_{a2}^2 - d_{b2}^2} - a_w\sin\alpha_{wt}\right]/p_{bt}$."""
        g1, g2 = self._roll_lengths_at_tips
        length = g1 + g2 - self.working_centre_distance * math.sin(self.alpha_wt)
        return length / self.transverse_base_pitch

    @property
    def overlap_ratio(self) -> float:
        r"""$\varepsilon_\beta = b\sin|\beta|/(\pi m_n)$."""
        return self.b * math.sin(math.radians(abs(self.beta))) / (math.pi * self.m_n)

    # -- ISO 6336-1 method B stiffness ---------------------------------------------------------

    @property
    def virtual_teeth(self) -> tuple[float, float]:
        r"""$z_{ni} = z_i/(\cos^2\beta_b\cos\beta)$ (ISO 6336-1 §9.3.1)."""
        f = math.cos(self.beta_b) ** 2 * self.cos_beta
        return (self.z1 / f, self.z2 / f)

    @property
    def q_prime(self) -> float:
        """Minimum flexibility $q'$ of a tooth pair [mm·µm/N]; the formula's gear 1 is the
        pinion (fewer teeth)."""
        zn1, zn2 = self.virtual_teeth
        x1, x2 = self.x1, self.x2
        if self.z1 > self.z2:
            zn1, zn2, x1, x2 = zn2, zn1, x2, x1
        c1, c2, c3, c4, c5, c6, c7, c8, c9 = _Q_COEFFICIENTS
        return (c1 + c2 / zn1 + c3 / zn2 + c4 * x1 + c5 * x1 / zn1 + c6 * x2 + c7 * x2 / zn2
                + c8 * x1 ** 2 + c9 * x2 ** 2)

    @property
    def c_th(self) -> float:
        """Theoretical single stiffness $c'_{th} = 1/q'$ [N/(mm·µm)]."""
        return 1.0 / self.q_prime

    @property
    def C_B(self) -> float:
        r"""Basic rack factor $[1 + 0.5(1.2 - h_{fP}/m_n)][1 - 0.02(20° - \alpha_n)]$."""
        return (1.0 + 0.5 * (1.2 - self.h_fP)) * (1.0 - 0.02 * (20.0 - self.alpha_n))

    @property
    def material_factor(self) -> float:
        r"""$E/E_{st}$, $E = 2E_1E_2/(E_1 + E_2)$ (ISO 6336-1), here with plane-strain moduli
        $E_i/(1 - \nu_i^2)$ against steel's $E_{st}/(1 - 0.3^2)$; 1 for steel on steel."""
        pair = 2.0 / ((1 - self.poisson1 ** 2) / self.E1 + (1 - self.poisson2 ** 2) / self.E2)
        return pair / (_E_STEEL / (1 - _POISSON_STEEL ** 2))

    @property
    def F_t(self) -> float:
        """Nominal transverse tangential load at the reference circle $F_t = 2000 T_1/d_1$ [N]."""
        return 2000.0 * self.T1 / self.reference_diameters[0]

    @property
    def line_load(self) -> float:
        """$F_t K_A/b$ [N/mm]."""
        return self.F_t * self.K_A / self.b

    @property
    def low_load_factor(self) -> float:
        r"""$[(F_t K_A/b)/100]^{1/4}$ below 100 N/mm (ISO 6336-1), else 1."""
        return min(1.0, (self.line_load / 100.0) ** 0.25)

    @property
    def c_prime(self) -> float:
        """Single stiffness $c'$ [N/(mm·µm)]."""
        return (self.c_th * _C_M * self.C_R * self.C_B * self.cos_beta * self.material_factor
                * self.low_load_factor)

    @property
    def c_gamma_alpha(self) -> float:
        r"""Mean mesh stiffness $c_{\gamma\alpha} = c'(0.75\varepsilon_\alpha + 0.25)$
        [N/(mm·µm)]."""
        return self.c_prime * (0.75 * self.contact_ratio + 0.25)

    # -- dynamics (SI) ------------------------------------------------------------------------

    @property
    def inertias(self) -> tuple[float, float]:
        r"""$(I_1, I_2)$ [kg·m²]: as given, or $\rho\pi b d_m^4/32$ with $d_m = (d_a + d_f)/2$."""
        return tuple(given if given is not None
                     else self.density * math.pi * 1e-3 * self.b * d_m ** 4 / 32.0
                     for given, d_m in zip((self.I1, self.I2), self._mean_diameters))

    @property
    def masses(self) -> tuple[float, float]:
        r"""$(m_1, m_2)$ [kg] moving with the gears' centres: as given (`mass1`, `mass2`), or the
        solid cylinder $\rho\pi b d_m^2/4$ with $d_m = (d_a + d_f)/2$ (as `inertias`)."""
        return tuple(given if given is not None
                     else self.density * math.pi * 1e-3 * self.b * d_m ** 2 / 4.0
                     for given, d_m in zip((self.mass1, self.mass2), self._mean_diameters))

    @property
    def _mean_diameters(self) -> tuple[float, float]:
        """$d_m = (d_a + d_f)/2$ [m] of both gears (the solid-cylinder inertias and masses)."""
        return tuple(0.5e-3 * (da + df)
                     for da, df in zip(self.tip_diameters, self.root_diameters))

    @property
    def m_red(self) -> float:
        r"""Equivalent mass on the line of action $m_1m_2/(m_1+m_2)$, $m_i = I_i/r_{bi}^2$ [kg]."""
        (i1, i2), (r1, r2) = self.inertias, self.base_radii_m
        m1, m2 = i1 / r1 ** 2, i2 / r2 ** 2
        return m1 * m2 / (m1 + m2)

    @property
    def k_mean(self) -> float:
        r"""Mean mesh stiffness $c_{\gamma\alpha} b$ [N/m]."""
        return self.c_gamma_alpha * self.b * 1e6

    @property
    def omega_n(self) -> float:
        r"""$\sqrt{k_{mean}/m_{red}}$ [rad/s]."""
        return math.sqrt(self.k_mean / self.m_red)

    @property
    def mesh_frequency(self) -> float:
        """$f_z = z_1 n_1/60$ [Hz]."""
        return self.z1 * self.n1 / 60.0

    @property
    def omega_mesh(self) -> float:
        r"""$2\pi f_z$ [rad/s]."""
        return 2 * math.pi * self.mesh_frequency

    @property
    def F_bt(self) -> float:
        """Transverse load on the line of action $T_1/r_{b1}$ [N]."""
        return self.T1 / self.base_radii_m[0]

    @property
    def delta_st(self) -> float:
        r"""Static deflection under the mean stiffness $F_{bt}/k_{mean}$ [m]."""
        return self.F_bt / self.k_mean

    @property
    def backlash_transverse(self) -> float:
        """Backlash $j_{bt}$ along the transverse line of action [µm]."""
        if self.backlash_type == "normal":
            return self.backlash / math.cos(self.beta_b)
        if self.backlash_type == "circumferential":
            return self.backlash * math.cos(self.alpha_wt)
        return self.backlash

    @property
    def transmission_error(self) -> float:
        """Amplitude of the harmonic transmission error on the line of action [µm]."""
        if self.te_amplitude is not None:
            return self.te_amplitude
        if self.quality is None:
            return 0.0
        f_pt = max(single_pitch_tolerance(self.quality, self.m_n, d)
                   for d in self.reference_diameters)
        return f_pt * math.cos(self.alpha_t)

    # -- dynamic factor K_v: ISO 6336-1:2019 method B (§6.5) ----------------------------------

    @property
    def total_contact_ratio(self) -> float:
        r"""Total contact ratio $\varepsilon_\gamma = \varepsilon_\alpha + \varepsilon_\beta$."""
        return self.contact_ratio + self.overlap_ratio

    @property
    def reduced_mass_per_width(self) -> float:
        r"""ISO 6336-1's reduced mass $m_{red}$ [kg/mm], per unit face width (§6.5.3, Formulae
        (7), (8)): $m_i^* = J_i^*/r_{bi}^2$ with $J_i^*$ the polar moment of inertia per unit face
        width, $m_{red} = m_1^* m_2^*/(m_1^* + m_2^*)$. From `inertias` and the base radii, it is
        `m_red` divided by $b$ (for solid blanks this is Formula (30) with $q = 0$, the
        mean diameter $d_m = (d_a + d_f)/2$ and the same density)."""
        return self.m_red / self.b

    @property
    def resonance_speed(self) -> float:
        r"""Resonance running speed $n_{E1}$ [min⁻¹] of gear 1 (ISO 6336-1:2019 Formula (6)):

        $$n_{E1} = \frac{30\,000}{\pi z_1}\sqrt{\frac{c_{\gamma\alpha}}{m_{red}}}$$

        ($c_{\gamma\alpha}$ in N/(mm·µm), $m_{red}$ = `reduced_mass_per_width` in kg/mm): the
        speed at which the mesh frequency equals $\omega_n/2\pi$. ISO's $z_1$ is the pinion;
        here it is gear 1 (the driver), so that $N = n_1/n_{E1}$ is the same either way (the
        mesh frequency $z_1 n_1 = z_2 n_2$)."""
        return 30000.0 / (math.pi * self.z1) * math.sqrt(
            self.c_gamma_alpha / self.reduced_mass_per_width)

    def resonance_ratio(self, n1=None):
        r"""Resonance ratio $N = n_1/n_{E1}$ (ISO 6336-1:2019 Formula (9)).

        $N = \omega_{mesh}/\omega_n$; the Sato frequency of `to_dimensionless(law)` is
        $\nu = N\sqrt{\bar k}$ (its time scale carries $k_{ref} = k_{mean}/\bar k$).

        **Arguments:**

        - `n1`: speed of gear 1 [min⁻¹], a number or an array; `None` uses the pair's `n1`.

        **Returns:** $N$, a float for a number, a numpy array for an array.
        """
        n = self._speeds(n1, "n1")
        out = n / self.resonance_speed
        return float(out) if out.ndim == 0 else out

    @property
    def N_S(self) -> float:
        r"""Lower limit $N_S$ of the main resonance range (ISO 6336-1:2019 Formulae (11),
        (12)): $0.5 + 0.35\sqrt{(F_tK_AK_\gamma/b)/100}$ below 100 N/mm, else 0.85
        ($K_\gamma = 1$, a single mesh)."""
        load = self.line_load
        return 0.5 + 0.35 * math.sqrt(load / 100.0) if load < 100.0 else 0.85

    @property
    def C_v(self) -> dict[str, float]:
        r"""The factors $C_{v1}, \dots, C_{v7}$ of ISO 6336-1:2019 Table 8 at
        $\varepsilon_\gamma$ = `total_contact_ratio`: for $1 < \varepsilon_\gamma \le 2$
        0.32, 0.34, 0.23, 0.90, 0.47, 0.47; above 2, $C_{v1} = 0.32$,
        $C_{v2} = 0.57/(\varepsilon_\gamma - 0.3)$, $C_{v3} = 0.096/(\varepsilon_\gamma - 1.56)$,
        $C_{v4} = (0.57 - 0.05\varepsilon_\gamma)/(\varepsilon_\gamma - 1.44)$, $C_{v5} = 0.47$,
        $C_{v6} = 0.12/(\varepsilon_\gamma - 1.74)$; $C_{v7}$ = 0.75 up to 1.5,
        $0.125\sin[\pi(\varepsilon_\gamma - 2)] + 0.875$ up to 2.5, 1 above. A dict
        `{"C_v1": ..., ..., "C_v7": ...}`."""
        e = self.total_contact_ratio
        if e <= 2.0:
            c2, c3, c4, c6 = 0.34, 0.23, 0.90, 0.47
        else:
            c2, c3 = 0.57 / (e - 0.3), 0.096 / (e - 1.56)
            c4, c6 = (0.57 - 0.05 * e) / (e - 1.44), 0.12 / (e - 1.74)
        if e <= 1.5:
            c7 = 0.75
        elif e <= 2.5:
            c7 = 0.125 * math.sin(math.pi * (e - 2.0)) + 0.875
        else:
            c7 = 1.0
        return {"C_v1": 0.32, "C_v2": c2, "C_v3": c3, "C_v4": c4, "C_v5": 0.47, "C_v6": c6,
                "C_v7": c7}

    @property
    def f_pb(self) -> float:
        r"""Base pitch deviation $f_{pb}$ [µm] of $K_v$: `transmission_error` (with a grade,
        $f_{pt}\cos\alpha_t$ of the larger gear, the one ISO 6336-1 §6.5.4 prescribes; with
        `te_amplitude`, that amplitude; else 0)."""
        return self.transmission_error

    @property
    def f_falpha(self) -> float:
        r"""Profile form deviation $f_{f\alpha}$ [µm] of $K_v$: `profile_form_deviation` when
        given; else, with a `quality` grade, `profile_form_tolerance` of the larger gear (the
        larger value, ISO 6336-1 §6.5.4); with `te_amplitude` only, $f_{pb}$ (ISO 6336-1
        §6.4.3 h, Method C's $f_{f\alpha} = f_{pb}$); with neither, 0."""
        if self.profile_form_deviation is not None:
            return self.profile_form_deviation
        if self.quality is not None:
            return max(profile_form_tolerance(self.quality, self.m_n, d)
                       for d in self.reference_diameters)
        return self.f_pb

    @property
    def C_ay(self) -> float:
        r"""Tip relief produced by running-in $C_{ay}$ [µm] (ISO 6336-1:2019 Table 8, note 1):
        $\tfrac{1}{18}(\sigma_{H\lim}/97 - 18.45)^2 + 1.5$; 0 with `running_in="none"`."""
        if self.running_in == "none":
            return 0.0
        return (self.sigma_Hlim / 97.0 - 18.45) ** 2 / 18.0 + 1.5

    @property
    def C_a(self) -> float:
        """Tip relief $C_a$ [µm] of $K_v$: `tip_relief`, or `C_ay` when it is None."""
        return self.C_ay if self.tip_relief is None else self.tip_relief

    def pitch_line_velocity(self, n1=None):
        r"""Pitch line velocity $v = \pi d_1 n_1/60\,000$ [m/s] at the reference circle.

        **Arguments:**

        - `n1`: speed of gear 1 [min⁻¹], a number or an array; `None` uses the pair's `n1`.

        **Returns:** $v$, a float for a number, a numpy array for an array.
        """
        out = math.pi * self.reference_diameters[0] * self._speeds(n1, "n1") / 60000.0
        return float(out) if out.ndim == 0 else out

    def running_in_allowances(self, n1=None):
        r"""Running-in allowances $(y_p, y_f)$ [µm] of $f_{pb}$ and $f_{f\alpha}$ (ISO
        6336-1:2019 §6.5.4: $y_p = y_\alpha$ of §8.3.6.2, and $y_f$ the same formula applied to
        $f_{f\alpha}$), by `running_in`, with $v$ = `pitch_line_velocity`:

        - `"case-hardened"` (Formula (79)): $y = 0.075 f$, at most 3 µm;
        - `"through-hardened"` (77): $y = 160 f/\sigma_{H\lim}$, at most
          $12\,800/\sigma_{H\lim}$ for $5 < v \le 10$ m/s and $6400/\sigma_{H\lim}$ above;
        - `"cast-iron"` (78): $y = 0.275 f$, at most 22 µm for $5 < v \le 10$ m/s and 11 µm
          above;
        - `"none"`: 0.

        One class for both gears (Formula (80)'s mean of two materials is not offered).

        **Arguments:**

        - `n1`: speed of gear 1 [min⁻¹], a number or an array; `None` uses the pair's `n1`.

        **Returns:** `(y_p, y_f)`, floats for a number, numpy arrays for an array.
        """
        v = np.asarray(self.pitch_line_velocity(n1), dtype=float)
        out = tuple(self._running_in(f, v) for f in (self.f_pb, self.f_falpha))
        return tuple(float(y) for y in out) if v.ndim == 0 else out

    def _running_in(self, f, v):
        if self.running_in == "none":
            return np.zeros_like(v)
        if self.running_in == "case-hardened":
            return np.full_like(v, min(0.075 * f, 3.0))
        if self.running_in == "through-hardened":
            y, cap_mid, cap_high = 160.0 * f / self.sigma_Hlim, 12800.0, 6400.0
            cap_mid, cap_high = cap_mid / self.sigma_Hlim, cap_high / self.sigma_Hlim
        else:
            y, cap_mid, cap_high = 0.275 * f, 22.0, 11.0
        cap = np.where(v <= 5.0, np.inf, np.where(v <= 10.0, cap_mid, cap_high))
        return np.minimum(y, cap)

    def iso_dynamic_factor_parameters(self, n1=None) -> dict:
        r"""The inputs of ISO 6336-1 method B's $K_v$ at the speeds `n1` (see
        `iso_dynamic_factor`): with the specific load $w = F_tK_AK_\gamma/b$ (`line_load`,
        $K_\gamma = 1$) and $c'$ = `c_prime`,

        $$B_p = \frac{c' f_{pb,eff}}{w},\quad B_f = \frac{c' f_{f\alpha,eff}}{w},\quad
        B_k = \left|1 - \frac{c' C_a}{w}\right|,\quad f_{pb,eff} = f_{pb} - y_p,\quad
        f_{f\alpha,eff} = f_{f\alpha} - y_f$$

        (ISO 6336-1:2019 Formulae (15)–(19); Formula (17)'s $\min(C_{a1} + C_{f2},
        C_{a2} + C_{f1})$ is $C_a$ for the same tip relief on both gears and no root relief,
        the 2006 edition's form).

        **Arguments:**

        - `n1`: speed of gear 1 [min⁻¹], a number or an array; `None` uses the pair's `n1`.

        **Returns:** a dict with `N`, `N_S`, `n_E1` [min⁻¹], `B_p`, `B_f`, `B_k`, `f_pb`,
        `f_falpha`, `y_p`, `y_f`, `f_pb_eff`, `f_falpha_eff`, `C_a` [µm] and `C_v1`..`C_v7`
        (`N`, `B_p`, `B_f`, `y_p`, `y_f` and the effective deviations follow the shape of `n1`;
        the running-in limits of the through-hardened and cast-iron classes depend on speed).
        """
        n = self._speeds(n1, "n1")
        y_p, y_f = (np.asarray(y, dtype=float) for y in self.running_in_allowances(n))
        w, c = self.line_load, self.c_prime
        f_pb_eff, f_fa_eff = self.f_pb - y_p, self.f_falpha - y_f
        out = {"N": n / self.resonance_speed, "N_S": self.N_S, "n_E1": self.resonance_speed,
               "B_p": c * f_pb_eff / w, "B_f": c * f_fa_eff / w,
               "B_k": abs(1.0 - c * self.C_a / w), "f_pb": self.f_pb, "f_falpha": self.f_falpha,
               "y_p": y_p, "y_f": y_f, "f_pb_eff": f_pb_eff, "f_falpha_eff": f_fa_eff,
               "C_a": self.C_a, **self.C_v}
        if n.ndim == 0:
            out = {k: float(v) for k, v in out.items()}
        return out

    def iso_dynamic_factor(self, n1=None, *, N=None, with_range: bool = False,
                           design_limits: bool = False):
        r"""The dynamic factor $K_v$ of ISO 6336-1:2019 method B (§6.5; the same in the 2006
        edition's §6.3), by the range of the resonance ratio $N = n_1/n_{E1}$
        (`resonance_ratio`; $N_S$ = `N_S`):

        $$K_v = \begin{cases}
        N\,(C_{v1}B_p + C_{v2}B_f + C_{v3}B_k) + 1 & N \le N_S \text{ (subcritical, (13))}\\
        C_{v1}B_p + C_{v2}B_f + C_{v4}B_k + 1 & N_S < N \le 1.15 \text{ (main resonance, (20))}\\
        K_{1.5} + \dfrac{K_{1.15} - K_{1.5}}{0.35}(1.5 - N) & 1.15 < N < 1.5
            \text{ (intermediate, (22))}\\
        C_{v5}B_p + C_{v6}B_f + C_{v7} & N \ge 1.5 \text{ (supercritical, (21))}
        \end{cases}$$

        with $K_{1.15}$, $K_{1.5}$ the main-resonance and supercritical values, and $B_p$,
        $B_f$, $B_k$, $C_{v1..7}$ of `iso_dynamic_factor_parameters` (the effective deviations
        at the speed itself: with a speed-dependent running-in, `"through-hardened"` or
        `"cast-iron"` above 5 m/s, the end values of the interpolation are those at $N$).

        The standard does not recommend method B where $(v z_1/100)\sqrt{u^2/(1 + u^2)} <
        3$ m/s (Method C is then accurate enough); no warning is raised, so that speed sweeps
        can start from rest. $K_v$ is the formula's value, not bounded, the curve to set
        beside a computed one; `design_limits=True` applies the standard's limits for rating,
        $K_v \ge 1$ (§6.3) and, in the subcritical and supercritical ranges, $K_v \le 2$
        (§6.2.6; in the main resonance and intermediate ranges the standard asks for method
        A instead, and the value is left as it is).

        **Arguments:**

        - `n1`: speed of gear 1 [min⁻¹], a number or an array; `None` (with `N` also None)
          uses the pair's `n1`.
        - `N`: the resonance ratio instead of `n1` (a number or an array); give one of them.
        - `with_range`: also return the range of each speed.
        - `design_limits`: apply the limits $1 \le K_v$ (and $K_v \le 2$ outside main
          resonance and the intermediate range).

        **Returns:** $K_v$, a float for a number and a numpy array for an array; with
        `with_range`, `(K_v, ranges)`, `ranges` a string (or an array of strings) among
        `"subcritical"`, `"main resonance"`, `"intermediate"`, `"supercritical"`.

        Raises `ValueError` naming `n1` (or `N`) for a speed that is not finite and positive.

        **Sources:** written from ISO 6336-1:2019 §6.5.3–§6.5.7, Table 8 and §8.3.6.2;
        cross-checked against the open-source `drivetrain` package (`ISO_6336`) and a C++
        implementation. They agree on every coefficient; where they differ from the standard (a
        MATLAB version's $C_{v7}$ in degrees, $y_f$ without the 3 µm limit) the standard is
        followed (`docs/physical.md`, "Dynamic factor K_v").
        """
        if N is not None:
            if n1 is not None:
                _fail("N", N, "None when n1 is given (give one of n1, N)")
            ratio = self._speeds(N, "N")
            n = ratio * self.resonance_speed
        else:
            n = self._speeds(n1, "n1")
            ratio = n / self.resonance_speed
        p = self.iso_dynamic_factor_parameters(n)
        b_p, b_f, b_k = (np.asarray(p[k], dtype=float) for k in ("B_p", "B_f", "B_k"))
        c1, c2, c3, c4, c5, c6, c7 = (p[f"C_v{i}"] for i in range(1, 8))
        k_sub = ratio * (c1 * b_p + c2 * b_f + c3 * b_k) + 1.0
        k_main = c1 * b_p + c2 * b_f + c4 * b_k + 1.0
        k_super = c5 * b_p + c6 * b_f + c7
        k_mid = k_super + (k_main - k_super) / 0.35 * (1.5 - ratio)
        code = np.select([ratio <= p["N_S"], ratio <= 1.15, ratio < 1.5], [0, 1, 2], 3)
        k_v = np.choose(code, [k_sub, k_main, k_mid, k_super])
        if design_limits:
            k_v = np.maximum(k_v, 1.0)
            k_v = np.where((code == 0) | (code == 3), np.minimum(k_v, 2.0), k_v)
        names = np.asarray(_KV_RANGES)[code]
        if k_v.ndim == 0:
            k_v, names = float(k_v), str(names)
        return (k_v, names) if with_range else k_v

    def _speeds(self, value, name: str) -> np.ndarray:
        """`value` (default: the pair's n1) as a float array, checked finite and positive."""
        if value is None:
            value = self.n1
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            _fail(name, value, f"finite {name} > 0 (a number or an array of numbers)")
        if isinstance(value, bool) or arr.dtype == bool:
            _fail(name, value, f"finite {name} > 0 (a number or an array of numbers)")
        bad = ~np.isfinite(arr) | ~(arr > 0)
        if np.any(bad):
            first = float(arr[bad].flat[0]) if arr.ndim else float(arr)
            unit = " [1/min]" if name == "n1" else ""
            _fail(name, first, f"finite {name} > 0{unit}" + (
                "" if arr.ndim == 0 else f" (element {int(np.flatnonzero(bad)[0])} of the array)"))
        return arr

    # -- mapping to the Sato model --------------------------------------------------------------

    def scales(self, stiffness: str = "trapezoidal") -> dict[str, float]:
        r"""The reference scales of the dimensionless model (SI).

        The Sato stiffness laws are normalised to 1 in double contact, not to their mean; their
        mean $\bar k$ (`_mean_law_stiffness`) must carry the physical mean stiffness. Hence
        $k_{ref} = k_{mean}/\bar k$, $\omega_{ref} = \sqrt{k_{ref}/m_{red}}$,
        $\delta_{ref} = F_{bt}/k_{ref}$ (so $B_0 = 1$).

        **Arguments:**

        - `stiffness`: `"trapezoidal"`, `"rectangular"`, `"sinusoidal"` or `"constant"`.

        **Returns:** a dict with `mean_stiffness` ($\bar k$), `k_ref` [N/m], `omega_ref`
        [rad/s], `time_scale` ($1/\omega_{ref}$, s per dimensionless time unit) and
        `delta_ref` [m] (the length scale).
        """
        if stiffness not in _STIFFNESS_LAWS:
            _fail("stiffness", stiffness, ", ".join(map(repr, _STIFFNESS_LAWS)))
        k_bar = _mean_law_stiffness(stiffness, self.contact_ratio)
        k_ref = self.k_mean / k_bar
        omega_ref = math.sqrt(k_ref / self.m_red)
        return {"mean_stiffness": k_bar, "k_ref": k_ref, "omega_ref": omega_ref,
                "time_scale": 1.0 / omega_ref, "delta_ref": self.F_bt / k_ref}

    def to_dimensionless(self, stiffness: str = "trapezoidal") -> dict[str, float]:
        r"""The dimensionless Sato parameters of this pair.

        With the scales of `scales` (time $1/\omega_{ref}$, length $\delta_{ref}$) and the
        transmission error $e(t) = e\cos(\omega_{mesh} t)$ entering the mesh deformation
        $\psi = x - e$, the equation $m\psi'' + c\psi' + k(t)g(\psi) = F_{bt} - m e'' - c e'$
        becomes the Sato equation with

        $$\nu = \frac{\omega_{mesh}}{\omega_{ref}},\quad \zeta_{dl} = \zeta\sqrt{\bar k},\quad
        B_0 = 1,\quad \eta = \frac{j_{bt}}{\delta_{ref}},\quad
        B = \frac{e}{\delta_{ref}}\,\nu\sqrt{\nu^2 + 4\zeta_{dl}^2}$$

        ($\zeta$ is relative to $k_{mean}$, hence the $\sqrt{\bar k}$). The phase of the
        excitation relative to the stiffness is not fixed by the gear data; the Sato model's
        $\theta = 0$ is kept.

        **Arguments:**

        - `stiffness`: the dimensionless stiffness law the parameters are meant for.

        **Returns:** a dict with `zeta`, `nu`, `B0`, `B`, `eta`, `contact_ratio`.

        Raises `ValueError` when $\varepsilon_\alpha \ge 2$ (the Sato laws need
        $1 < \varepsilon < 2$); warns for helical pairs (the laws model the stiffness
        fluctuation of spur gears).
        """
        eps = self.contact_ratio
        if eps >= 2.0:
            _fail("contact_ratio", round(eps, 6), "1 < contact_ratio < 2 for the Sato model",
                  "the transverse contact ratio of this pair")
        if self.beta != 0:
            warnings.warn(
                f"beta = {self.beta} deg: the Sato stiffness laws describe a spur mesh; for a "
                f"helical pair (overlap ratio {self.overlap_ratio:.3g}) they overstate the "
                "stiffness fluctuation", stacklevel=2)
        s = self.scales(stiffness)
        delta_um = s["delta_ref"] * 1e6
        nu = self.omega_mesh / s["omega_ref"]
        zeta = self.zeta * math.sqrt(s["mean_stiffness"])
        B = self.transmission_error / delta_um * nu * math.sqrt(nu * nu + 4 * zeta * zeta)
        return {"zeta": zeta, "nu": nu, "B0": 1.0, "B": B,
                "eta": self.backlash_transverse / delta_um, "contact_ratio": eps}

    def to_sato_model(self, stiffness: str = "trapezoidal", **overrides):
        """A `gearjax.SatoModel` with the parameters of `to_dimensionless`.

        **Arguments:**

        - `stiffness`: `"trapezoidal"`, `"rectangular"`, `"sinusoidal"` or `"constant"` (the
          constant law $k = 1$).
        - `**overrides`: keyword arguments of `SatoModel` that replace the mapped ones (for
          example `theta=...` or `smoothing=...`).

        **Returns:** the `SatoModel`.
        """
        from gearjax import SatoModel  # lazy: the model package imports jax

        params = self.to_dimensionless(stiffness)
        params["stiffness"] = 1.0 if stiffness == "constant" else stiffness
        params.update(overrides)
        return SatoModel(**params)

    def to_muller_model(self, *, key=None, teeth: int | None = None, a: float = 0.0,
                        b: float = 0.0, **overrides):
        r"""A `gearjax.MullerModel` (spring palisade) of this pair.

        Scales as for the rectangular law (`scales("rectangular")`): with the default pair
        stiffness $(0.5, 0.6)$ the palisade's total stiffness is 1 in double and 0.6 in single
        contact, the rectangular law's, whose mean $\bar k = 0.6 + 0.4(\varepsilon - 1)$ then
        carries $k_{mean}$. So $\zeta$, $\nu$, $B_0 = 1$, $\eta$ and $\varepsilon$ are those of
        `to_dimensionless("rectangular")`.

        **The excitation** (a choice, stated here): with a `quality` grade the manufacturing
        error enters as what it is, per-tooth base-pitch errors, drawn uniformly in
        $\pm f_{pb}/\delta_{ref}$ ($f_{pb} = f_{pt}\cos\alpha_t$, the larger gear's $f_{pt}$,
        as `transmission_error`) for the `teeth` teeth of the wheel (default $z_2$) from `key`;
        the harmonic excitation is then $B = 0$. With `te_amplitude` instead, there are no
        pitch errors and $B$ is the harmonic equivalent of `to_dimensionless`. With neither,
        both are zero.

        **Arguments:**

        - `key`: a `jax.random` key for the pitch errors (needed with a `quality` grade).
        - `teeth`: teeth carrying the errors (default `z2`): the excitation repeats every
          `teeth` mesh periods (`MullerModel.error_period`).
        - `a`, `b`: the tip-relief parabola and the linear profile term (dimensionless, in units
          of $\delta_{ref}$).
        - `**overrides`: further keyword arguments of `MullerModel` (e.g. `theta`, `smoothing`,
          `B`).

        **Returns:** the `MullerModel`.
        """
        from gearjax import MullerModel  # lazy: the model package imports jax

        params = self.to_dimensionless("rectangular")
        if self.quality is not None:
            if key is None:
                _fail("key", key, "a jax.random key", "the pitch errors of the quality grade")
            z = self.z2 if teeth is None else teeth
            if isinstance(z, bool) or not isinstance(z, int) or z < 1:
                _fail("teeth", teeth, "an integer >= 1")
            delta_um = self.scales("rectangular")["delta_ref"] * 1e6
            params.update(B=0.0, z=z, key=key, f_pi=self.transmission_error / delta_um)
        elif key is not None or teeth is not None:
            _fail("key", key, "None without a quality grade (pitch errors come from the grade)")
        params.update(a=a, b=b)
        params.update(overrides)
        return MullerModel(**params)

    def to_bearing_model(self, stiffness: str = "trapezoidal", **overrides):
        r"""A `gearjax.GearBearingModel` of this pair on its bearings (`docs/models.md` §3).

        The mesh is mapped with the scales of `to_dimensionless` (`scales(stiffness)`: stiffness
        $k_{ref}$, time $1/\omega_{ref}$, length $\delta_{ref}$, equivalent mass
        $m_e = m_{red}$): $\zeta$, $\nu$, $B_0 = 1$, $\eta$ and $\varepsilon$ are those of
        `to_dimensionless`. Gear 1 (the driver) is the pinion, gear 2 the gear:

        $$\mu_i = \frac{m_i}{m_{red}},\quad \kappa_i = \frac{k_{b,i}}{k_{ref}},\quad
        \zeta_i = \frac{c_{b,i}}{2 m_{red}\,\omega_{ref}},\quad
        \eta_i = \frac{c_{r,i}}{\delta_{ref}}$$

        ($m_i$ = `masses`, $k_{b,i}$, $c_{b,i}$, $c_{r,i}$ the bearing stiffness, damping and
        clearance). **The excitation** differs from `to_dimensionless`'s: in §3 the mesh damper
        acts on the mesh deflection $\delta$, which contains the transmission error $e(t)$, so
        the error enters only through $-m_e\ddot e$ and $B = \nu^2 e/\delta_{ref}$ (the Sato
        mapping's damper acts on the rigid-body coordinate and adds $-c\dot e$, a factor
        $\sqrt{1 + 4\zeta^2/\nu^2}$ on $B$: 0.4 % at $\zeta = 0.07$, $\nu = 1.5$).
        $\theta = 0$ as there.

        **Arguments:**

        - `stiffness`: `"trapezoidal"`, `"rectangular"`, `"sinusoidal"` or `"constant"`.
        - `**overrides`: keyword arguments of `GearBearingModel` that replace the mapped ones.

        **Returns:** the `GearBearingModel`. Raises `ValueError` naming `bearing_stiffness1` or
        `bearing_stiffness2` when it was not given.
        """
        from gearjax import GearBearingModel  # lazy: the model package imports jax

        for name in ("bearing_stiffness1", "bearing_stiffness2"):
            if getattr(self, name) is None:
                _fail(name, None, f"{name} > 0 [N/m] (to_bearing_model needs the bearings)")
        params = self.to_dimensionless(stiffness)
        s = self.scales(stiffness)
        delta_um = s["delta_ref"] * 1e6
        m_e, k_ref, omega = self.m_red, s["k_ref"], s["omega_ref"]
        params["B"] = self.transmission_error / delta_um * params["nu"] ** 2
        params["stiffness"] = 1.0 if stiffness == "constant" else stiffness
        (m1, m2) = self.masses
        params.update(
            mu_p=m1 / m_e, mu_g=m2 / m_e,
            kappa_p=self.bearing_stiffness1 / k_ref, kappa_g=self.bearing_stiffness2 / k_ref,
            zeta_p=self.bearing_damping1 / (2 * m_e * omega),
            zeta_g=self.bearing_damping2 / (2 * m_e * omega),
            eta_p=self.bearing_clearance1 / delta_um, eta_g=self.bearing_clearance2 / delta_um)
        params.update(overrides)
        return GearBearingModel(**params)
