"""``replace: adaptive``: the paper's relevance-based memory, which notices a changed plant.

The paper evicts the least relevant sample, relevance being a sample's running squared fit
error. After the plant changes, the old samples disagree with the new ones around them, so
their errors -- their relevance -- rise, and the paper's rule keeps exactly the samples that
are now wrong: on the pendulum whose motor loses 65 % of its torque (K x 0.35, after 10
nominal episodes, 30 after), relevance succeeds in 0.61 of the episodes after the change,
oldest-first replacement in 0.72 (teacher seeds 0-19; ``scripts/memory_experiment.py``).

``adaptive`` keeps the paper's rule and watches each new sample's a-priori error (the
relevance it enters with, ``||y - f(x)||^2`` against the memory before it): a short average
(``SHORT`` samples) against a long one (``LONG``). When the short one exceeds ``RATIO`` x the
long one (after ``WARM`` samples), the memory has met a plant it does not know: for the next
``n_max`` evictions the oldest sample goes (the samples from before the change, in the order
they came), then relevance again, the long average restarting from the short one. A plant
that does not change keeps the paper's rule (and its Fig. 1 advantages) but for the rare
spells the rule mistakes for a change.

Set on teacher seeds 0-19 (ratio 4, flushing n_max evictions; 2 or 3, 2 n_max and a 60-sample
short average were no better): success after the change 0.73 [0.65, 0.80], last 10 episodes
0.78 [0.67, 0.88], against oldest-first 0.72 [0.64, 0.79] and 0.77 [0.68, 0.85]; held out
(seeds 20-39, 40-59) adaptive - oldest -0.01 [-0.05, +0.04] and -0.04 [-0.08, +0.00], adaptive
- relevance +0.11 [+0.04, +0.17] and +0.14 [+0.08, +0.20] (README "Real rigs").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["LONG", "RATIO", "SHORT", "WARM", "ChangeWatch"]

#: Samples the short average of the a-priori error spans (exponential, 1 / SHORT per sample).
SHORT = 30
#: Samples the long average spans.
LONG = 500
#: The short average over the long one at which the plant counts as changed.
RATIO = 4.0
#: Samples learned before the watch may call a change (the long average settles first).
WARM = 200

#: The memory's ``meta`` keys that keep the watch across a save and a load.
META_KEYS = ("change_short", "change_long", "change_seen", "change_flush")


@dataclass
class ChangeWatch:
    """The state of one memory's watch.

    Attributes
    ----------
    short, long : the two averages of the a-priori squared error (None before the first)
    seen : samples watched
    flush : evictions left that take the oldest sample (0: relevance decides)
    changes : changes noticed since this watch was made (not saved)
    """

    short: float | None = None
    long: float | None = None
    seen: int = 0
    flush: int = 0
    changes: int = 0

    def update(self, err: float, n_max: int) -> None:
        """One new sample's a-priori squared error ``err``, in a memory of ``n_max``."""
        if not err == err:  # NaN: nothing to learn from
            return
        self.seen += 1
        if self.short is None or self.long is None:
            self.short = self.long = float(err)
        self.short += (err - self.short) / SHORT
        if self.flush > 0:
            self.flush -= 1
            if self.flush == 0:  # the old samples are gone: a new baseline
                self.long = self.short
            return
        self.long += (err - self.long) / LONG
        if self.seen > WARM and self.short > RATIO * self.long:
            self.flush = int(n_max)
            self.changes += 1

    @property
    def oldest_first(self) -> bool:
        """Whether the next eviction takes the oldest sample."""
        return self.flush > 0

    def as_meta(self) -> dict[str, float | int]:
        """The state as the memory's ``meta`` keeps it."""
        if self.short is None or self.long is None:
            return {"change_seen": self.seen, "change_flush": self.flush}
        return {
            "change_short": self.short,
            "change_long": self.long,
            "change_seen": self.seen,
            "change_flush": self.flush,
        }

    @classmethod
    def from_meta(cls, meta: dict) -> ChangeWatch:
        """The state a memory's ``meta`` kept (a fresh watch where it kept none or a
        value of the wrong kind)."""

        def num(key, kind):
            v = meta.get(key)
            ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            return kind(v) if ok and v >= 0 else None

        short, long = num("change_short", float), num("change_long", float)
        if short is None or long is None:
            short = long = None
        return cls(short, long, num("change_seen", int) or 0, num("change_flush", int) or 0)
