"""Metrics of an imitation run (``mbi evaluate``), with the definitions of the product brief.

For an episode of T steps with measured states ``s_0 .. s_T`` (``state``, shape (T+1, d)),
desired next states ``R(s_t)`` (``desired``, shape (T, d)) and inputs ``u`` (T, n_u):

- **tracking error** of step t: ``wrap(s_{t+1} - R(s_t))``, the difference wrapped into
  [-pi, pi) in periodic dimensions; ``tracking_rmse`` is its root mean square over the
  steps, per state dimension (a mapping state name -> value);
- the state ``s_j`` is measured at time ``tau_j = t_j`` for j < T and
  ``tau_T = t_{T-1} + Ts``;
- the **success criterion** is a set of bands, state -> [low, high] (periodic states
  wrapped into [-pi, pi) first), and a time ``hold_s``: the config's ``success`` section
  (the plant's default, e.g. the pendulum's |alpha| <= 0.1 rad over the last 1 s). An
  episode **succeeds** when every banded state is in its band at every measured state
  ``s_1 .. s_T`` whose time lies in its last ``hold_s`` seconds
  (``tau_j >= tau_T - hold_s``, 1e-6 Ts tolerance), the episode lasted at least ``hold_s``
  and it was not cut short (an interrupted episode is not a success);
- ``time_to_success_s`` is ``tau_j - tau_0`` for the first j from which the bands hold to
  the end; None when the episode fails;
- an episode whose bands hold at every measured state ``s_0 .. s_T`` **started in band**
  (``started_in_band``): it learned nothing, so it is not judged (``success`` None, left out
  of the success rate) unless ``success.count_started_in_band`` says so (then a success,
  time to success 0);
- with ``success.goal: terminated`` (goal-reaching tasks whose plant ends the episode at
  the goal) an episode succeeds when the plant terminated it (``EpisodeLog.end``; not
  truncated, not cut short, not run to its length) and, with bands, its last state lies
  in them; ``time_to_success_s`` is ``tau_T - tau_0``, when it terminated; ``hold_s`` is
  not used;
- a plant's own metrics (its ``PlantSpec.metrics``, e.g. the arm's path error) may judge
  success instead, per episode;
- ``rms_input``: root mean square of all input entries; ``saturated_fraction``,
  ``guard_fraction``, ``bootstrap_fraction``, ``not_learned_fraction``: fraction of steps
  with that flag; ``deadline_misses``: steps flagged DEADLINE_MISS or whose compute time
  exceeded Ts; ``step_time_median_ms``/``step_time_p99_ms``: median and 99th percentile
  (linear interpolation) of the compute time per step, ms.

The summary pools all steps of all episodes for the step-wise quantities, takes the
median of ``time_to_success_s`` over successful episodes and counts the episodes that
started in band (``n_started_in_band``); the success rate is successes over the judged
episodes (``n_judged``: all but those that started in band, unless they count).
Everything is plain Python (float, int, bool, str, None; never NaN), ready for
``json.dumps``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mbi_cli.core.angles import wrap_angle, wrapped_diff
from mbi_cli.core.episode import BOOTSTRAP, DEADLINE_MISS, GUARD, NOT_LEARNED, SATURATED, EpisodeLog
from mbi_cli.errors import ConfigError, InputError
from mbi_cli.io.runs import RunLog, to_jsonable

if TYPE_CHECKING:
    from rich.table import Table

__all__ = [
    "SuccessBands",
    "Verdict",
    "angle_dimension",
    "band_analysis",
    "criterion_of_run",
    "episode_metrics",
    "episode_verdict",
    "evaluate_run",
    "success_rate",
    "summary_table",
    "tracking_errors",
    "upright_analysis",
]


def _f(x: float | np.floating | None) -> float | None:
    """A plain float, or None for None/NaN/inf."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def angle_dimension(
    state_names: Sequence[str], periodic: np.ndarray, angle_dim: int | str | None = None
) -> int | None:
    """Index of a periodic state dimension (the legacy default success criterion's).

    Parameters
    ----------
    state_names : names of the d state dimensions
    periodic : (d,) bool
    angle_dim : index or name to use; None: the first periodic dimension

    Returns
    -------
    int or None
        None when ``angle_dim`` is None and no dimension is periodic.
    """
    names = list(state_names)
    if angle_dim is None:
        idx = np.flatnonzero(np.asarray(periodic, dtype=bool))
        return int(idx[0]) if idx.size else None
    if isinstance(angle_dim, str):
        if angle_dim not in names:
            raise InputError(f"angle_dim: {angle_dim!r} is not a state name (have {names})")
        return names.index(angle_dim)
    if not 0 <= int(angle_dim) < len(names):
        raise InputError(f"angle_dim: expected an index in [0, {len(names)}), got {angle_dim}")
    return int(angle_dim)


def tracking_errors(ep: EpisodeLog, periodic: np.ndarray) -> np.ndarray:
    """Tracking error of each step, ``wrap(s_{t+1} - R(s_t))``.

    Parameters
    ----------
    ep : the episode; ``state`` (T+1, d), ``desired`` (T, d)
    periodic : (d,) bool

    Returns
    -------
    ndarray, shape (T, d)
    """
    state = np.asarray(ep.state, dtype=float)
    desired = np.asarray(ep.desired, dtype=float)
    if state.ndim != 2 or desired.shape != (state.shape[0] - 1, state.shape[1]):
        raise InputError(
            f"episode {ep.index}: 'desired' has shape {desired.shape}, expected "
            f"({state.shape[0] - 1}, {state.shape[1] if state.ndim == 2 else 'd'}) to match "
            f"'state' {state.shape}"
        )
    if desired.shape[0] == 0:
        return np.zeros((0, state.shape[1]))
    return wrapped_diff(state[1:], desired, periodic)


def _state_times(ep: EpisodeLog, Ts: float) -> np.ndarray:
    """Times tau_0 .. tau_T of the measured states, shape (T+1,)."""
    t = np.asarray(ep.t, dtype=float)
    if t.size == 0:
        return np.zeros(1)
    return np.append(t, t[-1] + Ts)


@dataclass(frozen=True)
class SuccessBands:
    """A success criterion: state index -> (low, high) bands that must hold for ``hold_s``,
    or, with ``goal="terminated"``, an episode the plant terminated (in the bands, if any).

    Attributes
    ----------
    bands : tuple of (int, float, float)
        (state index, low, high) per banded state (may be empty with a goal).
    hold_s : float
        s (> 0); not used with a goal.
    names : tuple of str
        The banded states' names (for messages and the summary).
    goal : {None, "terminated"}
        ``"terminated"``: the config's ``success.goal: terminated``.
    count_started_in_band : bool
        Count an episode that started in its bands (and stayed) as a success.
    """

    bands: tuple[tuple[int, float, float], ...]
    hold_s: float = 1.0
    names: tuple[str, ...] = ()
    goal: str | None = None
    count_started_in_band: bool = False

    def __post_init__(self) -> None:
        if self.goal not in (None, "terminated"):
            raise InputError(f"SuccessBands.goal: expected None or 'terminated', {self.goal!r}")
        if not self.bands and self.goal is None:
            raise InputError("SuccessBands: expected bands, or goal='terminated'")

    def describe(self) -> dict[str, Any]:
        """JSON-ready form: ``{"bands": {name: [low, high]}, "hold_s": s}``, plus
        ``"goal": "terminated"`` and ``"count_started_in_band": true`` where set."""
        names = self.names or tuple(str(j) for j, _, _ in self.bands)
        out: dict[str, Any] = {
            "bands": {n: [lo, hi] for n, (_, lo, hi) in zip(names, self.bands, strict=True)},
            "hold_s": self.hold_s,
        }
        if self.goal is not None:
            out["goal"] = self.goal
        if self.count_started_in_band:
            out["count_started_in_band"] = True
        return out

    @classmethod
    def from_config(cls, success: Any, state_names: Sequence[str]) -> SuccessBands | None:
        """From a config's ``success`` section (None for ``kind: none`` without a goal)."""
        if success is None:
            return None
        goal = None if getattr(success, "goal", "none") == "none" else success.goal
        banded = success.kind == "bands" and bool(success.bands)
        if not banded and goal is None:
            return None
        names = list(state_names)
        bands = []
        for name, (lo, hi) in success.bands if banded else ():
            if name not in names:
                raise InputError(f"success.bands: {name!r} is not a state ({names})")
            bands.append((names.index(name), float(lo), float(hi)))
        return cls(
            tuple(bands),
            float(success.hold_s),
            tuple(n for n, _ in success.bands) if banded else (),
            goal,
            bool(getattr(success, "count_started_in_band", False)),
        )


@dataclass(frozen=True)
class Verdict:
    """How one episode is judged (see the module docstring).

    Attributes
    ----------
    success : bool
    time_to_success_s : float or None
        None unless ``success``.
    started_in_band : bool
        The bands held at every measured state, the first included.
    """

    success: bool
    time_to_success_s: float | None = None
    started_in_band: bool = False


_FAILED = Verdict(False)


def _in_bands(
    state: np.ndarray, criterion: SuccessBands, periodic: np.ndarray | None
) -> np.ndarray:
    """Whether each state (rows of ``state``) lies in every band, shape (rows,)."""
    ok = np.ones(state.shape[0], dtype=bool)
    for j, lo, hi in criterion.bands:
        x = state[:, j]
        if periodic is None or periodic[j]:
            x = np.asarray(wrap_angle(x))
        ok &= (x >= lo) & (x <= hi)
    return ok


def episode_verdict(
    ep: EpisodeLog, Ts: float, criterion: SuccessBands, periodic: np.ndarray | None = None
) -> Verdict:
    """Success, time to success and whether the episode started in band (definitions in the
    module docstring).

    Parameters
    ----------
    ep : the episode; ``state`` (T+1, d), ``t`` (T,), ``end``
    Ts : sampling period, s
    criterion : the bands and hold time, or the goal
    periodic : (d,) bool; periodic states are wrapped before the comparison

    Returns
    -------
    Verdict
    """
    T = ep.n_steps
    if T == 0 or ep.interrupted:
        return _FAILED
    tau = _state_times(ep, Ts)
    state = np.asarray(ep.state, dtype=float)
    ok = _in_bands(state, criterion, periodic)
    started = bool(criterion.bands) and bool(ok.all())
    if criterion.goal == "terminated":
        if ep.end != "terminated" or not ok[T]:
            return _FAILED
        t_ok = float(tau[T] - tau[0])
    else:
        tol = 1e-6 * Ts
        hold_s = criterion.hold_s
        if tau[T] - tau[0] < hold_s - tol:
            return _FAILED
        window = np.flatnonzero(tau >= tau[T] - hold_s - tol)
        window = window[window >= 1]
        if not ok[window].all():
            return _FAILED
        out = np.flatnonzero(~ok)
        t_ok = float(tau[int(out[-1]) + 1] - tau[0]) if out.size else 0.0
    if started:
        if criterion.count_started_in_band:
            return Verdict(True, 0.0, True)
        return Verdict(False, None, True)
    return Verdict(True, t_ok)


def band_analysis(
    ep: EpisodeLog, Ts: float, criterion: SuccessBands, periodic: np.ndarray | None = None
) -> tuple[bool, float | None]:
    """Success and time to success of one episode (:func:`episode_verdict`'s first two).

    Parameters
    ----------
    ep : the episode; ``state`` (T+1, d), ``t`` (T,)
    Ts : sampling period, s
    criterion : the bands and hold time (or goal)
    periodic : (d,) bool; periodic states are wrapped before the comparison

    Returns
    -------
    (success, time_to_success_s)
        ``time_to_success_s`` is None when the episode fails. An episode that started in
        its bands and stayed is no success unless ``criterion.count_started_in_band``.
    """
    v = episode_verdict(ep, Ts, criterion, periodic)
    return v.success, v.time_to_success_s


def success_rate(
    episodes: Sequence[EpisodeLog],
    Ts: float,
    criterion: SuccessBands,
    periodic: np.ndarray | None = None,
) -> tuple[float | None, int]:
    """Success rate of ``episodes`` as ``evaluate`` counts it: over the judged episodes, those
    that started in their bands (and stayed) left out unless the criterion counts them.

    Returns
    -------
    (rate, n_judged)
        ``rate`` is None when no episode was judged.
    """
    verdicts = [episode_verdict(ep, Ts, criterion, periodic) for ep in episodes]
    judged = [v for v in verdicts if criterion.count_started_in_band or not v.started_in_band]
    if not judged:
        return None, 0
    return sum(v.success for v in judged) / len(judged), len(judged)


def upright_analysis(
    ep: EpisodeLog,
    Ts: float,
    angle: int,
    success_angle: float = 0.1,
    hold_s: float = 1.0,
) -> tuple[bool, float | None]:
    """:func:`band_analysis` with one band, ``|wrap(state[angle])| <= success_angle``."""
    crit = SuccessBands(((angle, -success_angle, success_angle),), hold_s)
    return band_analysis(ep, Ts, crit)


def criterion_of_run(run: RunLog, overrides: Sequence[str] = ()) -> SuccessBands | None:
    """The success criterion a run was made with: its stored config's ``success``.

    None when the log stores no config (such a run is not judged: no criterion is guessed).
    ``overrides`` (``dotted.key=value``) apply to the stored config; when that config does not
    validate here (its plant is not installed, say), overrides that are all ``success.*`` and
    make a whole criterion judge the run on purpose, the rest of the config unread.

    Raises
    ------
    ConfigError
        The stored config does not validate (and no whole criterion was given), or an
        override is bad.
    """
    from mbi_cli.config import success_from_yaml_text

    try:
        cfg = run.stored_config(overrides)
    except ConfigError:
        keys = [o.partition("=")[0].strip() for o in overrides]
        if not keys or not all(k.startswith("success.") for k in keys):
            raise
        suc = success_from_yaml_text(
            run.config_yaml, run.state_names, f"{run.source} (its config)", overrides
        )
        return SuccessBands.from_config(suc, run.state_names)
    return None if cfg is None else SuccessBands.from_config(cfg.success, run.state_names)


def _frac(mask: np.ndarray) -> float | None:
    return float(np.mean(mask)) if mask.size else None


def _step_stats(
    errors: np.ndarray, u: np.ndarray, step_time: np.ndarray, flags: np.ndarray, Ts: float
) -> dict[str, Any]:
    """Step-wise quantities over a set of steps (one episode or all pooled)."""
    n = int(flags.shape[0])
    flags = flags.astype(np.uint8, copy=False)
    out: dict[str, Any] = {
        "rmse": np.sqrt(np.mean(errors**2, axis=0)) if n else None,
        "rms_u": np.sqrt(np.mean(u**2, axis=0)) if n else None,
        "rms_input": _f(np.sqrt(np.mean(u**2))) if u.size else None,
        "saturated_fraction": _frac((flags & SATURATED) != 0),
        "guard_fraction": _frac((flags & GUARD) != 0),
        "bootstrap_fraction": _frac((flags & BOOTSTRAP) != 0),
        "not_learned_fraction": _frac((flags & NOT_LEARNED) != 0),
        "deadline_misses": int(np.count_nonzero(((flags & DEADLINE_MISS) != 0) | (step_time > Ts))),
        "step_time_median_ms": _f(np.median(step_time) * 1e3) if n else None,
        "step_time_p99_ms": _f(np.percentile(step_time, 99) * 1e3) if n else None,
        "n_steps": n,
    }
    return out


def _named(values: np.ndarray | None, names: Sequence[str]) -> dict[str, float | None]:
    if values is None:
        return {name: None for name in names}
    return {name: _f(v) for name, v in zip(names, values, strict=True)}


def episode_metrics(
    ep: EpisodeLog, run: RunLog, criterion: SuccessBands | None = None
) -> dict[str, Any]:
    """The metrics of one episode as a JSON-ready dict (one row of ``evaluate_run``)."""
    errors = tracking_errors(ep, run.periodic)
    stats = _step_stats(
        errors,
        np.asarray(ep.u, dtype=float).reshape(ep.n_steps, run.n_input),
        np.asarray(ep.step_time, dtype=float),
        np.asarray(ep.flags),
        run.Ts,
    )
    success: bool | None = None  # not judged without a criterion
    t_ok, started = None, False
    if criterion is not None:
        v = episode_verdict(ep, run.Ts, criterion, run.periodic)
        success, t_ok, started = v.success, v.time_to_success_s, v.started_in_band
        if started and not criterion.count_started_in_band:
            success = None  # neither a success nor a failure of learning: not judged
    memory = np.asarray(ep.memory_size)
    return {
        "index": int(ep.index),
        "success": success,
        "time_to_success_s": _f(t_ok),
        "started_in_band": started,
        "end": ep.end,
        "tracking_rmse": _named(stats.pop("rmse"), run.state_names),
        "rms_input": stats.pop("rms_input"),
        "rms_input_by_name": _named(stats.pop("rms_u"), run.input_names),
        **stats,
        "duration_s": _f(ep.n_steps * run.Ts),
        "final_memory_size": int(memory[-1]) if memory.size else None,
        "interrupted": bool(ep.interrupted),
    }


def evaluate_run(
    run: RunLog,
    criterion: SuccessBands | None | str = "config",
    *,
    success_angle: float | None = None,
    hold_s: float | None = None,
    angle_dim: int | str | None = None,
) -> dict[str, Any]:
    """Evaluate a run log: one row per episode and a summary.

    Parameters
    ----------
    run : RunLog
    criterion : SuccessBands, None or "config"
        The success criterion; ``"config"`` (default): the one of the run's config (see
        :func:`criterion_of_run`); None: none (``success`` and the rates are None).
    success_angle, angle_dim : optional
        Shorthand for one band ``|wrap(angle)| <= success_angle`` (default 0.1) on the state
        ``angle_dim`` (default the first periodic one); overrides ``criterion``.
    hold_s : optional
        Overrides the criterion's hold time, s (> 0).

    Returns
    -------
    dict
        ``{"summary": {...}, "episodes": [{...}, ...]}``, JSON-serialisable. Summary keys:
        ``episodes``, ``n_success``, ``success_rate``, ``median_time_to_success_s``,
        ``tracking_rmse`` (name -> value, pooled over all steps), ``rms_input``,
        ``rms_input_by_name``, ``saturated_fraction``, ``guard_fraction``,
        ``bootstrap_fraction``, ``not_learned_fraction``, ``step_time_median_ms``,
        ``step_time_p99_ms``, ``deadline_misses``, ``n_steps``, ``interrupted``,
        ``final_memory_size``, ``success_criterion``, ``state_units``, ``input_units``,
        ``Ts``, ``source``, ``meta``, ``n_started_in_band``, ``ends`` (how many episodes
        ended how, see ``EpisodeLog.end``; "unknown": not recorded). Episode keys:
        ``index``, ``success``, ``time_to_success_s``, ``started_in_band``, ``end``,
        ``tracking_rmse``, ``rms_input``, ``rms_input_by_name``,
        ``saturated_fraction``, ``guard_fraction``, ``bootstrap_fraction``,
        ``not_learned_fraction``, ``deadline_misses``, ``step_time_median_ms``,
        ``step_time_p99_ms``, ``n_steps``, ``duration_s``, ``final_memory_size``,
        ``interrupted``. Quantities over zero steps are None. Every registered metric
        (:func:`mbi_cli.evaluate.registry.register_metric`) adds its name to each episode
        and to the summary, which then lists them under ``registered_metrics``.
    """
    if not isinstance(run, RunLog):
        raise InputError(f"run: expected a RunLog, got {type(run).__name__}")
    for name, value in (("success_angle", success_angle), ("hold_s", hold_s)):
        if value is None:
            continue
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise InputError(f"{name}: expected a number > 0, got {value!r}")
    if success_angle is not None or angle_dim is not None:
        angle = angle_dimension(run.state_names, run.periodic, angle_dim)
        a = 0.1 if success_angle is None else float(success_angle)
        criterion = (
            None
            if angle is None
            else SuccessBands(((angle, -a, a),), 1.0, (run.state_names[angle],))
        )
    elif isinstance(criterion, str):
        if criterion != "config":
            raise InputError(f"criterion: expected SuccessBands, None or 'config': {criterion!r}")
        criterion = criterion_of_run(run)
    if criterion is not None and hold_s is not None:
        criterion = dataclasses.replace(criterion, hold_s=float(hold_s))
    rows = [episode_metrics(ep, run, criterion) for ep in run.episodes]

    def cat(parts: list[np.ndarray], width: int) -> np.ndarray:
        return np.concatenate(parts) if parts else np.zeros((0, width))

    d, n_u = run.n_state, run.n_input
    errors = cat([tracking_errors(ep, run.periodic) for ep in run.episodes], d)
    u = cat([np.asarray(ep.u, dtype=float).reshape(ep.n_steps, n_u) for ep in run.episodes], n_u)
    step_time = np.concatenate(
        [np.asarray(ep.step_time, dtype=float) for ep in run.episodes] or [np.zeros(0)]
    )
    flags = np.concatenate(
        [np.asarray(ep.flags, dtype=np.uint8) for ep in run.episodes]
        or [np.zeros(0, dtype=np.uint8)]
    )
    stats = _step_stats(errors, u, step_time, flags, run.Ts)

    n_success = sum(1 for r in rows if r["success"])
    n_judged = sum(1 for r in rows if r["success"] is not None)  # not: started in band
    times = [r["time_to_success_s"] for r in rows if r["success"]]
    ends: dict[str, int] = {}
    for r in rows:
        key = r["end"] or "unknown"
        ends[key] = ends.get(key, 0) + 1
    final_memory = next(
        (r["final_memory_size"] for r in reversed(rows) if r["final_memory_size"] is not None),
        None,
    )
    summary = {
        "episodes": len(rows),
        "n_success": n_success if criterion is not None else None,
        "n_judged": n_judged if criterion is not None else None,
        "success_rate": _f(n_success / n_judged) if n_judged and criterion is not None else None,
        "median_time_to_success_s": _f(np.median(times)) if times else None,
        "n_started_in_band": sum(1 for r in rows if r["started_in_band"]),
        "ends": ends,
        "tracking_rmse": _named(stats.pop("rmse"), run.state_names),
        "rms_input": stats.pop("rms_input"),
        "rms_input_by_name": _named(stats.pop("rms_u"), run.input_names),
        **stats,
        "interrupted": bool(run.interrupted),
        # link faults a serial plant reported (lost and corrupt state frames), 0 in simulation
        "frames_lost": int(sum(np.sum(e.extras.get("lost", 0)) for e in run.episodes)),
        "frames_corrupt": int(sum(np.sum(e.extras.get("corrupt", 0)) for e in run.episodes)),
        "final_memory_size": final_memory,
        "success_criterion": None if criterion is None else criterion.describe(),
        "state_units": dict(zip(run.state_names, run.units, strict=True)),
        "input_units": dict(zip(run.input_names, run.input_units, strict=True)),
        "Ts": float(run.Ts),
        "source": run.source,
        "meta": to_jsonable(run.meta),
    }
    _add_registered(run, rows, summary)
    return {"summary": summary, "episodes": rows}


def _add_registered(run: RunLog, rows: list[dict], summary: dict) -> None:
    """The registered metrics (:mod:`mbi_cli.evaluate.registry`) into each row and the summary."""
    from mbi_cli.evaluate.registry import metrics

    extra = metrics()
    built_in = set(summary) | (set(rows[0]) if rows else set())
    for metric in extra:
        if metric.name in built_in:
            raise InputError(
                f"metric {metric.name!r}: the name of a built-in key of the evaluation; "
                "register it under another name"
            )
        values, total = metric.values(run)
        for row, value in zip(rows, values, strict=True):
            row[metric.name] = value
        summary[metric.name] = total
    if extra:
        summary["registered_metrics"] = {
            m.name: {"description": m.description, "unit": m.unit, "sweep": m.sweep} for m in extra
        }


# -- table ---------------------------------------------------------------------------------


def _num(x: float | None, fmt: str = ".3g") -> str:
    return "-" if x is None else format(x, fmt)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def _ok(success: bool | None, started_in_band: bool = False) -> str:
    if started_in_band:  # learned nothing: said so whether or not it counts
        return "[green]start[/]" if success else "[yellow]start[/]"
    return "-" if success is None else ("[green]yes[/]" if success else "[red]no[/]")


#: RMSE columns of the 80-column table (more with ``wide``).
NARROW_RMSE_COLUMNS = 2


def summary_table(result: dict, max_rows: int = 20, wide: bool = False) -> Table:
    """A ``rich`` table of :func:`evaluate_run`'s result: one row per episode, then "all".

    Parameters
    ----------
    result : the dict returned by :func:`evaluate_run`
    max_rows : int
        With more episodes, only the first and last ``max_rows // 2`` are shown, with a
        row saying how many were left out.
    wide : bool
        An RMSE column for every state; otherwise the table fits 80 columns, with at most
        ``NARROW_RMSE_COLUMNS`` of them (positions before rates: units without "/s" first).

    Returns
    -------
    rich.table.Table
        Columns: episode (``*`` = interrupted), success (yes/no; "start": started in its
        success bands and stayed, counted only with ``count_started_in_band``), time to
        success, tracking
        RMSE per state, RMS input, saturated and bootstrap share, compute time per step
        (median/p99), steps, inverse memory size at the end ("mem"); the "all" row holds the
        summary (success rate, median time to success over successes, pooled values).
    """
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    s, rows = result["summary"], result["episodes"]
    units = s.get("state_units", {})
    names = list(s["tracking_rmse"])
    hidden_states: list[str] = []
    if not wide and len(names) > NARROW_RMSE_COLUMNS:
        order = sorted(names, key=lambda n: ("/s" in units.get(n, ""), names.index(n)))
        keep = set(order[:NARROW_RMSE_COLUMNS])
        hidden_states = [n for n in names if n not in keep]
        names = [n for n in names if n in keep]
    input_units = [u for u in s.get("input_units", {}).values() if u]
    source = s.get("source", "<memory>")
    title = "Imitation run" + (f": {escape(str(source))}" if source != "<memory>" else "")
    table = Table(
        title=title,
        title_justify="left",
        box=box.SIMPLE_HEAD,
        show_edge=False,
        collapse_padding=True,
        caption_justify="left",
    )

    def unit(u: str) -> str:
        return f"\\[{escape(u)}]" if u else ""

    success_cols = s["success_rate"] is not None  # no success criterion: no such columns
    table.add_column("ep", justify="right")
    if success_cols:
        table.add_column("ok", justify="center")
        table.add_column(f"t ok\n{unit('s')}", justify="right")
    for name in names:
        table.add_column(f"RMSE\n{escape(name)}\n{unit(units.get(name, ''))}", justify="right")
    table.add_column(
        "RMS u\n" + (unit(input_units[0]) if len(input_units) == 1 else ""), justify="right"
    )
    table.add_column("sat", justify="right")
    table.add_column("boot", justify="right")
    table.add_column(f"step {unit('ms')}\nmed/p99", justify="right")
    table.add_column("steps", justify="right")
    table.add_column("mem", justify="right")

    def cells(r: dict, up: str) -> list[str]:
        first = [up, _num(r["time_to_success_s"], ".2f")] if success_cols else []
        return [
            *first,
            *(_num(r["tracking_rmse"][n]) for n in names),
            _num(r["rms_input"], ".2f"),
            _pct(r["saturated_fraction"]),
            _pct(r["bootstrap_fraction"]),
            f"{_num(r['step_time_median_ms'], '.2f')}/{_num(r['step_time_p99_ms'], '.2f')}",
            str(r["n_steps"]),
            _num(r["final_memory_size"], "d"),
        ]

    if len(rows) > max_rows:
        head = max(max_rows // 2, 1)
        tail = max(max_rows - head, 1)
        shown = [*rows[:head], None, *rows[-tail:]]
        hidden = len(rows) - head - tail
    else:
        shown, hidden = rows, 0
    for i, r in enumerate(shown):
        last = i == len(shown) - 1
        if r is None:
            table.add_row("...", *[""] * (len(table.columns) - 1))
            continue
        label = f"{r['index']}" + ("*" if r["interrupted"] else "")
        ok = _ok(r["success"], bool(r.get("started_in_band")))
        table.add_row(label, *cells(r, ok), end_section=last)

    rate = "-" if s["success_rate"] is None else f"{100 * s['success_rate']:.0f}%"
    all_row = dict(s, time_to_success_s=s["median_time_to_success_s"])
    table.add_row("all", *cells(all_row, rate), style="bold")

    crit = s.get("success_criterion")
    if s["n_success"] is None:
        verdict = (
            "[yellow]no success criterion[/] (the config's success.kind is none, no "
            "success.goal): no episode is judged"
        )
    elif crit is None:  # judged by the plant's own metrics
        verdict = f"{s['n_success']}/{s['episodes']} episodes successful ({s.get('success_by')})"
    else:
        bands = ", ".join(
            f"{escape(n)} in [{lo:g}, {hi:g}] {escape(units.get(n, ''))}".rstrip()
            for n, (lo, hi) in crit["bands"].items()
        )
        verdict = f"{s['n_success']}/{s['n_judged']} episodes successful: "
        if crit.get("goal") == "terminated":
            verdict += "the plant terminated them (their goal)" + (
                f", {bands} at the end" if bands else ""
            )
        else:
            verdict += f"{bands} over the last {crit['hold_s']:g} s"
    started = s.get("n_started_in_band") or 0
    if started and s["n_success"] is not None:
        counted = bool(crit and crit.get("count_started_in_band"))
        verdict += f"; {started} started in the bands and stayed (start): " + (
            "counted as successes" if counted else "not judged"
        )
    notes = [verdict]
    ends = s.get("ends") or {}
    if set(ends) - {"duration", "unknown"}:
        notes.append(
            "episode ends: "
            + ", ".join(f"{n} {end}" for end, n in sorted(ends.items(), key=lambda kv: -kv[1]))
        )
    if hidden:
        notes.append(f"... {hidden} episodes not shown (--json lists all)")
    if hidden_states:
        notes.append(f"RMSE of {', '.join(hidden_states)}: --wide or --json")
    notes += [
        *(
            ["t ok: time to success; in the 'all' row the median over successful episodes"]
            if success_cols
            else []
        ),
        f"sat/boot: share of saturated/bootstrap steps; mem: inverse memory size at the end; "
        f"deadline misses: {s['deadline_misses']}"
        + (
            f"; link: {s['frames_lost']} frames lost, {s['frames_corrupt']} corrupt, "
            f"{100 * (s['not_learned_fraction'] or 0):.1f}% of transitions not learned"
            if s.get("frames_lost") or s.get("frames_corrupt")
            else ""
        ),
    ]
    if s["interrupted"]:
        notes.append("the run was interrupted; * marks an episode cut short")
    table.caption = "\n".join(notes)
    return table
