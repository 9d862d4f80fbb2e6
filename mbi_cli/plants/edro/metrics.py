"""Metrics of EdRo arm runs: end-effector path both ways, period, domain, contact; success.

Definitions (each per episode; the run summary takes the *last* episode, i.e. after
learning). "After the first period" drops the first demonstration period (the start from
rest) of the episode and of the demonstration alike:

- ``ee_path_mean_m``, ``ee_path_p95_m`` (imitation -> demonstration): distance from each
  imitated end-effector position, after the first demonstration period of the episode, to
  the nearest point of the demonstrated path (the polyline through the demonstrated
  end-effector positions), m. Small when the arm stays on the demonstrated path, but blind
  to a part of it that the arm never visits;
- ``ee_coverage``, ``ee_coverage_p95_m`` (demonstration -> imitation): the demonstrated path
  after its first period, resampled every millimetre of its length, and the distance of
  each of those points to the imitated path (the polyline through the imitated positions
  after the first period); ``ee_coverage`` is the share of the demonstrated path's length
  within ``COVERAGE_TOL_M`` (1 cm) of the imitated path, ``ee_coverage_p95_m`` the 95th
  percentile of that distance, m. A skipped lobe or a shortcut lowers the coverage however
  close the imitation stays to the demonstration;
- ``period_ratio``: period of the imitated motion / period of the demonstration, both
  estimated the same way (first autocorrelation peak of the mean-removed end-effector
  coordinates, after the first period);
- ``max_state_distance``: largest weighted L1 distance (the reference model's metric) from an
  imitated state to the nearest demonstrated state: how far the motion left the domain of
  the demonstrations;
- ``ee_extent_ratio``: size (bounding-box diagonal) of the imitated end-effector path after
  the first period / that of the demonstrated path;
- with contact forces logged (an obstacle): ``contact_peak_n``, ``contact_mean_n`` (mean over
  steps in contact), ``contact_time_s``, and ``travel_after_contact_m`` (end-effector path
  length after the first contact).

**Success** (:func:`arm_success`, ``success`` of each episode; ``mbi evaluate``'s verdict
for arm runs): the arm redid the demonstrated path, all of it, at about its pace. After the
first period,

- ``ee_coverage >= 0.95``: at least 95 % of the demonstrated path's length lies within
  1 cm of the imitated path (nothing skipped or cut short; equivalently the
  demonstration -> imitation distance has its 95th percentile within 1 cm),
- ``ee_path_p95_m <= 0.02``: 95 % of the imitated positions lie within 2 cm of the
  demonstrated path (no excursions, no shortcuts across it), and ``ee_path_mean_m <= 0.01``,
- ``0.8 <= period_ratio <= 1.2``: one loop takes 0.8-1.2 times the demonstrated period.

(assumed: the paper reports paths, not a pass mark. 1 cm is about twice the imitation's
typical distance on the shipped paths and a fifth of a figure-eight lobe's width; the pace
band is that of the arm issue. 2 cm leaves room for the corners of a path, where LLR cuts
the curve slightly, but not for a shortcut through the middle of a figure-eight.) An episode
too short to have anything after the first period fails.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mbi_cli.config import Config
from mbi_cli.evaluate.metrics import _num
from mbi_cli.io.runs import RunLog

CONTACT_THRESHOLD_N = 1e-6  #: a step is "in contact" when the force exceeds this
COVERAGE_TOL_M = 0.010  #: a demonstrated point is covered within this distance, m
COVERAGE_STEP_M = 0.001  #: the demonstrated path is resampled every this length, m
SUCCESS_COVERAGE = 0.95  #: least ``ee_coverage`` of a successful episode
SUCCESS_PATH_P95_M = 0.020  #: largest ``ee_path_p95_m`` of a successful episode, m
SUCCESS_PATH_MEAN_M = 0.010  #: largest ``ee_path_mean_m`` of a successful episode, m
SUCCESS_PERIOD_RATIO = (0.8, 1.2)  #: allowed ``period_ratio`` of a successful episode

#: The criterion in words, for tables, plots and the JSON summary.
SUCCESS_TEXT = (
    f"coverage >= {SUCCESS_COVERAGE:g} within {1000 * COVERAGE_TOL_M:g} mm, path "
    f"p95 <= {1000 * SUCCESS_PATH_P95_M:g} mm and mean <= {1000 * SUCCESS_PATH_MEAN_M:g} mm, "
    f"period ratio in [{SUCCESS_PERIOD_RATIO[0]:g}, {SUCCESS_PERIOD_RATIO[1]:g}]"
)


#: What an arm episode is judged by, for plots (``mbi evaluate``'s learning curve): each
#: quantity of an episode row with its unit scale and the band a success must be in.
JUDGED_BY = (
    {"key": "ee_coverage", "label": "coverage", "unit": "", "scale": 1.0,
     "low": SUCCESS_COVERAGE, "high": None},
    {"key": "ee_path_mean_m", "label": "path mean", "unit": "mm", "scale": 1000.0,
     "low": None, "high": SUCCESS_PATH_MEAN_M},
    {"key": "ee_path_p95_m", "label": "path p95", "unit": "mm", "scale": 1000.0,
     "low": None, "high": SUCCESS_PATH_P95_M},
    {"key": "period_ratio", "label": "period ratio", "unit": "", "scale": 1.0,
     "low": SUCCESS_PERIOD_RATIO[0], "high": SUCCESS_PERIOD_RATIO[1]},
)  # fmt: skip


def run_config(run: RunLog) -> Config | None:
    """The config a run log was made with, or None (see :meth:`RunLog.stored_config`)."""
    return run.stored_config()


def _ee(states: np.ndarray, params) -> np.ndarray:
    from mbi_cli.plants.edro.sim import end_effector

    return end_effector(np.asarray(states)[:, 0::2], params)


def polyline_distance(points: np.ndarray, paths: list[np.ndarray]) -> np.ndarray:
    """Distance of each point ``(n, 3)`` to the nearest segment of any polyline ``(m_i, 3)``."""
    best = np.full(len(points), np.inf)
    for path in paths:
        a, b = path[:-1], path[1:]
        ab = b - a
        L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
        for lo in range(0, len(points), 256):  # bounded memory: (256, m, 3)
            p = points[lo : lo + 256, None, :]
            t = np.clip(np.einsum("pij,ij->pi", p - a, ab) / L2, 0.0, 1.0)
            closest = a + t[..., None] * ab
            d = np.sqrt(((p - closest) ** 2).sum(-1)).min(axis=1)
            best[lo : lo + 256] = np.minimum(best[lo : lo + 256], d)
    return best


def resample_path(path: np.ndarray, step: float = COVERAGE_STEP_M) -> np.ndarray:
    """Points every ``step`` metres along a polyline ``(m, 3)`` (and its last point).

    Returns
    -------
    ndarray, shape (k, 3)
        Evenly spaced by arc length, so that a share of these points is a share of length.
        A polyline of one point (or of zero length) gives its first point.
    """
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return path[:1].copy()
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    ell = np.concatenate([[0.0], np.cumsum(seg)])
    if ell[-1] <= 0:
        return path[:1].copy()
    m = int(np.floor(ell[-1] / step + 1e-9))  # whole steps (rounding must not add one)
    at = step * np.arange(m + 1)
    if ell[-1] - at[-1] > 1e-9 * step:
        at = np.append(at, ell[-1])
    return np.stack([np.interp(at, ell, path[:, j]) for j in range(path.shape[1])], axis=1)


def path_coverage(
    demonstrated: list[np.ndarray],
    imitated: list[np.ndarray],
    tol: float = COVERAGE_TOL_M,
    step: float = COVERAGE_STEP_M,
) -> tuple[float | None, float | None]:
    """How much of the demonstrated path(s) the imitated path(s) pass near.

    Parameters
    ----------
    demonstrated : list of ndarray, each (m_i, 3)
        Demonstrated polylines, m (each resampled every ``step`` of its length).
    imitated : list of ndarray, each (n_j, 3)
        Imitated polylines, m.
    tol : float
        A demonstrated point is covered when an imitated polyline passes within ``tol``, m.
    step : float
        Resampling step, m.

    Returns
    -------
    (coverage, p95)
        Share of the demonstrated length within ``tol`` of the imitation, in [0, 1], and the
        95th percentile of the demonstration -> imitation distance, m; (None, None) when
        either side is empty.
    """
    imitated = [np.asarray(p, dtype=float) for p in imitated if len(p)]
    # a single imitated point is a polyline of one zero-length segment
    imitated = [p if len(p) > 1 else np.vstack([p, p]) for p in imitated]
    pts = [resample_path(p, step) for p in demonstrated if len(p)]
    if not imitated or not pts:
        return None, None
    d = polyline_distance(np.concatenate(pts), imitated)
    return float(np.mean(d <= tol)), float(np.percentile(d, 95))


def arm_success(row: dict[str, Any]) -> bool:
    """Whether an episode's arm metrics pass the success criterion (module docstring).

    Parameters
    ----------
    row : dict
        One episode of :func:`arm_metrics` (``ee_coverage``, ``ee_path_p95_m``,
        ``ee_path_mean_m``, ``period_ratio``; None anywhere fails).
    """
    cov, p95, mean, ratio = (row.get(k) for k in ("ee_coverage", "ee_path_p95_m",
                                                   "ee_path_mean_m", "period_ratio"))  # fmt: skip
    if cov is None or p95 is None or mean is None or ratio is None:
        return False
    lo, hi = SUCCESS_PERIOD_RATIO
    return bool(
        cov >= SUCCESS_COVERAGE
        and p95 <= SUCCESS_PATH_P95_M
        and mean <= SUCCESS_PATH_MEAN_M
        and lo <= ratio <= hi
    )


def motion_period(x: np.ndarray, Ts: float, min_period_s: float = 0.5) -> float | None:
    """Period (s) of a roughly periodic multi-dimensional signal ``(n, k)``, or None.

    The first local maximum of the summed autocorrelation of the mean-removed coordinates
    beyond ``min_period_s``, refined by a parabola through its neighbours.
    """
    x = np.asarray(x, dtype=float)
    x = x - x.mean(axis=0)
    n = len(x)
    if n < 8 or not np.any(x):
        return None
    ac = np.zeros(n)
    for j in range(x.shape[1]):
        f = np.fft.rfft(x[:, j], 2 * n)
        ac += np.fft.irfft(f * np.conj(f))[:n]
    ac /= np.arange(n, 0, -1)  # unbiased: each lag averages over its own overlap
    lo = max(2, int(np.ceil(min_period_s / Ts)))
    hi = int(0.75 * n)  # lags with too little overlap are noise
    for i in range(lo, hi - 1):
        if ac[i] > 0 and ac[i] >= ac[i - 1] and ac[i] > ac[i + 1]:
            denom = ac[i - 1] - 2 * ac[i] + ac[i + 1]
            shift = 0.5 * (ac[i - 1] - ac[i + 1]) / denom if denom != 0 else 0.0
            return float((i + shift) * Ts)
    return None


def arm_metrics(run: RunLog, demo_states: list[np.ndarray]) -> dict[str, Any] | None:
    """Arm metrics of every episode and of the last one (module docstring), or None when
    the run is not an EdRo run.

    Parameters
    ----------
    run : RunLog of an EdRo run (its stored config names the arm's geometry)
    demo_states : the demonstrations' state trajectories, each (n_i, 6)
    """
    cfg = run_config(run)
    if cfg is None or cfg.plant.type != "edro":
        return None
    params = cfg.plant.params
    Ts = run.Ts
    demo_paths = [_ee(s, params) for s in demo_states]
    all_demo = np.concatenate(demo_states)
    demo_ee = np.concatenate(demo_paths)
    demo_period = motion_period(demo_ee, Ts)
    skip = int(round(demo_period / Ts)) if demo_period else 0
    demo_tails = [p[skip:] if len(p) > skip + 2 else p for p in demo_paths]
    demo_tail = np.concatenate(demo_tails)
    demo_extent = float(np.linalg.norm(np.ptp(demo_tail, axis=0)))
    w = np.asarray(cfg.reference.weights, dtype=float)
    episodes = []
    for ep in run.episodes:
        states = ep.state[1:]
        ee = _ee(states, params)
        tail = ee[skip:] if len(ee) > skip + 2 else ee
        d = polyline_distance(tail, demo_paths) if len(tail) else np.array([])
        coverage, coverage_p95 = path_coverage(demo_tails, [tail])
        period = motion_period(tail, Ts) if len(tail) > 8 else None
        dist_state = np.array(
            [np.min(np.abs(all_demo - s) @ w) for s in states] if len(states) else [np.nan]
        )
        row: dict[str, Any] = {
            "index": ep.index,
            "ee_path_mean_m": float(d.mean()) if d.size else None,
            "ee_path_p95_m": float(np.percentile(d, 95)) if d.size else None,
            "ee_coverage": coverage,
            "ee_coverage_p95_m": coverage_p95,
            "period_s": period,
            "period_ratio": (period / demo_period) if (period and demo_period) else None,
            "max_state_distance": float(np.nanmax(dist_state)) if len(states) else None,
            "ee_extent_ratio": (
                float(np.linalg.norm(np.ptp(tail, axis=0))) / demo_extent
                if len(tail) and demo_extent > 0
                else None
            ),
        }
        force = ep.extras.get("contact_force")
        if force is not None:
            touching = force > CONTACT_THRESHOLD_N
            row["contact_peak_n"] = float(force.max()) if len(force) else 0.0
            row["contact_mean_n"] = float(force[touching].mean()) if touching.any() else 0.0
            row["contact_time_s"] = float(touching.sum() * Ts)
            if touching.any():
                first = int(np.argmax(touching))
                seg = np.diff(ee[first:], axis=0)
                row["travel_after_contact_m"] = float(np.linalg.norm(seg, axis=1).sum())
            else:
                row["travel_after_contact_m"] = None
        row["success"] = arm_success(row)
        episodes.append(row)
    last = episodes[-1] if episodes else {}
    summary = {k: v for k, v in last.items() if k != "index"}
    summary["demo_period_s"] = demo_period
    summary["evaluated_episode"] = last.get("index")
    summary["n_success"] = sum(1 for r in episodes if r["success"])
    summary["success_criterion"] = SUCCESS_TEXT
    summary["judged_by"] = [dict(q) for q in JUDGED_BY]
    return {"summary": summary, "episodes": episodes}


def arm_table(arm: dict):
    """A ``rich`` table of :func:`mbi_cli.plants.edro.metrics.arm_metrics`: one row per episode."""
    from rich import box
    from rich.table import Table

    rows = arm["episodes"]
    contact = any(r.get("contact_peak_n") for r in rows)  # only when something was touched
    table = Table(
        title="End-effector path (after the first demonstration period)",
        title_justify="left",
        box=box.SIMPLE_HEAD,
        show_edge=False,
        collapse_padding=True,
        caption_justify="left",
    )
    cols = ["ep", "ok", "mean\n\\[mm]", "p95\n\\[mm]", "cover-\nage", "cov p95\n\\[mm]",
            "period\nratio", "max state\ndistance", "extent\nratio"]  # fmt: skip
    if contact:
        cols += ["contact\npeak [N]", "contact\nmean [N]", "contact\n\\[s]", "travel\n\\[m]"]
    for c in cols:
        table.add_column(c, justify="center" if c == "ok" else "right")

    def mm(v):
        return _num(None if v is None else 1000 * v, ".1f")

    for r in rows:
        ok = r.get("success")
        verdict = "-" if ok is None else ("[green]yes[/]" if ok else "[red]no[/]")
        cells = [str(r["index"]), verdict, mm(r["ee_path_mean_m"]), mm(r["ee_path_p95_m"]),
                 _num(r.get("ee_coverage"), ".2f"), mm(r.get("ee_coverage_p95_m")),
                 _num(r["period_ratio"], ".2f"), _num(r["max_state_distance"], ".3f"),
                 _num(r["ee_extent_ratio"], ".2f")]  # fmt: skip
        if contact:
            cells += [_num(r.get("contact_peak_n"), ".2f"), _num(r.get("contact_mean_n"), ".2f"),
                      _num(r.get("contact_time_s"), ".2f"),
                      _num(r.get("travel_after_contact_m"), ".3f")]  # fmt: skip
        table.add_row(*cells)
    s = arm["summary"]
    n_ok = sum(1 for r in rows if r.get("success"))
    table.caption = (
        f"arm success: {n_ok}/{len(rows)} episodes ({s.get('success_criterion', SUCCESS_TEXT)})\n"
        f"mean, p95: imitation -> demonstrated path; coverage: share of the demonstrated path "
        f"within {1000 * COVERAGE_TOL_M:g} mm of the imitated one, cov p95: demonstration -> "
        f"imitation\nsummary = episode {s.get('evaluated_episode')} (the last); demonstration "
        f"period {_num(s.get('demo_period_s'), '.2f')} s"
    )
    return table
