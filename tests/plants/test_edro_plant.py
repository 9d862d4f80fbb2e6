"""The simulated EdRo arm: MuJoCo against independent models, actuator, sensing, kinematics,
joint limits and obstacles."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mbi_cli.core.plant import Plant
from mbi_cli.errors import InputError, PlantError
from mbi_cli.plants.edro.sim import (
    EdroArm,
    EdroInitialSpec,
    EdroParams,
    JointLimits,
    Obstacle,
    arm_box_clearance,
    check_joint_limits,
    check_obstacle,
    edro_mjcf,
    elbow_position,
    end_effector,
    inverse_kinematics,
    motor_torque,
)

P = EdroParams()


# -- an independent model: Lagrange's equations written out by hand ------------------------


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(b: float) -> np.ndarray:
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


class _Lagrange:
    """M(q) qdd + c(q, qd) + dV/dq = N K/R u - (N^2 K^2/R + b) qd for the yaw + planar
    two-link arm, with the links' centre-of-mass Jacobians in closed form, the Coriolis
    terms from central differences of M, and the armature on the diagonal of M."""

    def __init__(self, p: EdroParams) -> None:
        self.p = p
        l1, l2 = p.upper_arm_length, p.forearm_length
        m1, m2 = p.upper_arm_mass, p.forearm_mass
        self.i1 = np.diag([m1 * l1**2 / 12, m1 * l1**2 / 12, m1 * p.upper_arm_radius**2 / 2])
        self.i2 = np.diag([m2 * p.forearm_radius**2 / 2, m2 * l2**2 / 12, m2 * l2**2 / 12])

    def _planar(self, q):
        """(r, z) of both centres of mass and their derivatives by (delta, phi)."""
        p = self.p
        l1, l2, h0 = p.upper_arm_length, p.forearm_length, p.shoulder_height
        d, f = q[1], q[2]
        sd, cd, sdf, cdf = math.sin(d), math.cos(d), math.sin(d + f), math.cos(d + f)
        upper = (0.5 * l1 * sd, h0 + 0.5 * l1 * cd, (0.5 * l1 * cd, 0.0), (-0.5 * l1 * sd, 0.0))
        fore = (
            l1 * sd + 0.5 * l2 * cdf,
            h0 + l1 * cd - 0.5 * l2 * sdf,
            (l1 * cd - 0.5 * l2 * sdf, -0.5 * l2 * sdf),
            (-l1 * sd - 0.5 * l2 * cdf, -0.5 * l2 * cdf),
        )
        return upper, fore

    def mass_matrix(self, q) -> np.ndarray:
        p = self.p
        a = q[0]
        ca, sa = math.cos(a), math.sin(a)
        zhat = np.array([0.0, 0.0, 1.0])
        yhat = _rz(a) @ np.array([0.0, 1.0, 0.0])
        m = np.diag([p.base_inertia, 0.0, 0.0]) + p.armature * np.eye(3)
        upper, fore = self._planar(q)
        links = (
            (p.upper_arm_mass, upper, self.i1, _rz(a) @ _ry(q[1]), (zhat, yhat, np.zeros(3))),
            (p.forearm_mass, fore, self.i2, _rz(a) @ _ry(q[1] + q[2]), (zhat, yhat, yhat)),
        )
        for mass, (r, _z, dr, dz), inertia, rot, jw_cols in links:
            jv = np.array(
                [
                    [-r * sa, dr[0] * ca, dr[1] * ca],
                    [r * ca, dr[0] * sa, dr[1] * sa],
                    [0.0, dz[0], dz[1]],
                ]
            )
            jw = np.column_stack(jw_cols)
            m += mass * jv.T @ jv + jw.T @ (rot @ inertia @ rot.T) @ jw
        return m

    def gravity(self, q) -> np.ndarray:
        p = self.p
        upper, fore = self._planar(q)
        return p.g * np.array(
            [
                0.0,
                p.upper_arm_mass * upper[3][0] + p.forearm_mass * fore[3][0],
                p.forearm_mass * fore[3][1],
            ]
        )

    def rhs(self, x, u) -> np.ndarray:
        p = self.p
        q, qd = x[:3], x[3:]
        h = 1e-6
        dm = []
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            dm.append((self.mass_matrix(q + e) - self.mass_matrix(q - e)) / (2 * h))
        # c_k = sum_ij (dM_kj/dq_i - 1/2 dM_ij/dq_k) qd_i qd_j
        c = np.array(
            [
                sum(qd[i] * (dm[i][k] @ qd) for i in range(3)) - 0.5 * qd @ dm[k] @ qd
                for k in range(3)
            ]
        )
        tau = p.gain * np.asarray(u) - (p.back_emf + p.friction) * qd
        qdd = np.linalg.solve(self.mass_matrix(q), tau - c - self.gravity(q))
        return np.concatenate([qd, qdd])


def _integrate(rhs, x0, inputs, Ts):  # noqa: N803
    """solve_ivp (DOP853, tight tolerances), one call per zero-order-hold period."""
    x = np.asarray(x0, dtype=float)
    out = []
    for u in inputs:
        sol = solve_ivp(
            lambda _t, y, u=u: rhs(y, u), (0.0, Ts), x, method="DOP853", rtol=1e-10, atol=1e-11
        )
        x = sol.y[:, -1]
        out.append(x)
    return np.array(out)


def _to_state(x: np.ndarray) -> np.ndarray:
    """[q (3), qd (3)] rows -> [alpha, alpha_dot, delta, delta_dot, phi, phi_dot] rows."""
    s = np.empty_like(x)
    s[..., 0::2], s[..., 1::2] = x[..., :3], x[..., 3:]
    return s


# -- dynamics --------------------------------------------------------------------------------


def test_base_joint_alone_obeys_the_single_link_motor_equation():
    """Arm stretched straight up (delta = 0, phi = -pi/2): no gravity torque on shoulder or
    elbow and no centrifugal coupling, so the base is one link driven by one motor:
    (J_base + N^2 J_r + J_links) alpha_dd = N K/R u - (N^2 K^2/R + b) alpha_d."""
    arm = EdroArm(P)
    n = int(round(2.0 / arm.Ts))
    t = arm.Ts * np.arange(n)
    inputs = np.zeros((n, 3))
    inputs[:, 0] = 3.0 * np.sin(2 * np.pi * t / 2.0) + 0.5
    j = (
        P.base_inertia
        + P.armature
        + P.upper_arm_mass * P.upper_arm_radius**2 / 2
        + P.forearm_mass * P.forearm_radius**2 / 2
    )
    damping = P.back_emf + P.friction

    def rhs(y, u):
        return np.array([y[1], (P.gain * u[0] - damping * y[1]) / j])

    x0 = np.array([-0.3, 0.4])
    ref = _integrate(rhs, x0, inputs, arm.Ts)
    arm.reset(state=[x0[0], x0[1], 0.0, 0.0, -math.pi / 2, 0.0])
    got = np.array([(arm.step(u), arm.true_state)[1] for u in inputs])
    err = np.abs(got[:, 0] - ref[:, 0]).max()
    assert err <= 1e-4, err
    assert np.abs(got[:, 1] - ref[:, 1]).max() <= 1e-3
    assert err <= 1e-6  # measured 5.8e-8 rad at 5 ms RK4 steps
    # The other joints stay where they are, and the base really moved.
    assert np.abs(got[:, 2:4]).max() < 1e-9
    assert np.abs(got[:, 4] + math.pi / 2).max() < 1e-9
    assert np.ptp(got[:, 0]) > 1.0


def test_three_joints_match_an_independent_lagrangian_model():
    arm = EdroArm(P)
    n = int(round(2.0 / arm.Ts))
    t = arm.Ts * np.arange(n)
    q0 = np.array([0.2, 0.3, 0.1])
    hold = arm.holding_voltage(q0)
    inputs = hold + np.column_stack(
        [1.5 * np.sin(2 * np.pi * t / 1.3), 0.8 * np.sin(2 * np.pi * t / 0.9 + 1.0),
         1.0 * np.cos(2 * np.pi * t / 1.1)]
    )  # fmt: skip
    x0 = np.concatenate([q0, [0.5, -0.3, 0.8]])
    ref = _integrate(_Lagrange(P).rhs, x0, inputs, arm.Ts)
    arm.reset(state=_to_state(x0))
    got = np.array([(arm.step(u), arm.true_state)[1] for u in inputs])
    ref = _to_state(ref)
    angle_err = np.abs(got[:, 0::2] - ref[:, 0::2]).max()
    assert angle_err <= 1e-4, angle_err
    assert angle_err <= 1e-6  # measured 7.8e-8 rad at 5 ms RK4 steps
    assert np.abs(got[:, 1::2] - ref[:, 1::2]).max() <= 1e-4  # measured 1.7e-6 rad/s
    # The difference is integration error only: it vanishes as the RK4 step shrinks
    # (1.2e-10 rad at 1 ms), so the two models describe the same dynamics.
    fine = EdroArm(P, substeps=50)
    fine.reset(state=_to_state(x0))
    got_fine = np.array([(fine.step(u), fine.true_state)[1] for u in inputs])
    assert np.abs(got_fine[:, 0::2] - ref[:, 0::2]).max() <= 1e-9
    # A real excursion of all three joints, inside the stops.
    assert np.all(np.ptp(ref[:, 0::2], axis=0) > 0.2)
    check_joint_limits(ref, JointLimits(), "reference run")


def test_actuator_gives_the_dc_motor_law():
    import mujoco

    arm = EdroArm(P)
    for u, omega in (([3.0, -5.0, 12.0], [0.0, 0.0, 0.0]), ([1.0, 2.0, -4.0], [1.5, -2.0, 0.7])):
        arm.reset(state=[0.1, omega[0], 0.2, omega[1], -0.3, omega[2]])
        arm.data.ctrl[:] = u
        mujoco.mj_forward(arm.model, arm.data)
        expected = P.gain * np.array(u) - P.back_emf * np.array(omega)
        np.testing.assert_allclose(arm.data.qfrc_actuator, expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(motor_torque(u, omega, P), expected, rtol=1e-15)
    # The parameters' derived constants: gain N K / R, back-EMF N^2 K^2 / R, armature N^2 J_r.
    assert math.isclose(P.gain, 100 * 0.0115 / 2.2)
    assert math.isclose(P.back_emf, (100 * 0.0115) ** 2 / 2.2)
    assert math.isclose(P.armature, 100**2 * 1e-6)
    np.testing.assert_allclose(arm.model.dof_armature, P.armature)
    np.testing.assert_allclose(arm.model.dof_damping, P.friction)
    assert arm.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert math.isclose(arm.model.opt.timestep, 0.005)


def test_holding_voltage_holds_the_arm_against_gravity():
    arm = EdroArm(P)
    # At the zero pose the forearm's weight pulls both shoulder and elbow forward/down:
    # m2 g L2/2 = 0.307 N m, i.e. -0.587 V on each.
    hold = P.forearm_mass * P.g * P.forearm_length / 2 / P.gain
    np.testing.assert_allclose(arm.holding_voltage([0.0, 0.0, 0.0]), [0.0, -hold, -hold])
    assert math.isclose(hold, 0.5865, abs_tol=1e-4)
    q = np.array([0.4, 0.6, 0.2])
    arm.reset(state=[q[0], 0, q[1], 0, q[2], 0])
    u = arm.holding_voltage()
    for _ in range(40):
        arm.step(u)
    assert np.abs(arm.true_state[0::2] - q).max() < 1e-9
    # Without it the arm falls (forward, onto the shoulder stop).
    arm.reset(state=[q[0], 0, q[1], 0, q[2], 0])
    for _ in range(40):
        s, _ = arm.step([0.0, 0.0, 0.0])
    assert s[2] > 1.4


# -- the Plant interface ---------------------------------------------------------------------


def test_arm_implements_the_plant_protocol():
    arm = EdroArm()
    assert isinstance(arm, Plant)
    assert arm.n_state == 6 and arm.n_input == 3 and arm.Ts == 0.05
    assert arm.state_names == ("alpha", "alpha_dot", "delta", "delta_dot", "phi", "phi_dot")
    assert arm.units == ("rad", "rad/s") * 3 and arm.input_units == ("V",) * 3
    assert not arm.periodic.any() and arm.periodic.shape == (6,)
    np.testing.assert_array_equal(arm.u_low, [-12.0] * 3)
    np.testing.assert_array_equal(arm.u_high, [12.0] * 3)
    s, info = arm.reset()
    np.testing.assert_array_equal(s, np.zeros(6))  # the default initial state: zero pose
    assert info["saturated"] is False and info["t"] == 0.0
    s, info = arm.step(np.zeros(3))
    assert s.shape == (6,) and info["t"] == pytest.approx(0.05) and info["contact_force"] == 0.0


def test_input_is_clipped_and_flagged():
    a, b = EdroArm(), EdroArm()
    start = [0.1, 0.0, 0.2, 0.0, 0.1, 0.0]
    a.reset(state=start)
    b.reset(state=start)
    sa, info = a.step([20.0, -20.0, 5.0])
    sb, info_b = b.step([12.0, -12.0, 5.0])
    assert info["saturated"] is True and info_b["saturated"] is False
    np.testing.assert_array_equal(info["u"], [12.0, -12.0, 5.0])
    np.testing.assert_array_equal(sa, sb)
    np.testing.assert_array_equal(a.true_state, b.true_state)


def test_bad_inputs_raise():
    arm = EdroArm()
    with pytest.raises(PlantError, match=r"before reset"):
        arm.step(np.zeros(3))
    arm.reset()
    with pytest.raises(InputError, match=r"3 voltages"):
        arm.step([1.0, 2.0])
    with pytest.raises(InputError, match=r"finite"):
        arm.step([1.0, math.nan, 0.0])
    with pytest.raises(InputError, match=r"6 finite numbers"):
        arm.reset(state=[0.0, 0.0])
    with pytest.raises(InputError, match=r"substeps"):
        EdroArm(substeps=0)
    with pytest.raises(InputError, match=r"u_low < u_high"):
        EdroArm(u_low=1.0, u_high=-1.0)
    with pytest.raises(InputError, match=r"noise_std"):
        EdroArm(noise_std=[0.1])
    with pytest.raises(InputError, match=r"EdroParams.K must be a number > 0"):
        EdroParams(K=0.0)


def test_initial_state_spec_is_sampled_on_reset():
    spec = EdroInitialSpec(state=(0.1, 0, 0.2, 0, 0.3, 0), spread=(0.05, 0, 0.05, 0, 0.05, 0))
    arm = EdroArm(initial=spec)
    s1, _ = arm.reset(seed=3)
    s2, _ = EdroArm(initial=spec).reset(seed=3)
    np.testing.assert_array_equal(s1, s2)
    assert 0 < np.abs(s1 - spec.state).max() <= 0.05
    assert np.all(s1[1::2] == 0.0)
    exact, _ = EdroArm(initial=EdroInitialSpec(state=spec.state)).reset()
    np.testing.assert_array_equal(exact, spec.state)
    with pytest.raises(InputError, match=r"6 finite numbers"):
        EdroInitialSpec(state=(0.0,) * 5)


# -- sensing ---------------------------------------------------------------------------------


def _drive(arm: EdroArm, n: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Measured and true states over ``n`` steps of a gentle input, each (n + 1, 6)."""
    s, _ = arm.reset(seed=1, state=[0.0, 0.5, 0.2, -0.3, 0.1, 0.4])
    meas, true = [s], [arm.true_state]
    for k in range(n):
        u = arm.holding_voltage() + np.array([1.0, -0.5, 0.5]) * math.sin(0.3 * k)
        s, _ = arm.step(u)
        meas.append(s)
        true.append(arm.true_state)
    return np.array(meas), np.array(true)


def test_velocities_are_differenced_angles():
    arm = EdroArm()
    meas, true = _drive(arm)
    np.testing.assert_array_equal(meas[:, 0::2], true[:, 0::2])  # sensor model off
    np.testing.assert_allclose(meas[1:, 1::2], np.diff(true[:, 0::2], axis=0) / arm.Ts, atol=1e-12)
    np.testing.assert_allclose(meas[0, 1::2], true[0, 1::2], atol=1e-12)  # reset: constant speed
    # Differencing is not the instantaneous velocity.
    assert np.abs(meas[1:, 1::2] - true[1:, 1::2]).max() > 1e-3


def test_encoder_quantises_the_angles():
    counts = 1024
    quantum = 2 * math.pi / counts
    arm = EdroArm(encoder_counts=counts)
    meas, true = _drive(arm)
    angles = meas[:, 0::2]
    np.testing.assert_allclose(angles / quantum, np.round(angles / quantum), atol=1e-9)
    assert np.abs(angles - true[:, 0::2]).max() <= quantum / 2 + 1e-12
    np.testing.assert_allclose(meas[1:, 1::2], np.diff(angles, axis=0) / arm.Ts, atol=1e-9)
    # Velocities come in multiples of one count per period.
    v = meas[:, 1::2] / (quantum / arm.Ts)
    np.testing.assert_allclose(v, np.round(v), atol=1e-6)


def test_encoder_noise_is_seeded_and_has_the_stated_spread():
    std = np.array([1e-3, 2e-3, 5e-4])
    a = EdroArm(noise_std=std)
    meas, true = _drive(a, n=200)
    again, _ = _drive(EdroArm(noise_std=std), n=200)
    np.testing.assert_array_equal(meas, again)
    err = meas[:, 0::2] - true[:, 0::2]
    np.testing.assert_allclose(err.std(axis=0), std, rtol=0.25)
    np.testing.assert_allclose(meas[1:, 1::2], np.diff(meas[:, 0::2], axis=0) / a.Ts, atol=1e-9)


def test_one_sample_of_measurement_delay():
    plain, _ = _drive(EdroArm())
    late, true = _drive(EdroArm(delay_samples=1))
    np.testing.assert_array_equal(late[1:], plain[:-1])  # the same motion, seen a period late
    # At reset the sensor's past is the arm moving at its initial velocity: one period back.
    back = true[0].copy()
    back[0::2] -= EdroArm().Ts * true[0, 1::2]
    np.testing.assert_allclose(late[0], back, atol=1e-12)
    with pytest.raises(InputError, match=r"delay_samples must be an integer >= 0"):
        EdroArm(delay_samples=-1)


def test_the_velocity_filter_is_a_first_order_low_pass_of_the_differences():
    tau = 0.1
    raw, _ = _drive(EdroArm())
    filt, _ = _drive(EdroArm(velocity_filter_s=tau))
    np.testing.assert_array_equal(filt[:, 0::2], raw[:, 0::2])  # angles untouched
    b = 1.0 - math.exp(-0.05 / tau)
    v = raw[0, 1::2].copy()  # settled on the initial velocity
    for t in range(1, len(raw)):
        v = v + b * (raw[t, 1::2] - v)
        np.testing.assert_allclose(filt[t, 1::2], v, atol=1e-12)
    assert (
        np.abs(np.diff(filt[:, 1::2], axis=0)).sum() < np.abs(np.diff(raw[:, 1::2], axis=0)).sum()
    )
    with pytest.raises(InputError, match=r"velocity_filter_s must be a number > 0"):
        EdroArm(velocity_filter_s=0.0)


def test_the_teacher_reads_through_the_same_sensor():
    from mbi_cli.config import load_config
    from mbi_cli.errors import ConfigError
    from mbi_cli.plants import make_plant, record_demos

    (plain,) = record_demos(load_config("configs/edro.yaml"))
    sensed = load_config("configs/edro.yaml", ["plant.sensor.delay_samples=1",
                                               "plant.sensor.velocity_filter_s=0.1"])  # fmt: skip
    (demo,) = record_demos(sensed)
    np.testing.assert_array_equal(demo.state[1:, 0::2], plain.state[:-1, 0::2])  # a period late
    np.testing.assert_array_equal(demo.state[0], plain.state[0])  # from rest
    b = 1.0 - math.exp(-0.05 / 0.1)
    v = np.zeros(3)
    for t in range(1, len(demo.state)):
        v = v + b * (plain.state[t - 1, 1::2] - v)
        np.testing.assert_allclose(demo.state[t, 1::2], v, atol=1e-12)
    arm = make_plant(sensed)
    assert arm.sensor.delay_samples == 1 and arm.sensor.velocity_filter_s == 0.1
    with pytest.raises(ConfigError, match=r"plant\.sensor\.delay_samples: expected an integer"):
        load_config("configs/edro.yaml", ["plant.sensor.delay_samples=0.5"])
    with pytest.raises(ConfigError, match=r"plant\.sensor\.velocity_filter_s: expected a number"):
        load_config("configs/edro.yaml", ["plant.sensor.velocity_filter_s=-1"])
    with pytest.raises(ConfigError, match=r"plant\.sensor\.velocity: the EdRo arm measures"):
        load_config("configs/edro.yaml", ["plant.sensor.velocity=true"])  # no tachometer


# -- kinematics ------------------------------------------------------------------------------


def test_zero_pose_and_forward_kinematics():
    zero = [P.forearm_length, 0.0, P.shoulder_height + P.upper_arm_length]
    np.testing.assert_allclose(end_effector([0.0, 0.0, 0.0]), zero)
    np.testing.assert_allclose(elbow_position([0.0, 0.0, 0.0]), [0.0, 0.0, 0.42])
    # Stretched straight up, and yawed a quarter turn.
    np.testing.assert_allclose(end_effector([0.0, 0.0, -math.pi / 2]), [0, 0, 0.67], atol=1e-15)
    np.testing.assert_allclose(end_effector([math.pi / 2, 0.0, 0.0]), [0, 0.25, 0.42], atol=1e-15)
    # The generated model agrees with the closed form (its end-effector site).
    import mujoco

    arm = EdroArm()
    rng = np.random.default_rng(0)
    for q in rng.uniform([-2, -1.4, -2.4], [2, 1.4, 1.2], size=(20, 3)):
        arm.data.qpos[:] = q
        mujoco.mj_kinematics(arm.model, arm.data)
        np.testing.assert_allclose(arm.data.site_xpos[0], end_effector(q), atol=1e-12)
        np.testing.assert_allclose(arm.end_effector(), end_effector(q), atol=1e-12)


def test_inverse_kinematics_round_trip():
    rng = np.random.default_rng(1)
    q = rng.uniform([-2.5, -1.4, -1.5], [2.5, 1.4, 1.3], size=(2000, 3))
    p = end_effector(q)
    # The arm faces the point: keep poses whose tip is in front of the yaw axis (r > 0 in
    # the arm's plane), away from the axis itself, where alpha is ambiguous.
    r = P.upper_arm_length * np.sin(q[:, 1]) + P.forearm_length * np.cos(q[:, 1] + q[:, 2])
    q, p = q[r > 0.02], p[r > 0.02]
    up = q[:, 2] > -math.pi / 2
    got = inverse_kinematics(p[up])
    np.testing.assert_allclose(got, q[up], atol=1e-9)
    down = inverse_kinematics(p[~up], elbow="down")
    np.testing.assert_allclose(down, q[~up], atol=1e-9)
    # Either branch reaches the point.
    np.testing.assert_allclose(end_effector(inverse_kinematics(p, elbow="down")), p, atol=1e-12)
    one = inverse_kinematics(end_effector([0.3, 0.4, 0.5]))
    assert one.shape == (3,)
    np.testing.assert_allclose(one, [0.3, 0.4, 0.5], atol=1e-12)


def test_out_of_reach_is_a_clear_error():
    with pytest.raises(InputError, match=r"\[0\.6, 0\.0, 0\.12\] m is out of reach: it is 0\.6000"):
        inverse_kinematics([0.6, 0.0, 0.12])
    with pytest.raises(InputError, match=r"out of reach.*reaches 0\.0500 to 0\.5500 m"):
        inverse_kinematics([0.01, 0.0, 0.12])
    pts = np.array([[0.3, 0.0, 0.3], [0.3, 0.0, 0.3], [1.0, 1.0, 1.0]])
    with pytest.raises(InputError, match=r"^demo: .*\(point 2, 1 of 3 out of reach\)"):
        inverse_kinematics(pts, where="demo")
    with pytest.raises(InputError, match=r"elbow"):
        inverse_kinematics([0.3, 0.0, 0.3], elbow="sideways")  # type: ignore[arg-type]


def test_joint_limits_check_names_the_sample():
    lim = JointLimits()
    ok = np.zeros((5, 6))
    check_joint_limits(ok, lim, "demo")
    bad = ok.copy()
    bad[3, 4] = 1.4  # phi above 1.3
    bad[4, 2] = -1.6  # delta below -1.5
    with pytest.raises(
        InputError,
        match=r"^demos\.h5: demo_000: sample 3 violates the joint limit of phi: 1\.4000 rad is "
        r"outside \[-2\.5, 1\.3\] \(2 of 5 samples violate the limits\)$",
    ):
        check_joint_limits(bad, lim, "demos.h5: demo_000")
    with pytest.raises(InputError, match=r"sample 0 violates the joint limit of alpha"):
        check_joint_limits([3.0, 0.0, 0.0], lim, "q")
    with pytest.raises(InputError, match=r"shape \(n, 6\) or joint angles \(n, 3\)"):
        check_joint_limits(np.zeros((4, 5)), lim, "x")
    check_joint_limits(bad, np.array([[-3, 3], [-3, 3], [-3, 3]]), "wide")
    with pytest.raises(InputError, match=r"low < high"):
        JointLimits(alpha=(1.0, -1.0))


def test_joint_stops_hold_the_arm_at_its_limits():
    arm = EdroArm(joint_limits=JointLimits(delta=(-1.0, 1.0)))
    arm.reset(state=np.zeros(6))
    for _ in range(40):
        s, _ = arm.step([0.0, 12.0, 0.0])
    assert 0.99 < s[2] < 1.03 and abs(s[3]) < 0.05
    free = EdroArm(joint_stops=False)
    free.reset(state=np.zeros(6))
    for _ in range(20):
        s, _ = free.step([0.0, 12.0, 0.0])
    assert s[2] > 1.5
    assert 'limited="false"' in edro_mjcf(joint_stops=False)


# -- obstacles -------------------------------------------------------------------------------

BOX = Obstacle(center=(0.15, -0.15, 0.42), half_size=(0.03, 0.03, 0.05), appear_at_s=0.5)


def test_obstacle_blocks_the_arm_and_reports_the_contact_force():
    arm = EdroArm(obstacles=[BOX])
    arm.reset(state=np.zeros(6))
    forces, active, alpha = [], [], []
    for _ in range(40):
        push = -3.0 if arm.time >= BOX.appear_at_s else 0.0
        s, info = arm.step(arm.holding_voltage() + np.array([push, 0.0, 0.0]))
        forces.append(info["contact_force"])
        active.append(info["obstacles_active"][0])
        alpha.append(s[0])
    forces, active, alpha = np.array(forces), np.array(active), np.array(alpha)
    t = arm.Ts * np.arange(1, 41)
    assert not active[t < 0.5 - 1e-9].any() and active[t >= 0.5 - 1e-9].all()
    assert np.all(forces[t < 0.5] == 0.0)
    # Pressed against the box at 3 V: a steady force of a few newtons, the arm stopped
    # at the box's edge (alpha of the box's near corner ~ -0.57 rad, less the link radius).
    assert forces[-10:].min() > 1.0 and np.ptp(forces[-10:]) < 0.05 * forces[-1]
    assert -0.6 < alpha[-1] < -0.4 and np.ptp(alpha[-10:]) < 1e-3
    assert arm_box_clearance(arm.true_state[0::2], BOX) > -0.01


def test_no_contact_before_the_obstacle_appears():
    late = Obstacle(BOX.center, BOX.half_size, appear_at_s=3.0)
    arm = EdroArm(obstacles=[late])
    arm.reset(state=np.zeros(6))
    through = False
    for _ in range(20):  # 1 s of sweeping through the box's place at -3 V
        s, info = arm.step(arm.holding_voltage() + np.array([-3.0, 0.0, 0.0]))
        assert info["contact_force"] == 0.0 and info["contact_force_peak"] == 0.0
        assert info["obstacles_active"] == (False,)
        through |= arm_box_clearance(arm.true_state[0::2], late) < 0
    assert through, "the arm never passed where the box will be"
    assert s[0] < -1.0
    # The next episode starts without the box again.
    _, info = arm.reset(state=np.zeros(6))
    assert info["obstacles_active"] == (False,)


def test_obstacle_waits_until_the_arm_is_clear():
    inside = Obstacle(center=(0.2, 0.0, 0.42), half_size=(0.03, 0.03, 0.05), appear_at_s=0.0)
    arm = EdroArm(obstacles=[inside])
    _, info = arm.reset(state=np.zeros(6))  # the forearm runs through the box
    assert info["obstacles_active"] == (False,)
    assert arm_box_clearance([0.0, 0.0, 0.0], inside) < 0
    for _ in range(20):
        _, info = arm.step(arm.holding_voltage() + np.array([2.0, 0.0, 0.0]))
        if info["obstacles_active"][0]:
            break
    assert info["obstacles_active"] == (True,)
    assert arm_box_clearance(arm.true_state[0::2], inside) > 0


def test_obstacle_outside_the_workspace_is_rejected():
    far = Obstacle(center=(1.0, 0.0, 0.3), half_size=(0.05, 0.05, 0.05))
    with pytest.raises(InputError, match=r"^obstacle 0: the box at \[1\.0, 0\.0, 0\.3\].*outside"):
        EdroArm(obstacles=[far])
    with pytest.raises(InputError, match=r"encloses the shoulder"):
        check_obstacle(Obstacle((0.0, 0.0, 0.1), (0.05, 0.05, 0.05)), P)
    check_obstacle(BOX, P)
    with pytest.raises(InputError, match=r"half_size"):
        Obstacle((0.3, 0.0, 0.3), (0.1, -0.1, 0.1))
    with pytest.raises(InputError, match=r"appear_at_s"):
        Obstacle((0.3, 0.0, 0.3), (0.1, 0.1, 0.1), appear_at_s=-1.0)


# -- speed -----------------------------------------------------------------------------------


def test_step_is_fast():
    arm = EdroArm()
    arm.reset(state=[0.0, 0.0, 0.3, 0.0, 0.2, 0.0])
    u = arm.holding_voltage()
    times = []
    for _ in range(200):
        t0 = time.perf_counter()
        arm.step(u)
        times.append(time.perf_counter() - t0)
    median_us = 1e6 * float(np.median(times))
    print(f"EdroArm.step: median {median_us:.0f} us")
    assert median_us < 2000  # measured ~60-90 us (10 RK4 substeps) on a 2-core CI machine
