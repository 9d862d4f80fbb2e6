"""Metrics registered by name: one more number per episode, and per run, in every evaluation.

The built-in metrics (success, time to success, tracking RMSE, input, flags, timing; see
:func:`mbi_cli.evaluate.metrics.evaluate_run`) are always computed. A registered
:class:`Metric` adds its ``name`` as a key to each episode's row and to the summary of
``evaluation.json`` (``mbi evaluate``, ``mbi run``, :func:`mbi_cli.pipeline.evaluate`), and
with ``sweep=True`` a column of a sweep's table, summarised per grid point (mean and 95 %
interval over seeds) like the built-in ones.

Where metrics come from, as plants do (:mod:`mbi_cli.core.registry`): :func:`register_metric`
called by imported code (a plugin file given to ``mbi --plugin``, which a sweep's workers
import too through ``$MBI_PLUGINS``), or an installed package's entry point in the group
``mbi.metrics`` naming a :class:`Metric` (``energy = "mypkg.metrics:ENERGY"``).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import metadata
from typing import TYPE_CHECKING, Any

from mbi_cli.core import registry as plant_registry
from mbi_cli.errors import InputError, MbiError

if TYPE_CHECKING:
    from mbi_cli.core.episode import EpisodeLog
    from mbi_cli.io.runs import RunLog

__all__ = ["ENTRY_POINT_GROUP", "Metric", "metrics", "register_metric", "unregister_metric"]

#: Entry-point group through which other packages add metrics.
ENTRY_POINT_GROUP = "mbi.metrics"


def _mean(values: Sequence[float | None]) -> float | None:
    finite = [v for v in values if v is not None]
    return math.fsum(finite) / len(finite) if finite else None


@dataclass(frozen=True)
class Metric:
    """One number per episode of a run, and one for the run.

    Attributes
    ----------
    name : str
        Its key in the evaluation (an identifier; not one of the built-in keys).
    episode : callable ``(episode, run) -> float or None``
        The value of one :class:`~mbi_cli.core.episode.EpisodeLog` of a
        :class:`~mbi_cli.io.runs.RunLog` (its ``states`` (n + 1, d), ``u`` (n, m),
        ``reference`` (n, d), ``flags`` (n,), ``step_time`` (n,), and the run's ``Ts``,
        ``state_names``, ``periodic``); None where it is not defined.
    description : str
        One line for the evaluation's ``registered_metrics`` and listings.
    unit : str
        Its unit (``"J"``, ``"V^2 s"``, ``""`` for a ratio).
    summary : callable ``(values) -> float or None``, optional
        The run's value from the episodes' (a list, None where undefined); default: the mean
        of the defined ones (None if there are none).
    sweep : bool
        Also a column of ``mbi sweep``'s table, summarised per grid point.
    """

    name: str
    episode: Callable[[EpisodeLog, RunLog], float | None]
    description: str = ""
    unit: str = ""
    summary: Callable[[list[float | None]], float | None] | None = None
    sweep: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise InputError(f"Metric: name must be an identifier, got {self.name!r}")
        if not callable(self.episode):
            raise InputError(f"Metric {self.name!r}: episode must be a function (episode, run)")

    def values(self, run: RunLog) -> tuple[list[float | None], float | None]:
        """The value of every episode of ``run`` and the run's.

        Raises
        ------
        MbiError
            The metric's function failed or gave something else than a finite number or
            None (the message names the metric and the episode).
        """
        values = [self._checked(self._call(self.episode, ep, run), f"episode {ep.index}")
                  for ep in run.episodes]  # fmt: skip
        combine = self.summary if self.summary is not None else _mean
        return values, self._checked(self._call(combine, values), "summary")

    def _call(self, fn: Callable, *args: Any) -> Any:
        try:
            return fn(*args)
        except Exception as exc:  # noqa: BLE001 - a plugin's code: one line naming it
            raise MbiError(f"metric {self.name!r} failed: {type(exc).__name__}: {exc}") from None

    def _checked(self, value: Any, where: str) -> float | None:
        if value is None:
            return None
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = math.nan
        if isinstance(value, bool) or not math.isfinite(number):
            raise MbiError(
                f"metric {self.name!r}, {where}: expected a finite number or None, got {value!r}"
            )
        return number


_registered: dict[str, Metric] = {}


def register_metric(metric: Metric, *, replace: bool = False) -> Metric:
    """Add ``metric`` to every evaluation from now on; returns it.

    Raises InputError when the name is taken by another metric and ``replace`` is False.
    """
    if not isinstance(metric, Metric):
        raise InputError(f"register_metric: expected a Metric, got {type(metric).__name__}")
    old = _registered.get(metric.name)
    if old is not None and old is not metric and not replace:
        raise InputError(f"metric {metric.name!r} is already registered; pass replace=True")
    _registered[metric.name] = metric
    return metric


def unregister_metric(name: str) -> None:
    """Remove a registered metric (no error if there is none of that name)."""
    _registered.pop(name, None)


def _entry_point_metrics() -> None:
    try:
        eps = list(metadata.entry_points(group=ENTRY_POINT_GROUP))
    except Exception:  # noqa: BLE001 - a broken installed distribution must not break mbi
        return
    for ep in eps:
        if ep.name in _registered:
            continue
        module, _, attr = ep.value.partition(":")
        try:
            obj = getattr(importlib.import_module(module), attr)
        except Exception as exc:  # noqa: BLE001 - the package's own code: one line naming it
            raise InputError(
                f"metric {ep.name!r} ({ep.value}, entry point {ENTRY_POINT_GROUP}): "
                f"cannot import it: {type(exc).__name__}: {exc}"
            ) from None
        if not isinstance(obj, Metric):
            raise InputError(f"metric {ep.name!r}: {ep.value} is not a Metric")
        _registered.setdefault(obj.name, obj)


def metrics() -> list[Metric]:
    """Every registered metric, in the order of registration: those of imported code, of
    the plugins ``$MBI_PLUGINS`` names (a sweep's worker sees those ``mbi --plugin`` loaded)
    and of installed packages' entry points."""
    plant_registry.load_env_plugins()
    _entry_point_metrics()
    return list(_registered.values())
