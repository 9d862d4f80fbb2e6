"""The four steps in memory: no file is read or written.

``record(config) -> DemoSet``, ``fit_reference(demos, config) -> (reference, report)``,
``imitate(config, reference) -> (run, inverse, result)``, ``evaluate(run) -> dict``: what the
``mbi`` commands do, for a notebook or a script that keeps everything in Python (a
parameter study, a test). Each step validates what it is given once, at its start, as its
command does; :mod:`mbi_cli.pipeline` wraps them with the files (atomic writes, locks, the
checks of untrusted inputs, runs that survive a failed save).

Example::

    from mbi_cli import steps
    from mbi_cli.config import load_config

    cfg = load_config("pendulum")
    demos = steps.record(cfg)
    reference, report = steps.fit_reference(demos, cfg)
    run, inverse, result = steps.imitate(cfg, reference, episodes=5)
    print(steps.evaluate(run, demos)["summary"]["success_rate"])
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from mbi_cli.errors import ConfigError, DataFormatError, InputError
from mbi_cli.imitation.models import (
    check_demos_fit_config,
    degenerate_demos,
    leave_one_demo_out,
)
from mbi_cli.io.demos import DemoSet
from mbi_cli.io.runs import RunLog

if TYPE_CHECKING:
    from pathlib import Path

    from mbi_cli.config import Config
    from mbi_cli.core.plant import Plant
    from mbi_cli.imitation.loop import ImitationResult, StepCallback
    from mbi_cli.imitation.preprocess import ConditioningReport
    from mbi_cli.llr import LLR

__all__ = ["ReferenceReport", "evaluate", "fit_reference", "imitate", "record"]


def record(config: Config, *, source: str = "<memory>") -> DemoSet:
    """The simulated teacher's demonstrations (states only), checked like a file's.

    Raises
    ------
    ConfigError
        The plant has no simulated teacher, or its demonstrations are degenerate (all the
        same path, or nothing moves: :func:`mbi_cli.imitation.models.degenerate_demos`).
    """
    from mbi_cli.plants import record_demos

    demos = record_demos(config)
    why = degenerate_demos(demos, config.system.periodic_mask)
    if why is not None:
        where = "" if source == "<memory>" else f" for {source} (not written)"
        raise ConfigError(
            f"{config.source}: teacher: the demonstrations it recorded{where} are degenerate: {why}"
        )
    return DemoSet.from_config(demos, config, source=source)


@dataclass
class ReferenceReport:
    """What :func:`fit_reference` did: samples, demos, leave-one-demo-out error.

    ``loo_rmse`` / ``loo_per_demo`` are those of the model as fitted (on the conditioned
    demonstrations, see ``reference.preprocess``); ``loo_rmse_raw`` the same on the
    demonstrations as recorded (None when conditioning is off). ``conditioning`` holds the
    noise estimates per demonstration and state; ``warnings`` sentences for the user (e.g.
    a demonstration whose start the reference model holds still). ``path``: the file it was
    saved to (None in memory). ``chosen``: the settings ``auto`` chose with their evidence
    (the model's :attr:`~mbi_cli.llr.LLR.chosen`; empty when every setting was a number).
    """

    n_samples: int
    n_demos: int
    loo_rmse: dict | None
    loo_per_demo: list
    path: Path | None
    loo_rmse_raw: dict | None = None
    conditioning: ConditioningReport | None = None
    warnings: list[str] = field(default_factory=list)
    chosen: dict = field(default_factory=dict)


def fit_reference(demos: DemoSet, config: Config) -> tuple[LLR, ReferenceReport]:
    """The reference model of a demonstration set, and how well it predicts.

    The set is checked against the config (state names, ``Ts``, at least ``reference.k``
    transitions, not degenerate, the plant's own checks), conditioned (``reference.preprocess``)
    and fitted; its quality is the leave-one-demo-out one-step prediction error of the
    wrapped state change.

    Raises
    ------
    DataFormatError
        Demonstrations that do not fit the config or cannot make a model (the message names
        ``demos.source``).
    """
    if not isinstance(demos, DemoSet):
        raise InputError(f"demos: expected a DemoSet, got {type(demos).__name__}")
    where = demos.source or "<memory>"
    check_demos_fit_config(demos.state_names, demos.Ts, config, where)
    why = degenerate_demos(demos.demos, config.system.periodic_mask)
    if why is not None:
        raise DataFormatError(f"{where}: degenerate demonstrations: {why}")
    n = sum(len(d.state) - 1 for d in demos.demos)
    if n < config.reference.k:
        raise DataFormatError(
            f"{where}: {n} transitions in all, fewer than reference.k = "
            f"{config.reference.k}; record longer or more demonstrations"
        )
    spec = config.plant_spec
    if spec.check_demos is not None:  # e.g. the arm refuses demos outside its joint limits
        spec.check_demos(demos, config, where)
    from mbi_cli.imitation.choose import with_models
    from mbi_cli.imitation.models import fit_reference as fit_reference_model
    from mbi_cli.imitation.models import keep_noise
    from mbi_cli.imitation.preprocess import condition_demos, still_starts

    conditioned, conditioning = condition_demos(demos.demos, config)
    origin = conditioning.origin  # a demo that rests midway comes back in pieces
    model = fit_reference_model(conditioned, config, condition=False)
    keep_noise(model, conditioning.noise_table(), demos.demos, config)
    config = with_models(config, reference=model)  # the leave-one-out models: auto's choice
    # each left-out demonstration predicted whole (its rest too), as without conditioning
    loo = leave_one_demo_out(conditioned, config, groups=origin,
                             targets=conditioning.whole or None)  # fmt: skip
    raw = None if conditioning.mode == "off" else leave_one_demo_out(demos.demos, config)["rmse"]
    firsts = [j for j, o in enumerate(origin) if j == 0 or origin[j - 1] != o]
    warnings = [
        f"{where}: the reference field is ~0 at the start of demonstration {origin[j]} "
        f"(|R(s_0)| = {ratio:.2g} x the demonstrations' mean step): imitation started "
        "there would never leave it"
        for j, ratio in still_starts(
            model, conditioned, config.reference.weights, config.system.periodic_mask,
            starts=firsts,
        )
    ]  # fmt: skip
    report = ReferenceReport(len(model), len(demos.demos), loo["rmse"], loo["per_demo"], None,
                             raw, conditioning, warnings, dict(model.chosen))  # fmt: skip
    return model, report


def imitate(
    config: Config,
    reference: LLR,
    inverse: LLR | None = None,
    *,
    plant: Plant | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    demos: DemoSet | None = None,
    on_step: StepCallback | None = None,
    meta: dict | None = None,
) -> tuple[RunLog, LLR, ImitationResult]:
    """Algorithm 3: closed-loop control with online inverse learning.

    Parameters
    ----------
    config : Config
    reference : LLR, d -> d
        From :func:`fit_reference` (or a file, :func:`mbi_cli.pipeline.load_reference`).
    inverse : LLR, 2 d -> n_u, optional
        The memory to continue learning in (changed in place); default a new, empty one.
    plant : Plant, optional
        Default the config's simulator (:func:`mbi_cli.plants.make_plant`).
    episodes, seed : optional
        Default ``run.episodes``, ``run.seed``.
    demos : DemoSet, optional
        For ``episode.initial.kind: demo_start`` on a plant without a teacher start.
    meta : dict, optional
        Added to the run log's ``meta``.

    Returns
    -------
    (RunLog, LLR, ImitationResult)
        The run log (as ``mbi imitate`` saves it), the inverse model learned, and the
        loop's own result (message, delay estimate, interruption).
    """
    from mbi_cli.imitation.choose import with_models
    from mbi_cli.imitation.loop import imitate as run_imitation
    from mbi_cli.imitation.models import check_reference, new_inverse
    from mbi_cli.llr import warm_up
    from mbi_cli.plants import make_plant

    check_reference(reference, config, "reference")
    inverse = new_inverse(config, reference) if inverse is None else inverse
    config = with_models(config, reference, inverse)  # the run log keeps what was used
    starts = demo_starts(config, demos, "demos=...")
    warm_up()
    plant = make_plant(config) if plant is None else plant
    result = run_imitation(plant, reference, inverse, config, episodes=episodes, seed=seed,
                           on_step=on_step, demo_starts=starts)  # fmt: skip
    run_meta = {
        "seed": config.run.seed if seed is None else int(seed),
        "controller": "mbi",
        "interrupted": result.interrupted,
        "message": result.message,
        "delay_samples": result.delay,
        "delay_estimate": None
        if result.delay_estimate is None
        else result.delay_estimate.as_dict(),
        **(meta or {}),
    }
    return RunLog.from_config(config, result.episodes, run_meta), inverse, result


def demo_starts(config: Config, demos: DemoSet | None, how: str):
    """The demonstrations' first states (n_demos, d) where episodes start at them
    (``episode.initial.kind: demo_start``) and the plant has no teacher start of its own;
    else None. ``how`` says how to give the demonstrations, for the error without them."""
    if config.episode.initial.kind != "demo_start" or config.plant_spec.demo_start is not None:
        return None
    if demos is None:
        raise InputError(
            "episode.initial.kind demo_start: this plant has no teacher start; give the "
            f"demonstrations ({how}) so that episodes start where they do"
        )
    import numpy as np

    return np.array([d.state[0] for d in demos.demos])


def evaluate(run: RunLog, demos: DemoSet | None = None) -> dict:
    """The metrics of a run (as ``mbi evaluate`` computes them, without plots): the generic
    ones judged by the run's own success criterion, the plant's own (e.g. the arm's path
    errors against ``demos``) and the registered ones."""
    from mbi_cli.evaluate.metrics import criterion_of_run, evaluate_run

    if not isinstance(run, RunLog):
        raise InputError(f"run: expected a RunLog, got {type(run).__name__}")
    result = evaluate_run(run, criterion_of_run(run))
    add_plant_metrics(result, run, demos, run.stored_config(()))
    return result


def add_plant_metrics(
    result: dict,
    run: RunLog,
    demos: DemoSet | None,
    config: Config | None,
    find_demos: Callable[[], DemoSet | None] | None = None,
) -> DemoSet | None:
    """Add the plant's own metrics (``PlantSpec.metrics``, e.g. the arm's path errors) and
    name to an evaluation; ``find_demos`` is asked for the demonstrations when the metrics
    need them and none were given. Returns the demonstrations used."""
    spec = config.plant_spec if config is not None else None
    if spec is None:
        return demos
    result["plant"] = spec.name
    if spec.metrics is None:
        return demos
    if demos is None and find_demos is not None:
        demos = find_demos()
    extra = spec.metrics(run, demos, config)
    if extra is not None:
        result[spec.metrics_key] = extra
        merge_plant_success(result, extra, spec.name, spec.summary_keys)
    return demos


def merge_plant_success(result: dict, extra: dict, plant: str, shown: tuple[str, ...]) -> None:
    """A plant's metrics that judge success per episode, when the config's criterion is none;
    the plant's ``shown`` summary keys (:attr:`PlantSpec.summary_keys`) copied to the summary."""
    rows = extra.get("episodes") or []
    verdicts = {r["index"]: r["success"] for r in rows if r.get("success") is not None}
    s = result["summary"]
    for key in shown:
        if key in (extra.get("summary") or {}):
            s[key] = extra["summary"][key]
    if not verdicts or s.get("success_criterion") is not None:
        return
    for row in result["episodes"]:
        if row["index"] in verdicts:
            row["success"] = bool(verdicts[row["index"]]) and not row["interrupted"]
    judged = [r for r in result["episodes"] if r["success"] is not None]
    s["n_success"] = sum(1 for r in judged if r["success"])
    s["n_judged"] = len(judged)
    s["success_rate"] = s["n_success"] / len(judged) if judged else None
    how = (extra.get("summary") or {}).get("success_criterion")  # the plant's, in words
    s["success_by"] = f"the {plant} plant's metrics" + (f": {how}" if how else "")
    judged_by = (extra.get("summary") or {}).get("judged_by")
    if judged_by:  # the quantities behind each verdict, for the learning curve
        s["success_judged_by"] = judged_by
        by_index = {r["index"]: r for r in rows}
        for row in result["episodes"]:
            plant_row = by_index.get(row["index"], {})
            row["judged"] = {q["key"]: plant_row.get(q["key"]) for q in judged_by}
