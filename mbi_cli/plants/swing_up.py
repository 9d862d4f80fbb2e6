"""The swing-up by energy pumping that every pendulum's teacher uses (the paper's DC-motor
pendulum, Gymnasium's Pendulum-v1): one definition, each plant giving its own constants.

For a pendulum ``J alpha'' = mgl sin(alpha) + b u + ...`` with ``alpha = 0`` upright, the
energy ``E = J alpha_dot^2 / 2 + mgl cos(alpha)`` is ``mgl`` at the upright rest. From rest
hanging down the pump (0) pushes at ``u_max`` in the chosen sense until the weight moves that
way faster than ``moving_rate``, (1) keeps pushing until it turns back, then (2) applies
``u = sat(gain (mgl - E) sign(alpha_dot))``: bang-bang while far from the upright energy, just
enough to make up for friction near it. The balance near upright (an LQR) is the teacher's.
"""

from __future__ import annotations

import math

from mbi_cli.errors import InputError

__all__ = ["EnergyPump"]


class EnergyPump:
    """The pump's three phases (see the module docstring), as a callable of the true state.

    Parameters
    ----------
    inertia : float
        ``J`` of the energy (any consistent unit: divide the equation by ``J`` and pass 1).
    mgl : float
        The potential's amplitude in the same unit (the upright rest has energy ``mgl``).
    u_max : float
        Input limit, in the input's unit (symmetric).
    gain : float
        Input per unit of energy error (large: bang-bang until the upright energy).
    moving_rate : float
        Angular rate, rad/s, in the first push's sense that counts as moving.
    """

    def __init__(
        self, inertia: float, mgl: float, u_max: float, gain: float, moving_rate: float
    ) -> None:
        if not (inertia > 0 and mgl > 0 and u_max > 0 and gain >= 0 and moving_rate >= 0):
            raise InputError(
                "EnergyPump: inertia, mgl and u_max must be > 0, gain and moving_rate >= 0"
            )
        self.inertia, self.mgl = float(inertia), float(mgl)
        self.u_max, self.gain, self.moving_rate = float(u_max), float(gain), float(moving_rate)
        self.first, self.phase = 1, 0

    def reset(self, first: int) -> None:
        """Start a swing-up whose first push has sign ``first`` (+1 or -1)."""
        if first not in (1, -1):
            raise InputError(f"first push must be +1 or -1, got {first!r}")
        self.first, self.phase = first, 0

    def __call__(self, angle: float, rate: float) -> float:
        """The input for the true angle (rad, 0 upright) and its rate (rad/s)."""
        d = self.first
        if self.phase == 0:
            if rate * d > self.moving_rate:  # moving the chosen way: now wait for the turn
                self.phase = 1
            return self.u_max * d
        if self.phase == 1:
            if rate * d > 0.0:
                return self.u_max * d
            self.phase = 2
        energy = 0.5 * self.inertia * rate * rate + self.mgl * math.cos(angle)
        u = self.gain * (self.mgl - energy) * (1.0 if rate >= 0 else -1.0)
        return max(-self.u_max, min(self.u_max, u))
