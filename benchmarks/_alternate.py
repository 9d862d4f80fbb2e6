"""How the benchmarks that compare sides time them: warm, alternating, with the spread.

A ratio of two timings taken one after the other, once each, measures the machine as much as
the code: the first side pays for compilation (numba's cache), imports and cold file caches,
and any drift in the load of a shared machine lands on one side only. So every benchmark here
that reports a ratio or sets two sides against each other

* runs each side once untimed first (:func:`alternate`'s ``warm``),
* then alternates the sides over ``repeats`` rounds, reversing the order every round
  (A B, B A, A B, ...: a linear drift in the load hits both sides alike over each pair of
  rounds),
* and reports per side the median and the range (min-max) over the rounds, and the ratio
  computed round by round (the two sides of one round ran back to back) with its median and
  range (:func:`ratios`, :class:`Spread`),
* with the usable CPUs and the load average at start and end (:func:`machine`).

Each round's :class:`Sample` holds its wall seconds and its CPU seconds (this process and
the children it reaped during the round), which are steadier than wall seconds on a shared
machine where the work runs in child processes. Latency benchmarks, whose sides are many
short steps on one evolving memory, split the step stream into contiguous blocks
(:func:`blocks`): round ``r`` runs block ``r`` on each side.
"""

from __future__ import annotations

import itertools
import math
import os
import statistics
import subprocess
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple


def cpu_seconds() -> float:
    """User and system CPU seconds of this process and of its children reaped so far."""
    t = os.times()  # its children's share: in clock ticks (10 ms), this process's finer
    return time.process_time() + t.children_user + t.children_system


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity; ``os.cpu_count()`` where unknown)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def machine(when: str) -> str:
    """One line: the CPUs and the load average (1, 5, 15 min) ``when`` (e.g. "start")."""
    one, five, fifteen = os.getloadavg()
    return (
        f"machine at {when}: {usable_cpus()} usable CPUs ({os.cpu_count()} on the machine), "
        f"load average {one:.2f} {five:.2f} {fifteen:.2f} (1, 5, 15 min)"
    )


class Spread(NamedTuple):
    """Median and range of a set of measurements; formats as ``median [min-max]``."""

    median: float
    lo: float
    hi: float
    n: int

    def __format__(self, spec: str) -> str:
        spec = spec or ".3g"
        return f"{self.median:{spec}} [{self.lo:{spec}}-{self.hi:{spec}}]"


def spread(xs: Iterable[float]) -> Spread:
    """The :class:`Spread` of ``xs``, NaNs left out (all NaN for none)."""
    v = [float(x) for x in xs if not math.isnan(x)]
    if not v:
        nan = float("nan")
        return Spread(nan, nan, nan, 0)
    return Spread(statistics.median(v), min(v), max(v), len(v))


def ratios(num: Sequence[float], den: Sequence[float]) -> list[float]:
    """``num[r] / den[r]`` round by round: each ratio compares two runs made back to back."""
    if len(num) != len(den):
        raise ValueError(f"{len(num)} against {len(den)} rounds")
    return [a / b for a, b in zip(num, den, strict=True)]


@dataclass(frozen=True)
class Sample:
    """One timed call of a side: wall and CPU seconds, and what the call returned."""

    wall: float
    cpu: float
    value: Any


def order(names: Sequence[str], repeats: int) -> list[list[str]]:
    """The sides' order in each round: as given, then reversed, and so on (A B, B A, ...)."""
    return [list(names) if r % 2 == 0 else list(reversed(names)) for r in range(repeats)]


def alternate(
    sides: Mapping[str, Callable[[], Any]],
    repeats: int,
    warm: bool | Mapping[str, Callable[[], Any]] = True,
) -> dict[str, list[Sample]]:
    """Time each side ``repeats`` times, alternating, after an untimed warm-up.

    Parameters
    ----------
    sides : name -> a call that runs that side once (a side that advances through a stream
        runs its next block at each call).
    repeats : rounds; every round calls each side once, in :func:`order`.
    warm : ``True``: each side's own call once, untimed, before the first round; a mapping:
        those calls instead (e.g. a shorter run of each side, or one that fills a cache);
        ``False``: the caller has warmed the sides.

    Returns
    -------
    name -> the ``repeats`` samples of that side, in round order (so ``[r]`` of two sides
    ran back to back).
    """
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    if warm is True:
        warm = sides
    for call in (warm or {}).values():
        call()
    out: dict[str, list[Sample]] = {name: [] for name in sides}
    for names in order(list(sides), repeats):
        for name in names:
            t0, c0 = time.perf_counter(), cpu_seconds()
            value = sides[name]()
            out[name].append(Sample(time.perf_counter() - t0, cpu_seconds() - c0, value))
    return out


def walls(samples: Sequence[Sample]) -> list[float]:
    """The wall seconds of ``samples``."""
    return [s.wall for s in samples]


def cpus(samples: Sequence[Sample]) -> list[float]:
    """The CPU seconds of ``samples``."""
    return [s.cpu for s in samples]


def blocks(n: int, repeats: int) -> list[slice]:
    """``n`` steps as ``min(repeats, n)`` contiguous blocks of near-equal length."""
    k = max(1, min(repeats, n))
    edges = [round(i * n / k) for i in range(k + 1)]
    return [slice(a, b) for a, b in zip(edges, edges[1:], strict=False)]


def stepper(parts: Sequence[Any], run: Callable[[Any], Any]) -> Callable[[], Any]:
    """A side for :func:`alternate` that runs ``run(parts[i])`` at its ``i``-th call."""
    it = iter(parts)
    return lambda: run(next(it))


def fresh_process(
    cmd: Sequence[str], numba_cache: str, env_extra: dict[str, str] | None = None, **kw: Any
) -> str:
    """Run ``cmd`` in a fresh process with ``NUMBA_CACHE_DIR=numba_cache`` (and
    ``env_extra``); its stdout (exit with its stderr when it fails)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=numba_cache, **(env_extra or {}))
    r = subprocess.run(list(cmd), env=env, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    return r.stdout


def cache_sides(
    run: Callable[[str], Any], tmp: str, names: tuple[str, str] = ("empty cache", "filled cache")
) -> tuple[dict[str, Callable[[], Any]], dict[str, Callable[[], Any]], str]:
    """Sides and warm-up for :func:`alternate` that compare a fresh process with an empty
    numba cache against one with a filled cache: ``run(cache_dir)`` starts the process.

    The first side gets a new empty folder under ``tmp`` at every call, the second one shared
    folder, filled by the warm-up (which also loads the file caches for both sides). Returns
    the sides, the warm-up and the shared folder.
    """
    count = itertools.count()
    filled = os.path.join(tmp, "numba-cache")
    sides = {
        names[0]: lambda: run(os.path.join(tmp, f"numba-cache-{next(count)}")),
        names[1]: lambda: run(filled),
    }
    return sides, {names[1]: sides[names[1]]}, filled
