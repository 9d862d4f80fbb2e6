"""A simulated kinesthetic teacher for the EdRo arm: a hand guiding the end effector.

In the paper the behaviour is demonstrated "by manually moving the end-effector along the
path (approximately three times during about 10 seconds)" with the motors passive, and only
the joint states are recorded. Here the hand is an ideal position source: it moves the end
effector along a closed path in 3-D; the joint angles follow by inverse kinematics (one
elbow branch throughout, so they are smooth and, after a whole number of loops, back where
they started). The recorded state passes through the arm's sensor model exactly as the
plant's does: the angles are read by the encoders (optional quantisation and noise) and the
velocities are differences of successive readings over ``Ts``. No actions are recorded.

The hand starts at rest and speeds up smoothly over ``ramp_s`` seconds (a cubic smoothstep
in speed), then keeps a constant speed along the path parameter; the recording stops after
exactly ``loops`` loops, with the hand still moving, so the last sample is at the start
point again and the demonstrated dynamics close on themselves (the reference model then
keeps cycling). Before t = 0 the hand was at rest, so the first measured velocity is 0.

Two paths (all lengths in m, in the world frame of :mod:`mbi_cli.plants.edro`):

- ``tilted_loop``: an ellipse ``c + a cos(s) e1 + b sin(s) e2`` with ``e1`` the world y
  axis (sideways for the arm at alpha = 0) and ``e2 = (cos tau, 0, sin tau)``, the forward
  direction tilted up by ``tilt_deg``; it exercises all three joints.
- ``circle``: a horizontal circle ``c + r (cos s e1 + sin s e2)`` with tau = 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from mbi_cli.errors import InputError
from mbi_cli.plants.edro import (
    EdroParams,
    JointLimits,
    check_joint_limits,
    end_effector,
    inverse_kinematics,
)
from mbi_cli.teachers.demo import Demo

if TYPE_CHECKING:
    from mbi_cli.config import Config

__all__ = [
    "EdroPath",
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


def _read(q: np.ndarray, rng: np.random.Generator, counts: int | None, std: np.ndarray | None):
    """Encoder readings of the angles ``q`` (n, 3): quantised, then noisy."""
    a = np.array(q, dtype=float)
    if counts is not None:
        step = 2.0 * math.pi / counts
        a = np.round(a / step) * step
    if std is not None:
        a = a + std * rng.standard_normal(a.shape)
    return a


def record_edro_demos(
    params: EdroParams | None = None,
    Ts: float = 0.05,
    path: EdroPath | None = None,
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
) -> list[Demo]:
    """Record the hand guiding the end effector ``loops`` times around ``path``.

    Parameters
    ----------
    params : EdroParams, optional
        The arm (its geometry is what matters here).
    Ts : float
        Sampling period, s.
    path : EdroPath, optional
        Default: the tilted loop of ``configs/edro.yaml``.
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
    encoder_counts, noise_std, seed
        Sensor model (as :class:`~mbi_cli.plants.edro.EdroArm`); ``seed`` seeds the noise.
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
    std = None
    if noise_std is not None:
        std = np.asarray(noise_std, dtype=float)
        if std.shape != (3,) or np.any(~np.isfinite(std)) or np.any(std < 0):
            raise InputError(f"noise_std must be 3 numbers >= 0 (rad), got {noise_std!r}")
        if not np.any(std > 0):
            std = None
    t = Ts * np.arange(-1, n + 1)  # one sample before 0: the sensor's previous reading
    s = hand_phase(t, n * Ts, loops, ramp_s)
    where = f"teacher path {path.kind!r}"
    q = inverse_kinematics(path.point(s), prm, elbow, where=where)
    jumps = np.abs(np.diff(q, axis=0)).max(axis=0)
    if np.any(jumps > max_step_rad):
        j = int(np.argmax(jumps))
        raise InputError(
            f"{where}: joint {('alpha', 'delta', 'phi')[j]} jumps {jumps[j]:.3f} rad between "
            f"two samples (the path passes too close to the base's axis or moves too fast)"
        )
    check_joint_limits(q[1:], joint_limits, where)
    rng = np.random.default_rng(seed)
    qm = _read(q, rng, encoder_counts, std)
    state = np.empty((n + 1, 6))
    state[:, 0::2] = qm[1:]
    state[:, 1::2] = np.diff(qm, axis=0) / Ts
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


def edro_path_from_config(config: Config) -> EdroPath:
    """The :class:`EdroPath` selected by ``teacher.path`` of a config."""
    p = config.teacher.path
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
