"""Public names no other test reaches: the paper cases against the paper's parameter sets,
`gearjax.plot.plot_map`, and the `AbstractGearModel` interface."""

import diffrax
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import pytest
from paper_params import MULLER_SETS, SATO_SETS, sato_ref, section_times

import gearjax as gj
import gearjax.plot

matplotlib.use("Agg")

# The tables of /work/shared/MODELS.md, written out: every set has nu = 1.5, B = 3.5, B0 = 1,
# theta = 0 (the constant-load check B = 0), contact ratio 1.5.
SATO_TABLE = {  # name: (zeta, eta, stiffness law, B)
    "fig1": (0.08, 7.0, "trapezoidal", 3.5),
    "fig2": (0.02, 14.0, "trapezoidal", 3.5),
    "fig3": (0.02, 7.0, "rectangular", 3.5),
    "fig4": (0.08, 7.0, "sinusoidal", 3.5),
    "sato6c": (0.02, 7.0, "trapezoidal", 3.5),
    "constant_load": (0.02, 1.0, "trapezoidal", 0.0),
}
MULLER_TABLE = {  # name: (zeta, eta, a, b)
    "fig5": (0.02, 100.0, 0.0, 0.0),
    "fig6": (0.08, 100.0, 0.0, 0.0),
    "fig7": (0.02, 100.0, 20.0, 2.0),
    "fig8": (0.02, 7.0, 20.0, 2.0),
}


def _common(model, B=3.5):
    return (float(model.nu), float(model.B), float(model.B0), float(model.theta),
            float(model.contact_ratio), model.smoothing) == (1.5, B, 1.0, 0.0, 1.5, None)


def test_sato_cases_are_the_papers_sets():
    assert [c.name for c in gj.SATO_CASES] == list(SATO_TABLE)
    for case in gj.SATO_CASES:
        zeta, eta, law, B = SATO_TABLE[case.name]
        model = case.model()
        assert isinstance(model, gj.SatoModel), case.name
        assert (float(model.zeta), float(model.eta), model.stiffness) == (zeta, eta, law), case
        assert _common(model, B), case.name
        assert case.paper_says and case.sections == (1,)
    # The literal sets the reference comparisons use (tests/paper_params.py) are the same.
    for name, (zeta, eta, law, B) in SATO_TABLE.items():
        assert SATO_SETS[name] == dict(zeta=zeta, nu=1.5, B=B, B0=1.0, eta=eta, stiffness=law)
    # Overrides go on top of the case's parameters.
    assert float(gj.SATO_CASES[0].model(zeta=0.3).zeta) == 0.3


def test_muller_cases_are_the_papers_sets():
    assert [c.name for c in gj.MULLER_CASES] == [*MULLER_TABLE, "random_pitch"]
    for case in gj.MULLER_CASES[:4]:
        zeta, eta, a, b = MULLER_TABLE[case.name]
        model = case.model()
        assert isinstance(model, gj.MullerModel), case.name
        got = (float(model.zeta), float(model.eta), float(model.a), float(model.b))
        assert got == (zeta, eta, a, b), case.name
        assert _common(model), case.name
        # No pitch errors; pair stiffness 0.5 in double and 0.6 in single contact (MODELS.md:
        # total 1 and 0.6, the Sato rectangular law at a = b = 0).
        np.testing.assert_array_equal(np.asarray(model.pitch_errors), [0.0])
        np.testing.assert_array_equal(np.asarray(model.pair_stiffness), [0.5, 0.6])
        assert case.sections == (1,)
    for name, (zeta, eta, a, b) in MULLER_TABLE.items():
        assert MULLER_SETS[name] == dict(zeta=zeta, nu=1.5, B=3.5, B0=1.0, eta=eta, a=a, b=b)
    # The Fig. 8 set with random pitch errors f_pi = 2 on z = 17 teeth, drawn from key(0).
    case = gj.MULLER_CASES[4]
    model = case.model()
    got = (float(model.zeta), float(model.eta), float(model.a), float(model.b))
    assert got == (0.02, 7.0, 20.0, 2.0) and _common(model)
    drawn = jax.random.uniform(jax.random.key(0), (17,), minval=-2.0, maxval=2.0)
    np.testing.assert_array_equal(np.asarray(model.pitch_errors), np.asarray(drawn))
    assert model.error_period == 17 and case.sections == (17, 1)


# -- plot_map ------------------------------------------------------------------------------


def test_plot_map_draws_each_member_in_its_cell_and_leaves_failed_ones_blank():
    import matplotlib.pyplot as plt

    assert gj.plot_map is gearjax.plot.plot_map
    params = gj.grid(nu=[1.0, 2.0, 3.0], B=[0.5, 1.5])  # nu-major: (1, .5), (1, 1.5), (2, .5)...
    n = 6
    status = np.zeros(n, np.int32)
    status[3] = int(gj.Status.MAX_STEPS)  # the member nu = 2, B = 1.5 failed
    result = gj.SweepResult(params, np.zeros((n, 1)), np.zeros((n, 1, 2)), status,
                            np.ones(n, int), np.zeros(n, int), {})
    values = np.array([10.0, 11.0, 20.0, 21.0, 30.0, 31.0])
    fig, ax = plt.subplots()
    try:
        assert gj.plot_map(result, values, ax=ax, label="lambda1") is ax
        (mesh,) = ax.collections
        drawn = np.ma.asarray(mesh.get_array()).reshape(2, 3)  # rows: B, columns: nu
        expected = np.ma.masked_invalid([[10.0, 20.0, 30.0], [11.0, np.nan, 31.0]])
        np.testing.assert_array_equal(drawn.mask, expected.mask)
        np.testing.assert_array_equal(drawn.compressed(), expected.compressed())
        # Each cell is centred on its member's (nu, B).
        centres = mesh.get_coordinates()  # cell corners, shape (3, 4, 2)
        mid = 0.25 * (centres[:-1, :-1] + centres[1:, :-1] + centres[:-1, 1:] + centres[1:, 1:])
        np.testing.assert_allclose(mid[..., 0], [[1.0, 2.0, 3.0]] * 2)
        np.testing.assert_allclose(mid[..., 1], [[0.5] * 3, [1.5] * 3])
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("ν", "B")
        assert fig.axes[-1].get_ylabel() == "lambda1"  # the colour bar
        # Axes swapped: the same map transposed.
        _, ax2 = plt.subplots()
        gj.plot_map(result, values, "B", "nu", ax=ax2)
        swapped = np.ma.asarray(ax2.collections[0].get_array()).reshape(3, 2)
        np.testing.assert_array_equal(swapped.mask, expected.mask.T)
        np.testing.assert_array_equal(swapped.compressed(), expected.T.compressed())
    finally:
        plt.close("all")


# -- AbstractGearModel -----------------------------------------------------------------------


class OneSidedSpring(gj.AbstractGearModel):
    """A user model through the public interface: x'' + 2 zeta x' + k max(x, 0) = forcing.

    Two modes (0 separated, 1 in contact), one event condition per mode, one time piece per
    period. With a backlash the back flank is never reached, it is the Sato model with constant
    stiffness k.
    """

    zeta: jax.Array
    nu: jax.Array
    B: jax.Array
    B0: jax.Array
    eta: jax.Array
    theta: jax.Array
    k: jax.Array
    smoothing: None = None

    def __init__(self, zeta, nu, B, B0, k):
        self.zeta, self.nu, self.B, self.B0, self.k = (jnp.asarray(float(v))
                                                       for v in (zeta, nu, B, B0, k))
        self.eta, self.theta = jnp.asarray(np.inf), jnp.asarray(0.0)

    @property
    def n_events(self):
        return 1

    def piece_offsets(self):
        return jnp.stack([jnp.zeros_like(self.period), self.period])

    def initial_mode(self, t, y):
        return (y[0] >= 0).astype(jnp.int32)

    def segment_vector_field(self, t, y, mode, piece, t_period):
        x, v = y[0], y[1]
        force = jnp.where(mode == 1, self.k * x, jnp.zeros_like(x))
        return jnp.stack([v, self.forcing(t - t_period) - 2 * self.zeta * v - force])

    def event_conditions(self, t, y, mode, piece, t_period):
        return jnp.where(mode == 1, y[0], -y[0])[None]

    def next_mode(self, mode, event_mask):
        return (1 - mode).astype(jnp.int32)

    def enter_piece(self, t, y, mode, piece, t_period):
        return mode

    def mesh_force(self, t, y):
        return self.k * jnp.maximum(y[..., 0], 0.0)


ABSTRACT_METHODS = ("n_events", "piece_offsets", "initial_mode", "segment_vector_field",
                    "event_conditions", "next_mode", "enter_piece", "mesh_force")


def test_models_implement_the_abstract_interface():
    assert isinstance(gj.SatoModel(**SATO_SETS["fig1"]), gj.AbstractGearModel)
    assert isinstance(gj.MullerModel(**MULLER_SETS["fig8"]), gj.AbstractGearModel)
    assert isinstance(OneSidedSpring(0.1, 1.5, 1.0, 1.0, 1.0), gj.AbstractGearModel)
    assert set(gj.AbstractGearModel.__abstractmethods__) >= set(ABSTRACT_METHODS)


@pytest.mark.parametrize("missing", ABSTRACT_METHODS)
def test_a_model_missing_an_abstract_method_cannot_be_instantiated(missing):
    namespace = {k: v for k, v in vars(OneSidedSpring).items()
                 if k in ABSTRACT_METHODS + ("__init__",) and k != missing}
    namespace["__annotations__"] = dict(OneSidedSpring.__annotations__)
    namespace["smoothing"] = None
    incomplete = type(f"Without_{missing}", (gj.AbstractGearModel,), namespace)
    with pytest.raises(TypeError, match=missing):
        incomplete(0.1, 1.5, 1.0, 1.0, 1.0)


def test_a_user_model_through_the_interface_matches_the_reference():
    # The package's integrator, events and sections on a model defined outside the package,
    # against the scipy reference of the Sato model with constant stiffness and a backlash
    # the motion never reaches.
    d = dict(zeta=0.08, nu=1.5, B=3.5, B0=1.0, stiffness=0.8)
    model = OneSidedSpring(d["zeta"], d["nu"], d["B"], d["B0"], d["stiffness"])
    ts = section_times(d, 8)
    sol = gj.simulate(model, jnp.zeros(2), ts[-1], ts=ts, solver=diffrax.Tsit5(), rtol=1e-10,
                      atol=1e-10)
    expected, events = sato_ref(d | dict(eta=1e6), (0.0, 0.0), ts, return_events=True)
    assert len(events.t) > 4 and int(sol.stats.num_events) == len(events.t)
    assert np.max(np.abs(np.asarray(sol.ys) - expected)) < 1e-7
    sec = gj.poincare(model, jnp.zeros(2), 2, 3, solver=diffrax.Tsit5(), rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(np.asarray(sec.ys) - expected[2:5])) < 1e-7
