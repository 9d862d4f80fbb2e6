"""A time-indexed trajectory tracker: the baseline the paper contrasts imitation with.

It follows the demonstrated joint trajectory as a function of *time*, with PD feedback on
each joint: ``u_j = Kp_j (q_d,j(t+1) - q_j) + Kd_j (qdot_d,j(t+1) - qdot_j)``, clipped to the
input limits. It has no notion of obstacles: when the arm is blocked it keeps pushing toward
where the trajectory says it should be by now. Selected with ``mbi imitate --controller
tracking``; it learns nothing (the inverse model passed through is left untouched).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mbi_cli.core.episode import SATURATED
from mbi_cli.errors import InputError


def position_velocity_pairs(state_names: Sequence[str]) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` of state indices where name j is name i + ``"_dot"``.

    Raises InputError when a position has no velocity (the tracker needs both).
    """
    names = list(state_names)
    pairs = []
    for i, n in enumerate(names):
        if n.endswith("_dot"):
            continue
        if n + "_dot" not in names:
            raise InputError(f"state_names: '{n}' has no velocity '{n}_dot' for the tracker")
        pairs.append((i, names.index(n + "_dot")))
    return pairs


class TrackingController:
    """PD tracking of a demonstrated state trajectory, indexed by time.

    Parameters
    ----------
    trajectory : (n, d) demonstrated states at ``t = i * Ts``; followed cyclically (it is a
        closed path demonstrated several times)
    state_names : the d state names (positions ``x`` with velocities ``x_dot``)
    kp, kd : (n_u,) gains, V/rad and V s/rad, one per position (input j drives position j)
    u_low, u_high : (n_u,) input limits
    """

    def __init__(self, trajectory, state_names, kp, kd, u_low, u_high):
        self.trajectory = np.asarray(trajectory, dtype=float)
        if self.trajectory.ndim != 2 or self.trajectory.shape[0] < 2:
            raise InputError(f"trajectory: expected shape (n >= 2, d), got {self.trajectory.shape}")
        self.pairs = position_velocity_pairs(state_names)
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self.u_low = np.asarray(u_low, dtype=float)
        self.u_high = np.asarray(u_high, dtype=float)
        n_u = len(self.pairs)
        for name, v in (("kp", self.kp), ("kd", self.kd), ("u_low", self.u_low)):
            if v.shape != (n_u,):
                raise InputError(f"{name}: expected {n_u} values (one per joint), got {v.shape}")
        self.pos = np.array([i for i, _ in self.pairs])
        self.vel = np.array([j for _, j in self.pairs])
        self.t = 0

    def reset(self) -> None:
        """Start following the trajectory from its beginning."""
        self.t = 0

    def act(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """``(desired, u, flags)`` for the measured state ``s``; advances the time index."""
        self.t += 1
        desired = self.trajectory[self.t % len(self.trajectory)]
        u = self.kp * (desired[self.pos] - s[self.pos]) + self.kd * (
            desired[self.vel] - s[self.vel]
        )
        u_applied = np.clip(u, self.u_low, self.u_high)
        flags = SATURATED if np.any(u_applied != u) else 0
        return desired.copy(), u_applied, flags
