"""The paper's experiments as one command each: ``mbi reproduce fig1 | pendulum | arm``.

Each writes its figures (PNG) and a Markdown table of the numbers (``RESULTS.md``) into the
output folder, and returns the table's text:

- ``fig1``: Fig. 1, LLR memory management and sample adjustment on a 1-D function (the four
  panels and their RMSE against the true function);
- ``pendulum``: Section V-A. For each seed: 10 learning episodes from hanging-down rest (does
  the first one swing up?), then 200 random initial states with the learned models (learning
  on, as the paper's runs; also with the inverse model frozen after the 10 episodes, stepped in
  lockstep by :func:`mbi_cli.imitation.lockstep.imitate_frozen`); the time
  to upright of imitation, of the simulated teacher and of the time-optimal bang-bang input
  for |u| <= u_max (computed once per parameter set and cached under ``~/.cache/mbi``, or
  ``$XDG_CACHE_HOME/mbi``, since it costs several seconds).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mbi_cli.errors import InputError
from mbi_cli.storage.outputs import check_folder, write_atomic

__all__ = ["EXPERIMENTS", "reproduce"]


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def fig1(out: Path, seed: int = 0, **_: object) -> str:
    """Fig. 1 into ``out/fig1.png``; returns the Markdown of its numbers."""
    from mbi_cli.llr.illustration import fig1_experiment, plot_fig1

    result = fig1_experiment(seed=seed)
    plot_fig1(result, out / "fig1.png")
    rows = [
        [f"({p.label}) {p.description}", f"{p.rmse:.4f}", f"{p.nonlinear_fraction:.2f}"]
        for p in result.panels
    ]
    return (
        f"## Fig. 1 (seed {result.seed}: {result.n_stream} samples, n_max {result.n_max}, "
        f"k {result.k}, gamma {result.gamma:g}, noise std {result.noise_std:g})\n\n"
        + _table(["panel", "RMSE", "kept samples in x >= 0"], rows)
        + "\n\n![Fig. 1](fig1.png)\n"
    )


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mbi"


def bang_bang_time(params, Ts: float, u_max: float) -> float:
    """The time-optimal swing-up time for these parameters, cached on disk by their hash."""
    from mbi_cli.plants.pendulum.teacher import bang_bang_min_time

    key = hashlib.sha256(json.dumps([repr(params), Ts, u_max]).encode()).hexdigest()[:16]
    path = _cache_dir() / f"bang-bang-{key}.json"
    try:
        return float(json.loads(path.read_text())["time"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    t = float(bang_bang_min_time(params, Ts, u_max=u_max).time)
    try:
        write_atomic(path, json.dumps({"time": t, "params": repr(params)}).encode(), "cache")
    except Exception:  # noqa: BLE001 - a cache that cannot be written is no error
        pass
    return t


def pendulum(out: Path, seeds: int = 3, config: str = "pendulum", **_: object) -> str:
    """Section V-A into ``out``; returns the Markdown of its numbers."""
    from mbi_cli.config import load_config
    from mbi_cli.evaluate.metrics import SuccessBands, band_analysis, success_rate
    from mbi_cli.evaluate.plots import plot_episode, plot_phase_plane
    from mbi_cli.imitation.lockstep import imitate_frozen
    from mbi_cli.imitation.loop import imitate, initial_states
    from mbi_cli.imitation.models import fit_reference, new_inverse
    from mbi_cli.io.runs import RunLog
    from mbi_cli.plants import make_plant, record_demos
    from mbi_cli.plants.pendulum.teacher import PendulumTeacher, _rollout, swing_up_time

    cfg = load_config(config)
    Ts = cfg.system.Ts
    crit = SuccessBands.from_config(cfg.success, cfg.system.state_names)

    def ok(ep):
        return band_analysis(ep, Ts, crit, cfg.system.periodic_mask)

    rows, t_learn, t_random = [], [], []
    for seed in range(seeds):
        c = load_config(config, [f"teacher.seed={seed}", f"inverse.bootstrap.seed={seed}"])
        box = load_config(config, [f"teacher.seed={seed}", "episode.initial.kind=box"])
        ref = fit_reference(record_demos(c), c)
        inv = new_inverse(c, ref)
        plant = make_plant(c)
        learn = imitate(plant, ref, inv, c, episodes=10, seed=seed)
        verdicts = [ok(e) for e in learn.episodes]
        t_learn += [t for s, t in verdicts if s]
        # before the learning-on run below changes inv: the model after the 10 episodes
        starts = initial_states(box, 200, 1000 + seed)  # the same starts imitate draws below
        frozen = imitate_frozen(functools.partial(make_plant, box), ref, inv, box, starts,
                                seed=1000 + seed)  # fmt: skip
        periodic = cfg.system.periodic_mask
        frozen_rate, _ = success_rate(frozen, Ts, crit, periodic)
        rand = imitate(plant, ref, inv, box, episodes=200, seed=1000 + seed)
        rv = [ok(e) for e in rand.episodes]
        t_random += [t for s, t in rv if s]
        up = sum(s for s, _ in verdicts)
        rate, judged = success_rate(rand.episodes, Ts, crit, periodic)
        rows.append([str(seed), "yes" if verdicts[0][0] else "no", f"{up}/10",
                     f"{rate:.3f} of {judged}", f"{frozen_rate:.3f}"])  # fmt: skip
        if seed == 0:
            log = RunLog.from_config(c, learn.episodes, {"seed": seed})
            plot_episode(log, learn.episodes[0], out / "first_episode.png", crit)
            plot_phase_plane(
                RunLog.from_config(box, rand.episodes[:40], {"seed": 1000}),
                out / "random_starts.png", None, ref,
            )  # fmt: skip
    params, u_max = cfg.plant.params, min(-cfg.system.u_low[0], cfg.system.u_high[0])
    teacher = PendulumTeacher(params, Ts, u_max=u_max)
    n = int(round(3.0 / Ts))
    plant = make_plant(cfg)
    teacher_t = min(
        swing_up_time(_rollout(plant, teacher, np.array([-np.pi, 0.0]), push, n, 0)[0], Ts)
        for push in (-1, 1)
    )
    bb = bang_bang_time(params, Ts, u_max)
    times = _table(
        ["swing-up from hanging rest", "time [s]"],
        [
            ["imitation, learning episodes (median)", f"{np.median(t_learn):.2f}"],
            ["imitation, random starts (median to success)", f"{np.median(t_random):.2f}"],
            ["simulated teacher", f"{teacher_t:.2f}"],
            [f"time-optimal bang-bang, abs(u) <= {u_max:g} V", f"{bb:.3f}"],
        ],
    )
    return (
        f"## Pendulum swing-up (Section V-A), {seeds} seed{'s' if seeds != 1 else ''}\n\n"
        + _table(["seed", "first episode up", "learning episodes up", "200 random starts",
                  "200 random starts, model frozen"], rows)
        + "\n\nRandom starts: the success rate of the judged episodes (a start already upright "
        "that stays there is not judged, see mbi evaluate).\n\n" + times
        + "\n\n![first episode](first_episode.png) ![random starts](random_starts.png)\n"
    )  # fmt: skip


def arm(out: Path, seeds: int = 1, episodes: int = 10, **_: object) -> str:
    """Section V-B into ``out``: the arm imitating the tilted loop and the figure-eight (last
    of ``episodes`` learning episodes), then meeting an unexpected obstacle with the learned
    inverse model against the time-indexed PD tracker; returns the Markdown."""
    import shutil

    from mbi_cli import pipeline
    from mbi_cli.config import load_config

    def learn(config: str, name: str, seed: int) -> tuple[Path, dict]:
        folder = out / f"{name}-seed{seed}"
        cfg = load_config(config, [f"teacher.seed={seed}", f"run.seed={seed}"])
        o = pipeline.run_all(cfg, folder, episodes=episodes)
        return folder, o.evaluation

    keys = ("ee_path_mean_m", "ee_path_p95_m", "ee_coverage", "period_ratio")
    rows, obstacle = [], []
    for seed in range(seeds):
        for config, name in (("edro", "loop"), ("edro-figure8", "figure8")):
            folder, ev = learn(config, name, seed)
            last = ev["arm"]["episodes"][-1]
            judged = [e["success"] for e in ev["episodes"] if e["success"] is not None]
            cells = [_fmt_arm(last.get(k), 1000 if k.endswith("_m") else 1) for k in keys]
            rows.append([name, str(seed), *cells, "yes" if last.get("success") else "no",
                         f"{sum(judged)}/{len(judged)}"])  # fmt: skip
            if seed == 0:
                for png in ("arm_joints.png", "arm_paths.png"):
                    shutil.copyfile(folder / "plots" / png, out / f"{name}-{png}")
            if name == "loop":
                ob = load_config("edro-obstacle", [f"run.seed={seed}"])
                for ctl in ("mbi", "tracking"):
                    run = folder / f"obstacle-{ctl}.h5"
                    pipeline.imitate_files(
                        ob, folder / "reference.h5", folder / f"obstacle-{ctl}-inverse.h5"
                        if ctl == "mbi" else None, run, inverse_path=folder / "inverse.h5",
                        episodes=1, controller=ctl, demos_path=folder / "demos.h5",
                    )  # fmt: skip
                    r, _ = pipeline.evaluate(run, None, folder / "demos.h5")
                    e = r["arm"]["episodes"][0]
                    obstacle.append([ctl, str(seed)] + [
                        _fmt_arm(e.get(k)) for k in ("contact_peak_n", "contact_mean_n",
                                                     "contact_time_s", "travel_after_contact_m")
                    ])  # fmt: skip
    return (
        f"## EdRo arm (Section V-B), {episodes} learning episodes\n\n"
        + _table(
            [
                "path",
                "seed",
                "mean [mm]",
                "p95 [mm]",
                "coverage",
                "period ratio",
                "last episode ok",
                "episodes ok",
            ],
            rows,
        )  # fmt: skip
        + "\n\nAn obstacle appears 5 s into the episode (one episode after learning):\n\n"
        + _table(
            [
                "controller",
                "seed",
                "peak force [N]",
                "mean force in contact [N]",
                "contact [s]",
                "travel after contact [m]",
            ],
            obstacle,
        )  # fmt: skip
        + "\n\n![loop](loop-arm_paths.png) ![figure-eight](figure8-arm_paths.png)\n"
    )


def _fmt_arm(v, scale: float = 1.0) -> str:
    return "-" if v is None else f"{scale * v:.3g}"


#: name -> function(out_dir, **options) -> Markdown
EXPERIMENTS: dict[str, Callable[..., str]] = {"fig1": fig1, "pendulum": pendulum, "arm": arm}


def reproduce(name: str, out: str | os.PathLike, **options: object) -> str:
    """Run experiment ``name`` into folder ``out``; write ``out/RESULTS.md``; return it."""
    if name not in EXPERIMENTS:
        raise InputError(f"reproduce: no experiment {name!r} (have: {', '.join(EXPERIMENTS)})")
    folder = check_folder(out, "results folder")
    text = EXPERIMENTS[name](folder, **options)
    write_atomic(folder / "RESULTS.md", text.encode(), "results table")
    return text
