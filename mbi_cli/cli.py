"""The ``mbi`` command line. Thin: parse, call one library function, print."""

from __future__ import annotations

import contextlib
import sys
import warnings
from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape

from mbi_cli import __version__
from mbi_cli.errors import (
    INTERNAL_EXIT_CODE,
    ConfigError,
    DataFormatError,
    InputError,
    MbiError,
    OutputError,
    PlantError,
)

#: Where an internal error (a bug) is to be reported; the package declares no project URL yet.
REPORT_BUGS_TO = "the mbi-cli maintainers (the project's issue tracker)"

#: What each exit code of ``mbi`` means (``mbi --help`` and the README list them).
EXIT_CODES: tuple[tuple[int, str], ...] = (
    (0, "success"),
    (MbiError.exit_code, "the command ran but did not do all it was asked (some sweep runs "
     "failed, no demonstration recorded)"),
    (InputError.exit_code, "usage: an unknown option, a bad option value, options that do not "
     "fit together"),
    (ConfigError.exit_code, "config: the file or a --set override is invalid"),
    (DataFormatError.exit_code, "data: an input file is missing, malformed, of the wrong kind, "
     "or does not fit the config"),
    (OutputError.exit_code, "output: a file cannot be written (exists, no space, permissions, "
     "another writer)"),
    (PlantError.exit_code, "plant or rig: the simulator failed, the serial link died"),
    (INTERNAL_EXIT_CODE, "internal error: a bug in mbi (rerun with --debug for the traceback)"),
    (130, "interrupted by Ctrl-C or SIGTERM (128 + N for other signals N)"),
)  # fmt: skip

app = typer.Typer(
    name="mbi",
    help=(
        "Model-based imitation: learn a reference model from state-only demonstrations "
        "and an inverse model online, then control the system (Algorithms 1-3 of "
        "'Imitation Learning with Non-Parametric Regression')."
    ),
    epilog="**Exit codes**\n\n" + "\n".join(f"- **{code}** {what}" for code, what in EXIT_CODES),
    no_args_is_help=True,
    rich_markup_mode="markdown",
    add_completion=False,
)
_python_showwarning = warnings.showwarning
console = Console()
err_console = Console(stderr=True, soft_wrap=True)  # an error stays one line in logs
_state = {"debug": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"mbi {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks instead of messages."),
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
    plugin: list[str] = typer.Option(
        [],
        "--plugin",
        "-p",
        metavar="FILE.py|MODULE",
        help="Import a file or module that registers plants (repeatable), e.g. mbi --plugin "
        "rail.py run -c rail.yaml; also read from $MBI_PLUGINS (os.pathsep-separated).",
    ),
) -> None:
    _state["debug"] = debug
    import os

    if plugin or os.environ.get("MBI_PLUGINS"):  # every command sees them (mbi plants too)
        from mbi_cli.core import registry

        registry.use_plugins(plugin)


ConfigOpt = typer.Option(
    ...,
    "--config",
    "-c",
    help="YAML config file, or the name of a packaged one (pendulum, edro, ...: mbi configs).",
    show_default=False,
)
# The config used to be positional for record, run and emulate: still accepted, with a note.
OptionalConfigOpt = typer.Option(
    None,
    "--config",
    "-c",
    help="YAML config file, or the name of a packaged one (pendulum, edro, ...: mbi configs).",
    show_default=False,
)
OldConfigArg = typer.Argument(
    None, help="Deprecated spelling of -c/--config.", show_default=False, metavar="CONFIG"
)
ForceOpt = typer.Option(False, "--force", "-f", help="Replace output files that exist already.")
SetOpt = typer.Option(
    [],
    "--set",
    metavar="KEY=VALUE",
    help="Override a config key, e.g. --set inverse.k=20 (repeatable; validated like the file).",
)
SeedOpt = typer.Option(
    None, "--seed", help="Seed of initial states and bootstrap (default run.seed)."
)
# --view alone opens a viewer: _main gives a bare --view the value "" (see _bare_view)
ViewOpt = typer.Option(
    None,
    "--view",
    help="Watch it live in Rerun (pip install 'mbi-cli[view]'); --view FILE.rrd saves the "
    "recording instead of opening a viewer.",
    metavar="[FILE.rrd]",
    show_default=False,
)


def _config(path: Path, overrides: list[str]):
    from mbi_cli.config import load_config

    return load_config(path, overrides)


def _config_either(option: Path | None, positional: Path | None, command: str) -> Path:
    """-c/--config, or the deprecated positional CONFIG of record, run and emulate."""
    if option is not None and positional is not None:
        raise typer.BadParameter("give the config once: -c/--config CONFIG")
    if option is None and positional is None:
        raise typer.BadParameter("missing the config: -c/--config CONFIG (e.g. -c pendulum)")
    if positional is not None:
        err_console.print(
            f"[yellow]note[/]: 'mbi {command} CONFIG' is deprecated and goes in the next "
            f"release; write 'mbi {command} -c {positional}'"
        )
    return option if option is not None else positional


def _open_view(cfg, view: str | None, force: bool, name: str):
    """The live view of ``--view`` (None without it): a viewer, or an .rrd file."""
    if view is None:
        return None
    from mbi_cli.view import open_view

    return open_view(cfg, view or None, name=name, overwrite=force)


@contextlib.contextmanager
def _closing_view(live):
    """Finish the view when the block ends, also on an error or Ctrl-C (what was logged is
    kept: it shows how the run went); say where it went and whether it stopped early."""
    if live is None:
        yield
        return
    try:
        yield
    finally:
        saved, problem = live.close()
        if saved is not None:
            console.print(escape(f"view: {saved} (open it with: rerun {saved})"))
        if problem:
            err_console.print(f"[yellow]warning[/]: {escape(problem)}")


def _loo_text(rep) -> str:
    if rep.loo_rmse is None:
        return "n/a (it needs at least two demonstrations)"
    return _fmt_map(rep.loo_rmse)


def _fmt_map(d: dict | None, unit: str = "") -> str:
    if not d:
        return "-"
    return ", ".join(f"{k}={v:.4g}{unit}" for k, v in d.items())


PlantOpt = typer.Option(
    None,
    "--plant",
    help="sim: the config's simulator. serial:PORT: a rig (or 'mbi emulate') over a serial "
    "port, any pyserial URL (/dev/ttyUSB0, socket://host:port, ...); protocol and calibration "
    "from the config's 'serial' section. Default: serial.port of the config if set, else sim.",
    show_default=False,
)


@app.command()
def record(
    config_pos: Path = OldConfigArg,
    config: Path = OptionalConfigOpt,
    out: Path = typer.Option(..., "--out", "-o", help="Demonstrations file to write (HDF5)."),
    force: bool = ForceOpt,
    plant: str = PlantOpt,
    duration: float = typer.Option(
        None, "--duration", help="serial: seconds per demonstration (default: Enter stops it)."
    ),
    demos: int = typer.Option(
        None, "--demos", min=1, help="serial: number of demonstrations (default: until Ctrl-C)."
    ),
    view: str = ViewOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """Record demonstrations (states only).

    With the simulator, its teacher demonstrates. With --plant serial:PORT the motors are
    held at zero while you move the rig by hand: one demonstration per --duration seconds, or
    from one Enter key press to the next; each is saved as soon as it ends, so a crash loses
    none. Ctrl-C (or SIGTERM) ends the recording, keeping what was recorded.
    """
    from mbi_cli import pipeline

    cfg = _config(_config_either(config, config_pos, "record"), overrides)
    if plant is None and cfg.serial.port:
        plant = f"serial:{cfg.serial.port}"
    live = _open_view(cfg, view, force, name=f"record {out.name}")
    with _closing_view(live):
        if plant in (None, "sim"):
            with console.status("recording demonstrations from the simulated teacher..."):
                ds = pipeline.record(cfg, out, overwrite=force)
            if live is not None:
                live.log_demos(ds)
            for i, d in enumerate(ds.demos[:20]):  # one line per demonstration, as by hand
                console.print(
                    f"demonstration {i + 1}: {len(d.state)} states"
                    + (f" ({d.direction})" if d.direction else "")
                )
            if len(ds.demos) > 20:
                console.print(f"... and {len(ds.demos) - 20} more")
        else:
            ds = _record_by_hand(cfg, plant, out, duration, demos, force, live)
            if ds is None:
                console.print("[yellow]no demonstration recorded[/]")
                raise typer.Exit(1)
        n = sum(len(d.state) for d in ds.demos)
        console.print(
            f"[green]wrote[/] {out}: {_plural(len(ds.demos), 'demonstration')}, {n} states at "
            f"Ts={ds.Ts:g} s"
        )


def _record_by_hand(cfg, plant: str, out: Path, duration, n_demos, force: bool, view=None):
    import threading

    from rich.live import Live

    from mbi_cli import pipeline

    names = cfg.system.state_names
    live = Live(console=console, refresh_per_second=10, transient=True)

    demo = {"i": 0}

    def on_sample(t, s, info):
        if view is not None:
            view.demo_sample(demo["i"], t, s)
        vals = "  ".join(f"{n}={v:+8.3f}" for n, v in zip(names, s, strict=False))
        live.update(f"[bold]recording[/] t={t:6.2f} s  {vals}")

    def stop_factory(i):
        if duration is not None:
            return None
        console.input(f"demonstration {i + 1}: press Enter to start, Enter again to stop ")
        event = threading.Event()
        threading.Thread(target=lambda: (input(), event.set()), daemon=True).start()
        return event.is_set

    def on_demo(i, rec, saved):
        if view is not None:
            view.end_demo(i)
        demo["i"] = i + 1
        live.stop()
        lost = f", {rec.lost} lost / {rec.filled} filled / {rec.corrupt} corrupt frames"
        n = 0 if rec.demo is None else len(rec.demo.state)
        console.print(f"demonstration {i + 1}: {n} states, saved to {out}{lost}")
        live.start()

    with live:
        return pipeline.record_hand(
            cfg, plant, out, n_demos=n_demos, duration_s=duration,
            stop_factory=stop_factory if duration is None else None, on_sample=on_sample,
            on_demo=on_demo, overwrite=force,
        )  # fmt: skip


@app.command()
def emulate(
    config_pos: Path = OldConfigArg,
    config: Path = OptionalConfigOpt,
    link: Path = typer.Option(
        None, "--link", help="Also make this path a symlink to the pseudo-terminal."
    ),
    passive: bool = typer.Option(
        False, "--passive", help="Replay the teacher's demonstrations as if moved by hand."
    ),
    drop: float = typer.Option(None, "--drop", help="Fraction of state frames dropped."),
    corrupt: float = typer.Option(None, "--corrupt", help="Fraction of frames corrupted."),
    delay: float = typer.Option(None, "--delay", help="Fraction of frames sent late."),
    delay_s: float = typer.Option(None, "--delay-s", help="How late, s."),
    disconnect_after: float = typer.Option(
        None, "--disconnect-after", help="Pull the cable after this many seconds."
    ),
    seed: int = typer.Option(None, "--seed", help="Seed of the fault injection."),
    overrides: list[str] = SetOpt,
) -> None:
    """A device emulator on a pseudo-terminal, backed by the config's simulator in real
    time: run record / imitate against it with --plant serial:PATH exactly as against a rig.

    Speaks the config's serial protocol (mbi-line, or edro-legacy for the arm); injects the
    faults of the config's emulator section or of the options. Stops on Ctrl-C.
    """
    from mbi_cli.hardware.emulator import serve
    from mbi_cli.hardware.from_config import emulator as make_emulator

    sets = list(overrides)
    for key, value in (("drop", drop), ("corrupt_frames", corrupt), ("delay", delay),
                       ("delay_s", delay_s), ("disconnect_after_s", disconnect_after),
                       ("seed", seed)):  # fmt: skip
        if value is not None:
            sets.append(f"emulator.faults.{key}={value}")
    cfg = _config(_config_either(config, config_pos, "emulate"), sets)
    emu = make_emulator(cfg, link=None if link is None else str(link), passive=passive)

    def ready(e):
        console.print(
            f"[green]serving[/] {cfg.system.name} over {emu.protocol} on [bold]{e.path}[/]"
            + (f" ({e.pty_path})" if e.path != e.pty_path else "")
            + (", passive (replaying demonstrations)" if passive else "")
            + f"; use --plant serial:{e.path}; Ctrl-C stops"
        )

    counters = serve(emu, on_ready=ready)
    c = counters.as_dict()
    served = ", ".join(
        f"{c.get(k, 0)} {k.replace('_', ' ')}"
        for k in ("frames_sent", "commands_received", "resets", "polls", "watchdog_trips")
        if c.get(k)
    )
    faults = ", ".join(f"{c[k]} {k}" for k in ("dropped", "corrupted", "delayed") if c.get(k))
    console.print(
        (f"stopped after {served}; " if served else "stopped; nothing was served; ")
        + (f"faults injected: {faults}" if faults else "no faults injected")
        + ("; the link was disconnected" if c.get("disconnected") else "")
        + "."
    )


@app.command("fit-reference")
def fit_reference(
    demos: Path = typer.Argument(
        ...,
        help="Demonstrations file from 'mbi record', or the name of an example that ships "
        "with mbi (pendulum: 10 swing-ups by the simulated teacher).",
    ),
    config: Path = ConfigOpt,
    out: Path = typer.Option(..., "--out", "-o", help="Reference model file to write (HDF5)."),
    force: bool = ForceOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """Build the reference model R from demonstrations and report its quality.

    Quality: leave-one-demo-out one-step prediction error of the state change (RMSE per
    state dimension), i.e. how well the other demonstrations predict each one.
    """
    from mbi_cli import pipeline
    from mbi_cli.io.demos import resolve_demos_path

    cfg = _config(config, overrides)
    rep = pipeline.fit_reference(resolve_demos_path(demos), cfg, out, overwrite=force)
    console.print(
        f"[green]wrote[/] {out}: {rep.n_samples} samples from "
        f"{_plural(rep.n_demos, 'demonstration')}"
    )
    for line in _conditioning_lines(rep, cfg):
        console.print(line)
    if rep.loo_rmse_raw is None:
        console.print(f"leave-one-demo-out one-step RMSE: {_loo_text(rep)}")
    else:
        console.print(
            f"leave-one-demo-out one-step RMSE: conditioned {_loo_text(rep)}; "
            f"as recorded {_fmt_map(rep.loo_rmse_raw)}"
        )
    for warning in rep.warnings:
        err_console.print(f"[yellow]warning[/]: {escape(warning)}")


def _conditioning_lines(rep, cfg, most: int = 20) -> list[str]:
    """The noise estimate per demonstration and state (``reference.preprocess``)."""
    import numpy as np

    c = rep.conditioning
    if c is None or c.mode == "off":
        return ["demonstrations used as recorded (reference.preprocess.mode: off)"]
    names, units = cfg.system.state_names, cfg.system.units
    head = ", ".join(f"{n} ({u})" if u else n for n, u in zip(names, units, strict=True))
    verb = "estimated" if c.mode == "auto" else "given"
    lines = [f"conditioned (reference.preprocess.mode: {c.mode}); noise std {verb}, {head}:"]
    table = c.noise_table()
    for i, row in enumerate(table[:most]):
        lines.append(f"  demo {i}: " + ", ".join(f"{v:.3g}" for v in row))
    if len(table) > most:
        lines.append(f"  ... {len(table) - most} more")
    if len(table) > 1:
        lines.append("  median: " + ", ".join(f"{v:.3g}" for v in np.median(table, axis=0)))
    dropped = sum(d.rest_dropped for d in c.demos)
    if dropped:
        lines.append(
            f"  {dropped} samples at rest left out (reference.preprocess.rest_keep: "
            f"{cfg.reference.preprocess.rest_keep} per rest)"
        )
    return lines


@app.command("import")
def import_demos(
    files: list[Path] = typer.Argument(
        ...,
        metavar="FILE",
        help="CSV, NPZ or ROS bag files (ROS 2: the bag folder, .db3 or .mcap), LeRobot "
        "dataset folders (meta/info.json, data/*.parquet), or Minari datasets (minari:ID, or "
        "the dataset's folder).",
    ),
    config: Path = typer.Option(..., "--config", "-c", help="YAML config (states, Ts, importer)."),
    out: Path = typer.Option(..., "--out", "-o", help="Demonstrations file to write (HDF5)."),
    fmt: str = typer.Option(
        None, "--format", help="csv, npz, ros, lerobot or minari (default: from the name)."
    ),
    force: bool = ForceOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """Import demonstrations logged by anything else, checked like recorded ones.

    CSV: a header row with t and the config's state names (optional demo, direction
    columns). NPZ: arrays t, state (optional demo, direction, state_names). ROS 1/2 bags:
    the config's importer.ros maps topics and message fields to states; resampled to Ts.
    Layouts: docs/formats.md.
    """
    from rich.markup import escape

    from mbi_cli import pipeline

    cfg = _config(config, overrides)
    rep = pipeline.import_demos_file(files, cfg, out, fmt=fmt, overwrite=force)
    for note in rep.notes:
        console.print(f"note: {escape(note)}")
    ds = rep.demo_set
    console.print(
        f"[green]wrote[/] {escape(str(out))}: {len(ds.demos)} demonstrations, {ds.n_samples} "
        f"states at Ts={ds.Ts:g} s"
    )


@app.command("export")
def export_demos(
    demos: Path = typer.Argument(
        ..., help="Demonstrations file (from 'mbi record' or import), or a sweep's sweep.h5."
    ),
    out: Path = typer.Option(
        ...,
        "--out",
        "-o",
        help="File to write: .csv or .npz, or a folder (no suffix) for a LeRobot dataset (a "
        "sweep table: .csv, .parquet).",
    ),
    fmt: str = typer.Option(
        None, "--format", help="csv, npz, lerobot or parquet (default: from the suffix)."
    ),
    table: str = typer.Option(
        "runs", "--table", help="sweep.h5: runs (one row per run) or summary (per grid point)."
    ),
    force: bool = ForceOpt,
) -> None:
    """Write demonstrations as CSV, NPZ or a LeRobot dataset, as 'mbi import' reads them; or
    the table of a sweep (sweep.h5) as CSV or Parquet, for pandas.read_csv, R, a spreadsheet."""
    from mbi_cli import pipeline
    from mbi_cli.sweep.tables import export_table, is_sweep_file

    if is_sweep_file(demos):
        path = export_table(demos, out, table=table, fmt=fmt, overwrite=force)
    else:
        path = pipeline.export_demos_file(demos, out, fmt=fmt, overwrite=force)
    console.print(f"[green]wrote[/] {path}")


def _progress_imitate(cfg, episodes: int | None):
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from mbi_cli.imitation.loop import episode_steps

    n_ep = cfg.run.episodes if episodes is None else episodes
    steps = episode_steps(cfg)
    progress = Progress(
        TextColumn("[bold]imitate[/]"),
        BarColumn(),
        TextColumn("{task.description}"),
        TimeRemainingColumn(),
        console=console,
        transient=False,
    )
    task = progress.add_task("", total=n_ep * steps)
    last = {"err": 0.0}

    def on_step(ep: int, t: float, err: float, mem: int) -> None:
        if not progress.live.is_started:  # drawn from the first step: no empty bar on errors
            progress.start()
        done = ep * steps + round(t / cfg.system.Ts)
        last["err"] = err
        if done % 5 == 0 or done == n_ep * steps:
            progress.update(
                task,
                completed=done,
                description=f"episode {ep + 1}/{n_ep}  t={t:5.2f} s  error={err:7.4f}  "
                f"memory={mem}",
            )

    def on_episode(log) -> None:  # the episode's last transition is learned after its step
        mem = int(log.memory_size[-1]) if log.n_steps else 0
        t = log.n_steps * cfg.system.Ts
        progress.update(
            task,
            description=f"episode {log.index + 1}/{n_ep}  t={t:5.2f} s  "
            f"error={last['err']:7.4f}  memory={mem}",
        )

    progress.on_episode = on_episode
    return progress, on_step


def _compile_kernels_visibly() -> None:
    """Compile (or load) the LLR kernels now, with a status line when their on-disk cache
    is empty: a first run spends its 10-30 s there, and should say so."""
    import os

    from mbi_cli import signals
    from mbi_cli.llr import kernels, warm_up

    root = os.environ.get("NUMBA_CACHE_DIR")  # numba mirrors the source tree below it
    cache = Path(root) if root else Path(kernels.__file__).parent / "__pycache__"
    cold = not any(cache.rglob("kernels*.nbi")) if cache.is_dir() else True
    with signals.no_raise():
        if cold:
            with console.status("compiling the LLR kernels (first run only, 10-30 s) ..."):
                warm_up()
        else:
            warm_up()


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


@app.command()
def imitate(
    config: Path = ConfigOpt,
    reference: Path = typer.Option(..., "--reference", "-r", help="Reference model file."),
    inverse: Path = typer.Option(
        None, "--inverse", help="Inverse model to start from (default: an empty memory)."
    ),
    inverse_out: Path = typer.Option(
        None,
        "--inverse-out",
        help="Where to save the learned inverse model (needed by --controller mbi).",
        show_default=False,
    ),
    run_out: Path = typer.Option(..., "--run-out", help="Where to save the run log (HDF5)."),
    episodes: int = typer.Option(
        None, "--episodes", "-n", min=1, help="Episodes (default run.episodes)."
    ),
    seed: int = SeedOpt,
    controller: str = typer.Option(
        "mbi",
        "--controller",
        help="mbi: imitation (Algorithm 3). tracking: the time-indexed PD tracker of the "
        "config's 'tracking' gains along the demonstration (a baseline; needs --demos).",
    ),
    demos: Path = typer.Option(
        None,
        "--demos",
        help="Demonstrations file (needed by --controller tracking; kept in "
        "the run log for evaluation).",
    ),
    plant: str = PlantOpt,
    force: bool = ForceOpt,
    view: str = ViewOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """Closed-loop imitation with online inverse learning (Algorithm 3).

    The inverse memory carries over between episodes and is saved at the end, and also on
    Ctrl-C (the loop stops; what was learned and logged is saved intact; exit code 130) and
    when a serial link fails (zero voltage is sent if the port still takes it; exit code 6).
    """
    from mbi_cli import pipeline

    if inverse_out is None and controller == "mbi":
        raise typer.BadParameter("needed to save what is learned", param_hint="--inverse-out")
    cfg = _config(config, overrides)
    progress, on_step = _progress_imitate(cfg, episodes)
    live = _open_view(cfg, view, force, name=f"imitate {run_out.name}")
    if live is not None:
        on_step = live.chain(on_step)
    _compile_kernels_visibly()
    with _closing_view(live):
        try:
            outcome = pipeline.imitate_files(
                cfg, reference, inverse_out, run_out, inverse_path=inverse, episodes=episodes,
                seed=seed, on_step=on_step, on_episode=progress.on_episode,
                controller=controller, demos_path=demos, plant_spec=plant, overwrite=force,
            )  # fmt: skip
        finally:
            if progress.live.is_started:
                progress.stop()
    res = outcome.result
    model = (
        f"inverse model {outcome.inverse_out} ({len(res.inverse)} samples) and "
        if outcome.inverse_out is not None
        else ""
    )
    console.print(f"[green]saved[/] {model}run log {outcome.run_out}: {res.message}")
    for warning in outcome.warnings:
        err_console.print(f"[yellow]warning[/]: {escape(warning)}")
    if res.interrupted:
        err_console.print("[yellow]interrupted[/]: the data above were saved intact")
        raise typer.Exit(_interrupted_exit_code())


@app.command()
def evaluate(
    run: Path = typer.Argument(..., help="Run log from 'mbi imitate'."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object instead of tables."),
    plots: Path = typer.Option(None, "--plots", help="Folder to write PNG plots into."),
    demos: Path = typer.Option(
        None, "--demos", help="Demonstrations file, drawn in the phase plot."
    ),
    use_run_paths: bool = typer.Option(
        False,
        "--use-run-paths",
        help="Also read the demonstrations (or, for an arm run, the reference model) that the "
        "run log names; without it mbi opens only the files given on the command line.",
    ),
    reference: Path = typer.Option(
        None, "--reference", "-r", help="Reference model: its field is drawn on the phase plane."
    ),
    episode: list[str] = typer.Option(
        [],
        "--episode",
        metavar="N|all",
        help="Episode for a detail plot: an index (repeatable) or 'all' (default: the first).",
    ),
    wide: bool = typer.Option(False, "--wide", help="Tables wider than 80 columns."),
    overrides: list[str] = typer.Option(
        [],
        "--set",
        help="Override a key of the run's stored config, e.g. --set success.hold_s=2.",
    ),
) -> None:
    """Tracking error, task success and timing of a run, per episode and in summary.

    Tracking error of step t: wrapped difference between the reached state s_t+1 and the
    desired state R(s_t). An episode succeeds when the states named in the config's
    success.bands stay within their bands at every step of its last success.hold_s seconds
    (the pendulum: |alpha| <= 0.1 rad for 1 s); time to success is the first step from
    which that holds to the end. A plant may judge success by its own metrics (the arm: its
    path error and pace).
    """
    import json

    from mbi_cli import pipeline
    from mbi_cli.evaluate.metrics import summary_table

    episodes = _episode_choice(episode)
    if episodes is not None and plots is None:
        raise typer.BadParameter("detail plots need a folder: --plots DIR", param_hint="--episode")
    result, paths = pipeline.evaluate(
        run, plots, demos, follow_meta=use_run_paths, overrides=overrides, episodes=episodes,
        reference_path=reference,
    )  # fmt: skip
    if json_out:
        typer.echo(json.dumps(result, indent=2))
    else:
        console.print(summary_table(result, wide=wide))
        _print_plant_table(result, wide=wide)
    for p in paths:
        (err_console if json_out else console).print(f"plot: {p}")


def _episode_choice(values: list[str]) -> list[int] | str | None:
    if not values:
        return None
    if values == ["all"]:
        return "all"
    try:
        return [int(v) for v in values]
    except ValueError:
        raise typer.BadParameter(
            f"expected episode indices or 'all', got {' '.join(values)!r}", param_hint="--episode"
        ) from None


def _print_plant_table(result: dict, wide: bool = False) -> None:
    """The plant's own metrics (e.g. the arm's path errors), as its spec prints them."""
    if "plant" not in result:
        return
    from mbi_cli.core import registry

    spec = registry.get(result["plant"])
    if spec.table is not None and spec.metrics_key in result:
        console.print(spec.table(result[spec.metrics_key]))


@app.command("run")
def run_cmd(
    config_pos: Path = OldConfigArg,
    config: Path = OptionalConfigOpt,
    out: Path = typer.Option(
        None,
        "--out",
        "-o",
        help="Output folder (default: a new runs/YYYYmmdd-HHMMSS; runs/latest links to it).",
        show_default=False,
    ),
    episodes: int = typer.Option(
        None, "--episodes", "-n", min=1, help="Episodes (default run.episodes)."
    ),
    seed: int = SeedOpt,
    plant: str = PlantOpt,
    force: bool = ForceOpt,
    view: str = ViewOpt,
    overrides: list[str] = SetOpt,
) -> None:
    """record -> fit-reference -> imitate -> evaluate in a row, into one folder.

    The demonstrations come from the config's simulated teacher; --plant picks where the
    imitation runs. A folder that holds results already is refused unless --force.
    """
    from mbi_cli import pipeline
    from mbi_cli.evaluate.metrics import summary_table

    cfg = _config(_config_either(config, config_pos, "run"), overrides)
    if out is None:
        out = _new_run_folder(Path("runs"))

    live = _open_view(cfg, view, force, name=f"run {out.name}")

    def on_stage(name: str) -> None:
        if name == "evaluate":
            progress.stop()
        console.print(f"[bold cyan]{name}[/]")
        if name == "fit-reference" and live is not None:  # the demonstrations just recorded
            from mbi_cli.io.demos import read_demos

            live.log_demos(read_demos(out / "demos.h5"))
        if name == "imitate":
            _compile_kernels_visibly()

    progress, on_step = _progress_imitate(cfg, episodes)
    if live is not None:
        on_step = live.chain(on_step)
    with _closing_view(live):
        try:
            outcome = pipeline.run_all(
                cfg, out, on_stage=on_stage, on_step=on_step, episodes=episodes, seed=seed,
                plant_spec=plant, overwrite=force,
            )  # fmt: skip
        finally:
            progress.stop()
    rep = outcome.reference_report
    console.print(f"reference: {rep.n_samples} samples, leave-one-demo-out RMSE {_loo_text(rep)}")
    console.print(summary_table(outcome.evaluation))
    _print_plant_table(outcome.evaluation)
    for name in ("demos", "reference", "inverse", "run"):
        console.print(f"{name}: {getattr(outcome, name)}")
    console.print(f"evaluation: {outcome.evaluation_file}")
    for p in outcome.plots:
        console.print(f"plot: {p}")
    for warning in [*rep.warnings, *outcome.imitation.warnings]:
        err_console.print(f"[yellow]warning[/]: {escape(warning)}")
    if outcome.imitation.result.interrupted:
        raise typer.Exit(_interrupted_exit_code())


def _new_run_folder(root: Path) -> Path:
    """runs/YYYYmmdd-HHMMSS (a suffix if taken), with runs/latest re-pointed to it."""
    import datetime as dt
    import os

    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    folder, i = root / stamp, 1
    while folder.exists():
        folder, i = root / f"{stamp}-{i}", i + 1
    folder.mkdir(parents=True)
    latest = root / "latest"
    if latest.is_symlink() or not latest.exists():  # never replace a real folder by that name
        tmp = root / f".latest.{os.getpid()}"
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(folder.name)
        os.replace(tmp, latest)
    return folder


@app.command()
def reproduce(
    experiment: str = typer.Argument(..., help="fig1, pendulum or arm."),
    out: Path = typer.Option(
        None, "--out", "-o", help="Folder for the figures and RESULTS.md (default runs/<name>)."
    ),
    seeds: int = typer.Option(
        None, "--seeds", min=1, help="Repetitions (default: pendulum 3, arm 1)."
    ),
) -> None:
    """Reproduce one of the paper's experiments: figures (PNG) and a Markdown table.

    fig1: LLR memory management and sample adjustment in 1-D (Fig. 1). pendulum: the swing-up
    of Section V-A over --seeds seeds (first episode from hanging rest, 200 random starts,
    swing-up times against the teacher and the time-optimal bang-bang input). arm: Section
    V-B (tilted loop, figure-eight, an obstacle against the PD tracker).
    """
    from mbi_cli.reproduce import EXPERIMENTS
    from mbi_cli.reproduce import reproduce as run

    if experiment not in EXPERIMENTS:
        raise typer.BadParameter(
            f"expected one of {', '.join(EXPERIMENTS)}", param_hint="EXPERIMENT"
        )
    folder = out or Path("runs") / experiment
    with console.status(f"reproducing {experiment} ..."):
        text = run(experiment, folder, **({} if seeds is None else {"seeds": seeds}))
    typer.echo(text)
    console.print(f"[green]wrote[/] {folder / 'RESULTS.md'} and its figures")


@app.command("configs")
def configs_cmd() -> None:
    """List the configs that ship with mbi (use a name wherever a config file goes)."""
    import textwrap

    from mbi_cli.catalog import config_summary
    from mbi_cli.config import packaged_configs

    width = _width()
    for name, path in packaged_configs().items():
        for line in textwrap.wrap(
            f"{name:16s} {config_summary(path.read_text())}",
            width,
            subsequent_indent=" " * 17,
            break_on_hyphens=False,
        ):
            typer.echo(line)  # fmt: skip
    typer.echo("plant types: " + ", ".join(_plant_types()) + " (mbi plants)")


@app.command("plants")
def plants_cmd() -> None:
    """List the plant types a config can name (plant.type): where each comes from (built
    in, or a package's entry point), what it is, its states and inputs."""
    from mbi_cli.catalog import format_plants, plants

    for line in format_plants(plants(), _width()):
        typer.echo(line)


config_app = typer.Typer(
    help="What a config can hold: 'mbi config keys' lists every key.", no_args_is_help=True
)
app.add_typer(config_app, name="config")


@config_app.command("keys")
def config_keys_cmd(
    plant: str = typer.Option(
        None, "--plant", help="Plant type whose keys and defaults to list (default: pendulum)."
    ),
    json_out: bool = typer.Option(False, "--json", help="One JSON list instead of text."),
) -> None:
    """List every config key: name, default, unit, what it accepts and a line of doc,
    generated from the schema (the plant's sections and defaults with --plant)."""
    import json

    from mbi_cli.catalog import config_keys, format_keys
    from mbi_cli.core.registry import DEFAULT_PLANT, available

    keys = config_keys(plant)
    if json_out:
        typer.echo(json.dumps([k.as_dict() for k in keys], indent=1))
        return
    if plant is None:
        others = ", ".join(p for p in available() if p != DEFAULT_PLANT)
        typer.echo(f"plant.type {DEFAULT_PLANT} (the default; --plant NAME for {others})")
    for line in format_keys(keys, _width()):
        typer.echo(line)


def _width() -> int:
    """The terminal's columns for text mbi wraps itself (80 where unknown, at most 120)."""
    import shutil

    return max(40, min(120, shutil.get_terminal_size((80, 24)).columns))


def _plant_types() -> list[str]:
    from mbi_cli.core import registry

    return registry.available()


@app.command()
def init(
    folder: Path = typer.Argument(..., help="Folder to copy the packaged configs into."),
    force: bool = typer.Option(False, "--force", help="Overwrite configs already there."),
) -> None:
    """Copy the packaged configs into FOLDER, to edit them."""
    from mbi_cli.config import packaged_configs
    from mbi_cli.storage.outputs import check_folder, write_atomic

    out = check_folder(folder, "config folder")
    shipped = packaged_configs()
    clash = [n for n in shipped if (out / f"{n}.yaml").exists()]
    if clash and not force:
        raise typer.BadParameter(
            f"{', '.join(f'{n}.yaml' for n in clash)} already in {out}; --force overwrites"
        )
    for name, path in shipped.items():
        write_atomic(out / f"{name}.yaml", path.read_bytes(), "config")
        console.print(f"[green]wrote[/] {out / f'{name}.yaml'}")


@app.command()
def sweep(
    config: Path = typer.Option(
        ...,
        "--config",
        "-c",
        help="YAML config file, or the name of a packaged one (pendulum, edro, ...).",
        show_default=False,
    ),
    grid: list[str] = typer.Option(
        [],
        "--grid",
        metavar="KEY=V1,V2,...",
        help="key=v1,v2,...: values of one config key, read like --set values (repeatable: "
        "a cartesian product), e.g. --grid inverse.k=10,15,20 --grid reference.k=5,10.",
    ),
    seeds: str = typer.Option(
        ...,
        "--seeds",
        help="Seeds of each grid point, A-B inclusive (e.g. 0-9; also 3 or 0-4,7). A seed "
        "sets teacher.seed and run.seed.",
        show_default=False,
    ),
    out: Path = typer.Option(
        ..., "--out", "-o", help="Sweep folder: runs/ and sweep.h5 (the same folder resumes)."
    ),
    workers: int = typer.Option(
        None, "--workers", "-j", min=1, help="Parallel runs (default: the CPUs available)."
    ),
    engine: str = typer.Option(
        "local",
        "--engine",
        help="local: a process pool on this machine. dask: a Dask cluster (pip install "
        "'mbi-cli[cluster]'): --scheduler, or a local cluster of --workers processes.",
    ),
    scheduler: str = typer.Option(
        None, "--scheduler", help="dask: a running scheduler's address (OUT on a shared disk)."
    ),
    overrides: list[str] = SetOpt,
) -> None:
    """Independent runs (record -> fit-reference -> imitate -> evaluate) over a grid of config
    values x seeds, in parallel; one results table (OUT/sweep.h5) and a summary with means
    and 95 % confidence intervals over seeds.

    Resumable: run the same command again after Ctrl-C (exit 130) and the finished runs are
    skipped. The table as CSV: mbi export OUT/sweep.h5 --out runs.csv; in pandas:
    pd.DataFrame(mbi_cli.sweep.read_table("OUT/sweep.h5")[0]); layout: mbi_cli/sweep/__init__.py.
    """
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    from mbi_cli import sweep as sweeps
    from mbi_cli.errors import InputError

    try:  # malformed options are usage errors (exit 2), like click's own
        axes = sweeps.parse_grid(grid)
        seed_list = sweeps.parse_seeds(seeds)
        sweeps.check_engine(engine, workers, scheduler)
    except InputError as exc:
        raise typer.BadParameter(str(exc)) from None
    progress = Progress(
        TextColumn("[bold]sweep[/]"), BarColumn(), MofNCompleteColumn(),
        TextColumn("{task.description}"), TimeElapsedColumn(), TimeRemainingColumn(),
        console=console,
    )  # fmt: skip
    task = progress.add_task("planning", total=None)

    def on_progress(p: sweeps.SweepProgress) -> None:
        if not progress.live.is_started:
            progress.start()
        failed = f", [red]{p.failed} failed[/]" if p.failed else ""
        progress.update(task, total=p.total, completed=p.done,
                        description=f"{p.skipped} done before{failed}")  # fmt: skip

    try:
        result = sweeps.sweep(
            config, axes, seed_list, out, overrides=overrides, workers=workers, engine=engine,
            scheduler=scheduler, on_progress=on_progress,
        )  # fmt: skip
    finally:
        progress.stop()
    console.print(sweeps.summary_table(result))
    console.print(f"table: {result.path} ({len(result.table['run'])} runs); runs: {out}/runs")
    failed = [
        (n, e) for n, st, e in zip(result.table["run"], result.table["status"],
                                   result.table["error"], strict=True) if st == "failed"
    ]  # fmt: skip
    for name, error in failed[:3]:
        err_console.print(f"[red]failed[/] {escape(name)}: {escape(error)}")
    if result.interrupted:
        err_console.print(
            f"[yellow]interrupted[/]: {len(result.table['run'])} of {result.n_planned} runs "
            "finished are in the table; the same command resumes"
        )
        raise typer.Exit(_interrupted_exit_code())
    if failed:
        err_console.print(f"{len(failed)} of {result.n_planned} runs failed; see the table")
        raise typer.Exit(1)


@app.command("view")
def view_cmd(
    file: Path = typer.Argument(..., help="Run log or demonstrations file (HDF5)."),
    save: Path = typer.Option(
        None, "--save", help="Write a Rerun recording (.rrd) instead of opening a viewer."
    ),
    force: bool = ForceOpt,
) -> None:
    """Replay a run log or demonstrations file in Rerun (pip install 'mbi-cli[view]').

    The same entities as the live view of --view: states and desired states, inputs,
    tracking error, memory size, deadline misses, link faults, the arm in 3-D.
    """
    from mbi_cli.view import view_file

    kind, n, saved = view_file(file, save, overwrite=force)
    what = _plural(n, "step") if kind == "run" else _plural(n, "demonstration")
    where = f"written to {saved}" if saved is not None else "sent to the Rerun viewer"
    console.print(escape(f"{file.name}: {what} {where}"))


@app.command()
def inspect(
    file: Path = typer.Argument(..., help="Any mbi file (demos, reference, inverse, run)."),
    config: bool = typer.Option(
        False,
        "--show-config",
        "--config",  # the old spelling, kept: inspect reads no config
        help="Also print the config it was made with.",
    ),
) -> None:
    """What an mbi file holds: kind, version, sizes, and the config that made it."""
    from mbi_cli.io.inspect import describe, format_description

    typer.echo(format_description(describe(file), show_config=config, columns=_width()))


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``mbi`` console script (``argv``: arguments, default sys.argv)."""
    from mbi_cli import signals

    signals.install()  # idempotent; mbi_cli.launch already did it before these imports
    _never_fail_on_encoding()
    with signals.on_exit(_show_cursor), warnings.catch_warnings():
        warnings.showwarning = _show_warning
        _main(argv)


def _never_fail_on_encoding() -> None:
    """Text the output cannot encode (an undecodable byte of a stored config or a path, shown
    as a lone surrogate; any non-ASCII text on an ASCII terminal) is escaped (\\xff), never a
    UnicodeEncodeError in the middle of a command's output."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None and getattr(stream, "errors", "") == "strict":
            try:
                reconfigure(errors="backslashreplace")
            except (ValueError, OSError):  # a stream that cannot be reconfigured now
                pass


def _interrupted_exit_code() -> int:
    """130 for SIGINT, SIGTERM or a plain KeyboardInterrupt; 128 + N for signal N otherwise
    (SIGHUP: 129; see mbi_cli.signals)."""
    from mbi_cli import signals

    return signals.exit_code()


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    from mbi_cli.schema import ConfigDeprecationWarning

    if issubclass(category, ConfigDeprecationWarning):  # an old config spelling: one line
        err_console.print(f"[yellow]note[/]: {escape(str(message))}")
    else:
        _python_showwarning(message, category, filename, lineno, file, line)


def _is_usage_error(exc: Exception) -> bool:
    # click's ClickException, or the copy of it that newer Typer vendors (no click import)
    return any(c.__name__ == "ClickException" for c in type(exc).__mro__) and hasattr(exc, "show")


def _one_line(text: str, limit: int = 300) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _show_cursor() -> None:
    # a progress bar hides the cursor; a signal that ends mbi must not leave it hidden
    if sys.stdout.isatty():
        sys.stdout.write("\x1b[?25h")
        sys.stdout.flush()


def _bare_view(argv: list[str]) -> list[str]:
    """``--view`` alone (not followed by an .rrd file) as ``--view=``: a viewer. Typer has
    no option with an optional value."""
    out = list(argv)
    for i, arg in enumerate(out):
        if arg == "--":
            break
        if arg == "--view":
            nxt = out[i + 1] if i + 1 < len(out) else ""
            if not nxt.lower().endswith(".rrd"):
                out[i] = "--view="
    return out


def _tidy_help(cmd) -> None:
    """Placeholders of the help that say something: none for a flag (Typer writes <bool>),
    ``<X>...`` for a repeatable value (not ``<list[X]>``), ``<int>`` with its range (not
    ``<int range>``); for ``cmd`` and its subcommands, --help included."""
    ctx = cmd.context_class(cmd, info_name=cmd.name)
    params = [*cmd.params, cmd.get_help_option(ctx)]
    for p in params:
        if p is None or p.metavar is not None or p.param_type_name != "option":
            continue
        if getattr(p, "is_flag", False):
            p.metavar = ""
            continue
        shown = p.display_type_rich(ctx) or ""
        if shown.startswith("<list[") and shown.endswith("]>"):
            p.metavar = f"<{shown[6:-2]}>..."
        elif shown.endswith(" range>"):
            p.metavar = shown[: -len(" range>")] + ">"
    for sub in getattr(cmd, "commands", {}).values():
        _tidy_help(sub)


def _main(argv: list[str] | None) -> None:
    from typer.main import get_command

    argv = _bare_view(sys.argv[1:] if argv is None else argv)
    command = get_command(app)
    _tidy_help(command)
    try:
        # standalone_mode=False: click returns typer.Exit's code here instead of exiting
        rc = command.main(args=argv, prog_name="mbi", standalone_mode=False)
        if isinstance(rc, int) and rc:
            sys.exit(rc)
    except MbiError as exc:
        if _state["debug"]:
            raise
        err_console.print(f"[bold red]error:[/] {escape(str(exc))}")  # [low, high] stays
        sys.exit(exc.exit_code)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        err_console.print("aborted")
        sys.exit(130)
    except Exception as exc:
        if _is_usage_error(exc) and not _state["debug"]:
            exc.show()  # a usage mistake: click's own usage line, the error, a --help hint
            sys.exit(exc.exit_code)
        if _state["debug"]:
            raise
        # not an error mbi raises on purpose: a bug; one line, the traceback behind --debug
        what = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        err_console.print(
            f"[bold red]internal error:[/] {escape(_one_line(what))} (a bug in mbi "
            f"{__version__}: please report it to {REPORT_BUGS_TO}, with the command and what "
            "'mbi --debug' and the same arguments print)"
        )
        sys.exit(INTERNAL_EXIT_CODE)
    except KeyboardInterrupt:  # raised where a loop saves; it did before re-raising
        if _state["debug"]:
            raise
        err_console.print("[yellow]interrupted[/]: files already written are complete")
        sys.exit(_interrupted_exit_code())
