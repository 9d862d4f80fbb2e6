"""The simulated pendulum: accuracy against scipy, input limits, wrapping, sensor model."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from mbi_cli.core.angles import wrap_angle, wrapped_diff
from mbi_cli.core.plant import Plant
from mbi_cli.errors import InputError, PlantError
from mbi_cli.plants import InitialStateSpec, Pendulum, PendulumParams, pendulum_rhs

# The paper's constants (Section V-A), written here again rather than read from the code.
J, M, G, L, B, K, R = 1.91e-4, 0.055, 9.81, 0.042, 3e-6, 0.0536, 9.5


def _paper_rhs(s, u):
    """The paper's model, transcribed independently of ``pendulum_rhs``:
    alpha_ddot = (m g l sin(alpha) - b alpha_dot - K^2/R alpha_dot + K/R u) / J."""
    alpha, alpha_dot = s
    return [alpha_dot, (M * G * L * np.sin(alpha) - B * alpha_dot - K**2 / R * alpha_dot
                        + K / R * u) / J]  # fmt: skip


def _reference_trajectory(x0, inputs, Ts):  # noqa: N803
    """solve_ivp of the paper's equation with tight tolerances, one call per zero-order-hold
    interval (unwrapped)."""
    y = np.asarray(x0, dtype=float)
    out = []
    for u in inputs:
        sol = solve_ivp(
            lambda _t, s, u=u: _paper_rhs(s, u),
            (0.0, Ts),
            y,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        y = sol.y[:, -1]
        out.append(y)
    return np.array(out)


def test_rk4_matches_solve_ivp_over_5_s_with_piecewise_constant_input():
    params = PendulumParams()
    plant = Pendulum(params)  # Ts = 0.03, 5 substeps
    rng = np.random.default_rng(3)
    n = int(round(5.0 / plant.Ts))
    # Piecewise-constant input that switches every 0.3 s and stays within the limits.
    inputs = np.repeat(rng.uniform(-3.0, 3.0, n // 10 + 1), 10)[:n]
    x0 = np.array([math.pi - 0.2, 0.5])
    ref = _reference_trajectory(x0, inputs, plant.Ts)
    plant.reset(state=x0)
    got = np.array([plant.step(float(u))[0] for u in inputs])
    angle_err = np.abs(wrap_angle(got[:, 0] - ref[:, 0]))
    assert angle_err.max() <= 1e-5
    assert np.abs(got[:, 1] - ref[:, 1]).max() <= 1e-4
    # The run really swings through the wrap point, so wrapping is exercised too.
    assert np.abs(ref[:, 0]).max() > math.pi


def test_rhs_is_the_papers_equation():
    """Each term on its own, against hand-evaluated values of the paper's equation."""
    p = PendulumParams()
    # gravity only: at alpha = pi/2 at rest, alpha_ddot = m g l / J
    np.testing.assert_allclose(pendulum_rhs(np.array([np.pi / 2, 0.0]), 0.0, p),
                               [0.0, M * G * L / J], rtol=1e-12)  # fmt: skip
    # input only: upright at rest, 1 V gives K / (R J)
    np.testing.assert_allclose(pendulum_rhs(np.array([0.0, 0.0]), 1.0, p),
                               [0.0, K / (R * J)], rtol=1e-12)  # fmt: skip
    # damping only: friction plus back-EMF, -(b + K^2 / R) alpha_dot / J
    np.testing.assert_allclose(pendulum_rhs(np.array([0.0, 2.0]), 0.0, p),
                               [2.0, -(B + K**2 / R) * 2.0 / J], rtol=1e-12)  # fmt: skip
    # all together, batched, against the transcription above
    S = np.array([[0.3, -2.0, 3.1], [1.0, 5.0, -7.0]])
    U = np.array([1.5, -3.0, 0.2])
    want = np.array([_paper_rhs(S[:, i], U[i]) for i in range(3)]).T
    np.testing.assert_allclose(pendulum_rhs(S, U, p), want, rtol=1e-12)


def test_input_is_clipped_and_flagged():
    plant = Pendulum()
    plant.reset(state=[0.5, 0.0])
    _, info = plant.step(2.0)
    assert info["saturated"] is False and info["u"] == 2.0

    a = Pendulum()
    b = Pendulum()
    a.reset(state=[0.5, 0.0])
    b.reset(state=[0.5, 0.0])
    sa, info = a.step(10.0)
    sb, _ = b.step(3.0)
    assert info["saturated"] is True and info["u"] == 3.0
    np.testing.assert_array_equal(sa, sb)
    _, info = a.step(np.array([-7.0]))
    assert info["saturated"] is True and info["u"] == -3.0


def test_bad_inputs_raise():
    plant = Pendulum()
    with pytest.raises(PlantError, match="reset"):
        plant.step(0.0)
    plant.reset(state=[0.0, 0.0])
    with pytest.raises(InputError, match="shape"):
        plant.step(np.zeros(2))
    with pytest.raises(InputError, match="NaN"):
        plant.step(float("nan"))
    with pytest.raises(InputError):
        plant.reset(state=[0.0, 0.0, 0.0])
    with pytest.raises(InputError):
        Pendulum(Ts=0.0)
    with pytest.raises(InputError):
        Pendulum(u_low=1.0, u_high=-1.0)


def test_angle_is_wrapped_into_minus_pi_pi():
    plant = Pendulum()
    s, _ = plant.reset(state=[math.pi, 0.0])  # +pi is the same point as -pi
    assert s[0] == -math.pi
    s, _ = plant.reset(state=[math.pi - 1e-3, 5.0])  # moving across the wrap point
    s, _ = plant.step(0.0)
    assert -math.pi <= s[0] < -math.pi + 0.5
    s, _ = plant.reset(state=[7.0, 0.0])
    assert s[0] == pytest.approx(7.0 - 2 * math.pi)


def test_wrap_angle_edges_and_arrays():
    assert wrap_angle(math.pi) == -math.pi
    assert wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(3 * math.pi) == -math.pi
    assert wrap_angle(0.25) == 0.25
    out = wrap_angle(np.array([math.pi, -math.pi, 2 * math.pi + 0.1, -0.1]))
    np.testing.assert_allclose(out, [-math.pi, -math.pi, 0.1, -0.1], atol=1e-12)


@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_wrap_angle_range_and_equivalence(x):
    y = wrap_angle(x)
    assert -math.pi <= y < math.pi
    k = (x - y) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-6


def test_wrapped_diff_wraps_only_periodic_dims():
    periodic = np.array([True, False])
    a = np.array([math.pi - 0.1, 10.0])
    b = np.array([-math.pi + 0.1, -10.0])
    np.testing.assert_allclose(wrapped_diff(a, b, periodic), [-0.2, 20.0], atol=1e-12)
    batch = wrapped_diff(np.tile(a, (3, 1)), b, periodic)
    assert batch.shape == (3, 2)
    with pytest.raises(InputError):
        wrapped_diff(a, b, np.array([True]))


def test_sensor_off_measures_true_state():
    plant = Pendulum(noise_std=[0.0, 0.0], encoder_counts=None)
    s, info = plant.reset(state=[-3.0, 0.4])
    np.testing.assert_array_equal(s, info["true_state"])
    for _ in range(20):
        s, _ = plant.step(1.0)
        np.testing.assert_array_equal(s, plant.true_state)


def test_encoder_quantises_angle():
    counts = 4096
    q = 2 * math.pi / counts
    plant = Pendulum(encoder_counts=counts)
    plant.reset(state=[-3.0, 0.4])
    for _ in range(50):
        s, _ = plant.step(2.0)
        true = plant.true_state
        steps = s[0] / q
        assert abs(steps - round(steps)) < 1e-6
        assert abs(wrap_angle(s[0] - true[0])) <= q / 2 + 1e-12
        assert s[1] == true[1]  # velocity is not quantised


def test_noise_is_seeded_and_has_the_requested_spread():
    std = (0.01, 0.2)
    runs = []
    for seed in (7, 7, 8):
        plant = Pendulum(noise_std=std)
        plant.reset(seed=seed, state=[0.0, 0.0])
        errs = []
        for _ in range(2000):
            s, _ = plant.step(0.0)  # upright at rest stays there
            errs.append(s - plant.true_state)
        runs.append(np.array(errs))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    np.testing.assert_allclose(runs[0].std(axis=0), std, rtol=0.1)


def test_reset_samples_initial_distribution_reproducibly():
    spec = InitialStateSpec(kind="uniform", alpha=(-1.0, 1.0), alpha_dot=(-2.0, 2.0))
    plant = Pendulum(initial=spec)
    first = [plant.reset(seed=5)[0] for _ in range(1)] + [plant.reset()[0] for _ in range(99)]
    again = [plant.reset(seed=5)[0] for _ in range(1)] + [plant.reset()[0] for _ in range(99)]
    np.testing.assert_array_equal(first, again)
    arr = np.array(first)
    assert np.all((arr[:, 0] >= -1) & (arr[:, 0] <= 1) & (np.abs(arr[:, 1]) <= 2))
    assert len(np.unique(arr[:, 0])) == 100
    hanging = Pendulum(initial="hanging")
    np.testing.assert_array_equal(hanging.reset(seed=1)[0], [-math.pi, 0.0])
    custom = Pendulum(initial=lambda rng: np.array([0.1, rng.uniform()]))
    assert custom.reset(seed=0)[0][0] == 0.1


def test_pendulum_satisfies_plant_protocol():
    plant = Pendulum()
    assert isinstance(plant, Plant)
    assert plant.state_names == ("alpha", "alpha_dot")
    assert plant.units == ("rad", "rad/s")
    np.testing.assert_array_equal(plant.periodic, [True, False])
    np.testing.assert_array_equal(plant.u_low, [-3.0])
    np.testing.assert_array_equal(plant.u_high, [3.0])
    assert (plant.n_state, plant.n_input, plant.Ts) == (2, 1, 0.03)


def test_params_are_the_papers_and_validated():
    p = PendulumParams()
    assert (p.J, p.m, p.g, p.l, p.b, p.K, p.R) == (1.91e-4, 0.055, 9.81, 0.042, 3e-6, 0.0536, 9.5)
    # Gravity beats the motor: the swing-up cannot be a single push (Section V-A).
    assert p.gain * 3.0 < p.mgl
    with pytest.raises(InputError):
        PendulumParams(J=0.0)
