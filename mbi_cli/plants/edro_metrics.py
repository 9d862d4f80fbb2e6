"""Metrics of EdRo arm runs: end-effector path, period, domain, contact.

Definitions (each per episode; the run summary takes the *last* episode, i.e. after
learning):

- ``ee_path_mean_m``, ``ee_path_p95_m``: distance from each imitated end-effector position,
  after the first demonstration period of the episode, to the nearest point of the
  demonstrated path (the polyline through the demonstrated end-effector positions), m;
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
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mbi_cli.config import Config, config_from_yaml_text
from mbi_cli.errors import DataFormatError
from mbi_cli.evaluate.metrics import _num
from mbi_cli.io.runs import RunLog

CONTACT_THRESHOLD_N = 1e-6  #: a step is "in contact" when the force exceeds this


def run_config(run: RunLog) -> Config | None:
    """The config a run log was made with, or None when it holds none."""
    if not run.config_yaml.strip():
        return None
    try:
        return config_from_yaml_text(run.config_yaml, source=f"{run.source} (config)")
    except Exception as exc:  # a file written by another version: say which and go on
        raise DataFormatError(f"{run.source}: its stored config does not load: {exc}") from None


def _ee(states: np.ndarray, params) -> np.ndarray:
    from mbi_cli.plants.edro import end_effector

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
    demo_tail = np.concatenate([p[skip:] for p in demo_paths])
    demo_extent = float(np.linalg.norm(np.ptp(demo_tail, axis=0)))
    w = np.asarray(cfg.reference.weights, dtype=float)
    episodes = []
    for ep in run.episodes:
        states = ep.state[1:]
        ee = _ee(states, params)
        tail = ee[skip:] if len(ee) > skip + 2 else ee
        d = polyline_distance(tail, demo_paths) if len(tail) else np.array([])
        period = motion_period(tail, Ts) if len(tail) > 8 else None
        dist_state = np.array(
            [np.min(np.abs(all_demo - s) @ w) for s in states] if len(states) else [np.nan]
        )
        row: dict[str, Any] = {
            "index": ep.index,
            "ee_path_mean_m": float(d.mean()) if d.size else None,
            "ee_path_p95_m": float(np.percentile(d, 95)) if d.size else None,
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
        episodes.append(row)
    last = episodes[-1] if episodes else {}
    summary = {k: v for k, v in last.items() if k != "index"}
    summary["demo_period_s"] = demo_period
    summary["evaluated_episode"] = last.get("index")
    return {"summary": summary, "episodes": episodes}


def arm_table(arm: dict):
    """A ``rich`` table of :func:`mbi_cli.plants.edro_metrics.arm_metrics`: one row per episode."""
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
    cols = ["ep", "mean\n\\[mm]", "p95\n\\[mm]", "period\nratio", "max state\ndistance",
            "extent\nratio"]  # fmt: skip
    if contact:
        cols += ["contact\npeak [N]", "contact\nmean [N]", "contact\n\\[s]", "travel\n\\[m]"]
    for c in cols:
        table.add_column(c, justify="right")

    def mm(v):
        return _num(None if v is None else 1000 * v, ".1f")

    for r in rows:
        cells = [str(r["index"]), mm(r["ee_path_mean_m"]), mm(r["ee_path_p95_m"]),
                 _num(r["period_ratio"], ".2f"), _num(r["max_state_distance"], ".3f"),
                 _num(r["ee_extent_ratio"], ".2f")]  # fmt: skip
        if contact:
            cells += [_num(r.get("contact_peak_n"), ".2f"), _num(r.get("contact_mean_n"), ".2f"),
                      _num(r.get("contact_time_s"), ".2f"),
                      _num(r.get("travel_after_contact_m"), ".3f")]  # fmt: skip
        table.add_row(*cells)
    s = arm["summary"]
    table.caption = (
        f"summary = episode {s.get('evaluated_episode')} (the last); demonstration period "
        f"{_num(s.get('demo_period_s'), '.2f')} s; distances to the demonstrated path"
    )
    return table
