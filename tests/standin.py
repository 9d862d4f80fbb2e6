"""A tiny 3-joint stand-in for the EdRo arm: three damped double integrators.

For the emulator's edro-legacy tests and benchmarks while the real EdRo simulator is not
available. Each joint obeys ``q_ddot = b u - d q_dot`` (exactly discretised, input held
over the period); the state is ``[q1, q1_dot, q2, q2_dot, q3, q3_dot]`` (rad, rad/s) and
the input one voltage per joint.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from mbi_cli.errors import InputError, PlantError

__all__ = ["JointStandIn"]


class JointStandIn:
    """Three independent damped double integrators (Plant protocol).

    Parameters
    ----------
    Ts : float
        Sampling period, s.
    b : float
        Acceleration per volt, rad/s^2/V.
    d : float
        Damping, 1/s (> 0).
    u_max : float
        Input limit, V (symmetric).
    n_joints : int
    """

    def __init__(
        self, Ts: float = 0.05, *, b: float = 2.0, d: float = 1.0, u_max: float = 12.0,
        n_joints: int = 3,
    ) -> None:  # fmt: skip
        if not (Ts > 0 and d > 0 and u_max > 0 and n_joints >= 1):
            raise InputError("JointStandIn needs Ts > 0, d > 0, u_max > 0, n_joints >= 1")
        self.Ts = float(Ts)
        self.n_joints = int(n_joints)
        self.n_state = 2 * self.n_joints
        self.n_input = self.n_joints
        self.state_names = tuple(
            n for j in range(self.n_joints) for n in (f"q{j + 1}", f"q{j + 1}_dot")
        )
        self.units = ("rad", "rad/s") * self.n_joints
        self.input_names = tuple(f"u{j + 1}" for j in range(self.n_joints))
        self.input_units = ("V",) * self.n_joints
        self.periodic = np.zeros(self.n_state, dtype=bool)
        self.u_low = np.full(self.n_input, -float(u_max))
        self.u_high = np.full(self.n_input, float(u_max))
        e = math.exp(-d * self.Ts)
        # exact zero-order-hold discretisation of [q, w]' = [w, b u - d w]
        self._a = (e, (1 - e) / d)  # w' = e w + b (1-e)/d u
        self._q = ((1 - e) / d, b * (self.Ts - (1 - e) / d) / d)  # q' = q + .. w + .. u
        self._bw = b * (1 - e) / d
        self._s: np.ndarray | None = None

    def reset(
        self, *, seed: int | None = None, state: np.ndarray | Sequence[float] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start at ``state`` (default: all zero)."""
        s = np.zeros(self.n_state) if state is None else np.asarray(state, dtype=float)
        if s.shape != (self.n_state,) or not np.all(np.isfinite(s)):
            raise InputError(f"state must be {self.n_state} finite numbers, got {state!r}")
        self._s = s.copy()
        return self._s.copy(), {"saturated": False}

    def step(self, u: np.ndarray | float) -> tuple[np.ndarray, dict[str, Any]]:
        """Hold ``u`` (V, one per joint, clipped) for one period."""
        if self._s is None:
            raise PlantError("JointStandIn.step() called before reset()")
        arr = np.asarray(u, dtype=float).reshape(-1)
        if arr.shape != (self.n_input,) or np.any(np.isnan(arr)):
            raise InputError(f"u must be {self.n_input} numbers, got {u!r}")
        v = np.clip(arr, self.u_low, self.u_high)
        q, w = self._s[0::2], self._s[1::2]
        q_new = q + self._q[0] * w + self._q[1] * v
        w_new = self._a[0] * w + self._bw * v
        self._s[0::2], self._s[1::2] = q_new, w_new
        return self._s.copy(), {"saturated": bool(np.any(v != arr)), "u": v}
