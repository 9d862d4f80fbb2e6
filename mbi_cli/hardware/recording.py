"""Recording by hand: zero input, read states while a person moves the rig.

:func:`record_hand_demo` records one demonstration from any plant (a
:class:`~mbi_cli.hardware.SerialPlant`, or a simulator in tests), sending zero every period
so the device's watchdog stays quiet and the motors stay off. Samples the link lost are
filled by interpolation so the demo keeps its fixed period; the counts say how many.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from mbi_cli.core.demo import Demo
from mbi_cli.errors import InputError

__all__ = ["HandRecording", "record_hand_demo"]

SampleCallback = Callable[[float, np.ndarray, dict[str, Any]], None]


@dataclass
class HandRecording:
    """One hand-recorded demonstration and what happened on the link meanwhile.

    Attributes
    ----------
    demo : Demo or None
        The states at ``t = Ts * arange(n)``; None when fewer than 2 samples came.
    steps : int
        Periods stepped.
    lost, corrupt : int
        Samples lost and damaged frames seen on the link.
    filled : int
        Samples interpolated in place of lost ones.
    not_learned : int
        Transitions the plant flagged ``not_learned``.
    stopped_by : {"duration", "stop", "interrupt"}
        What ended the recording.
    wall_s : float
        Wall-clock length, s.
    """

    demo: Demo | None
    steps: int
    lost: int
    corrupt: int
    filled: int
    not_learned: int
    stopped_by: str
    wall_s: float

    @property
    def interrupted(self) -> bool:
        """Whether Ctrl-C ended it."""
        return self.stopped_by == "interrupt"


def _interpolate(a: np.ndarray, b: np.ndarray, k: int, periodic: np.ndarray) -> np.ndarray:
    """``k`` evenly spaced states strictly between ``a`` and ``b``, shape (k, d)."""
    d = b - a
    d = np.where(periodic, (d + math.pi) % (2 * math.pi) - math.pi, d)
    f = (np.arange(1, k + 1) / (k + 1))[:, None]
    out = a + f * d
    return np.where(periodic, (out + math.pi) % (2 * math.pi) - math.pi, out)


def record_hand_demo(
    plant: Any,
    *,
    duration_s: float | None = None,
    stop: Callable[[], bool] | None = None,
    on_sample: SampleCallback | None = None,
    direction: str = "",
    source: str = "hand",
    max_duration_s: float = 3600.0,
) -> HandRecording:
    """Record one demonstration with the input held at zero.

    Parameters
    ----------
    plant : Plant
        Reset once at the start (on the emulator's passive mode this starts the next demo).
    duration_s : float, optional
        Record ``floor(duration_s / Ts)`` transitions.
    stop : callable, optional
        Polled once per period; recording ends when it returns True (e.g. Enter pressed).
    on_sample : callable, optional
        ``on_sample(t, state, info)`` per sample, for a live display.
    direction, source : str
        Stored in the Demo (``source`` e.g. ``"hand"`` or ``"hand:emulator"``).
    max_duration_s : float
        Upper bound without ``duration_s``.

    Returns
    -------
    HandRecording
        On Ctrl-C the samples so far are kept (``stopped_by="interrupt"``).
    """
    if duration_s is None and stop is None:
        raise InputError("record_hand_demo needs duration_s or a stop callable")
    Ts = float(plant.Ts)
    limit = max_duration_s if duration_s is None else duration_s
    n_steps = int(math.floor(limit / Ts + 1e-9))
    if n_steps < 1:
        raise InputError(f"duration {limit} s is shorter than one period ({Ts} s)")
    periodic = np.asarray(plant.periodic, dtype=bool)
    zero = np.clip(np.zeros(plant.n_input), plant.u_low, plant.u_high)
    states: list[np.ndarray] = []
    lost = corrupt = filled = not_learned = steps = 0
    stopped_by = "duration" if duration_s is not None else "stop"
    t0 = time.perf_counter()
    try:
        s, info = plant.reset()
        states.append(np.asarray(s, dtype=float))
        if on_sample is not None:
            on_sample(0.0, states[-1], info)
        while len(states) - 1 < n_steps:
            if stop is not None and stop():
                stopped_by = "stop"
                break
            s, info = plant.step(zero)
            s = np.asarray(s, dtype=float)
            steps += 1
            missing = int(info.get("lost", 0)) + int(info.get("skipped", 0))
            lost += int(info.get("lost", 0))
            corrupt += int(info.get("corrupt", 0))
            not_learned += bool(info.get("not_learned", False))
            if missing:
                room = n_steps - (len(states) - 1) - 1
                k = min(missing, max(room, 0))
                if k:
                    states.extend(_interpolate(states[-1], s, k, periodic))
                    filled += k
            if len(states) - 1 < n_steps:
                states.append(s)
            if on_sample is not None:
                on_sample((len(states) - 1) * Ts, states[-1], info)
        else:
            stopped_by = "duration" if duration_s is not None else "stop"
    except KeyboardInterrupt:
        stopped_by = "interrupt"
    wall = time.perf_counter() - t0
    demo = None
    if len(states) >= 2:
        st = np.vstack(states)
        demo = Demo(t=Ts * np.arange(len(st)), state=st, direction=direction, source=source)
    return HandRecording(demo, steps, lost, corrupt, filled, not_learned, stopped_by, wall)
