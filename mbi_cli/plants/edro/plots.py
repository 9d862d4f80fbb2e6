"""Plots of EdRo arm runs: joint trajectories (the paper's Fig. 10) and end-effector paths,
the latter titled with the last episode's path metrics and success verdict."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mbi_cli.evaluate.plots import save_figure
from mbi_cli.io.demos import DemoSet
from mbi_cli.io.runs import RunLog
from mbi_cli.plants.edro.metrics import SUCCESS_TEXT, arm_metrics, run_config
from mbi_cli.plants.edro.sim import end_effector


def plot_arm(run: RunLog, out_dir: str | Path, demos: DemoSet | None) -> list[Path]:
    """Write ``arm_joints.png`` (demonstration vs imitation, last episode) and
    ``arm_paths.png`` (end-effector paths in 3-D; with demonstrations, its title gives the
    last episode's coverage, distance, period ratio and success); return their paths."""
    out = Path(out_dir)
    cfg = run_config(run)
    params = cfg.plant.params
    ep = run.episodes[-1]
    Ts = run.Ts
    paths = []

    controller = run.meta.get("controller")
    who = f", {controller} controller" if isinstance(controller, str) else ""
    fig = Figure(figsize=(9, 7), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    names = run.state_names
    appear = _obstacle_times(cfg)
    for row, j in enumerate(range(0, 6, 2)):  # the paper's Fig. 10, overlaid to compare
        ax = axes[row]
        if demos is not None and demos.demos:
            d = demos.demos[0]
            ax.plot(d.t, d.state[:, j], color="0.3", lw=2.0, label="demonstrated")
        ax.plot(np.arange(ep.n_steps + 1) * Ts, ep.state[:, j], color="tab:blue", lw=1.2,
                label=f"imitated, episode {ep.index}")  # fmt: skip
        for t in appear:
            ax.axvline(t, color="tab:red", lw=1, ls="--",
                       label="obstacle appears" if t == appear[0] else None)  # fmt: skip
        ax.set_ylabel(f"{names[j]} [rad]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize="small")
    axes[0].set_title(f"Joint angles: demonstration and imitation (episode {ep.index}{who})")
    axes[-1].set_xlabel("time [s]")
    p = out / "arm_joints.png"
    save_figure(fig, p, dpi=110)
    paths.append(p)

    fig = Figure(figsize=(8, 7), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    if demos is not None:
        for i, d in enumerate(demos.demos):
            e = end_effector(d.state[:, 0::2], params)
            ax.plot(*e.T, color="0.3", lw=2.5, label="demonstrated" if i == 0 else None)
    first = run.episodes[0]
    if first is not ep:  # one episode: drawn once, not twice under the same name
        e = end_effector(first.state[:, 0::2], params)
        ax.plot(*e.T, color="tab:orange", lw=0.8, alpha=0.7, label=f"episode {first.index}")
    e = end_effector(ep.state[:, 0::2], params)
    ax.plot(*e.T, color="tab:blue", lw=1.2, label=f"episode {ep.index}{who}")
    for k, t in enumerate(appear):  # where the arm was when the obstacle appeared
        i = min(int(round(t / Ts)), len(e) - 1)
        ax.scatter(*e[i], color="tab:red", marker="X", s=60, depthshade=False,
                   label="obstacle appears" if k == 0 else None)  # fmt: skip
    for ob in getattr(cfg.plant, "obstacles", ()) or ():
        c, h = np.asarray(ob.center), np.asarray(ob.half_size)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        pts = c + corners * h
        for a in range(8):
            for b in range(a + 1, 8):
                if np.sum(corners[a] != corners[b]) == 1:
                    ax.plot(*pts[[a, b]].T, color="tab:red", lw=1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    title = "End-effector paths"
    arm = arm_metrics(run, [d.state for d in demos.demos]) if demos is not None else None
    if arm is not None and arm["episodes"]:
        r = arm["episodes"][-1]

        def num(v, scale=1.0, spec=".2f"):
            return "-" if v is None else format(scale * v, spec)

        title += (
            f"\nepisode {r['index']}: coverage {num(r['ee_coverage'])}, mean "
            f"{num(r['ee_path_mean_m'], 1000, '.1f')} mm, "
            f"p95 {num(r['ee_path_p95_m'], 1000, '.1f')} mm, "
            f"period ratio {num(r['period_ratio'])}: "
            f"{'success' if r['success'] else 'no success'}\n"
            + textwrap.fill(f"(success: {SUCCESS_TEXT})", 80)
        )
    ax.set_title(title, fontsize="small")
    ax.legend(loc="upper left")
    p = out / "arm_paths.png"
    save_figure(fig, p, dpi=110)
    paths.append(p)
    return paths


def _obstacle_times(cfg) -> list[float]:
    """When each configured obstacle appears in an episode, s (sorted, distinct)."""
    return sorted({float(ob.appear_at_s) for ob in getattr(cfg.plant, "obstacles", ()) or ()})
