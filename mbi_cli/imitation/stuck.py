"""A state that does not follow: random inputs until it moves (``inverse.stuck_s``).

The inverse model learns from what the inputs did. Where they do nothing -- a joint held
against its end stop by gravity and dry friction, a command inside a driver's dead zone --
every sample says "no input changes anything", the model's input there is the mean of the
inputs tried, and the state can stay put for good: the EdRo arm over a link that cannot
reset, ``plant.rig: typical``, fell onto its shoulder's stop during the bootstrap and
stayed there for all 10 episodes on seeds 0, 1 and 4 of 0-4 (the README's "Real rigs").

:class:`StuckWatch` tells that case from a slow or saturated motion: a state is *stuck* in
a step when it is outside the range the demonstrations cover (where the models know
nothing; a state on the circle never is), the reference asked it to change by at least its
typical demonstrated step (the median absolute change of that state over the reference
model's samples) and it moved by at most a tenth of what was asked. Inside the demonstrated
range a state that does not follow is left to the model (an obstacle on the path stops a
joint there, and random pushes against it are what the task must not do) unless nothing
moves at all: every state changed by at most a hundredth of its typical step while one was
asked to move by a tenth of its (the learned inputs stay inside a dead zone or under the
static friction, as near a demonstration's resting start, where the reference asks little).

After ``stuck_s`` seconds of consecutive stuck steps (at least :data:`MIN_STEPS`) the
controller sends random inputs, as the bootstrap does, their range doubling every step from
the bootstrap's amplitude to the whole input range, until no state is stuck; their
transitions are learned like any other, so the memory gets the samples that tell how to
leave the place. Evaluations with frozen models explore nothing. Measured noise moves every
state a little each step, so a noisy sensor never reads stuck unless the reference asks for
ten times its noise.
"""

from __future__ import annotations

import numpy as np

from mbi_cli.core.angles import wrap_periodic

__all__ = ["ASK", "FOLLOW", "MIN_STEPS", "STILL", "StuckWatch"]

#: A state counts as asked to move when the reference asks at least this many of its typical
#: demonstrated steps (median |change| per sample).
ASK = 1.0
#: ... and as not following when it moved by at most this share of what was asked.
FOLLOW = 0.1
#: A stall: every state moved by at most this share of its typical step (nothing moves) while
#: one was asked to move by at least FOLLOW of its typical step.
STILL = 0.01
#: At least this many consecutive steps, whatever ``stuck_s`` is at a coarse period: one
#: sample that did not follow is a reversal as often as a stop.
MIN_STEPS = 3


class StuckWatch:
    """Counts consecutive steps in which a state did not follow the reference.

    Parameters
    ----------
    steps_of_change : (d,) typical demonstrated change of each state per step (> 0 to be
        watched; a state that never changed in the demonstrations is not)
    periodic : (d,) bool, states on the circle (changes wrapped)
    steps : consecutive stuck steps before :attr:`exploring` (>= 1)
    low, high : (d,) the demonstrated range of each state, inside which it is left to the
        model (-inf/inf: never watched, a state on the circle); default none: every state is
        watched wherever it is
    """

    def __init__(
        self,
        steps_of_change: np.ndarray,
        periodic: np.ndarray,
        steps: int,
        low: np.ndarray | None = None,
        high: np.ndarray | None = None,
    ) -> None:
        self.scale = np.asarray(steps_of_change, dtype=float)
        self.watched = self.scale > 0
        self.periodic = np.asarray(periodic, dtype=bool)
        d = len(self.scale)
        self.low = np.full(d, np.inf) if low is None else np.asarray(low, dtype=float)
        self.high = np.full(d, -np.inf) if high is None else np.asarray(high, dtype=float)
        self.steps = int(steps)
        self.count = 0
        self._asked: np.ndarray | None = None
        #: steps with random inputs so far (over all episodes), and the states that were stuck
        self.explored = 0
        self.stuck_states: set[int] = set()

    @classmethod
    def from_reference(
        cls, inputs: np.ndarray, outputs: np.ndarray, periodic, Ts: float, stuck_s: float
    ):
        """From the reference model's samples: ``inputs`` (n, d) the demonstrated states,
        ``outputs`` (n, d) their changes."""
        periodic = np.asarray(periodic, dtype=bool)
        steps = max(MIN_STEPS, round(stuck_s / Ts))
        if not len(outputs):
            return cls(np.zeros(len(periodic)), periodic, steps)  # nothing watched
        scale = np.median(np.abs(outputs), axis=0)
        low, high = inputs.min(axis=0), inputs.max(axis=0)
        low[periodic], high[periodic] = -np.inf, np.inf  # on the circle: nowhere outside
        return cls(scale, periodic, steps, low, high)

    def start_episode(self) -> None:
        """A new episode (or the bootstrap's own random inputs): nothing counted yet."""
        self.count = 0
        self._asked = None

    def update(self, prev_s: np.ndarray | None, s: np.ndarray, desired: np.ndarray) -> int:
        """Count the step into ``s`` (from ``prev_s``, None at an episode's start) against
        what the last step asked; remember what this one asks (``desired``). Returns the
        number of consecutive stuck steps so far."""
        asked = self._asked
        self._asked = wrap_periodic(desired - s, self.periodic)
        if asked is None or prev_s is None:
            self.count = 0
            return 0
        moved = np.abs(wrap_periodic(s - prev_s, self.periodic))
        big = np.abs(asked)
        w = self.watched
        asked_to_move = w & (big >= ASK * self.scale)
        outside = (s < self.low) | (s > self.high)
        stuck = asked_to_move & outside & (moved <= FOLLOW * big)
        asked_some = w & (big >= FOLLOW * self.scale)
        if asked_some.any() and np.all(moved[w] <= STILL * self.scale[w]):
            stuck = asked_some  # nothing moves at all though asked to: a stall, wherever
        self.count = self.count + 1 if stuck.any() else 0
        if self.exploring:
            self.explored += 1
            self.stuck_states.update(int(j) for j in np.flatnonzero(stuck))
        return self.count

    @property
    def exploring(self) -> bool:
        """Whether the state has been stuck for ``steps`` steps (random inputs are due)."""
        return self.count >= self.steps

    def amplitude(self, base: float) -> float:
        """The random inputs' share of the input range: ``base`` doubled every further step."""
        return min(1.0, base * 2.0 ** (self.count - self.steps))
