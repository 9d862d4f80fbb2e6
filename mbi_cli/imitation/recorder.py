"""One episode's log as it runs, shared by the control loop and the lockstep evaluation.

Both step a plant and keep, per step, the desired state, the input applied, the state reached,
the step's flags, its compute time and the memory size; both read the same things from the
plant's ``info`` (the flags it raises, the extras it measures, whether it ended the episode).
:class:`EpisodeRecorder` does that bookkeeping once, so the two cannot drift apart.
"""

from __future__ import annotations

import numpy as np

from mbi_cli.core.episode import (
    DEADLINE_MISS,
    NOT_LEARNED,
    SATURATED,
    EpisodeLog,
    episode_end,
)
from mbi_cli.errors import PlantError

__all__ = ["EXTRA_KEYS", "EpisodeRecorder"]

#: Numbers a plant may report per step in its ``info`` that the run log keeps as extras.
EXTRA_KEYS = ("contact_force", "state_age_s", "rtt_s", "lost", "corrupt")

#: Extras that count events: a step without a report counted none. The others are
#: measurements, NaN at steps where the plant reported none (an unknown round trip is not 0 s).
_COUNT_EXTRAS = frozenset({"lost", "corrupt"})


def _as_number(value, key: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise PlantError(f"the plant reported {key}={value!r}, expected a number") from None


class EpisodeRecorder:
    """The arrays of one :class:`~mbi_cli.core.episode.EpisodeLog`, filled step by step.

    Parameters
    ----------
    n_steps, n_state, n_input : int
        Most steps of the episode, the state's and the input's sizes.

    Attributes
    ----------
    state : (n_steps + 1, n_state) array; ``state[0]`` is the state after the reset
    desired : (n_steps, n_state); u : (n_steps, n_input); step_time : (n_steps,)
    flags : (n_steps,) uint8; memory_size : (n_steps,) int64
    done : int
        Steps recorded so far.
    info : dict
        The episode's own notes (``plant_done``, ``plant_error``, ``no_state``).
    """

    def __init__(self, n_steps: int, n_state: int, n_input: int) -> None:
        self.n_steps = n_steps
        self.state = np.empty((n_steps + 1, n_state))
        self.desired = np.empty((n_steps, n_state))
        self.u = np.empty((n_steps, n_input))
        self.step_time = np.zeros(n_steps)
        self.flags = np.zeros(n_steps, dtype=np.uint8)
        self.memory_size = np.zeros(n_steps, dtype=np.int64)
        self.extras: dict[str, np.ndarray] = {}
        self.info: dict = {}
        self.last_info: dict | None = None
        self.done = 0

    def plant_flags(self, info: dict, t: int) -> int:
        """The flags the plant's ``info`` of step ``t`` raises (a deadline it missed, an input
        it clipped, a transition not to learn from); keeps its extras for step ``t``."""
        self.last_info = info
        f = 0
        if info.get("deadline_miss", False):
            f |= DEADLINE_MISS
        if info.get("saturated", False):
            f |= SATURATED
        if info.get("not_learned", False):  # a lost or corrupt frame
            f |= NOT_LEARNED
        for key in EXTRA_KEYS:
            value = info.get(key)
            if value is not None:  # None: the plant measured nothing (e.g. no round trip)
                if key not in self.extras:
                    self.extras[key] = np.full(self.n_steps, np.nan)
                self.extras[key][t] = _as_number(value, key)
        return f

    def record(self, t, desired, u, s_next, flags: int, step_time: float, memory: int) -> None:
        """Step ``t``: what was wanted, applied and reached."""
        self.desired[t], self.u[t], self.memory_size[t] = desired, u, memory
        self.state[t + 1] = s_next
        self.flags[t], self.step_time[t] = flags, step_time
        self.done = t + 1

    def plant_ended(self, info: dict) -> bool:
        """Whether the plant ended the episode (``info["done"]``) before its last step."""
        if info.get("done", False) and self.done < self.n_steps:
            self.info["plant_done"] = True
            return True
        return False

    def log(self, index: int, Ts: float, interrupted: bool) -> EpisodeLog:
        """The episode's log: the recorded steps (copies)."""
        n = self.done
        return EpisodeLog(
            index=index,
            t=np.arange(n) * Ts,
            state=self.state[: n + 1].copy(),
            desired=self.desired[:n].copy(),
            u=self.u[:n].copy(),
            step_time=self.step_time[:n].copy(),
            flags=self.flags[:n].copy(),
            memory_size=self.memory_size[:n].copy(),
            interrupted=interrupted,
            extras={
                k: np.nan_to_num(v[:n], nan=0.0) if k in _COUNT_EXTRAS else v[:n].copy()
                for k, v in self.extras.items()
            },
            info=self.info,
            end=episode_end(interrupted, self.last_info),
        )
