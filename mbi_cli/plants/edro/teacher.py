"""A simulated kinesthetic teacher for the EdRo arm: a hand guiding the end effector.

In the paper the behaviour is demonstrated "by manually moving the end-effector along the
path (approximately three times during about 10 seconds)" with the motors passive, and only
the joint states are recorded. Here the hand is an ideal position source: it moves the end
effector along a closed path in 3-D; the joint angles follow by inverse kinematics (one
elbow branch throughout, so they are smooth and, after a whole number of loops, back where
they started). The recorded state passes through the arm's sensor model exactly as the
plant's does (:class:`~mbi_cli.plants.edro.sim.EdroSensor`: encoder quantisation and noise,
velocities by differencing successive readings over ``Ts``, optional velocity filter and
measurement delay). No actions are recorded.

The hand starts at rest and speeds up smoothly over ``ramp_s`` seconds (a cubic smoothstep
in speed), then keeps a constant speed along the path parameter; the recording stops after
exactly ``loops`` loops, with the hand still moving, so the last sample is at the start
point again and the demonstrated dynamics close on themselves (the reference model then
keeps cycling). Before t = 0 the hand was at rest, so the first measured velocity is 0.

Three kinds of path (all lengths in m, in the world frame of :mod:`mbi_cli.plants.edro.sim`):

- ``tilted_loop``: an ellipse ``c + a cos(s) e1 + b sin(s) e2`` with ``e1`` the world y
  axis (sideways for the arm at alpha = 0) and ``e2 = (cos tau, 0, sin tau)``, the forward
  direction tilted up by ``tilt_deg``; it exercises all three joints.
- ``circle``: a horizontal circle ``c + r (cos s e1 + sin s e2)`` with tau = 0.
- ``waypoints`` (:class:`WaypointPath`): any closed path, a periodic cubic spline through a
  list of end-effector points, traversed at constant speed (s proportional to arc length);
  it may cross itself (a figure-eight).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np

from mbi_cli.core.demo import Demo
from mbi_cli.errors import InputError
from mbi_cli.plants.edro.sim import (
    JOINT_NAMES,
    EdroParams,
    EdroSensor,
    JointLimits,
    check_joint_limits,
    end_effector,
    inverse_kinematics,
)

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = [
    "EdroPath",
    "HandPath",
    "WaypointPath",
    "check_waypoints",
    "demo_end_effector_path",
    "edro_path_from_config",
    "edro_teacher_start",
    "hand_phase",
    "record_edro_demos",
]

SOURCE = "sim-teacher:edro-kinesthetic"


@dataclass(frozen=True)
class EdroPath:
    """A closed end-effector path, parameterised by an angle s (one loop per 2 pi).

    Attributes
    ----------
    kind : {"tilted_loop", "circle"}
        Label of the path (also the demos' ``direction``).
    center : (float, float, float)
        Centre, m.
    radii : (float, float)
        Semi-axes along ``e1`` (sideways, world y) and ``e2`` (forward, tilted), m.
    tilt_deg : float
        Tilt of ``e2`` above the horizontal, degrees (0 = horizontal path).
    """

    kind: str
    center: tuple[float, float, float]
    radii: tuple[float, float]
    tilt_deg: float = 0.0

    def __post_init__(self) -> None:
        c = tuple(float(v) for v in self.center)
        r = tuple(float(v) for v in self.radii)
        if len(c) != 3 or not all(math.isfinite(v) for v in c):
            raise InputError(f"EdroPath.center must be 3 finite numbers, got {self.center!r}")
        if len(r) != 2 or not all(math.isfinite(v) and v > 0 for v in r):
            raise InputError(f"EdroPath.radii must be 2 numbers > 0, got {self.radii!r}")
        if not math.isfinite(self.tilt_deg):
            raise InputError(f"EdroPath.tilt_deg must be finite, got {self.tilt_deg!r}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radii", r)

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The unit vectors ``e1`` and ``e2`` of the path's plane, each shape (3,)."""
        tau = math.radians(self.tilt_deg)
        return np.array([0.0, 1.0, 0.0]), np.array([math.cos(tau), 0.0, math.sin(tau)])

    def point(self, s: np.ndarray | float) -> np.ndarray:
        """Points of the path at parameters ``s`` (rad), shape ``np.shape(s) + (3,)``, m."""
        s = np.asarray(s, dtype=float)
        e1, e2 = self.axes
        a, b = self.radii
        return (
            np.asarray(self.center)
            + (a * np.cos(s))[..., None] * e1
            + (b * np.sin(s))[..., None] * e2
        )

    def sample(self, n: int = 720) -> np.ndarray:
        """``n`` points evenly spaced in s over one loop, shape (n, 3), m."""
        return self.point(np.linspace(0.0, 2.0 * math.pi, n, endpoint=False))


class HandPath(Protocol):
    """What the teacher needs of a closed path: a label and its points, one loop per 2 pi."""

    kind: str

    def point(self, s: np.ndarray | float) -> np.ndarray:
        """Points at parameters ``s`` (rad), shape ``np.shape(s) + (3,)``, m."""
        ...

    def sample(self, n: int = 720) -> np.ndarray:
        """``n`` points evenly spaced in s over one loop, shape (n, 3), m."""
        ...


#: Table points per spline segment for the arc-length parameterisation and the checks.
_PER_SEGMENT = 256


@dataclass(frozen=True)
class WaypointPath:
    """A closed path through end-effector waypoints: a periodic cubic spline, constant speed.

    The spline interpolates the points in order and back to the first, with continuous
    position, tangent and curvature everywhere (also at the first point). Knots are spaced
    by chord length (it overshoots less than uniform knots); the path parameter s is then
    made proportional to arc length (s / 2 pi = the fraction of the loop's length travelled),
    so the hand moves at constant speed along the path after its ramp. The path may cross
    itself.

    Attributes
    ----------
    points : tuple of (float, float, float)
        The waypoints, m, at least 3 distinct consecutive ones; s = 0 is the first. A last
        point equal to the first (an explicitly closed list) is dropped.
    kind : str
        Label of the path (the demos' ``direction``), "waypoints".
    """

    points: tuple[tuple[float, float, float], ...]
    kind: str = "waypoints"
    _knots: np.ndarray = field(init=False, repr=False, compare=False)
    _u: np.ndarray = field(init=False, repr=False, compare=False)
    _ell: np.ndarray = field(init=False, repr=False, compare=False)
    _spline: object = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        try:
            P = np.asarray(self.points, dtype=float)
        except (TypeError, ValueError):
            raise InputError("waypoints must be a list of [x, y, z] points (m)") from None
        if P.ndim != 2 or P.shape[1] != 3:
            raise InputError(f"waypoints must be a list of [x, y, z] points, got shape {P.shape}")
        if not np.all(np.isfinite(P)):
            i = int(np.flatnonzero(~np.isfinite(P).all(axis=1))[0])
            raise InputError(f"waypoint {i} {P[i].tolist()} is not finite")
        if len(P) > 3 and np.allclose(P[-1], P[0], rtol=0.0, atol=1e-9):
            P = P[:-1]  # an explicitly closed list: the spline closes it anyway
        if len(P) < 3:
            raise InputError(
                f"a closed path needs at least 3 waypoints, got {len(P)}; the spline returns "
                "from the last to the first by itself"
            )
        closed = np.vstack([P, P[:1]])
        chord = np.linalg.norm(np.diff(closed, axis=0), axis=1)
        if np.any(chord < 1e-4):
            i = int(np.argmax(chord < 1e-4))
            raise InputError(
                f"waypoints {i} and {(i + 1) % len(P)} coincide ({P[i].tolist()}, less than "
                "0.1 mm apart); remove one"
            )
        knots = np.concatenate([[0.0], np.cumsum(chord)])
        spline = CubicSpline(knots, closed, bc_type="periodic")
        u = np.linspace(0.0, knots[-1], _PER_SEGMENT * len(P) + 1)
        ell = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(spline(u), axis=0), axis=1))])
        object.__setattr__(self, "points", tuple(tuple(float(v) for v in p) for p in P))
        object.__setattr__(self, "_knots", knots)
        object.__setattr__(self, "_u", u)
        object.__setattr__(self, "_ell", ell)
        object.__setattr__(self, "_spline", spline)

    @property
    def length(self) -> float:
        """Length of one loop, m."""
        return float(self._ell[-1])

    @property
    def center(self) -> tuple[float, float, float]:
        """Mean of the waypoints, m."""
        return tuple(np.mean(self.points, axis=0).tolist())

    def _param(self, s: np.ndarray | float) -> np.ndarray:
        """Spline parameter (chord-length knots) at path parameters ``s``."""
        frac = np.mod(np.asarray(s, dtype=float) / (2.0 * math.pi), 1.0)
        return np.interp(frac * self._ell[-1], self._ell, self._u)

    def point(self, s: np.ndarray | float) -> np.ndarray:
        """Points of the path at parameters ``s`` (rad; 2 pi per loop, proportional to arc
        length), shape ``np.shape(s) + (3,)``, m."""
        return np.asarray(self._spline(self._param(s)))

    def sample(self, n: int = 720) -> np.ndarray:
        """``n`` points evenly spaced along the path over one loop, shape (n, 3), m."""
        return self.point(np.linspace(0.0, 2.0 * math.pi, n, endpoint=False))

    def waypoint_s(self) -> np.ndarray:
        """The path parameter of each waypoint, shape (n_points,), rad in [0, 2 pi)."""
        ell = np.interp(self._knots[:-1], self._u, self._ell)
        return 2.0 * math.pi * ell / self._ell[-1]

    def segment(self, s: np.ndarray | float) -> np.ndarray:
        """Index i of the spline segment (waypoint i to i + 1) holding each ``s``."""
        u = self._param(s)
        return np.clip(np.searchsorted(self._knots, u, side="right") - 1, 0, len(self.points) - 1)

    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """The spline at its table points: ``(points (m, 3), segment index (m,))``."""
        u = self._u[:-1]
        seg = np.clip(np.searchsorted(self._knots, u, side="right") - 1, 0, len(self.points) - 1)
        return np.asarray(self._spline(u)), seg


def check_waypoints(
    path: WaypointPath,
    params: EdroParams | None = None,
    elbow: Literal["up", "down"] = "up",
    joint_limits: JointLimits | None = None,
    *,
    where: str = "waypoints",
    min_radius: float = 0.02,
) -> None:
    """Raise :class:`InputError` naming the waypoint (or the stretch between two) where the
    path leaves the arm's workspace or its joint limits.

    Checked first at each waypoint, then along the spline between them (a cubic spline can
    overshoot its points): the distance from the shoulder within ``[|L1 - L2|, L1 + L2]``,
    the horizontal distance from the base's yaw axis at least ``min_radius`` (alpha is
    undefined on the axis and turns fast near it), and the joint angles of the chosen elbow
    branch within ``joint_limits``.

    Parameters
    ----------
    path : WaypointPath
    params : EdroParams, optional
    elbow : {"up", "down"}
    joint_limits : JointLimits, optional
    where : str
        Prefix of the message, e.g. ``"teacher.path.waypoints.points"``.
    min_radius : float
        Smallest allowed distance from the yaw axis, m.
    """
    prm = params if params is not None else EdroParams()
    lim = (joint_limits if joint_limits is not None else JointLimits()).as_array()
    l1, l2 = prm.upper_arm_length, prm.forearm_length
    lo_r, hi_r = abs(l1 - l2), l1 + l2
    n = len(path.points)

    def first_problem(P: np.ndarray) -> tuple[int, str] | None:
        """The first point of ``P`` (m, 3) that is wrong, and why (phrased to follow "is")."""
        dist = np.linalg.norm(P - prm.shoulder, axis=1)
        bad = (dist < lo_r - 1e-12) | (dist > hi_r + 1e-12)
        if bad.any():
            i = int(np.argmax(bad))
            return i, (
                f"out of reach: it is {dist[i]:.4f} m from the shoulder at "
                f"{prm.shoulder.tolist()}, the arm reaches {lo_r:.4f} to {hi_r:.4f} m"
            )
        r = np.hypot(P[:, 0], P[:, 1])
        if (r < min_radius).any():
            i = int(np.argmax(r < min_radius))
            return i, (
                f"too close to the base's yaw axis: {r[i]:.4f} m from it (at least "
                f"{min_radius:g} m; the base would have to turn abruptly there)"
            )
        q = inverse_kinematics(P, prm, elbow)
        out = (q < lim[:, 0]) | (q > lim[:, 1])
        if out.any():
            i = int(np.argmax(out.any(axis=1)))
            j = int(np.argmax(out[i]))
            return i, (
                f"outside the joint limits: joint {JOINT_NAMES[j]} would be {q[i, j]:.4f} rad, "
                f"outside [{lim[j, 0]:g}, {lim[j, 1]:g}] (elbow {elbow})"
            )
        return None

    waypoints = np.asarray(path.points)
    found = first_problem(waypoints)
    if found is not None:
        i, why = found
        raise InputError(f"{where}: waypoint {i} {np.round(waypoints[i], 4).tolist()} is {why}")
    pts, seg = path.dense()
    found = first_problem(pts)
    if found is not None:
        k, why = found
        i = int(seg[k])
        raise InputError(
            f"{where}: between waypoints {i} and {(i + 1) % n} the spline passes "
            f"{np.round(pts[k], 4).tolist()}, which is {why}; move those waypoints or add one "
            "between them"
        )


def hand_phase(t: np.ndarray, duration: float, loops: float, ramp_s: float) -> np.ndarray:
    """The hand's path parameter s(t), rad: at rest before 0, smooth start, constant speed.

    Speed ``w0 * sigma(t / ramp_s)`` with ``sigma(x) = 3 x^2 - 2 x^3`` on [0, 1] (1 after),
    and ``w0 = 2 pi loops / (duration - ramp_s / 2)`` so that s(duration) = 2 pi loops.

    Parameters
    ----------
    t : ndarray, any shape
        Times, s.
    duration, loops, ramp_s : float
        Demo length s (> ramp_s / 2), loops (> 0), ramp time s (>= 0).

    Returns
    -------
    ndarray, shape of ``t``
    """
    t = np.asarray(t, dtype=float)
    if not (duration > 0 and loops > 0 and 0 <= ramp_s < 2 * duration):
        raise InputError(
            f"hand_phase needs duration > 0, loops > 0 and 0 <= ramp_s < 2 duration, got "
            f"{duration}, {loops}, {ramp_s}"
        )
    w0 = 2.0 * math.pi * loops / (duration - 0.5 * ramp_s)
    if ramp_s == 0:
        return w0 * np.maximum(t, 0.0)
    x = np.clip(t / ramp_s, 0.0, 1.0)
    ramp = ramp_s * (x**3 - 0.5 * x**4)  # integral of sigma over [0, x], times ramp_s
    return w0 * np.where(t < ramp_s, ramp, 0.5 * ramp_s + (t - ramp_s))


def record_edro_demos(
    params: EdroParams | None = None,
    Ts: float = 0.05,
    path: HandPath | None = None,
    *,
    duration: float = 10.0,
    loops: float = 3.0,
    ramp_s: float = 0.5,
    elbow: Literal["up", "down"] = "up",
    joint_limits: JointLimits | None = None,
    encoder_counts: int | None = None,
    noise_std: Sequence[float] | None = None,
    seed: int = 0,
    max_step_rad: float = 0.5,
    delay_samples: int = 0,
    velocity_filter_s: float | None = None,
) -> list[Demo]:
    """Record the hand guiding the end effector ``loops`` times around ``path``.

    Parameters
    ----------
    params : EdroParams, optional
        The arm (its geometry is what matters here).
    Ts : float
        Sampling period, s.
    path : EdroPath or WaypointPath (any :class:`HandPath`), optional
        Default: the tilted loop of ``configs/edro.yaml``. A :class:`WaypointPath` is first
        checked with :func:`check_waypoints` (errors name the waypoint).
    duration : float
        Demo length, s: ``floor(duration / Ts)`` transitions (10 s at 0.05 s: 201 states,
        200 transitions, the paper's ~200 samples).
    loops, ramp_s : float
        Number of loops (a whole number closes the demo on its start) and the hand's
        speed-up time, s (see :func:`hand_phase`).
    elbow : {"up", "down"}
        Inverse-kinematics branch.
    joint_limits : JointLimits, optional
        Every demonstrated angle must lie within them.
    encoder_counts, noise_std, delay_samples, velocity_filter_s
        Sensor model (:class:`~mbi_cli.plants.edro.sim.EdroSensor`, as the plant's).
    seed : int
        Seeds the sensor noise.
    max_step_rad : float
        Largest joint change allowed between two samples, rad (guards against a path that
        passes the yaw axis, where alpha would jump).

    Returns
    -------
    list of Demo
        One demo, ``state`` of shape (n, 6)
        ``[alpha, alpha_dot, delta, delta_dot, phi, phi_dot]`` (rad, rad/s),
        ``t = Ts * arange(n)``, ``direction`` = the path's kind.

    Raises
    ------
    InputError
        The path leaves the arm's reach or the joint limits, or makes a joint jump.
    """
    prm = params if params is not None else EdroParams()
    if path is None:
        path = EdroPath("tilted_loop", (0.28, 0.0, 0.30), (0.12, 0.10), 30.0)
    if not (isinstance(Ts, int | float) and Ts > 0):
        raise InputError(f"Ts must be a positive number of seconds, got {Ts!r}")
    n = int(math.floor(duration / Ts + 1e-9))
    if n < 2:
        raise InputError(f"duration {duration} s gives fewer than 2 periods of {Ts} s")
    sensor = EdroSensor(
        Ts,
        encoder_counts=encoder_counts,
        noise_std=noise_std,
        delay_samples=delay_samples,
        velocity_filter_s=velocity_filter_s,
    )
    where = f"teacher path {path.kind!r}"
    if isinstance(path, WaypointPath):
        check_waypoints(path, prm, elbow, joint_limits, where=where)
    t = Ts * np.arange(-1, n + 1)  # one sample before 0: the hand at rest
    s = hand_phase(t, n * Ts, loops, ramp_s)
    q = inverse_kinematics(path.point(s), prm, elbow, where=where)
    jumps = np.abs(np.diff(q, axis=0)).max(axis=0)
    if np.any(jumps > max_step_rad):
        j = int(np.argmax(jumps))
        raise InputError(
            f"{where}: joint {('alpha', 'delta', 'phi')[j]} jumps {jumps[j]:.3f} rad between "
            f"two samples (the path passes too close to the base's axis or moves too fast)"
        )
    check_joint_limits(q[1:], joint_limits, where)
    sensor.seed(np.random.default_rng(seed))
    state = sensor.measure_trajectory(q[1:])  # at rest before 0
    return [
        Demo(
            t=Ts * np.arange(n + 1),
            state=state,
            direction=path.kind,
            source=f"{SOURCE}-{path.kind}",
        )
    ]


def demo_end_effector_path(demo: Demo, params: EdroParams | None = None) -> np.ndarray:
    """End-effector positions along a demonstration (or any arm state trajectory).

    Parameters
    ----------
    demo : Demo or ndarray of shape (n, 6)
        Arm states ``[alpha, alpha_dot, delta, delta_dot, phi, phi_dot]``.
    params : EdroParams, optional

    Returns
    -------
    ndarray, shape (n, 3)
        ``[x, y, z]``, m.
    """
    state = np.asarray(demo.state if isinstance(demo, Demo) else demo, dtype=float)
    if state.ndim != 2 or state.shape[1] != 6:
        raise InputError(
            f"expected arm states of shape (n, 6) [alpha, alpha_dot, delta, delta_dot, phi, "
            f"phi_dot], got {state.shape}"
        )
    return end_effector(state[:, 0::2], params)


# -- config glue ---------------------------------------------------------------------------


def edro_path_from_config(config: Config) -> EdroPath | WaypointPath:
    """The path selected by ``teacher.path`` of a config (:class:`EdroPath` or, for
    ``kind: waypoints``, :class:`WaypointPath`)."""
    p = config.teacher.path
    if p.kind == "waypoints":
        return WaypointPath(p.waypoints.points)
    if p.kind == "circle":
        c = p.circle
        return EdroPath("circle", c.center, (c.radius, c.radius), 0.0)
    lp = p.tilted_loop
    return EdroPath("tilted_loop", lp.center, lp.radii, lp.tilt_deg)


def edro_teacher_start(config: Config) -> np.ndarray:
    """The demonstration's first true state at rest, shape (6,): the joint angles of the
    path's start point (inverse kinematics), velocities 0."""
    path = edro_path_from_config(config)
    q = inverse_kinematics(
        path.point(0.0), config.plant.params, config.teacher.path.elbow, where="teacher.path"
    )
    out = np.zeros(6)
    out[0::2] = q
    return out
