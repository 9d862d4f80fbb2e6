"""A demonstration: one state trajectory, sampled at a fixed period. No actions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mbi_cli.errors import InputError

__all__ = ["Demo"]


@dataclass(frozen=True, eq=False)
class Demo:
    """One state-only demonstration (the paper records no control input).

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times, s, strictly increasing (from 0 for recorded demos).
    state : ndarray, shape (n, d)
        States at ``t``; for the pendulum ``[alpha (rad), alpha_dot (rad/s)]``.
    direction : str
        Label of the motion; for the pendulum ``"cw"`` or ``"ccw"``, the sense of the
        final swing-up (``"ccw"``: alpha_dot > 0 as the weight rises through the top).
    source : str
        Who or what produced it, e.g. ``"sim-teacher:pendulum-energy-lqr"`` or ``"hand"``.

    Both arrays are stored as read-only float copies.
    """

    t: np.ndarray
    state: np.ndarray
    direction: str
    source: str

    def __post_init__(self) -> None:
        t = np.array(self.t, dtype=float)
        state = np.array(self.state, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise InputError(f"Demo.t must have shape (n,) with n >= 2, got shape {t.shape}")
        if state.ndim != 2 or state.shape[0] != t.size:
            raise InputError(
                f"Demo.state must have shape (n, d) = ({t.size}, d) to match t, got {state.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(state))):
            raise InputError("Demo.t and Demo.state must be finite")
        if np.any(np.diff(t) <= 0):
            raise InputError("Demo.t must be strictly increasing")
        if not isinstance(self.direction, str) or not isinstance(self.source, str):
            raise InputError("Demo.direction and Demo.source must be strings")
        t.setflags(write=False)
        state.setflags(write=False)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "state", state)

    @property
    def n_transitions(self) -> int:
        """Number of consecutive state pairs (samples of the reference model), n - 1."""
        return self.t.size - 1
