"""What one imitation episode records, step by step (the run log's in-memory form)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Bits of EpisodeLog.flags, one byte per step.
SATURATED = 1  #: the input was clipped to the plant's limits
GUARD = 2  #: the extrapolation guard of the reference or inverse model was active
BOOTSTRAP = (
    4  #: a random input (the bootstrap rule, or a stall: inverse.stall_steps), not the model
)
DEADLINE_MISS = 8  #: the step's compute time exceeded the sample period
NOT_LEARNED = 16  #: this step's transition s_t -> s_t+1 was not learned from (e.g. a lost frame)

FLAG_NAMES = {
    SATURATED: "saturated",
    GUARD: "guard",
    BOOTSTRAP: "bootstrap",
    DEADLINE_MISS: "deadline_miss",
    NOT_LEARNED: "not_learned",
}

#: How an episode ended (``EpisodeLog.end``): it ran its ``episode.duration_s``; the plant
#: reported a terminal state (a Gymnasium environment's ``terminated``: its goal reached or,
#: for others, a failure such as a fallen pole); the plant's own time limit cut it
#: (``truncated``); the plant ended it without saying which; Ctrl-C or a plant failure.
ENDS = ("duration", "terminated", "truncated", "plant", "interrupted")


def episode_end(interrupted: bool, last_info: dict | None) -> str:
    """``EpisodeLog.end`` of an episode from whether it was cut short and the ``info`` of
    its last step (None: no step); a plant's ``done`` on the last step counts as its end."""
    if interrupted:
        return "interrupted"
    if last_info and last_info.get("done", False):
        if last_info.get("terminated", False):
            return "terminated"
        if last_info.get("truncated", False):
            return "truncated"
        return "plant"
    return "duration"


@dataclass
class EpisodeLog:
    """One episode of Algorithm 3.

    Attributes
    ----------
    index : int
        Episode number within the run (0-based).
    t : (T,) float
        Time of each control step, s (``t[i] = i * Ts``).
    state : (T + 1, d) float
        Measured states ``s_0 .. s_T`` (``s_T`` is the state reached by the last input).
    desired : (T, d) float
        Desired next state ``R(s_t)`` of each step (angles wrapped).
    u : (T, n_u) float
        Input applied at each step (after clipping to the limits).
    step_time : (T,) float
        Compute time of each step (reference query, inverse query, learning), s.
    flags : (T,) uint8
        Bit set of ``SATURATED | GUARD | BOOTSTRAP | DEADLINE_MISS | NOT_LEARNED``.
    memory_size : (T,) int
        Inverse-model memory size after each step.
    interrupted : bool
        True when the episode was cut short (Ctrl-C, a plant failure); arrays hold the steps
        that completed.
    info : dict
        JSON-serialisable facts about the episode.
    extras : dict of str -> (T,) float
        Per-step numbers the plant reported, e.g. ``contact_force`` (N, arm simulator),
        ``state_age_s`` (s, serial plants).
    end : str or None
        How the episode ended, one of :data:`ENDS` (``"terminated"``: the plant, e.g. a
        Gymnasium environment, reported a terminal state after the last step); None: not
        recorded (a run log written before mbi recorded it).
    """

    index: int
    t: np.ndarray
    state: np.ndarray
    desired: np.ndarray
    u: np.ndarray
    step_time: np.ndarray
    flags: np.ndarray
    memory_size: np.ndarray
    interrupted: bool = False
    info: dict = field(default_factory=dict)
    extras: dict = field(default_factory=dict)
    end: str | None = None

    @property
    def n_steps(self) -> int:
        """Number of control steps T."""
        return int(self.t.shape[0])
