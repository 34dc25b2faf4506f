"""Integration options: one set of defaults for every entry point of gearjax.

`IntegrationOptions` holds the solver, the tolerances and the budgets of an integration;
`merge_options` applies an entry point's keyword shorthands (`solver=`, `rtol=`, ...) on top of
it. Every entry point that integrates a gear model takes `options=` and the shorthands and calls
`merge_options` once, before tracing; the flow then works on the private `_Config` that
`IntegrationOptions.config` builds for the span of one call (`gearjax/_integrate.py`).
"""

import dataclasses

import diffrax
import equinox as eqx
import numpy as np

__all__ = ["IntegrationOptions", "merge_options"]


def check_count(name, value, low=1):
    """Raise a ValueError unless `value` is an integer >= `low` (bools are not counts)."""
    if isinstance(value, (bool, np.bool_)) or not (isinstance(value, (int, np.integer))
                                                   and value >= low):
        raise ValueError(f"{name} = {value!r} is out of range; allowed: integer >= {low}")
    return int(value)


def check_tolerance(name, value):
    """Raise a ValueError unless `value` is a number in (0, 1) (an rtol or atol)."""
    if not (isinstance(value, (int, float)) and not isinstance(value, bool)
            and np.isfinite(value) and 0 < value < 1):
        raise ValueError(f"{name} = {value!r} is out of range; allowed: 0 < {name} < 1")


def _needs_refinement(solver) -> bool:
    """Whether located events should be re-integrated to (see `gearjax/_integrate.py`).

    Measured on the Sato model at tol 1e-10 over 10 chaotic periods (error against the scipy
    reference): Kvaerno5 (cubic Hermite dense output) 1.5e-5 without, 1.2e-7 with; Dopri8
    1.6e-6 without, 1.6e-8 with; Tsit5 and Dopri5, whose dense output is accurate to the
    method's order, 3e-9 and 6e-9 without, no better with.
    """
    return not isinstance(solver, (diffrax.Tsit5, diffrax.Dopri5))


# The segment budget of one flow call when `max_segments` is None: every breakpoint plus ~40
# contact switches per mesh period.
def _default_max_segments(span_periods) -> int:
    return int(64 * max(1.0, float(span_periods)) + 64)


_DEFAULT_MAX_STEPS = 100_000  # per segment, diffrax path


class _Config(eqx.Module):
    """Resolved options of one flow call (no None left); hashable, static apart from the
    solver. Built by `IntegrationOptions.config`."""

    solver: diffrax.AbstractSolver
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    max_segments: int = eqx.field(static=True)
    refine_events: bool = eqx.field(static=True)


class IntegrationOptions(eqx.Module):
    r"""How gearjax integrates: the solver, its tolerances and the work budgets.

    Every entry point (`simulate`, `flow`, `poincare`, `advance`, `lyapunov_spectrum`,
    `find_periodic_orbit`, `continuation`, `switch_branch`, `fit`,
    `synthetic_transmission_error`, `paper_figures`) takes `options=IntegrationOptions(...)`
    and keeps its keyword shorthands (`solver=`, `rtol=`, `atol=`, ...) as overrides: a
    shorthand left at `None` comes from `options`, one that is given wins.

    **One set of defaults, and why.** Without `options` every entry point integrates with
    `IntegrationOptions()`: `diffrax.Tsit5()` at `rtol = atol = 1e-9`. The models are not stiff
    at the paper's parameters: on the case of `benchmarks/bench_sweep.py` the implicit
    `Kvaerno5` takes the same number of steps as `Tsit5` (33 663 against 32 977 per member) at
    2.5x the cost per step, so an implicit default only costs time. 1e-9 is the loosest
    tolerance the paper used (it reports 1e-9 to 1e-12); pass `rtol`/`atol` down to 1e-12 for
    more (float64 needed below ~1e-6).

    **Arguments:**

    - `solver`: a diffrax solver (default `diffrax.Tsit5()`); an implicit one, e.g.
      `diffrax.Kvaerno5(root_finder=diffrax.with_stepsize_controller_tols(optx.Newton)())`,
      for a stiff case.
    - `rtol`, `atol`: tolerances of the PID step-size controller (max norm over `(x, v)`),
      each in `(0, 1)`; default 1e-9.
    - `max_steps`: the step budget; `None` (default) is the engine's default: per segment
      100 000 on the diffrax path.
    - `max_segments`: the budget of segments (breakpoints plus contact switches) of one flow
      call, integer >= 1; `None` (default) sizes it by the span: `64 * max(1, periods) + 64`.
    - `refine_events`: re-integrate each segment to exactly its located contact switch
      ("event polishing", `docs/integration.md`); `None` (default) decides by solver: on,
      except for `Tsit5` and `Dopri5`, whose dense output is accurate to their order.

    Bad values raise a `ValueError` naming the field, its value and the allowed range.
    """

    solver: diffrax.AbstractSolver = eqx.field(default_factory=diffrax.Tsit5)
    rtol: float = eqx.field(default=1e-9, static=True)
    atol: float = eqx.field(default=1e-9, static=True)
    max_steps: int | None = eqx.field(default=None, static=True)
    max_segments: int | None = eqx.field(default=None, static=True)
    refine_events: bool | None = eqx.field(default=None, static=True)

    def __check_init__(self):
        if not isinstance(self.solver, diffrax.AbstractSolver):
            raise ValueError(f"solver = {self.solver!r} is not a diffrax solver; allowed: an "
                             "instance of diffrax.AbstractSolver, e.g. diffrax.Tsit5()")
        check_tolerance("rtol", self.rtol)
        check_tolerance("atol", self.atol)
        for name in ("max_steps", "max_segments"):
            value = getattr(self, name)
            if value is not None:
                try:
                    check_count(name, value)
                except ValueError as e:
                    raise ValueError(f"{e} or None (the default)") from None
        if self.refine_events is not None and not isinstance(self.refine_events,
                                                             (bool, np.bool_)):
            raise ValueError(f"refine_events = {self.refine_events!r}; allowed: None, True or "
                             "False (None: by solver)")

    def replace(self, **changes) -> "IntegrationOptions":
        """A copy with the given fields changed (and checked again).

        **Arguments:** `**changes`: field names and their new values (`None` is a value here:
        `replace(max_steps=None)` restores the engine's default).

        **Returns:** an `IntegrationOptions`.
        """
        return dataclasses.replace(self, **changes)

    def for_span(self, span_periods) -> "IntegrationOptions":
        """These options with `max_segments` sized for flows of `span_periods` mesh periods
        (unchanged when `max_segments` is given). Call it before tracing, where the span is
        known: inside `jit` a flow's span is not, and one period is assumed.

        **Arguments:** `span_periods`: mesh periods spanned by one flow call.

        **Returns:** an `IntegrationOptions` with `max_segments` set.
        """
        if self.max_segments is not None:
            return self
        return self.replace(max_segments=_default_max_segments(span_periods))

    def config(self, span_periods=1.0) -> _Config:
        """The resolved configuration of one flow call spanning `span_periods` mesh periods
        (every `None` replaced by its default). Internal: the flow reads it.

        **Arguments:** `span_periods`: mesh periods spanned by the call (sizes `max_segments`
        when that is None).

        **Returns:** the private `_Config`.
        """
        return _Config(
            self.solver, float(self.rtol), float(self.atol),
            _DEFAULT_MAX_STEPS if self.max_steps is None else int(self.max_steps),
            _default_max_segments(span_periods) if self.max_segments is None
            else int(self.max_segments),
            _needs_refinement(self.solver) if self.refine_events is None
            else bool(self.refine_events),
        )


def merge_options(options: IntegrationOptions | None = None, *, solver=None, rtol=None,
                  atol=None, max_steps=None, max_segments=None,
                  refine_events=None) -> IntegrationOptions:
    """`options` (default `IntegrationOptions()`) with the keyword shorthands that are not
    None put on top: the one place where an entry point's `options=` and its `solver=`,
    `rtol=`, ... are combined.

    **Arguments:**

    - `options`: an `IntegrationOptions` or None.
    - `solver`, `rtol`, `atol`, `max_steps`, `max_segments`, `refine_events`: overrides; None
      means "from `options`".

    **Returns:** an `IntegrationOptions` (checked: a bad shorthand raises a `ValueError`
    naming it).
    """
    if options is None:
        options = IntegrationOptions()
    elif not isinstance(options, IntegrationOptions):
        raise ValueError(f"options = {options!r} is not an IntegrationOptions; allowed: None or "
                         "gearjax.IntegrationOptions(solver=..., rtol=..., ...)")
    changes = {name: value for name, value in (
        ("solver", solver), ("rtol", rtol), ("atol", atol), ("max_steps", max_steps),
        ("max_segments", max_segments), ("refine_events", refine_events))
        if value is not None}
    return options.replace(**changes) if changes else options
