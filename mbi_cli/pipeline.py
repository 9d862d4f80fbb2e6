"""The product's four steps as library functions, each behind one ``mbi`` command.

``record`` -> demonstrations file, ``fit_reference`` -> reference model file, ``imitate`` ->
inverse model file + run log, ``evaluate`` -> metrics and plots; ``run_all`` does the four
in a row into one folder. Every file is written atomically: a failure or Ctrl-C never
leaves a half-written file nor damages one that was there.
"""

from __future__ import annotations

import contextlib
import os
import time as _time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mbi_cli import signals, steps
from mbi_cli.config import Config
from mbi_cli.core.episode import NOT_LEARNED
from mbi_cli.core.plant import Plant
from mbi_cli.errors import (
    ConfigError,
    DataFormatError,
    InputError,
    PlantError,
    RunNotSavedError,
)
from mbi_cli.imitation.choose import with_models
from mbi_cli.imitation.loop import ImitationResult, StepCallback, imitate
from mbi_cli.imitation.models import (
    check_demos_fit_config,
    check_inverse,
    check_reference,
    new_inverse,
    new_reference,
    settings_changed,
)
from mbi_cli.io.demos import DemoSet, read_demos, write_demos
from mbi_cli.io.runs import RunLog, read_run, to_jsonable, write_run
from mbi_cli.llr import LLR, warm_up
from mbi_cli.plants import make_plant
from mbi_cli.steps import ReferenceReport
from mbi_cli.storage.outputs import (
    check_folder,
    check_space,
    claim_outputs,
    describe_saved,
    save_rescued,
)
from mbi_cli.storage.siblings import file_checksums, own_file

if TYPE_CHECKING:
    pass

PathLike = str | os.PathLike


@contextlib.contextmanager
def open_plant(config: Config, plant_spec: str | Plant | None = None) -> Iterator:
    """The plant of a run: the config's simulator (``"sim"``), a rig over a serial port
    (``"serial:PORT"``, any pyserial URL, closed with zero input sent on exit), or a Plant
    object of your own, used as it is. ``None``: the config's ``serial.port`` if set, else
    the simulator."""
    if plant_spec is not None and not isinstance(plant_spec, str):  # a Plant object
        yield plant_spec
        return
    if plant_spec is None and config.serial.port:
        plant_spec = f"serial:{config.serial.port}"
    if plant_spec in (None, "", "sim"):
        yield make_plant(config)
        return
    from mbi_cli.hardware.from_config import open_serial_plant

    plant = open_serial_plant(config, plant_spec)
    try:
        with signals.on_exit(plant.close):  # a signal that ends mbi still sends zero
            yield plant
    finally:
        plant.close()


def record_hand(
    config: Config,
    plant_spec: str,
    out: PathLike,
    *,
    n_demos: int | None = None,
    duration_s: float | None = None,
    stop_factory: Callable[[int], Callable[[], bool]] | None = None,
    on_sample: Callable | None = None,
    on_demo: Callable | None = None,
    overwrite: bool = True,
) -> DemoSet | None:
    """Record demonstrations by hand on a rig: the motors held at zero while a person moves
    it, one demo per ``duration_s`` or until ``stop_factory(i)()`` says stop; each demo is
    appended to ``out`` (atomically) as soon as it ends, so a crash loses none. Ctrl-C ends
    the recording, keeping the demo in progress. Returns the demos saved (None if none)."""
    from mbi_cli.hardware.recording import record_hand_demo
    from mbi_cli.io.demos import append_demo

    if duration_s is None and stop_factory is None:
        raise InputError("record_hand: give duration_s or a stop_factory")
    out = Path(out)
    header = DemoSet.from_config([], config, source=str(out))
    saved = None
    with (
        claim_outputs({"demonstrations": out}, overwrite=overwrite),
        open_plant(config, plant_spec) as plant,
        signals.interruptible(),
    ):
        i = 0
        while n_demos is None or i < n_demos:
            stop = stop_factory(i) if stop_factory is not None else None
            rec = record_hand_demo(plant, duration_s=duration_s, stop=stop, on_sample=on_sample,
                                   source=f"hand:{plant_spec}")  # fmt: skip
            if rec.demo is not None:
                saved = append_demo(out, rec.demo, header if saved is None else None)
            if on_demo is not None:
                on_demo(i, rec, saved)
            if rec.interrupted:
                break
            i += 1
    return saved


def record(config: Config, out: PathLike, *, overwrite: bool = True) -> DemoSet:
    """Record the simulated teacher's demonstrations (states only) into ``out``
    (:func:`mbi_cli.steps.record`, then the file).

    Raises ConfigError (nothing written) when they are degenerate (all the same path, or
    nothing moves: see :func:`mbi_cli.imitation.models.degenerate_demos`).
    """
    with claim_outputs({"demonstrations": out}, overwrite=overwrite):
        demo_set = steps.record(config, source=str(out))
        write_demos(out, demo_set)
    return demo_set


def fit_reference(
    demos_path: PathLike, config: Config, out: PathLike, *, overwrite: bool = True
) -> ReferenceReport:
    """Build the reference model from a demonstrations file and save it to ``out``.

    The demonstrations are validated (kind, finite values, consistent Ts, state layout equal
    to the config's, at least ``reference.k`` samples in all); the model's quality is the
    leave-one-demo-out one-step prediction error of the wrapped state change.
    """
    with claim_outputs({"reference model": out}, overwrite=overwrite):
        return _fit_reference(demos_path, config, Path(out))


def _fit_reference(demos_path: PathLike, config: Config, out: Path) -> ReferenceReport:
    model, report = steps.fit_reference(read_demos(demos_path), config)
    model.save(out, kind="reference", config_yaml=config.to_yaml())
    report.path = out
    return report


def load_reference(path: PathLike, config: Config, changed: list[str] | None = None) -> LLR:
    """Load a reference model file, check it fits the config, and run its memory with the
    config's settings (``reference.k``, ``weights``, ``guard``, ...; a setting the config
    leaves at ``auto`` takes the file's, the value chosen at fit time); each setting the
    config changes from the file's is appended to ``changed`` as a sentence for the user."""
    model = LLR.load(path, kinds=("reference",))
    check_reference(model, config, str(path))
    used = new_reference(config, ridge=model.ridge, weights=model.weights).adopt_memory(model)
    for key in ("ridge", "weights"):  # a number in the config is used, not the file's choice
        if getattr(config.reference, key) != "auto":
            used.chosen.pop(key, None)
    if changed is not None:
        changed += settings_changed(model, used, str(path), "reference")
    return used


def load_inverse(path: PathLike, config: Config, changed: list[str] | None = None) -> LLR:
    """Load an inverse model file, check it fits the config, and run its memory with the
    config's settings (``inverse.k``, ``gamma``, ``guard``, ``n_max``, ...); what the config
    changes from the file's settings is appended to ``changed``."""
    model = LLR.load(path, kinds=("inverse",))
    check_inverse(model, config, str(path))
    if len(model) > config.inverse.n_max:
        raise DataFormatError(
            f"{path}: the inverse memory holds {len(model)} samples, more than the config's "
            f"inverse.n_max = {config.inverse.n_max}"
        )
    used = new_inverse(config, weights=model.weights).adopt_memory(model)
    for key in ("weights", "state_filter"):  # a config's number is used, not the file's choice
        if getattr(config.inverse, key) != "auto":
            used.chosen.pop(key, None)
    if changed is not None:
        changed += settings_changed(model, used, str(path), "inverse")
    return used


@dataclass
class ImitationOutcome:
    """What :func:`imitate_files` produced; ``warnings``: sentences for the user, also in the
    run log's ``meta["warnings"]``."""

    result: ImitationResult
    run: RunLog
    inverse_out: Path
    run_out: Path
    warnings: list[str] = field(default_factory=list)


def run_warnings(config: Config) -> list[str]:
    """What a run of ``config`` should tell its user up front: a run without a success
    criterion (``success.kind: none``, no goal, and no plant metrics that judge) gets no
    verdict, which a table without one would let pass unnoticed."""
    from mbi_cli.evaluate.metrics import SuccessBands

    out = []
    if (
        SuccessBands.from_config(config.success, config.system.state_names) is None
        and config.plant_spec.metrics is None
    ):
        out.append(
            f"{config.source}: no success criterion (success.kind: none, no success.goal): "
            "no episode is judged a success or a failure; set success.kind: bands with "
            "success.bands and success.hold_s, or success.goal: terminated for a "
            "goal-reaching environment"
        )
    return out


def link_warnings(totals: dict, config: Config, delay: int | None) -> list[str]:
    """What a serial link's round trips say about the measurement delay: a p99 beyond one
    period means readings arrive at least a period late, which the run should have learned
    with (``inverse.delay``)."""
    p99 = totals.get("rtt_p99_s")
    if p99 is None or p99 <= config.system.Ts:
        return []
    periods = p99 / config.system.Ts
    used = "not estimated" if delay is None else f"{delay} sample(s)"
    return [
        f"the link's round trip (p99 {1000 * p99:.1f} ms) is {periods:.1f} periods of "
        f"{1000 * config.system.Ts:g} ms: readings arrive late; the run learned with a delay "
        f"of {used} (inverse.delay: {config.inverse.delay})"
    ]


def imitate_files(
    config: Config,
    reference_path: PathLike,
    inverse_out: PathLike | None,
    run_out: PathLike,
    *,
    inverse_path: PathLike | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    on_step: StepCallback | None = None,
    on_episode: Callable | None = None,
    controller: str = "mbi",
    demos_path: PathLike | None = None,
    plant_spec: str | Plant | None = None,
    overwrite: bool = True,
) -> ImitationOutcome:
    """Algorithm 3 on the config's plant; save the inverse model and the run log.

    Starts from an empty inverse memory, or from ``inverse_path``. Both outputs are saved
    also when the run is interrupted (Ctrl-C): the result says so. ``controller="tracking"``
    runs the time-indexed PD tracker of ``config.tracking`` along the first demonstration of
    ``demos_path`` instead (a baseline; nothing is learned, and ``inverse_out`` may be None:
    no inverse model is written).
    ``plant_spec``: ``"serial:PORT"`` for a rig (see :func:`open_plant`). When the plant
    fails (a dead link), both files are saved and PlantError says so.

    A run is never lost to its outputs: the free space (and the file-size limit) is checked
    against the planned run's outputs before it starts (OutputError, nothing run); at the end
    each output gets its own attempt, and one that cannot be written where asked (a full
    disk, the path turned into a folder, a second hard link, a symlink planted there) is
    written to a rescue path (see :func:`mbi_cli.storage.outputs.rescue_paths`); then
    :class:`~mbi_cli.errors.RunNotSavedError` says where each output went.
    """
    if controller not in ("mbi", "tracking"):
        raise InputError(f"controller: expected 'mbi' or 'tracking', got {controller!r}")
    if plant_spec is None and config.serial.port:
        plant_spec = f"serial:{config.serial.port}"
    if inverse_out is None and controller == "mbi":
        raise InputError("inverse_out: the inverse model learned must be saved somewhere")
    outputs = {"run log": run_out}
    if inverse_out is not None:
        outputs = {"inverse model": inverse_out, **outputs}
    with claim_outputs(outputs, overwrite=overwrite):
        return _imitate_files(
            config, reference_path, None if inverse_out is None else Path(inverse_out),
            Path(run_out), inverse_path, episodes,
            seed, on_step, on_episode, controller, demos_path, plant_spec,
        )  # fmt: skip


def _imitate_files(
    config, reference_path, inverse_out, run_out, inverse_path, episodes, seed, on_step,
    on_episode, controller, demos_path, plant_spec,
) -> ImitationOutcome:  # fmt: skip
    changed: list[str] = []  # settings the config changes from the model files
    reference = load_reference(reference_path, config, changed)
    inverse = (
        load_inverse(inverse_path, config, changed)
        if inverse_path
        else new_inverse(config, reference)
    )
    config = with_models(config, reference, inverse)  # auto: what the models run with
    tracker = None
    demo_set = None
    if controller == "tracking":
        tracker, demo_set = _tracker(config, demos_path)
    elif demos_path is not None:
        demo_set = read_demos(demos_path)  # validated now rather than found broken later
    demo_starts = steps.demo_starts(config, demo_set, "--demos FILE")
    n_episodes = config.run.episodes if episodes is None else int(episodes)
    needs = {"run log": (run_out, _run_log_bytes(config, n_episodes))}
    if inverse_out is not None:
        needs["inverse model"] = (inverse_out, _inverse_bytes(config, inverse, n_episodes))
    check_space(needs, f" of the planned {n_episodes} episode(s)")
    with signals.no_raise():  # compile before a rig is opened: its watchdog would trip
        warm_up()
    inserted_before = inverse.n_inserted
    # from the loop's first step until both files are saved a signal is noted, never fatal:
    # between the loop's own block and the saving it killed a sweep worker whose sweep died
    # (its second SIGTERM), losing the run
    with contextlib.ExitStack() as until_saved:
        with open_plant(config, plant_spec) as plant:
            late = until_saved.enter_context(signals.held(redeliver=False))
            result = imitate(
                plant, reference, inverse, config, episodes=episodes, seed=seed,
                on_step=on_step, on_episode=on_episode, tracker=tracker, demo_starts=demo_starts,
            )  # fmt: skip
            totals = dict(getattr(plant, "totals", {}) or {})
        n_steps = sum(e.n_steps for e in result.episodes)
        nothing_learned = (
            controller == "mbi"
            and n_steps > 0
            and inverse.n_inserted == inserted_before
            and not result.plant_error
            and not result.interrupted
        )
        if nothing_learned:
            skipped = sum(int(np.count_nonzero(e.flags & NOT_LEARNED)) for e in result.episodes)
            result.message += (
                f", but nothing was learned: {skipped} of {n_steps} transitions were not learned "
                "from (lost, corrupt or late frames)"
            )
        warnings = changed + run_warnings(config) + link_warnings(totals, config, result.delay)
        meta = {
            **({"warnings": warnings} if warnings else {}),
            "reference": str(reference_path),
            "inverse": None if inverse_path is None else str(inverse_path),
            "inverse_out": None if inverse_out is None else str(inverse_out),
            "seed": config.run.seed if seed is None else int(seed),
            "controller": controller,
            "demos": None if demos_path is None else str(demos_path),
            "interrupted": result.interrupted or bool(late),
            "message": result.message,
            # the measurement delay learned with, periods, and how auto estimated it
            "delay_samples": result.delay,
            "delay_estimate": None
            if result.delay_estimate is None
            else result.delay_estimate.as_dict(),
            "plant": _plant_label(plant_spec),
            "link": to_jsonable(totals),
            # what mbi evaluate checks before using the run's own files (mbi_cli.storage.siblings)
            "sha256": file_checksums(reference=reference_path, demos=demos_path),
        }
        run = RunLog.from_config(config, result.episodes, meta)
        yaml_text = config.to_yaml()
        # a second Ctrl-C must not cut the saving short; it marks the run interrupted. Each
        # output gets its own attempt, and one that cannot go where asked goes elsewhere
        stamp = _time.strftime("%Y%m%d-%H%M%S")
        outcomes = []
        if inverse_out is not None:
            inv = save_rescued(
                "inverse model", inverse_out,
                lambda p: inverse.save(p, kind="inverse", config_yaml=yaml_text), stamp,
            )  # fmt: skip
            outcomes.append(inv)
            if not inv.as_asked:  # the log names the model where it really is
                run.meta["inverse_out"] = None if inv.path is None else str(inv.path)
        outcomes.append(save_rescued("run log", run_out, lambda p: write_run(p, run), stamp))
    if late:
        result.interrupted = True
    if not all(o.as_asked for o in outcomes):
        lead = (
            f"{result.plant_error} -- stopped after {n_steps} steps"
            if result.plant_error
            else result.message
        )
        lost = [o.what for o in outcomes if o.path is None]
        head = (
            f"the run could not be saved whole ({' and '.join(lost)} lost)"
            if lost
            else "the run could not be saved where asked"
        )
        raise RunNotSavedError(f"{head}: {describe_saved(outcomes)} -- {lead}", outcomes)
    saved = (
        f"saved the inverse model ({len(inverse)} samples) to {inverse_out} and the run log "
        f"to {run_out}"
        if inverse_out is not None
        else f"saved the run log to {run_out}"
    )
    if result.plant_error:
        raise PlantError(f"{result.plant_error} -- stopped after {n_steps} steps; {saved}")
    if nothing_learned:
        raise PlantError(f"{result.message}; check the link (mbi evaluate {run_out}); {saved}")
    return ImitationOutcome(result, run, inverse_out, run_out, warnings)


def _run_log_bytes(config: Config, episodes: int) -> int:
    """An upper estimate of the run log's size: every array and extra of every step, 8 bytes
    a number, plus the HDF5 overhead per episode (measured: 3 KiB a dataset, 24 KiB for a
    simulated episode's 7, 32 KiB for a serial one's 11; at most 12)."""
    from mbi_cli.imitation.loop import episode_steps
    from mbi_cli.imitation.recorder import EXTRA_KEYS

    d, m = config.system.n_state, config.system.n_input
    per_step = 8 * (3 * d + 2 * m + 4 + len(EXTRA_KEYS))  # t, step_time, flags, memory_size
    return 32 * 1024 + episodes * (40 * 1024 + episode_steps(config) * per_step)


def _inverse_bytes(config: Config, inverse: LLR, episodes: int) -> int:
    """An upper estimate of the inverse model file: its memory bound (n_max) or every step
    learned, whichever is smaller, 8 bytes a number plus the ids and relevances."""
    from mbi_cli.imitation.loop import episode_steps

    n = min(config.inverse.n_max, len(inverse) + episodes * episode_steps(config))
    return 32 * 1024 + n * 8 * (inverse.n_inputs + inverse.n_outputs + 3)


def _plant_label(plant_spec) -> str:
    if plant_spec is None or isinstance(plant_spec, str):
        return plant_spec or "sim"
    return f"object:{type(plant_spec).__name__}"


def _tracker(config: Config, demos_path: PathLike | None):
    from mbi_cli.imitation.tracking import TrackingController

    if demos_path is None:
        raise InputError("controller 'tracking' needs the demonstrations it follows: --demos FILE")
    tr = config.tracking
    if tr.kp is None or tr.kd is None:
        raise ConfigError(
            f"{config.source}: tracking.kp and tracking.kd: the tracker needs its gains, "
            "one per joint"
        )
    ds = read_demos(demos_path)
    check_demos_fit_config(ds.state_names, ds.Ts, config, str(demos_path))
    sys_ = config.system
    tracker = TrackingController(
        ds.demos[0].state, sys_.state_names, tr.kp, tr.kd, sys_.u_low, sys_.u_high
    )
    return tracker, ds


def evaluate(
    run_path: PathLike,
    plots: PathLike | None = None,
    demos_path: PathLike | None = None,
    *,
    follow_meta: bool = False,
    overrides: Iterable[str] = (),
    episodes: Iterable[int] | str | None = None,
    reference_path: PathLike | None = None,
    on_plots: Callable[[dict], None] | None = None,
) -> tuple[dict, list[Path]]:
    """Metrics of a run log (see ``mbi_cli.evaluate.metrics``) and, with ``plots``, PNGs
    (``on_plots(metrics)`` is called when the metrics are done and the plots begin).

    The files a run log names (``meta.demos``, ``meta.reference``) are opened only with
    ``follow_meta=True``: a run file is input like any other, and the paths inside it must not
    make mbi open (or reveal the existence of) files the user did not ask for. Without
    ``demos_path`` / ``reference_path``, the run's own files are used where they lie beside
    the run log under the names it gives and have the checksums it recorded (the files an
    ``mbi run`` folder holds; see :mod:`mbi_cli.storage.siblings`).

    ``overrides`` (``dotted.key=value``) apply to the config stored in the run log, e.g.
    ``success.hold_s=2``. ``episodes``: the episodes that get a detail plot (indices, or
    ``"all"``; default the first). ``reference_path`` (or, with ``follow_meta``, the
    reference the run names): its field is drawn on the phase plane.
    """
    from mbi_cli.evaluate.metrics import criterion_of_run, evaluate_run

    run = read_run(run_path)
    overrides = list(overrides)
    # judged by its own criterion, by one given on purpose (success.* overrides), or not at
    # all (a log with no config): never by a guess
    criterion = criterion_of_run(run, overrides)
    try:
        cfg = _run_config(run, overrides)
    except ConfigError:  # criterion_of_run accepted a whole criterion given on purpose
        cfg = None
    result = evaluate_run(run, criterion)
    if demos_path is None and follow_meta and run.meta.get("demos"):
        demos = _read_named(run, "demos", read_demos)
    else:
        demos = read_demos(demos_path) if demos_path is not None else None
    if demos is None and demos_path is None:  # the run's own, beside it, checked by checksum
        demos = own_file(run, run_path, "demos", read_demos)
    spec = cfg.plant_spec if cfg is not None else None
    find = None
    if follow_meta and run.meta.get("reference"):  # demos the run's reference was fitted on

        def find() -> DemoSet:
            return _demos_from_reference(run)

    demos = steps.add_plant_metrics(result, run, demos, cfg, find)
    paths: list[Path] = []
    if plots is not None:
        if on_plots is not None:
            on_plots(result)
        from mbi_cli.evaluate.plots import plot_run

        folder = check_folder(plots, "plots folder")
        ref = None
        if reference_path is not None:
            ref = LLR.load(reference_path, kinds=("reference",))
        elif follow_meta and run.meta.get("reference"):
            ref = _read_named(run, "reference", lambda p: LLR.load(p, kinds=("reference",)))
        else:
            ref = own_file(run, run_path, "reference", lambda p: LLR.load(p, kinds=("reference",)))
        paths = plot_run(run, folder, demos=demos, result=result, criterion=criterion,
                         episodes=episodes, reference=ref)  # fmt: skip
        if spec is not None and spec.plots is not None:
            paths += spec.plots(run, folder, demos, cfg)
    return result, paths


def _run_config(run: RunLog, overrides: list[str] | None = None) -> Config | None:
    """The config a run was made with (see :meth:`RunLog.stored_config`)."""
    return run.stored_config(overrides or ())


def _read_named(run: RunLog, key: str, read: Callable):
    """Read the file the run log names under ``meta[key]`` (the user confirmed it)."""
    try:
        return read(run.meta[key])
    except DataFormatError as exc:
        raise DataFormatError(f"{run.source}: the file its meta.{key} names: {exc}") from None


def _demos_from_reference(run: RunLog) -> DemoSet:
    """The demonstrated states, as the reference model the run names holds them (its inputs)."""
    from mbi_cli.core.demo import Demo

    model = _read_named(run, "reference", lambda p: LLR.load(p, kinds=("reference",)))
    X = model.inputs
    demo = Demo(t=np.arange(len(X)) * run.Ts, state=X, direction="", source="reference inputs")
    return DemoSet(
        demos=[demo], Ts=run.Ts, state_names=run.state_names, units=run.units,
        periodic=run.periodic, source=str(run.meta["reference"]),
    )  # fmt: skip


#: The evaluation ``run_all`` leaves in its folder (what ``mbi evaluate RUN --json`` prints).
EVALUATION_NAME = "evaluation.json"


def write_evaluation(path: PathLike, evaluation: dict) -> Path:
    """Write an evaluation as JSON (the layout of ``mbi evaluate --json``), atomically."""
    import json

    from mbi_cli.storage.outputs import write_atomic

    text = json.dumps(to_jsonable(evaluation), indent=2, allow_nan=False)
    return write_atomic(path, (text + "\n").encode(), "evaluation")


@dataclass
class RunAllOutcome:
    """Files and results of :func:`run_all`."""

    demos: Path
    reference: Path
    inverse: Path
    run: Path
    reference_report: ReferenceReport
    imitation: ImitationOutcome
    evaluation: dict
    plots: list[Path]
    evaluation_file: Path | None = None  #: ``evaluation.json`` in the folder


def run_all(
    config: Config,
    out_dir: PathLike,
    *,
    on_stage: Callable[[str], None] | None = None,
    on_step: StepCallback | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    plant_spec: str | Plant | None = None,
    overwrite: bool = True,
    on_evaluation: Callable[[ReferenceReport, dict], None] | None = None,
) -> RunAllOutcome:
    """record -> fit-reference -> imitate -> evaluate, all files in ``out_dir``.

    ``episodes``, ``seed``, ``plant_spec``: as for :func:`imitate_files` (the demonstrations
    come from the simulated teacher). ``overwrite=False`` refuses a folder that holds results.
    ``on_evaluation(reference_report, evaluation)`` is called once the metrics are known,
    before the plots are drawn (a summary can be shown while they are).
    """
    out = check_folder(out_dir, "run folder")
    stage = on_stage or (lambda s: None)
    paths = {k: out / f"{k}.h5" for k in ("demos", "reference", "inverse", "run")}
    check_folder(out / "plots", "plots folder")
    outputs = {f"{k} file": p for k, p in paths.items()}
    outputs["evaluation"] = out / EVALUATION_NAME
    with claim_outputs(outputs, overwrite=overwrite):  # all of them, before starting
        return _run_all(
            config, out, paths, stage, on_step, episodes, seed, plant_spec, on_evaluation
        )


def _run_all(
    config, out, paths, stage, on_step, episodes, seed, plant_spec, on_evaluation=None
) -> RunAllOutcome:
    stage("record")
    record(config, paths["demos"])
    stage("fit-reference")
    rep = fit_reference(paths["demos"], config, paths["reference"])
    stage("imitate")
    imi = imitate_files(
        config, paths["reference"], paths["inverse"], paths["run"], on_step=on_step,
        episodes=episodes, seed=seed, plant_spec=plant_spec, demos_path=paths["demos"],
    )  # fmt: skip
    stage("evaluate")

    def before_plots(result: dict) -> None:  # the metrics are known: shown while plots draw
        if on_evaluation is not None:
            on_evaluation(rep, result)
        stage("plots")

    evaluation, plots = evaluate(
        paths["run"], out / "plots", demos_path=paths["demos"], reference_path=paths["reference"],
        on_plots=before_plots,
    )  # fmt: skip
    stage("write evaluation.json")
    write_evaluation(out / EVALUATION_NAME, evaluation)
    return RunAllOutcome(
        paths["demos"], paths["reference"], paths["inverse"], paths["run"], rep, imi,
        evaluation, plots, out / EVALUATION_NAME,
    )  # fmt: skip


@dataclass
class ImportReport:
    """What :func:`import_demos_file` did: the demonstrations written, notes, the file."""

    demo_set: DemoSet
    notes: list[str]
    path: Path


def import_demos_file(
    paths: PathLike | list[PathLike] | tuple[PathLike, ...],
    config: Config,
    out: PathLike,
    *,
    fmt: str | None = None,
    overwrite: bool = True,
) -> ImportReport:
    """Import demonstrations logged by any program (CSV, NPZ, ROS bags: see
    :mod:`mbi_cli.io.importers`) into one demonstrations file ``out``, the demos of each
    input in order. Every input is read and checked before ``out`` is written (atomically).
    ``overwrite=False`` refuses an ``out`` that exists (the command line's default)."""
    from mbi_cli.io.importers import import_demos

    sources = [paths] if isinstance(paths, str | os.PathLike) else list(paths)
    if not sources:
        raise InputError("import_demos_file: expected at least one file to import")
    notes: list[str] = []
    with claim_outputs({"demonstrations": out}, overwrite=overwrite):
        demos = []
        for path in sources:
            demos += import_demos(path, config, fmt=fmt, notes=notes).demos
        demo_set = DemoSet.from_config(demos, config, source=str(out))
        write_demos(out, demo_set)
    return ImportReport(demo_set, notes, Path(out))


def export_demos_file(
    demos_path: PathLike, out: PathLike, *, fmt: str | None = None, overwrite: bool = True
) -> Path:
    """Write a demonstrations file as CSV or NPZ (the layouts ``mbi import`` reads), as a
    LeRobot dataset folder (``fmt="lerobot"``, or an ``out`` without a suffix), or as a Minari
    dataset (``fmt="minari"``, or an ``out`` of the form ``minari:ID``; a folder otherwise);
    ``overwrite=False`` refuses an ``out`` that exists (the command line's default)."""
    from mbi_cli.io.importers import export_demos
    from mbi_cli.io.importers.minari_dataset import PREFIX, export_minari

    if fmt == "minari" or (fmt is None and os.fspath(out).startswith(PREFIX)):
        return export_minari(read_demos(demos_path), out, overwrite=overwrite)
    if fmt == "lerobot" or (fmt is None and not Path(out).suffix):  # a dataset folder
        from mbi_cli.io.importers.lerobot_dataset import export_lerobot

        return export_lerobot(read_demos(demos_path), out, overwrite=overwrite)
    with claim_outputs({"exported demonstrations": out}, overwrite=overwrite):
        return export_demos(read_demos(demos_path), out, fmt=fmt)
