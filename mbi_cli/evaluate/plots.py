"""Plots of an imitation run (``mbi evaluate --plots DIR``), written as PNG files.

- ``phase_plane.png``: alpha against alpha_dot, the demonstrations in grey and the imitated
  trajectories coloured by episode (the paper's Figs. 4-5). Lines break where alpha wraps
  at +/-pi instead of crossing the plot.
- ``episode_XXX.png``: desired ``R(s_t)`` and reached ``s_{t+1}`` per state dimension and
  the input over time for one episode (the paper's Fig. 6).
- ``learning_curve.png``: tracking RMSE per state dimension and time to success against
  the episode number (successes as the run's criterion, or the plant's metrics, judge).

Figures are drawn on matplotlib's Agg canvas without pyplot: no display is needed and
no global matplotlib state is changed.
"""

from __future__ import annotations

import io
import math
import os
import textwrap
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from mbi_cli.core.angles import wrap_angle
from mbi_cli.core.episode import BOOTSTRAP, SATURATED, EpisodeLog
from mbi_cli.errors import ConfigError, DataFormatError, InputError
from mbi_cli.evaluate.metrics import (
    SuccessBands,
    angle_dimension,
    criterion_of_run,
    episode_metrics,
    evaluate_run,
)
from mbi_cli.io.demos import DemoSet
from mbi_cli.io.runs import RunLog
from mbi_cli.storage.outputs import write_atomic

__all__ = ["plot_episode", "plot_learning_curve", "plot_phase_plane", "plot_run"]

_DPI = 120
_PI_TICKS = ([-math.pi, -math.pi / 2, 0.0, math.pi / 2, math.pi], ["-π", "-π/2", "0", "π/2", "π"])


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def _break_wraps(x: np.ndarray, *others: np.ndarray) -> tuple[np.ndarray, ...]:
    """Insert NaN where the angle ``x`` jumps by more than pi (a wrap at +/-pi).

    Parameters
    ----------
    x : (n,) angles, rad
    others : (n,) arrays plotted against or with ``x``

    Returns
    -------
    tuple of (n + k,) arrays
        ``x`` and ``others`` with NaN at the k jumps, so lines stop instead of crossing.
    """
    x = np.asarray(x, dtype=float)
    jumps = np.flatnonzero(np.abs(np.diff(x)) > math.pi) + 1
    return tuple(np.insert(np.asarray(a, dtype=float), jumps, np.nan) for a in (x, *others))


def save_figure(fig: Figure, path: Path, dpi: int = _DPI) -> Path:
    """Write ``fig`` as a PNG atomically (a failure leaves the previous plot, and says so).

    zlib level 1: a tenth larger files than matplotlib's 6, and the encoding a third faster.
    """
    FigureCanvasAgg(fig)
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format="png", pil_kwargs={"compress_level": 1})
    write_atomic(path, buf.getvalue(), "plot")
    return Path(path)


# Fixed margins, in inches, instead of matplotlib's constrained layout: that layout measures
# every text by drawing the figure once more (about a third of a plot's CPU, profiled). The
# left margin is measured from the y tick labels themselves (the only text whose width
# depends on the data); the rest is the same for every plot. 10 pt text.
_CHAR_IN = 0.09  # the width of one tick label character (DejaVu Sans digits), in
_LINE_IN = 0.2  # the height of one line of text, in


def _tick_chars(ax) -> int:
    """The longest y tick label of ``ax`` within its limits, in characters."""
    lo, hi = sorted(ax.get_ylim())
    labels = []
    y = ax.yaxis
    for locs, formatter in ((y.get_majorticklocs(), y.get_major_formatter()),
                            (y.get_minorticklocs(), y.get_minor_formatter())):  # fmt: skip
        shown = [v for v in locs if lo <= v <= hi]
        labels += formatter.format_ticks(shown) if shown else []
    return max((len(text.strip("$")) for text in labels), default=1)


def _fixed_layout(fig: Figure, axes, *, title_lines: int = 0, below_lines: int = 1,
                  right_in: float = 0.25, gap_in: float = 0.15) -> None:  # fmt: skip
    """Margins for ``axes`` (stacked, one column; x labels on the last only): room for the
    y tick labels and label on the left, ``title_lines`` above, ``below_lines`` below
    (the x tick labels and label are one), ``gap_in`` between panels."""
    w, h = fig.get_size_inches()
    left = 0.3 + _LINE_IN + _CHAR_IN * max(_tick_chars(ax) for ax in axes)
    top = 0.12 + _LINE_IN * title_lines
    bottom = 0.22 + _LINE_IN * (below_lines + 1)
    panel = (h - top - bottom - gap_in * (len(axes) - 1)) / len(axes)
    fig.subplots_adjust(left=left / w, right=1 - right_in / w, top=1 - top / h,
                        bottom=bottom / h, hspace=gap_in / panel)  # fmt: skip


def _plain_log_labels(ax) -> None:
    """Log-scale tick labels as plain numbers (0.01, 0.1, 1), not mathtext powers of ten:
    parsing those is a tenth of a learning curve's CPU."""
    from matplotlib.ticker import LogFormatter

    class Plain(LogFormatter):  # the log scale's choice of labelled ticks, as 0.002, 0.01
        def _num_to_string(self, x, vmin, vmax):
            return f"{x:g}"

    ax.yaxis.set_major_formatter(Plain())
    ax.yaxis.set_minor_formatter(Plain(labelOnlyBase=False))


def _phase_dims(run: RunLog) -> tuple[int, int]:
    angle = angle_dimension(run.state_names, run.periodic)
    if run.n_state < 2:
        raise InputError("phase plane: needs at least 2 state dimensions")
    x = 0 if angle is None else angle
    y = next(j for j in range(run.n_state) if j != x)
    return x, y


def _prepare(run: RunLog, dim: int, values: np.ndarray) -> np.ndarray:
    return np.asarray(wrap_angle(values), dtype=float) if run.periodic[dim] else values


#: Colours of up to 10 episodes: tab10 without its grey (the demonstrations') and its cyan
#: (the reference field's), with black and a dark orange instead.
_EPISODE_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                   "tab:pink", "tab:olive", "black", "#b15928")  # fmt: skip


def plot_phase_plane(
    run: RunLog,
    path: str | os.PathLike,
    demos: DemoSet | None = None,
    reference=None,
    criterion: SuccessBands | None | str = "config",
) -> Path:
    """Write the phase plane (first periodic state against the next) of all episodes, the
    demos and, for a 2-state system, the reference model's field (the paper's Fig. 4).

    Parameters
    ----------
    run : RunLog with d >= 2 (x: the first periodic dimension, y: the next other one)
    path : PNG file to write
    demos : DemoSet, optional, drawn in grey underneath
    reference : LLR, optional; the field R(s) - s drawn as arrows over a grid (d = 2 only)
    criterion : success criterion whose bands are shaded, as given to :func:`evaluate_run`

    Returns
    -------
    Path
    """
    path = Path(path)
    xd, yd = _phase_dims(run)
    fig = Figure(figsize=(7.5, 5.5))
    ax = fig.add_subplot()
    handles: list = []
    if demos is not None:
        if demos.state_names != run.state_names:
            raise InputError(
                f"demos {demos.source}: state {list(demos.state_names)} does not match the "
                f"run's {list(run.state_names)}"
            )
        for demo in demos.demos:
            x, y = _break_wraps(_prepare(run, xd, demo.state[:, xd]), demo.state[:, yd])
            ax.plot(x, y, color="0.6", lw=1.0, alpha=0.8, zorder=1)
        handles.append(Line2D([], [], color="0.6", lw=1.5, label="demonstrations"))
    n = len(run.episodes)
    few = n <= len(_EPISODE_COLORS)
    cmap = colormaps["viridis"]
    norm = Normalize(vmin=0, vmax=max(n - 1, 1))
    for i, ep in enumerate(run.episodes):
        state = np.asarray(ep.state, dtype=float)
        color = _EPISODE_COLORS[i] if few else cmap(norm(i))
        x, y = _break_wraps(_prepare(run, xd, state[:, xd]), state[:, yd])
        ax.plot(x, y, color=color, lw=1.4 if few else 0.8, alpha=1.0 if few else 0.7, zorder=2)
        ax.plot(state[0, xd], state[0, yd], "o", color=color, ms=4, zorder=3)
        if few:
            handles.append(Line2D([], [], color=color, lw=1.5, label=f"episode {ep.index}"))
    if not few:
        sm = ScalarMappable(
            norm=Normalize(run.episodes[0].index, run.episodes[-1].index), cmap=cmap
        )
        fig.colorbar(sm, ax=ax, label="imitated trajectory: episode", fraction=0.08, pad=0.02)
        handles.append(Line2D([], [], color=cmap(0.7), lw=1.5, label="imitated (colour = episode)"))
    if n:
        handles.append(Line2D([], [], color="k", marker="o", ls="", ms=4, label="start of episode"))
    if reference is not None and run.n_state == 2 and reference.n_inputs == 2:
        _draw_field(ax, run, reference, xd, yd)
        handles.append(Line2D([], [], color="tab:cyan", lw=1.2, label="reference R(s) − s"))
    crit = criterion_of_run(run) if isinstance(criterion, str) else criterion
    goal = _goal_box(crit, xd, yd)
    if goal is not None:  # where success requires the state to stay, on x, y or both
        from matplotlib.patches import Patch, Rectangle

        (x0, x1), (y0, y1) = goal
        style = {"color": "tab:green", "alpha": 0.2, "lw": 0, "zorder": 0}
        if x0 is not None and y0 is not None:
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, **style))
        elif x0 is not None:
            ax.axvspan(x0, x1, **style)
        else:
            ax.axhspan(y0, y1, **style)
        handles.append(Patch(color="tab:green", alpha=0.3, label="success band"))
    if run.periodic[xd]:
        ax.set_xlim(-math.pi, math.pi)
        ax.set_xticks(*_PI_TICKS)
    ax.set_xlabel(_label(run.state_names[xd], run.units[xd]))
    ax.set_ylabel(_label(run.state_names[yd], run.units[yd]))
    ax.set_title(
        f"Phase plane: {n} imitated episode{'s' if n != 1 else ''}"
        + ("" if demos is None else f" and {len(demos.demos)} demonstrations")
    )
    ax.grid(True, alpha=0.3)
    # below the axes: never over a trajectory, and no search for the emptiest corner
    # (loc="best" scored every plotted point: 0.9 s of a warm mbi run's 7.4 s, profiled)
    ncols = min(4, max(len(handles), 1))
    rows = -(-len(handles) // ncols)
    _fixed_layout(fig, [ax], title_lines=1.5, below_lines=1.5 + 1.1 * rows)
    below = 0.55 / (ax.get_position().height * fig.get_size_inches()[1])  # under the x label
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -below), ncols=ncols,
              fontsize="small", frameon=False)  # fmt: skip
    return save_figure(fig, path)


def _input_limits(run: RunLog) -> tuple[np.ndarray, np.ndarray] | None:
    """Input limits from the run's config YAML, when it has one that parses."""
    try:
        cfg = run.stored_config()
    except ConfigError:  # judged by a criterion given on purpose: only the lines are lost
        return None
    if cfg is None:
        return None
    lo, hi = np.asarray(cfg.system.u_low), np.asarray(cfg.system.u_high)
    return (lo, hi) if lo.shape == (run.n_input,) else None


def _shade(ax, t: np.ndarray, mask: np.ndarray, Ts: float, color: str) -> None:
    """Shade the steps where ``mask`` is set (runs of consecutive steps as one span)."""
    if not mask.any():
        return
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        ax.axvspan(t[a], t[b - 1] + Ts, color=color, alpha=0.15, lw=0)


def _draw_field(ax, run: RunLog, reference, xd: int, yd: int, n: int = 21) -> None:
    """Arrows of the reference model's state change over a grid spanning the data."""
    states = [np.asarray(ep.state, dtype=float) for ep in run.episodes]
    pts = np.concatenate([*states, reference.inputs]) if states else reference.inputs
    lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
    if run.periodic[xd]:
        lo[xd], hi[xd] = -math.pi, math.pi
    gx, gy = np.meshgrid(np.linspace(lo[xd], hi[xd], n), np.linspace(lo[yd], hi[yd], n))
    q = np.zeros((gx.size, 2))
    q[:, xd], q[:, yd] = gx.ravel(), gy.ravel()
    ds = reference.predict(q)
    # direction only, equal length in axes units: the step sizes differ by orders of
    # magnitude across the plane, and the field's shape is what the figure shows
    span = np.array([hi[xd] - lo[xd], hi[yd] - lo[yd]])
    span[span <= 0] = 1.0
    v = np.stack([ds[:, xd] / span[0], ds[:, yd] / span[1]], axis=1)
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    v = np.where(norm > 0, v / np.where(norm > 0, norm, 1), 0.0) * (0.6 / n)
    ax.quiver(q[:, xd], q[:, yd], v[:, 0] * span[0], v[:, 1] * span[1], color="tab:cyan",
              alpha=0.7, angles="xy", scale_units="xy", scale=1.0, width=0.0025,
              headwidth=4, zorder=0)  # fmt: skip


def _goal_box(crit: SuccessBands | None, xd: int, yd: int):
    if crit is None:
        return None
    bands = {j: (lo, hi) for j, lo, hi in crit.bands}
    if xd not in bands and yd not in bands:
        return None
    return bands.get(xd, (None, None)), bands.get(yd, (None, None))


def plot_episode(
    run: RunLog,
    ep: EpisodeLog,
    path: str | os.PathLike,
    criterion: SuccessBands | None | str = "config",
) -> Path:
    """Write desired vs reached state per dimension and the input over time for one episode.

    Parameters
    ----------
    run : the RunLog holding ``ep`` (names, units, Ts)
    ep : the episode; ``state`` (T+1, d), ``desired`` (T, d), ``u`` (T, n_u)
    path : PNG file to write
    criterion : success criterion (see ``evaluate_run``); its bands are drawn

    Returns
    -------
    Path
    """
    path = Path(path)
    d, n_u = run.n_state, run.n_input
    T = ep.n_steps
    t = np.asarray(ep.t, dtype=float)
    t_next = t + run.Ts
    state = np.asarray(ep.state, dtype=float)
    desired = np.asarray(ep.desired, dtype=float)
    u = np.asarray(ep.u, dtype=float).reshape(T, n_u)
    flags = np.asarray(ep.flags, dtype=np.uint8)
    crit = criterion_of_run(run) if isinstance(criterion, str) else criterion
    m = episode_metrics(ep, run, crit)
    bands = {} if crit is None else {j: (lo, hi) for j, lo, hi in crit.bands}

    fig = Figure(figsize=(8.5, 2.3 * (d + n_u) + 0.6))
    axes = fig.subplots(d + n_u, 1, sharex=True, squeeze=False)[:, 0]
    boot = (flags & BOOTSTRAP) != 0
    for j in range(d):
        ax = axes[j]
        reached, want = state[1:, j], desired[:, j]
        if run.periodic[j]:
            reached = np.asarray(wrap_angle(reached))
            want = np.asarray(wrap_angle(want))
            r, tr = _break_wraps(reached, t_next)
            w, tw = _break_wraps(want, t_next)
            ax.set_ylim(-math.pi * 1.05, math.pi * 1.05)
            ax.set_yticks(*_PI_TICKS)
        else:
            tr, r, tw, w = t_next, reached, t_next, want
        # plain Unicode labels, not mathtext: parsing "$R(s_t)$" cost a run ~0.1 s of CPU
        ax.plot(tw, w, color="tab:orange", lw=1.6, ls="--", label="desired R(sₜ)")
        ax.plot(tr, r, color="tab:blue", lw=1.2, label="reached sₜ₊₁")
        if j in bands:
            ax.axhspan(*bands[j], color="tab:green", alpha=0.12, lw=0, label="success band")
            if m["time_to_success_s"] is not None:
                ax.axvline(
                    t[0] + m["time_to_success_s"] if T else 0.0,
                    color="tab:green",
                    lw=1,
                    ls=":",
                    label="in the bands from here",
                )
        _shade(ax, t, boot, run.Ts, "tab:purple")
        ax.set_ylabel(_label(run.state_names[j], run.units[j]))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="small", framealpha=0.9)
    limits = _input_limits(run)
    sat = (flags & SATURATED) != 0
    for k in range(n_u):
        ax = axes[d + k]
        if T:
            ax.step(
                np.append(t, t[-1] + run.Ts),
                np.append(u[:, k], u[-1, k]),
                where="post",
                color="tab:red",
                lw=1.2,
                label=f"applied {run.input_names[k]}",
            )
        if sat.any():
            ax.plot(t[sat], u[sat, k], "x", color="k", ms=3, label="saturated")
        if limits is not None:
            for v in (limits[0][k], limits[1][k]):
                ax.axhline(v, color="0.4", lw=0.8, ls="--")
        _shade(ax, t, boot, run.Ts, "tab:purple")
        ax.set_ylabel(_label(run.input_names[k], run.input_units[k]))
        ax.grid(True, alpha=0.3)
        handles, _ = ax.get_legend_handles_labels()
        if limits is not None:
            handles.append(Line2D([], [], color="0.4", lw=0.8, ls="--", label="input limits"))
        if boot.any():
            from matplotlib.patches import Patch

            handles.append(Patch(color="tab:purple", alpha=0.15, label="bootstrap steps"))
        if handles:
            ax.legend(handles=handles, loc="upper right", fontsize="small", framealpha=0.9)
    if T == 0:
        axes[0].text(
            0.5, 0.5, "no steps recorded", transform=axes[0].transAxes, ha="center", va="center"
        )
    axes[-1].set_xlabel("time [s]")
    if m["success"] is None or crit is None:
        verdict = ""
    elif m["started_in_band"]:
        verdict = ": started in the success bands and stayed" + (
            "" if m["success"] else " (not counted as a success)"
        )
    elif m["success"]:
        verdict = f": successful after {m['time_to_success_s']:.2f} s"
    elif not T:
        verdict = ": no steps recorded"
    elif crit.goal == "terminated":
        verdict = f": not terminated at its goal (ended: {ep.end or 'not recorded'})"
    else:
        verdict = f": not in the success bands for the last {crit.hold_s:g} s"
    rmse = ", ".join(
        f"{n} {v:.3g} {run.units[i]}"
        for i, (n, v) in enumerate(m["tracking_rmse"].items())
        if v is not None
    )
    controller = run.meta.get("controller")
    who = f" ({controller} controller)" if isinstance(controller, str) else ""
    title = (
        f"Episode {ep.index}{who}{verdict}"
        + (" (interrupted)" if ep.interrupted else "")
        # many states make a long line: wrapped, so the title is never clipped
        + ("\n" + textwrap.fill(f"tracking RMSE: {rmse}", 95) if rmse else "")
    )
    fig.suptitle(title, fontsize="medium", y=1 - 0.08 / fig.get_size_inches()[1], va="top")
    _fixed_layout(fig, axes, title_lines=title.count("\n") + 1.3)
    return save_figure(fig, path)


def plot_learning_curve(run: RunLog, path: str | os.PathLike, result: dict | None = None) -> Path:
    """Write tracking RMSE (per state dimension) and what success is judged by against the
    episode: the time to success for a band criterion, or, for a run its plant's metrics
    judge (the arm: coverage, path error, period ratio), each of those quantities with the
    band a success must be in.

    Parameters
    ----------
    run : RunLog
    path : PNG file to write
    result : :func:`evaluate_run`'s result for ``run`` (computed when None)

    Returns
    -------
    Path
    """
    path = Path(path)
    result = evaluate_run(run) if result is None else result
    rows = result["episodes"]
    s = result["summary"]
    crit = s.get("success_criterion")
    judged_by = [] if crit else list(s.get("success_judged_by") or [])
    idx = np.array([r["index"] for r in rows], dtype=float)
    d = run.n_state
    n_panels = d + max(1, len(judged_by))
    marker = "o" if len(rows) <= 60 else None
    fig = Figure(figsize=(8.0, 2.2 * n_panels + 0.6))
    axes = fig.subplots(n_panels, 1, sharex=True, squeeze=False)[:, 0]
    for j, name in enumerate(run.state_names):
        ax = axes[j]
        v = np.array(
            [np.nan if r["tracking_rmse"][name] is None else r["tracking_rmse"][name] for r in rows]
        )
        ax.plot(idx, v, marker=marker, ms=3, lw=1.2, color="tab:blue")
        if np.any(v > 0):
            ax.set_yscale("log")
            _plain_log_labels(ax)
        ax.set_ylabel(_label(f"RMSE {name}", run.units[j]))
        ax.grid(True, which="both", alpha=0.3)
    judged = np.array([r["success"] is not None for r in rows], dtype=bool)
    ok = np.array([bool(r["success"]) for r in rows], dtype=bool)
    if judged_by:
        for i, (ax, q) in enumerate(zip(axes[d:], judged_by, strict=True)):
            _judged_panel(ax, q, rows, idx, judged, ok, legend=i == 0)
    else:
        _time_to_success_panel(axes[d], result, idx, judged, ok)
    axes[-1].set_xlabel("episode")
    rate = "" if s["success_rate"] is None else f", success rate {100 * s['success_rate']:.0f}%"
    if rate and s.get("n_judged") is not None and s["n_judged"] != len(rows):
        rate += f" of the {s['n_judged']} judged"
    by = s.get("success_by") if s["success_rate"] is not None and not crit else None
    by = "\n" + textwrap.fill(f"success: {by}", 90) if by else ""  # a plant's criterion
    title = f"Learning curve: {len(rows)} episodes{rate}{by}"
    fig.suptitle(title, fontsize="medium", y=1 - 0.08 / fig.get_size_inches()[1], va="top")
    if len(rows) and idx.max() - idx.min() < 20:
        axes[-1].set_xticks(idx)
    _fixed_layout(fig, axes, title_lines=title.count("\n") + 1.3)
    return save_figure(fig, path)


def _time_to_success_panel(ax, result: dict, idx, judged, ok) -> None:
    """Time to success of the successes, a cross above them for each failure."""
    rows = result["episodes"]
    crit = result["summary"].get("success_criterion")
    y_top = None
    t_up = np.array(
        [np.nan if r.get("time_to_success_s") is None else r["time_to_success_s"] for r in rows]
    )
    ax.plot(idx[ok], t_up[ok], "o", ms=4, color="tab:green", label="succeeded: time to success")
    why = "not judged"
    if crit and crit.get("goal") == "terminated":
        why = "not terminated at the goal"
    elif crit:
        why = f"not in the bands for the last {crit['hold_s']:g} s"
    started = np.array([bool(r.get("started_in_band")) for r in rows], dtype=bool)
    bad = judged & ~ok
    idle = started & ~judged  # started in the bands: neither a success nor a failure
    if bad.any() or idle.any():
        top = np.nanmax(t_up) if ok.any() else 1.0
        fail_y = top * 1.1 + 0.05
        if bad.any():
            ax.plot(
                idx[bad], np.full(bad.sum(), fail_y), "x", ms=6, color="tab:red",
                label=f"failed ({why})",
            )  # fmt: skip
        if idle.any():
            ax.plot(
                idx[idle], np.full(idle.sum(), fail_y), "s", ms=5, color="tab:orange",
                mfc="none", label="started in the bands (not judged)",
            )  # fmt: skip
        y_top = fail_y * 1.1
    if result["summary"]["median_time_to_success_s"] is not None:
        ax.axhline(
            result["summary"]["median_time_to_success_s"],
            color="tab:green",
            lw=0.8,
            ls="--",
            label="median over successes",
        )
    ax.set_ylabel("time to success [s]")
    ax.grid(True, alpha=0.3)
    if rows:
        ax.legend(loc="upper right", fontsize="small", framealpha=0.9)
        ax.set_ylim(0, y_top)


def _judged_panel(ax, q: dict, rows: list[dict], idx, judged, ok, legend: bool) -> None:
    """One quantity a plant judges success by: its value per episode (green where the
    episode succeeded, red where it failed) and the band a success must be in."""
    scale = float(q.get("scale") or 1.0)
    v = np.array(
        [np.nan if (r.get("judged") or {}).get(q["key"]) is None
         else scale * r["judged"][q["key"]] for r in rows], dtype=float,
    )  # fmt: skip
    ax.plot(idx, v, lw=0.8, color="0.6")
    ax.plot(idx[ok], v[ok], "o", ms=4, color="tab:green", label="succeeded")
    bad = judged & ~ok
    ax.plot(idx[bad], v[bad], "x", ms=6, color="tab:red", label="failed")
    lo, hi = q.get("low"), q.get("high")
    for bound in (lo, hi):
        if bound is not None:
            ax.axhline(scale * bound, color="tab:green", lw=0.8, ls="--")
    finite = v[np.isfinite(v)]
    if finite.size and finite.min() > 0 and finite.max() > 30 * finite.min():
        ax.set_yscale("log")  # a first episode metres off must not flatten the rest
        _plain_log_labels(ax)
    if lo is not None or hi is not None:
        bottom, top = ax.get_ylim()  # an open side of the band reaches the axis' edge
        ax.axhspan(
            scale * lo if lo is not None else bottom, scale * hi if hi is not None else top,
            color="tab:green", alpha=0.08, lw=0, label="success band",
        )  # fmt: skip
        ax.set_ylim(bottom, top)
    ax.set_ylabel(_label(q["label"], q.get("unit") or ""))
    ax.grid(True, which="both", alpha=0.3)
    if rows and legend:
        ax.legend(loc="upper right", fontsize="small", framealpha=0.9)


def _pick_episode(run: RunLog, episode: int | None) -> EpisodeLog:
    if not run.episodes:
        raise InputError(f"{run.source}: the run holds no episodes to plot")
    if episode is None:
        return run.episodes[0]
    for ep in run.episodes:
        if ep.index == episode:
            return ep
    have = [ep.index for ep in run.episodes]
    shown = f"{have[0]}..{have[-1]}" if len(have) > 8 else ", ".join(map(str, have))
    raise InputError(f"episode: no episode {episode} in {run.source} (episodes: {shown})")


def plot_run(
    run: RunLog,
    out_dir: str | os.PathLike,
    demos: DemoSet | None = None,
    episode: int | None = None,
    result: dict | None = None,
    criterion: SuccessBands | None | str = "config",
    episodes: Iterable[int] | str | None = None,
    reference=None,
) -> list[Path]:
    """Write the run's plots as PNG files into ``out_dir`` (created when missing).

    Parameters
    ----------
    run : RunLog
    out_dir : folder for the PNGs
    demos : DemoSet, optional
        Demonstrations drawn in grey on the phase plane.
    episode : int, optional
        ``EpisodeLog.index`` of the episode for ``episode_XXX.png``; default the first.
    result : :func:`evaluate_run`'s result, to avoid computing it twice
    criterion : success criterion, as given to :func:`evaluate_run`
    episodes : indices of the episodes that get a detail plot, or ``"all"`` (overrides
        ``episode``)
    reference : LLR, optional; its field is drawn on the phase plane

    Returns
    -------
    list of Path
        ``phase_plane.png``, ``episode_XXX.png`` and ``learning_curve.png`` (the phase plane
        only with >= 2 state dimensions; the episode and learning curve only with episodes).

    Raises
    ------
    InputError
        ``episode`` is not in the run, or ``demos`` has another state layout.
    DataFormatError
        ``out_dir`` cannot be created.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DataFormatError(f"{out}: cannot create the plot folder: {exc}") from None
    paths: list[Path] = []
    if episodes == "all":
        chosen = list(run.episodes)
    elif episodes is not None:
        chosen = [_pick_episode(run, int(i)) for i in episodes]
    elif run.episodes or episode is not None:
        chosen = [_pick_episode(run, episode)]
    else:
        chosen = []
    if run.n_state >= 2:
        paths.append(plot_phase_plane(run, out / "phase_plane.png", demos, reference, criterion))
    for ep in chosen:
        paths.append(plot_episode(run, ep, out / f"episode_{ep.index:03d}.png", criterion))
    if chosen:
        if result is None:
            result = evaluate_run(run, criterion)
        paths.append(plot_learning_curve(run, out / "learning_curve.png", result))
    return paths
