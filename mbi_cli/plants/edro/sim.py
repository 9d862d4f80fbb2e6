"""Simulated EdRo arm of Section V-B: base yaw, shoulder and elbow driven by DC motors.

The three controlled joints of the EdRo manipulator (Fig. 7 of the paper) are simulated
with MuJoCo (headless, CPU). The MJCF model is generated in code from
:class:`EdroParams` (:func:`edro_mjcf`). The paper gives no physical parameters: every
default below is an *assumption* of this project (plausible values for a light educational
arm), kept in the config.

Geometry (all lengths in m, angles in rad)::

    base yaw alpha   hinge about the vertical z axis through the origin
    shoulder delta   hinge at (0, 0, shoulder_height), axis horizontal, in the arm's plane
    elbow phi        hinge at the end of the upper arm, axis parallel to the shoulder's

At the zero pose the upper arm points straight up and the forearm is horizontal, pointing
along +x. Positive delta leans the upper arm forward (towards the end effector); positive
phi turns the forearm down; positive alpha turns the arm counter-clockwise seen from above.
In the arm's plane (horizontal distance r from the yaw axis, height z)::

    r = L1 sin(delta) + L2 cos(delta + phi)
    z = h0 + L1 cos(delta) - L2 sin(delta + phi)

and the end effector is ``(r cos(alpha), r sin(alpha), z)``. phi = -pi/2 stretches the arm
straight, phi = +pi/2 folds the forearm back onto the upper arm.

Each joint is driven by a DC motor through a gearbox (ratio N), with the armature voltage u
as input. With the motor inductance neglected the joint torque is

    tau = N K / R * u - N^2 K^2 / R * omega,

realised exactly by a MuJoCo ``general`` actuator (gain N K / R on the control, affine bias
-N^2 K^2 / R on the joint velocity); the rotor inertia J_r appears at the joint as
``armature`` N^2 J_r, and viscous joint friction b as ``damping``. Gravity acts along -z.
Integration is MuJoCo's fixed-step RK4 with ``substeps`` steps per sampling period (10 steps
of 5 ms match an independent hand-written model to ~1e-7 rad over 2 s), the voltage held
constant over each period (zero-order hold).

Sensing follows the real arm (:class:`EdroSensor`, shared with the kinesthetic teacher): the
joint angles come from encoders (optional quantisation to ``encoder_counts`` counts per
revolution, then additive Gaussian noise), the velocities are differences of successive
measured angles divided by ``Ts`` (optionally low-pass filtered), and the whole measured
state may arrive ``delay_samples`` periods late; all off by default. The plant returns this
*measured* state; :attr:`EdroArm.true_state` is the exact one.

Obstacles are boxes (:class:`Obstacle`) that appear at a given time into each episode:
until then their collision flags are off; from then on MuJoCo computes their contact with
the two arm links, and ``info["contact_force"]`` reports the total normal force on the arm,
N, read with ``mj_contactForce``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from mbi_cli.errors import InputError, PlantError
from mbi_cli.plants.rig import Backlash, InputStage, RigConfig, jitter_factor, per_item

__all__ = [
    "EDRO_INPUT_NAMES",
    "EDRO_STATE_UNITS",
    "EDRO_STATE_NAMES",
    "EdroArm",
    "EdroInitialSpec",
    "EdroParams",
    "EdroSensor",
    "JointLimits",
    "Obstacle",
    "arm_box_clearance",
    "check_joint_limits",
    "check_obstacle",
    "edro_mjcf",
    "elbow_position",
    "end_effector",
    "inverse_kinematics",
    "motor_torque",
]

_TWO_PI = 2.0 * math.pi
JOINT_NAMES: tuple[str, str, str] = ("alpha", "delta", "phi")
EDRO_STATE_NAMES: tuple[str, ...] = (
    "alpha",
    "alpha_dot",
    "delta",
    "delta_dot",
    "phi",
    "phi_dot",
)
EDRO_STATE_UNITS: tuple[str, ...] = ("rad", "rad/s", "rad", "rad/s", "rad", "rad/s")
EDRO_INPUT_NAMES: tuple[str, ...] = ("u_alpha", "u_delta", "u_phi")
_ANGLES = np.array([0, 2, 4])  # positions of the joint angles in the 6-D state


# -- parameters ----------------------------------------------------------------------------


@dataclass(frozen=True)
class EdroParams:
    """Physical parameters of the simulated EdRo arm (all assumptions: the paper has none).

    Attributes
    ----------
    shoulder_height : float
        Height of the shoulder axis above the base (the yaw axis origin), m.
    upper_arm_length, upper_arm_mass, upper_arm_radius : float
        Upper arm (shoulder to elbow): length m, mass kg, capsule radius m. The link is a
        uniform rod (inertia m L^2 / 12 about its centre, m r^2 / 2 about its axis).
    forearm_length, forearm_mass, forearm_radius : float
        Forearm (elbow to end effector), as the upper arm.
    base_inertia : float
        Inertia of the rotating base about the yaw axis, kg m^2 (the arm's own inertia
        about that axis is added by the simulator and depends on the pose).
    gear_ratio : float
        Gearbox ratio N (motor turns per joint turn), the same for the three joints.
    R : float
        Motor armature resistance, ohm.
    K : float
        Motor torque (and back-EMF) constant, N m/A (= V s/rad).
    rotor_inertia : float
        Motor rotor inertia J_r, kg m^2 (seen at the joint as N^2 J_r).
    friction : float
        Viscous joint friction b, N m s/rad (at the joint).
    g : float
        Gravitational acceleration, m/s^2.
    """

    shoulder_height: float = 0.12
    upper_arm_length: float = 0.30
    upper_arm_mass: float = 0.40
    upper_arm_radius: float = 0.02
    forearm_length: float = 0.25
    forearm_mass: float = 0.25
    forearm_radius: float = 0.015
    base_inertia: float = 5e-3
    gear_ratio: float = 100.0
    R: float = 2.2
    K: float = 0.0115
    rotor_inertia: float = 1e-6
    friction: float = 1e-3
    g: float = 9.81

    def __post_init__(self) -> None:
        for f in self.__dataclass_fields__:
            value = getattr(self, f)
            ok = isinstance(value, int | float) and math.isfinite(value)
            if not ok or value < 0 or (value == 0 and f not in ("friction", "shoulder_height")):
                need = ">= 0" if f in ("friction", "shoulder_height") else "> 0"
                raise InputError(f"EdroParams.{f} must be a number {need}, got {value!r}")

    @property
    def gain(self) -> float:
        """Stall torque per volt at the joint, N K / R, N m/V."""
        return self.gear_ratio * self.K / self.R

    @property
    def back_emf(self) -> float:
        """Back-EMF damping at the joint, N^2 K^2 / R, N m s/rad."""
        return (self.gear_ratio * self.K) ** 2 / self.R

    @property
    def armature(self) -> float:
        """Rotor inertia reflected to the joint, N^2 J_r, kg m^2."""
        return self.gear_ratio**2 * self.rotor_inertia

    @property
    def reach(self) -> float:
        """Largest distance of the end effector from the shoulder, L1 + L2, m."""
        return self.upper_arm_length + self.forearm_length

    @property
    def shoulder(self) -> np.ndarray:
        """Shoulder position, shape (3,), m (it does not move with alpha)."""
        return np.array([0.0, 0.0, self.shoulder_height])

    def no_load_speed(self, u: float) -> float:
        """Steady joint speed with voltage ``u`` and no load, rad/s."""
        return self.gain * u / (self.back_emf + self.friction)


def motor_torque(
    u: np.ndarray | float, omega: np.ndarray | float, params: EdroParams
) -> np.ndarray:
    """The DC-motor-and-gearbox law tau = N K / R u - N^2 K^2 / R omega, N m.

    Parameters
    ----------
    u : float or ndarray
        Armature voltage, V (not clipped here).
    omega : float or ndarray, broadcastable with ``u``
        Joint velocity, rad/s.
    params : EdroParams

    Returns
    -------
    ndarray, the broadcast shape of ``u`` and ``omega``
        Joint torque, N m (without the friction b omega, which MuJoCo adds as damping).
    """
    return params.gain * np.asarray(u, dtype=float) - params.back_emf * np.asarray(
        omega, dtype=float
    )


@dataclass(frozen=True)
class JointLimits:
    """Allowed joint angle ranges, rad (assumptions; the real arm's stops are not known).

    Attributes
    ----------
    alpha, delta, phi : (float, float)
        ``(low, high)`` per joint, low < high.
    """

    alpha: tuple[float, float] = (-2.5, 2.5)
    delta: tuple[float, float] = (-1.5, 1.5)
    phi: tuple[float, float] = (-2.5, 1.3)

    def __post_init__(self) -> None:
        for name in JOINT_NAMES:
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise InputError(f"JointLimits.{name} must satisfy low < high, got {(lo, hi)}")
            object.__setattr__(self, name, (float(lo), float(hi)))

    def as_array(self) -> np.ndarray:
        """Limits as an array, shape (3, 2): rows alpha, delta, phi; columns low, high."""
        return np.array([self.alpha, self.delta, self.phi], dtype=float)


@dataclass(frozen=True)
class Obstacle:
    """An axis-aligned box that appears during each episode.

    Attributes
    ----------
    center : (float, float, float)
        Centre of the box in the world frame, m.
    half_size : (float, float, float)
        Half-lengths along x, y and z, m (> 0).
    appear_at_s : float
        Time into the episode (since ``reset``) from which the box is present, s (>= 0;
        0 = from the start). A box never appears inside the arm: if the arm overlaps it at
        that time, it appears at the first sampling instant after which the arm is clear.
    """

    center: tuple[float, float, float]
    half_size: tuple[float, float, float]
    appear_at_s: float = 0.0

    def __post_init__(self) -> None:
        c = tuple(float(v) for v in self.center)
        h = tuple(float(v) for v in self.half_size)
        if len(c) != 3 or not all(math.isfinite(v) for v in c):
            raise InputError(f"Obstacle.center must be 3 finite numbers, got {self.center!r}")
        if len(h) != 3 or not all(math.isfinite(v) and v > 0 for v in h):
            raise InputError(f"Obstacle.half_size must be 3 numbers > 0, got {self.half_size!r}")
        t = float(self.appear_at_s)
        if not (math.isfinite(t) and t >= 0):
            raise InputError(f"Obstacle.appear_at_s must be a number >= 0, got {t!r}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "half_size", h)
        object.__setattr__(self, "appear_at_s", t)


def check_obstacle(obstacle: Obstacle, params: EdroParams, where: str = "obstacle") -> None:
    """Raise :class:`InputError` when a box cannot meet the arm, or encloses its shoulder.

    The arm's links can touch only points within ``L1 + L2 + forearm_radius`` of the
    shoulder; a box entirely farther away is outside the workspace. A box that contains
    the shoulder would hold the arm inside it.

    Parameters
    ----------
    obstacle : Obstacle
    params : EdroParams
    where : str
        Names the obstacle in the message, e.g. ``"configs/x.yaml: plant.obstacles item 0"``.
    """
    c = np.asarray(obstacle.center)
    h = np.asarray(obstacle.half_size)
    sh = params.shoulder
    nearest = np.clip(sh, c - h, c + h)
    dist = float(np.linalg.norm(nearest - sh))
    reach = params.reach + params.forearm_radius
    box = f"the box at {list(obstacle.center)} (half sizes {list(obstacle.half_size)})"
    if dist > reach:
        raise InputError(
            f"{where}: {box} is outside the arm's workspace: its nearest point is "
            f"{dist:.3f} m from the shoulder at {sh.tolist()}, the arm reaches {reach:.3f} m"
        )
    if dist <= params.upper_arm_radius:
        raise InputError(
            f"{where}: {box} encloses the shoulder at {sh.tolist()}; the arm could not move"
        )


# -- sensor --------------------------------------------------------------------------------


class EdroSensor:
    """The arm's joint sensing as a real rig has it; used by the plant and the teacher alike.

    Each sampling instant the three joint angles are read by encoders and turned into a
    measured state ``[alpha, alpha_dot, delta, delta_dot, phi, phi_dot]``:

    1. quantisation to ``encoder_counts`` counts per revolution (round to the nearest count);
    2. additive Gaussian noise of ``noise_std`` rad per angle;
    3. velocity = (reading_t - reading_t-1) / Ts, then, with ``velocity_filter_s``, a
       first-order low-pass ``v_t = v_t-1 + b (raw_t - v_t-1)``, ``b = 1 - exp(-Ts / tau)``;
    4. the measured state is delivered ``delay_samples`` periods late (a transport delay:
       the controller at step t sees the state of step t - delay).

    Parameters
    ----------
    Ts : float
        Sampling period, s.
    encoder_counts : int or None
        Counts per joint revolution; None = no quantisation.
    noise_std : sequence of 3 floats or None
        Standard deviation of the noise on each angle, rad; None or all 0 = none.
    delay_samples : int
        Measurement delay, sampling periods (>= 0).
    velocity_filter_s : float or None
        Time constant tau of the velocity low-pass, s (> 0); None = raw differences.
    backlash : (3,) array or None
        Gear play per joint between joint and encoder, rad (``plant.rig.backlash_rad``).
    """

    def __init__(
        self,
        Ts: float,
        *,
        encoder_counts: int | None = None,
        noise_std: Sequence[float] | None = None,
        delay_samples: int = 0,
        velocity_filter_s: float | None = None,
        backlash: np.ndarray | None = None,
    ) -> None:
        if not (isinstance(Ts, int | float) and math.isfinite(Ts) and Ts > 0):
            raise InputError(f"Ts must be a positive number of seconds, got {Ts!r}")
        self.Ts = float(Ts)
        self._play = None if backlash is None else Backlash(backlash, np.zeros(3, dtype=bool))
        if encoder_counts is not None and (
            isinstance(encoder_counts, bool)
            or int(encoder_counts) != encoder_counts
            or encoder_counts < 1
        ):
            raise InputError(
                f"encoder_counts must be a positive integer or None, got {encoder_counts!r}"
            )
        self.encoder_counts = None if encoder_counts is None else int(encoder_counts)
        std = None
        if noise_std is not None:
            std = np.asarray(noise_std, dtype=float)
            if std.shape != (3,) or not np.all(np.isfinite(std)) or np.any(std < 0):
                raise InputError(
                    f"noise_std must be 3 non-negative numbers (rad, per angle), got {noise_std!r}"
                )
            std = None if not np.any(std > 0) else std
        self.noise_std: np.ndarray | None = std
        if (
            isinstance(delay_samples, bool)
            or int(delay_samples) != delay_samples
            or (delay_samples < 0)
        ):
            raise InputError(f"delay_samples must be an integer >= 0, got {delay_samples!r}")
        self.delay_samples = int(delay_samples)
        if velocity_filter_s is not None and not (
            isinstance(velocity_filter_s, int | float)
            and math.isfinite(velocity_filter_s)
            and velocity_filter_s > 0
        ):
            raise InputError(
                f"velocity_filter_s must be a number > 0 (s) or None, got {velocity_filter_s!r}"
            )
        self.velocity_filter_s = None if velocity_filter_s is None else float(velocity_filter_s)
        self._b = (
            1.0 if self.velocity_filter_s is None else -math.expm1(-self.Ts / velocity_filter_s)
        )
        self._quantum = None if self.encoder_counts is None else _TWO_PI / self.encoder_counts
        self._rng = np.random.default_rng()
        self._noise = np.empty((0, 3))
        self._noise_i = 0
        self._prev = np.zeros(3)
        self._vel = np.zeros(3)
        self._queue: list[np.ndarray] = []

    @property
    def active(self) -> bool:
        """Whether the sensor changes anything (measured state != true state at rest)."""
        return (
            self.encoder_counts is not None
            or self.noise_std is not None
            or self.delay_samples > 0
            or self.velocity_filter_s is not None
        )

    def seed(self, rng: np.random.Generator) -> None:
        """Draw the noise from ``rng`` from now on (its stream depends only on its seed)."""
        self._rng = rng
        self._noise = np.empty((0, 3))
        self._noise_i = 0

    def read_angles(self, q: np.ndarray) -> np.ndarray:
        """One encoder reading of the angles ``q`` (3,): quantised, then noisy, shape (3,)."""
        a = np.array(q, dtype=float)
        if self._quantum is not None:
            a = np.round(a / self._quantum) * self._quantum
        if self.noise_std is not None:
            if self._noise_i >= len(self._noise):
                # Noise in blocks: one generator call per 1024 readings keeps step() cheap,
                # and the stream is that of one standard_normal((n, 3)) call.
                self._noise = self._rng.standard_normal((1024, 3))
                self._noise_i = 0
            a = a + self.noise_std * self._noise[self._noise_i]
            self._noise_i += 1
        return a

    def reset(self, q: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Start at true angles ``q`` (3,) moving at ``qdot`` (3,); the first measured state.

        The past the sensor needs (the previous reading, the filter, the delay line) is that
        of the arm having moved at ``qdot`` before: angles ``q - j Ts qdot`` at step -j, so
        the measured state equals the true one when the sensor model is off.

        Returns
        -------
        ndarray, shape (6,)
        """
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)
        D = self.delay_samples
        if self._play is not None:
            self._play.reset(q - (D + 1) * self.Ts * qdot)
        self._prev = self.read_angles(q - (D + 1) * self.Ts * qdot)
        self._vel = qdot.copy()  # the filter has settled on the past's constant velocity
        self._queue = []
        out = self._push(q - D * self.Ts * qdot)
        for j in range(D - 1, -1, -1):
            out = self._push(q - j * self.Ts * qdot)
        return out

    def measure(self, q: np.ndarray) -> np.ndarray:
        """Read the true angles ``q`` (3,) one period after the last reading; the measured
        state delivered now, shape (6,)."""
        return self._push(q)

    def _push(self, q: np.ndarray) -> np.ndarray:
        a = self.read_angles(q if self._play is None else self._play(q))
        raw = (a - self._prev) / self.Ts
        self._prev = a
        # raw differences exactly when unfiltered (v + (raw - v) can differ from raw)
        self._vel = raw if self._b == 1.0 else self._vel + self._b * (raw - self._vel)
        s = np.empty(6)
        s[_ANGLES] = a
        s[_ANGLES + 1] = self._vel
        self._queue.append(s)
        # the delay line holds the last D + 1 measurements; the oldest is delivered
        if len(self._queue) > self.delay_samples + 1:
            del self._queue[0]
        return self._queue[0].copy()

    def measure_trajectory(self, q: np.ndarray, qdot0: np.ndarray | None = None) -> np.ndarray:
        """Measured states of a whole true angle trajectory ``q`` (n, 3), one per Ts,
        starting at ``q[0]`` with velocity ``qdot0`` (default 0, at rest); shape (n, 6)."""
        q = np.asarray(q, dtype=float)
        out = np.empty((len(q), 6))
        out[0] = self.reset(q[0], np.zeros(3) if qdot0 is None else qdot0)
        for i in range(1, len(q)):
            out[i] = self._push(q[i])
        return out


# -- kinematics ----------------------------------------------------------------------------


def _params(params: EdroParams | None) -> EdroParams:
    return params if params is not None else EdroParams()


def _angles(q: np.ndarray | Sequence[float], name: str = "q") -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 3:
        raise InputError(
            f"{name} must have shape (3,) or (n, 3) [alpha, delta, phi], got {q.shape}"
        )
    return q


def end_effector(q: np.ndarray | Sequence[float], params: EdroParams | None = None) -> np.ndarray:
    """Forward kinematics: the end-effector (forearm tip) position.

    Parameters
    ----------
    q : array_like, shape (3,) or (n, 3)
        Joint angles ``[alpha, delta, phi]``, rad.
    params : EdroParams, optional

    Returns
    -------
    ndarray, shape (3,) or (n, 3)
        ``[x, y, z]`` in the world frame, m.
    """
    p = _params(params)
    q = _angles(q)
    a, d, f = q[..., 0], q[..., 1], q[..., 2]
    r = p.upper_arm_length * np.sin(d) + p.forearm_length * np.cos(d + f)
    z = p.shoulder_height + p.upper_arm_length * np.cos(d) - p.forearm_length * np.sin(d + f)
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=-1)


def elbow_position(q: np.ndarray | Sequence[float], params: EdroParams | None = None) -> np.ndarray:
    """Position of the elbow, shape (3,) or (n, 3), m, for joint angles ``q`` (3,) or (n, 3)."""
    p = _params(params)
    q = _angles(q)
    a, d = q[..., 0], q[..., 1]
    r = p.upper_arm_length * np.sin(d)
    z = p.shoulder_height + p.upper_arm_length * np.cos(d)
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=-1)


def inverse_kinematics(
    p: np.ndarray | Sequence[float],
    params: EdroParams | None = None,
    elbow: Literal["up", "down"] = "up",
    *,
    where: str = "inverse_kinematics",
) -> np.ndarray:
    """Joint angles that put the end effector at ``p``.

    alpha = atan2(y, x) (the arm faces the point; alpha = 0 on the yaw axis itself), then
    the planar two-link solution in the arm's plane. ``elbow="up"`` keeps the elbow above
    the line from the shoulder to the point (phi in [-pi/2, pi/2]; the zero pose is of this
    kind), ``"down"`` below it.

    Parameters
    ----------
    p : array_like, shape (3,) or (n, 3)
        End-effector positions ``[x, y, z]``, m.
    params : EdroParams, optional
    elbow : {"up", "down"}
    where : str
        Prefix of the error message.

    Returns
    -------
    ndarray, shape (3,) or (n, 3)
        ``[alpha, delta, phi]``, rad, with alpha in (-pi, pi].

    Raises
    ------
    InputError
        A point is out of reach (farther than L1 + L2 from the shoulder, or nearer than
        |L1 - L2|); the message names the point and, for several, its index.
    """
    prm = _params(params)
    if elbow not in ("up", "down"):
        raise InputError(f"{where}: elbow must be 'up' or 'down', got {elbow!r}")
    pts = np.asarray(p, dtype=float)
    if pts.ndim == 0 or pts.shape[-1] != 3:
        raise InputError(f"{where}: p must have shape (3,) or (n, 3) [x, y, z], got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError(f"{where}: p must be finite")
    l1, l2 = prm.upper_arm_length, prm.forearm_length
    x, y = pts[..., 0], pts[..., 1]
    r = np.hypot(x, y)
    zr = pts[..., 2] - prm.shoulder_height
    d2 = r * r + zr * zr
    c = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    tol = 1e-12
    bad = (c > 1.0 + tol) | (c < -1.0 - tol)
    if np.any(bad):
        flat = np.flatnonzero(np.reshape(bad, -1))
        i = int(flat[0])
        pt = np.reshape(pts, (-1, 3))[i]
        dist = float(np.sqrt(np.reshape(d2, -1)[i]))
        idx = f" (point {i}, {flat.size} of {np.size(bad)} out of reach)" if pts.ndim > 1 else ""
        raise InputError(
            f"{where}: the point {np.round(pt, 4).tolist()} m is out of reach{idx}: it is "
            f"{dist:.4f} m from the shoulder, the arm reaches {abs(l1 - l2):.4f} to "
            f"{l1 + l2:.4f} m"
        )
    c = np.clip(c, -1.0, 1.0)
    # Planar angles from the horizontal: theta1 of the upper arm, theta2 of the forearm
    # relative to it; delta = pi/2 - theta1 and phi = -pi/2 - theta2.
    th2 = -np.arccos(c) if elbow == "up" else np.arccos(c)
    th1 = np.arctan2(zr, r) - np.arctan2(l2 * np.sin(th2), l1 + l2 * np.cos(th2))
    alpha = np.where(r > 1e-12, np.arctan2(y, x), 0.0)
    delta = 0.5 * math.pi - th1
    phi = -0.5 * math.pi - th2
    return np.stack([alpha, delta, phi], axis=-1)


def check_joint_limits(
    states: np.ndarray | Sequence[float],
    limits: JointLimits | np.ndarray | None = None,
    where: str = "states",
    *,
    tol: float = 0.0,
) -> None:
    """Raise :class:`InputError` if any sample leaves the joint limits.

    Parameters
    ----------
    states : array_like, shape (n, 6) or (n, 3), or one of them
        Arm states ``[alpha, alpha_dot, delta, delta_dot, phi, phi_dot]`` or joint angles
        ``[alpha, delta, phi]``, rad.
    limits : JointLimits or ndarray of shape (3, 2), optional
        The default :class:`JointLimits` when omitted.
    where : str
        What the states are, for the message (e.g. ``"demos.h5: demo_000"``).
    tol : float
        Allowed excess, rad.

    Raises
    ------
    InputError
        Names the first violating sample, the joint, its value and the limit, and how many
        samples violate.
    """
    if limits is None:
        limits = JointLimits()
    lim = limits.as_array() if isinstance(limits, JointLimits) else np.asarray(limits, float)
    if lim.shape != (3, 2):
        raise InputError(f"joint limits must have shape (3, 2), got {lim.shape}")
    s = np.asarray(states, dtype=float)
    if s.ndim == 1:
        s = s[None, :]
    if s.ndim != 2 or s.shape[1] not in (3, 6):
        raise InputError(
            f"{where}: expected states of shape (n, 6) or joint angles (n, 3), got {s.shape}"
        )
    q = s[:, _ANGLES] if s.shape[1] == 6 else s
    low = q < lim[:, 0] - tol
    high = q > lim[:, 1] + tol
    nan = ~np.isfinite(q)
    bad = low | high | nan
    if not bad.any():
        return
    rows = np.flatnonzero(bad.any(axis=1))
    i = int(rows[0])
    j = int(np.flatnonzero(bad[i])[0])
    more = f" ({rows.size} of {len(q)} samples violate the limits)" if rows.size > 1 else ""
    raise InputError(
        f"{where}: sample {i} violates the joint limit of {JOINT_NAMES[j]}: "
        f"{q[i, j]:.4f} rad is outside [{lim[j, 0]:g}, {lim[j, 1]:g}]{more}"
    )


def _point_box_distance(p: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    return float(np.linalg.norm(p - np.clip(p, lo, hi)))


def _segment_box_distance(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Distance from the segment a-b to the box [lo, hi], m (golden-section search: the
    distance of a point to a box is convex, so it is convex along the segment too)."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    t0, t1 = 0.0, 1.0
    for _ in range(60):
        u = t1 - g * (t1 - t0)
        v = t0 + g * (t1 - t0)
        if _point_box_distance(a + u * (b - a), lo, hi) <= _point_box_distance(
            a + v * (b - a), lo, hi
        ):
            t1 = v
        else:
            t0 = u
    t = 0.5 * (t0 + t1)
    return min(
        _point_box_distance(a + t * (b - a), lo, hi),
        _point_box_distance(a, lo, hi),
        _point_box_distance(b, lo, hi),
    )


def arm_box_clearance(
    q: np.ndarray | Sequence[float], obstacle: Obstacle, params: EdroParams | None = None
) -> float:
    """Smallest gap between the arm's link capsules and a box, m (<= 0: they overlap).

    Parameters
    ----------
    q : array_like, shape (3,)
        Joint angles ``[alpha, delta, phi]``, rad.
    obstacle : Obstacle
    params : EdroParams, optional
    """
    p = _params(params)
    q = _angles(q)
    c = np.asarray(obstacle.center)
    h = np.asarray(obstacle.half_size)
    lo, hi = c - h, c + h
    sh, el, ee = p.shoulder, elbow_position(q, p), end_effector(q, p)
    return min(
        _segment_box_distance(sh, el, lo, hi) - p.upper_arm_radius,
        _segment_box_distance(el, ee, lo, hi) - p.forearm_radius,
    )


# -- MJCF ----------------------------------------------------------------------------------


def _f(x: float) -> str:
    return repr(float(x))


def _v(xs: Sequence[float]) -> str:
    return " ".join(_f(x) for x in xs)


def edro_mjcf(
    params: EdroParams | None = None,
    *,
    timestep: float = 0.005,
    joint_limits: JointLimits | None = None,
    joint_stops: bool = True,
    obstacles: Sequence[Obstacle] = (),
    u_low: Sequence[float] = (-12.0, -12.0, -12.0),
    u_high: Sequence[float] = (12.0, 12.0, 12.0),
    frictionloss: Sequence[float] | None = None,
) -> str:
    """The MJCF (MuJoCo XML) model of the arm.

    Parameters
    ----------
    params : EdroParams, optional
    timestep : float
        Integration step, s (RK4).
    joint_limits : JointLimits, optional
        Used as mechanical stops (MuJoCo joint ranges) when ``joint_stops``.
    joint_stops : bool
        Whether the joints have stops at the limits.
    obstacles : sequence of Obstacle
        Boxes ``obstacle_<i>``. They are compiled with ``conaffinity="1"`` (MuJoCo's
        broad phase filters on the per-body OR of the geoms' flags, fixed at compile time);
        :class:`EdroArm` switches each geom's own flag off until the box appears.
    u_low, u_high : sequence of 3 floats
        Control range of the actuators, V.
    frictionloss : sequence of 3 floats, optional
        Dry friction per joint, N m (MuJoCo's ``frictionloss``: it holds a joint up to that
        torque and opposes its motion with it; ``plant.rig.coulomb_friction``).

    Returns
    -------
    str
        The XML text.
    """
    p = _params(params)
    lim = joint_limits if joint_limits is not None else JointLimits()
    l1, l2 = p.upper_arm_length, p.forearm_length
    m1, m2 = p.upper_arm_mass, p.forearm_mass
    r1, r2 = p.upper_arm_radius, p.forearm_radius
    # Uniform rods: transverse m L^2 / 12 about the centre, axial m r^2 / 2.
    i1 = (m1 * l1 * l1 / 12.0, m1 * l1 * l1 / 12.0, m1 * r1 * r1 / 2.0)  # axis along z
    i2 = (m2 * r2 * r2 / 2.0, m2 * l2 * l2 / 12.0, m2 * l2 * l2 / 12.0)  # axis along x
    h0 = p.shoulder_height
    jb = p.base_inertia

    dry = dict(zip(("alpha", "delta", "phi"), frictionloss or (0.0,) * 3, strict=True))

    def joint(name: str, axis: str) -> str:
        rng = getattr(lim, name)
        stop = f' limited="true" range="{_v(rng)}"' if joint_stops else ' limited="false"'
        fl = f' frictionloss="{_f(dry[name])}"' if dry[name] > 0 else ""
        return (
            f'<joint name="{name}" type="hinge" axis="{axis}" armature="{_f(p.armature)}" '
            f'damping="{_f(p.friction)}"{fl}{stop}/>'
        )

    obs = []
    for i, o in enumerate(obstacles):
        obs.append(
            f'    <geom name="obstacle_{i}" type="box" pos="{_v(o.center)}" '
            f'size="{_v(o.half_size)}" contype="0" conaffinity="1" rgba="0.8 0.2 0.2 0.15"/>'
        )
    acts = "\n".join(
        f'    <general name="u_{j}" joint="{j}" gaintype="fixed" gainprm="{_f(p.gain)}" '
        f'biastype="affine" biasprm="0 0 {_f(-p.back_emf)}" ctrllimited="true" '
        f'ctrlrange="{_f(lo)} {_f(hi)}"/>'
        for j, lo, hi in zip(JOINT_NAMES, u_low, u_high, strict=True)
    )
    base_h = max(h0, 1e-3)
    return f"""<mujoco model="edro">
  <compiler angle="radian" autolimits="false"/>
  <option timestep="{_f(timestep)}" integrator="RK4" gravity="0 0 {_f(-p.g)}"/>
  <worldbody>
    <body name="base" pos="0 0 0">
      {joint("alpha", "0 0 1")}
      <inertial pos="0 0 {_f(base_h / 2)}" mass="0.5" diaginertia="{_v((jb, jb, jb))}"/>
      <geom name="base" type="cylinder" size="0.05 {_f(base_h / 2)}" pos="0 0 {_f(base_h / 2)}"
            contype="0" conaffinity="0" rgba="0.3 0.3 0.3 1"/>
      <body name="upper_arm" pos="0 0 {_f(h0)}">
        {joint("delta", "0 1 0")}
        <inertial pos="0 0 {_f(l1 / 2)}" mass="{_f(m1)}" diaginertia="{_v(i1)}"/>
        <geom name="upper_arm" type="capsule" fromto="0 0 0 0 0 {_f(l1)}" size="{_f(r1)}"
              contype="1" conaffinity="0" rgba="0.9 0.6 0.1 1"/>
        <body name="forearm" pos="0 0 {_f(l1)}">
          {joint("phi", "0 1 0")}
          <inertial pos="{_f(l2 / 2)} 0 0" mass="{_f(m2)}" diaginertia="{_v(i2)}"/>
          <geom name="forearm" type="capsule" fromto="0 0 0 {_f(l2)} 0 0" size="{_f(r2)}"
                contype="1" conaffinity="0" rgba="0.9 0.6 0.1 1"/>
          <site name="end_effector" pos="{_f(l2)} 0 0" size="0.01"/>
        </body>
      </body>
    </body>
{chr(10).join(obs)}
  </worldbody>
  <actuator>
{acts}
  </actuator>
</mujoco>
"""


# -- initial states ------------------------------------------------------------------------


@dataclass(frozen=True)
class EdroInitialSpec:
    """Distribution of the true initial state: a centre state plus an optional uniform box.

    Attributes
    ----------
    state : tuple of 6 floats
        Centre ``[alpha, alpha_dot, delta, delta_dot, phi, phi_dot]`` (rad, rad/s); the zero
        pose at rest by default. ``make_plant`` puts the demonstration's start here for
        ``episode.initial.kind: demo_start``.
    spread : tuple of 6 floats or None
        Half-widths of a uniform offset per dimension; None = always exactly ``state``.
    """

    state: tuple[float, ...] = (0.0,) * 6
    spread: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        s = tuple(float(v) for v in self.state)
        if len(s) != 6 or not all(math.isfinite(v) for v in s):
            raise InputError(f"initial state must be 6 finite numbers, got {self.state!r}")
        object.__setattr__(self, "state", s)
        if self.spread is not None:
            w = tuple(float(v) for v in self.spread)
            if len(w) != 6 or not all(math.isfinite(v) and v >= 0 for v in w):
                raise InputError(f"initial spread must be 6 numbers >= 0, got {self.spread!r}")
            object.__setattr__(self, "spread", w)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """Draw one true state, shape (6,)."""
        s = np.array(self.state)
        if self.spread is None:
            return s
        w = np.array(self.spread)
        return s + rng.uniform(-w, w)


# -- the plant -----------------------------------------------------------------------------


def _limits3(value: float | Sequence[float], name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite, got {value!r}")
    return arr


class EdroArm:
    """The EdRo arm's base, shoulder and elbow, simulated with MuJoCo (RK4).

    State ``[alpha, alpha_dot, delta, delta_dot, phi, phi_dot]``: joint angles in rad
    (not periodic: the joints have limits well inside (-pi, pi), and alpha too is kept
    unwrapped) and joint velocities in rad/s, *measured* as the real arm does
    (:class:`EdroSensor`: angles from the encoder model, velocities by differencing
    successive measured angles over ``Ts``, optionally filtered, optionally delayed).
    Input ``[u_alpha, u_delta, u_phi]``: motor voltages, V, clipped to [u_low, u_high]
    (+-12 V supply by default; ``info["saturated"]`` says when). Sampling period ``Ts``, s.

    Parameters
    ----------
    params : EdroParams, optional
        Physical parameters (assumptions; see :class:`EdroParams`).
    Ts : float
        Sampling period, s.
    substeps : int
        RK4 steps per period (timestep = Ts / substeps; 10 gives 5 ms).
    u_low, u_high : float or sequence of 3 floats
        Voltage limits, V.
    encoder_counts : int or None
        Encoder resolution, counts per joint revolution; None = no quantisation.
    noise_std : sequence of 3 floats or None
        Standard deviation of additive Gaussian noise on each measured angle, rad.
    delay_samples : int
        Measurement delay, sampling periods (see :class:`EdroSensor`).
    velocity_filter_s : float or None
        Time constant of the velocity low-pass, s; None = raw differences.
    joint_limits : JointLimits, optional
        Joint ranges (mechanical stops when ``joint_stops``).
    joint_stops : bool
        Model the limits as stops (MuJoCo joint-limit constraints).
    obstacles : sequence of Obstacle
        Boxes that appear during each episode; each is checked with :func:`check_obstacle`.
    initial : EdroInitialSpec or callable ``rng -> state (6,)``, optional
        Distribution of the true initial state when ``reset`` gets no ``state``
        (default: the zero pose at rest).

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The MuJoCo model and its simulation data (read them; do not step them directly).
    xml : str
        The generated MJCF.
    """

    state_names: tuple[str, ...] = EDRO_STATE_NAMES
    units: tuple[str, ...] = EDRO_STATE_UNITS
    input_names: tuple[str, ...] = EDRO_INPUT_NAMES
    input_units: tuple[str, ...] = ("V", "V", "V")
    n_state: int = 6
    n_input: int = 3

    def __init__(
        self,
        params: EdroParams | None = None,
        *,
        Ts: float = 0.05,
        substeps: int = 10,
        u_low: float | Sequence[float] = -12.0,
        u_high: float | Sequence[float] = 12.0,
        encoder_counts: int | None = None,
        noise_std: Sequence[float] | None = None,
        delay_samples: int = 0,
        velocity_filter_s: float | None = None,
        joint_limits: JointLimits | None = None,
        joint_stops: bool = True,
        obstacles: Sequence[Obstacle] = (),
        initial: EdroInitialSpec | Callable[[np.random.Generator], np.ndarray] | None = None,
        rig: RigConfig | None = None,
    ) -> None:
        import mujoco  # imported here: loading the config must not pay for MuJoCo

        self._mj = mujoco
        self.params = _params(params)
        if not (isinstance(Ts, int | float) and math.isfinite(Ts) and Ts > 0):
            raise InputError(f"Ts must be a positive number of seconds, got {Ts!r}")
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise InputError(f"substeps must be a positive integer, got {substeps!r}")
        self.Ts = float(Ts)
        self.substeps = int(substeps)
        self.timestep = self.Ts / self.substeps
        self.u_low = _limits3(u_low, "u_low")
        self.u_high = _limits3(u_high, "u_high")
        if not np.all(self.u_low < self.u_high):
            raise InputError(
                f"input limits must satisfy u_low < u_high, got {self.u_low}, {self.u_high}"
            )
        self.periodic = np.zeros(6, dtype=bool)
        self.rig = RigConfig() if rig is None else rig
        self.sensor = EdroSensor(
            self.Ts,
            encoder_counts=encoder_counts,
            noise_std=noise_std,
            delay_samples=delay_samples,
            velocity_filter_s=velocity_filter_s,
            backlash=per_item(self.rig.backlash_rad, 3, "plant.rig.backlash_rad"),
        )
        self.encoder_counts = self.sensor.encoder_counts
        self.noise_std: np.ndarray | None = self.sensor.noise_std
        self.joint_limits = joint_limits if joint_limits is not None else JointLimits()
        self.joint_stops = bool(joint_stops)
        self.obstacles: tuple[Obstacle, ...] = tuple(obstacles)
        for i, o in enumerate(self.obstacles):
            if not isinstance(o, Obstacle):
                raise InputError(f"obstacles[{i}] must be an Obstacle, got {type(o).__name__}")
            check_obstacle(o, self.params, f"obstacle {i}")
        if initial is None:
            initial = EdroInitialSpec()
        if not (isinstance(initial, EdroInitialSpec) or callable(initial)):
            raise InputError(f"initial must be an EdroInitialSpec or a callable, got {initial!r}")
        self.initial = initial

        if self.rig.static_friction is not None:
            raise InputError("the arm models dry friction as one torque (coulomb_friction)")
        self._input = InputStage(self.rig, self.u_low, self.u_high)
        dry = per_item(self.rig.coulomb_friction, 3, "plant.rig.coulomb_friction")
        self._jitter = self.rig.jitter_std or 0.0
        self._jrng = np.random.default_rng()
        self.xml = edro_mjcf(
            self.params,
            timestep=self.timestep,
            joint_limits=self.joint_limits,
            joint_stops=self.joint_stops,
            obstacles=self.obstacles,
            u_low=self.u_low,
            u_high=self.u_high,
            frictionloss=None if dry is None else tuple(dry),
        )
        try:
            self.model = mujoco.MjModel.from_xml_string(self.xml)
        except ValueError as exc:  # pragma: no cover - the generator emits valid MJCF
            raise PlantError(f"MuJoCo rejected the generated EdRo model: {exc}") from None
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        m = self.model
        self._arm_geoms = frozenset(
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("upper_arm", "forearm")
        )
        self._obs_geoms = [
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"obstacle_{i}")
            for i in range(len(self.obstacles))
        ]
        self._obs_geom_set = frozenset(self._obs_geoms)
        self._ee_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        self._contact_bit = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self._f6 = np.zeros(6)
        self._rng = np.random.default_rng()
        self.sensor.seed(self._rng)
        self._active = [False] * len(self.obstacles)
        self._k = 0
        self._ready = False
        self._set_contacts()

    # -- Gymnasium-like interface ---------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, state: np.ndarray | Sequence[float] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode at time 0, obstacles not yet appeared (unless at 0 s).

        Parameters
        ----------
        seed : int, optional
            Reseeds the plant's generator (initial state and sensor noise). None keeps it.
        state : array_like, shape (6,), optional
            True initial state ``[alpha, alpha_dot, delta, delta_dot, phi, phi_dot]``;
            drawn from ``initial`` when omitted.

        Returns
        -------
        state : ndarray, shape (6,)
            The measured initial state. The sensor's past (previous reading, filter, delay
            line) is taken as that of the arm moving at the initial velocity before, so the
            measured state matches the true one when the sensor model is off.
        info : dict
            ``true_state`` (6,), ``saturated`` (False), ``contact_force`` (N),
            ``obstacles_active`` (tuple of bool), ``t`` (0.0).
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            self._jrng = np.random.default_rng([seed, 1])  # its own stream: noise unchanged
            self.sensor.seed(self._rng)
        if state is None:
            state = (
                self.initial.sample(self._rng)
                if isinstance(self.initial, EdroInitialSpec)
                else self.initial(self._rng)
            )
        s = np.asarray(state, dtype=float)
        if s.shape != (6,) or not np.all(np.isfinite(s)):
            raise InputError(
                "initial state must be 6 finite numbers "
                f"[alpha, alpha_dot, delta, delta_dot, phi, phi_dot], got {state!r}"
            )
        mj, d = self._mj, self.data
        mj.mj_resetData(self.model, d)
        d.qpos[:] = s[_ANGLES]
        d.qvel[:] = s[_ANGLES + 1]
        self._k = 0
        self._active = [False] * len(self.obstacles)
        self._set_contacts()
        mj.mj_forward(self.model, d)
        self._update_obstacles()
        self._ready = True
        measured = self.sensor.reset(d.qpos, d.qvel)
        return measured, {
            "true_state": self.true_state,
            "saturated": False,
            "contact_force": self._contact_force() if any(self._active) else 0.0,
            "obstacles_active": tuple(self._active),
            "t": 0.0,
        }

    def step(self, u: np.ndarray | Sequence[float]) -> tuple[np.ndarray, dict[str, Any]]:
        """Hold the voltages ``u`` for one period ``Ts``; return the measured state.

        Parameters
        ----------
        u : array_like, shape (3,)
            ``[u_alpha, u_delta, u_phi]``, V; clipped to [u_low, u_high].

        Returns
        -------
        state : ndarray, shape (6,)
            Measured state at the end of the period.
        info : dict
            ``saturated`` (bool), ``u`` (ndarray (3,), the voltages applied, V),
            ``contact_force`` (float, total normal force of the obstacles on the arm at the
            end of the period, N), ``contact_force_peak`` (float, largest over the
            substeps, N), ``in_contact`` (bool), ``obstacles_active`` (tuple of bool),
            ``t`` (time since reset at the end of the period, s).
        """
        if not self._ready:
            raise PlantError("EdroArm.step() called before reset(); call reset() first")
        arr = np.asarray(u, dtype=float)
        if arr.size != 3:
            raise InputError(
                f"u must be 3 voltages [u_alpha, u_delta, u_phi] (shape (3,)), got shape "
                f"{arr.shape}"
            )
        arr = arr.reshape(3)
        if not np.all(np.isfinite(arr)):
            raise InputError(f"u must be finite, got {arr}; the controller produced no voltage")
        ua = np.minimum(np.maximum(arr, self.u_low), self.u_high)
        saturated = bool(np.any(ua != arr))
        if self._input.active:
            ua = self._input(ua)
        mj, m, d = self._mj, self.model, self.data
        if self._jitter:
            m.opt.timestep = self.timestep * jitter_factor(self._jrng, self._jitter)
        d.ctrl[:] = ua
        peak = 0.0
        if any(self._active):
            for _ in range(self.substeps):
                mj.mj_step(m, d)
                f = self._contact_force()
                if f > peak:
                    peak = f
        else:
            mj.mj_step(m, d, self.substeps)
        self._k += 1
        t = self._k * self.Ts
        if not np.all(np.isfinite(d.qpos)) or not np.all(np.isfinite(d.qvel)):
            raise PlantError(f"the EdRo simulation diverged at t = {t:.3f} s (non-finite state)")
        force = 0.0
        if self.obstacles:
            if not all(self._active):
                self._update_obstacles()
            if any(self._active):
                mj.mj_forward(m, d)
                force = self._contact_force()
                peak = max(peak, force)
        return self.sensor.measure(d.qpos), {
            "saturated": saturated,
            "u": ua,
            "contact_force": force,
            "contact_force_peak": peak,
            "in_contact": peak > 0.0,
            "obstacles_active": tuple(self._active),
            "t": t,
        }

    # -- state access ---------------------------------------------------------------------

    @property
    def true_state(self) -> np.ndarray:
        """The exact state ``[alpha, alpha_dot, delta, delta_dot, phi, phi_dot]``, shape (6,)."""
        s = np.empty(6)
        s[_ANGLES] = self.data.qpos
        s[_ANGLES + 1] = self.data.qvel
        return s

    @property
    def time(self) -> float:
        """Time since the last reset, s."""
        return self._k * self.Ts

    @property
    def obstacles_active(self) -> tuple[bool, ...]:
        """Whether each obstacle has appeared in this episode."""
        return tuple(self._active)

    def end_effector(self, q: np.ndarray | Sequence[float] | None = None) -> np.ndarray:
        """End-effector position, m: of the true state when ``q`` is None, else of ``q``
        (joint angles, shape (3,) or (n, 3)); see :func:`end_effector`."""
        if q is None:
            return end_effector(self.data.qpos, self.params)
        return end_effector(q, self.params)

    def holding_voltage(self, q: np.ndarray | Sequence[float] | None = None) -> np.ndarray:
        """Voltages that hold the arm at rest against gravity at joint angles ``q``.

        Parameters
        ----------
        q : array_like, shape (3,), optional
            ``[alpha, delta, phi]``, rad; the current true angles when omitted.

        Returns
        -------
        ndarray, shape (3,)
            V (alpha's is 0: gravity has no torque about the vertical axis).
        """
        q = self.data.qpos if q is None else _angles(q)
        if q.shape != (3,):
            raise InputError(f"q must have shape (3,), got {q.shape}")
        sd = self._scratch
        sd.qpos[:] = q
        sd.qvel[:] = 0.0
        self._mj.mj_forward(self.model, sd)  # at rest qfrc_bias is the gravity torque
        return sd.qfrc_bias.copy() / self.params.gain

    # -- internals ------------------------------------------------------------------------

    def _set_contacts(self) -> None:
        m = self.model
        for gid, on in zip(self._obs_geoms, self._active, strict=True):
            m.geom_conaffinity[gid] = 1 if on else 0
            m.geom_rgba[gid, 3] = 0.8 if on else 0.15
        if any(self._active):
            m.opt.disableflags &= ~self._contact_bit
        else:
            m.opt.disableflags |= self._contact_bit

    def _update_obstacles(self) -> None:
        """Switch on the obstacles whose time has come, unless the arm is inside them."""
        t = self._k * self.Ts + 1e-9
        due = [
            i for i, o in enumerate(self.obstacles) if not self._active[i] and o.appear_at_s <= t
        ]
        if not due:
            return
        q = np.array(self.data.qpos)
        for i in due:
            # MuJoCo's box-capsule test can miss a capsule that runs right through a box, so
            # the overlap is decided geometrically: each link is a capsule around a segment.
            if arm_box_clearance(q, self.obstacles[i], self.params) > 0.0:
                self._active[i] = True
        self._set_contacts()

    def _contact_force(self) -> float:
        """Total normal force between the arm's links and the obstacles, N (data.contact)."""
        d = self.data
        total = 0.0
        arm, obs = self._arm_geoms, self._obs_geom_set
        for c in range(d.ncon):
            con = d.contact[c]
            g1, g2 = con.geom1, con.geom2
            if (g1 in arm and g2 in obs) or (g2 in arm and g1 in obs):
                self._mj.mj_contactForce(self.model, d, c, self._f6)
                total += self._f6[0]
        return float(total)
