"""Real-time tests on a loaded machine: telling the machine's load from a defect.

A test that runs the real driver against the emulator in real time can be spoiled by the
machine it runs on: a poll that leaves a few ms late, an emulator thread that wakes late, a
host that stalls for three periods and trips the device's watchdog. Such an episode proves
nothing either way, so a test sorts its checks in two kinds:

- what load cannot change (decoded values against a reference that follows the device's own
  clock, flags that must go with what the device reported) is asserted in every episode;
- what load can spoil as well as a defect (one device period per step, a reply within a
  period, no watchdog trip while commands flow) makes the episode raise :class:`Disturbed`
  with the evidence, and :func:`on_time` runs a fresh episode.

A defect spoils every episode the same way, so the test still fails, with every episode's
evidence; load spoils only some.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import pytest

T = TypeVar("T")


class Disturbed(Exception):
    """The episode's own evidence shows it did not run on time; the message says how."""


def on_time(episode: Callable[[], T], tries: int = 10) -> T:
    """Run ``episode`` until one finishes without raising :class:`Disturbed`.

    Parameters
    ----------
    episode : callable
        Builds its own emulator and link, asserts what load cannot change and raises
        :class:`Disturbed` for what it can.
    tries : int
        Episodes at most.

    Returns
    -------
    The first undisturbed episode's result.
    """
    reasons = []
    for k in range(tries):
        try:
            return episode()
        except Disturbed as e:
            reasons.append(f"  episode {k + 1}: {e}")
    pytest.fail(
        f"none of {tries} episodes ran on time, so what needs one was not checked (a defect "
        "that spoils every episode, or a machine too loaded for this test):\n" + "\n".join(reasons),
        pytrace=False,
    )
