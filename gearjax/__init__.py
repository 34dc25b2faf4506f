"""gearjax: nonlinear gear dynamics in JAX (Dyk, Krupa, Osiński 1994, and beyond)."""

# ruff: noqa: E402
# (the call below must run before the other imports)
from ._devices import enable_compilation_cache as enable_compilation_cache
from ._devices import use_all_cores as _use_all_cores

_use_all_cores()  # one JAX CPU device per core, before any JAX computation (gearjax/_devices.py)

from ._integrate import (
    advance as advance,
    flow as flow,
    FlowState as FlowState,
    FlowStats as FlowStats,
    poincare as poincare,
    PoincareSection as PoincareSection,
    simulate as simulate,
    Solution as Solution,
)
from ._classify import (
    Classification as Classification,
    classify as classify,
    plot_regime_map as plot_regime_map,
    Regime as Regime,
    regime_label as regime_label,
    regime_map as regime_map,
    RegimeMap as RegimeMap,
)
from ._continuation import (
    BifurcationPoint as BifurcationPoint,
    Branch as Branch,
    continuation as continuation,
    switch_branch as switch_branch,
)
from ._curves import (
    bifurcation_curve as bifurcation_curve,
    BifurcationCurve as BifurcationCurve,
    SpecialPoint as SpecialPoint,
)
from ._dynamic_factor import (
    dynamic_factor as dynamic_factor,
    DynamicFactorCurve as DynamicFactorCurve,
)
from ._data import (
    load_transmission_error as load_transmission_error,
    TransmissionErrorData as TransmissionErrorData,
)
from ._fit import (
    fit as fit,
    FitResult as FitResult,
    synthetic_transmission_error as synthetic_transmission_error,
    SyntheticTransmissionError as SyntheticTransmissionError,
    write_fit_report as write_fit_report,
)
from ._loads import LoadMeasures as LoadMeasures, load_measures as load_measures
from ._lyapunov import lyapunov_spectrum as lyapunov_spectrum, LyapunovResult as LyapunovResult
from ._models._base import (
    AbstractGearModel as AbstractGearModel,
    AbstractPiecewiseModel as AbstractPiecewiseModel,
    check_fields as check_fields,
    check_parameter as check_parameter,
    dynamic_load as dynamic_load,
)
from ._models.bearing import GearBearingModel as GearBearingModel
from ._models.muller import (
    MullerModel as MullerModel,
    torques_to_excitation as torques_to_excitation,
)
from ._models.sato import SatoModel as SatoModel
from ._models.switched import (
    check_continuity as check_continuity,
    SwitchedModel as SwitchedModel,
)
from ._newton import DampedNewton as DampedNewton
from ._options import IntegrationOptions as IntegrationOptions
from ._physical import SpurGearPair as SpurGearPair
from ._plot_branch import plot_branch as plot_branch
from ._plot_curves import plot_bifurcation_curves as plot_bifurcation_curves
from ._shooting import (
    ConvergenceError as ConvergenceError,
    find_periodic_orbit as find_periodic_orbit,
    floquet_multipliers as floquet_multipliers,
    PeriodicOrbit as PeriodicOrbit,
)
from ._sweep import (
    grid as grid,
    load_sweep as load_sweep,
    sweep as sweep,
    SweepResult as SweepResult,
)
from ._paper import (
    MULLER_CASES as MULLER_CASES,
    paper_figures as paper_figures,
    PaperCase as PaperCase,
    SATO_CASES as SATO_CASES,
)
from ._steady import (
    orbit_sensitivities as orbit_sensitivities,
    steady_state as steady_state,
    SteadyState as SteadyState,
)
from .plot import plot_bifurcation as plot_bifurcation, plot_map as plot_map
from ._status import SolveFailedError as SolveFailedError, Status as Status

__version__ = "0.1.0"
