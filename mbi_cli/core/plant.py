"""The plant protocol shared by simulators and hardware drivers.

A plant is a sampled system: ``step(u)`` applies the input ``u`` for one sampling period
``Ts`` and returns the state measured at the end of it. The interface follows Gymnasium's
``Env`` where that fits: seeding happens only through ``reset``, units live in the class
docstring and in ``units``, and episode length is handled by the caller, never the plant.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["Plant"]


@runtime_checkable
class Plant(Protocol):
    """A sampled plant with a continuous state and a box-bounded input.

    Attributes
    ----------
    state_names : tuple of str, length n_state
        Names of the state dimensions, e.g. ``("alpha", "alpha_dot")``.
    units : tuple of str, length n_state
        Unit of each state dimension, e.g. ``("rad", "rad/s")``.
    input_names, input_units : tuple of str, length n_input
        Names and units of the inputs, e.g. ``("u",)`` and ``("V",)``.
    periodic : ndarray of bool, shape (n_state,)
        True where the dimension is an angle living in [-pi, pi).
    Ts : float
        Sampling period in seconds.
    u_low, u_high : ndarray of float, shape (n_input,)
        Input limits; inputs outside them are clipped and flagged as saturated.
    n_state, n_input : int
        State and input dimensions.
    """

    state_names: tuple[str, ...]
    units: tuple[str, ...]
    input_names: tuple[str, ...]
    input_units: tuple[str, ...]
    periodic: np.ndarray
    Ts: float
    u_low: np.ndarray
    u_high: np.ndarray
    n_state: int
    n_input: int

    def reset(
        self, *, seed: int | None = None, state: np.ndarray | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; return the measured state, shape (n_state,), and an info dict.

        ``seed`` reseeds every random source of the plant (initial state, sensor noise);
        ``None`` keeps the current generator. ``state`` sets the true initial state; when
        omitted it is drawn from the plant's initial-state distribution.
        """
        ...

    def step(self, u: np.ndarray | float) -> tuple[np.ndarray, dict[str, Any]]:
        """Apply ``u``, shape (n_input,), for one period ``Ts``; return (state, info).

        ``info["saturated"]`` is True when ``u`` was clipped to [u_low, u_high].
        """
        ...
