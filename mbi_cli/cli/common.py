"""What every ``mbi`` command shares: the Typer app, the consoles, the exit codes, the
common options and the helpers that turn results into lines."""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape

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


_COMPILING = "compiling the LLR kernels (first run only, 10-30 s) ..."


def _kernels_cold(stage: str) -> bool:
    """Whether numba's on-disk cache lacks a kernel that ``stage`` (``fit`` or ``control``)
    compiles first: then the stage spends its first 10-30 s compiling, and should say so."""
    from mbi_cli.llr import kernels

    needed = {  # what every config's stage compiles (e.g. not the noise filter: mode off)
        "fit": (kernels.predict_batch,),
        "control": (kernels.control_step, kernels.query_and_learn),
    }[stage]
    for kernel in needed:
        try:  # numba's own cache locator: NUMBA_CACHE_DIR, beside the source, or user-wide
            index = Path(kernel._cache._cache_file._index_path)
        except AttributeError:  # a numba without that layout: say nothing rather than guess
            return False
        if not index.is_file():
            return True
    return False


def _compiling_status(stage: str) -> Any:
    """A context: a status line while a stage compiles its kernels (a cold cache), else
    nothing."""
    if _kernels_cold(stage):
        return console.status(_COMPILING)
    return contextlib.nullcontext()


def _compile_kernels_visibly() -> None:
    """Compile (or load) the control kernels now, with a status line when their on-disk
    cache is empty."""
    from mbi_cli import signals
    from mbi_cli.llr import warm_up

    with signals.no_raise(), _compiling_status("control"):
        warm_up()


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def _print_plant_table(result: dict, wide: bool = False) -> None:
    """The plant's own metrics (e.g. the arm's path errors), as its spec prints them, and
    the registered metrics' values."""
    if "plant" in result:
        from mbi_cli.core import registry

        spec = registry.get(result["plant"])
        if spec.table is not None and spec.metrics_key in result:
            console.print(spec.table(result[spec.metrics_key]))
    _print_registered_metrics(result)


def _print_registered_metrics(result: dict) -> None:
    """One line with the run's value of each registered metric (``mbi --plugin``)."""
    s = result.get("summary") or {}
    shown = [
        f"{name} {_fmt_value(s.get(name))}" + (f" {about['unit']}" if about.get("unit") else "")
        for name, about in (s.get("registered_metrics") or {}).items()
    ]
    if shown:
        console.print("metrics: " + ", ".join(shown))


def _fmt_value(value) -> str:
    return "-" if value is None else f"{value:.4g}"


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


def _width() -> int:
    """The terminal's columns for text mbi wraps itself (80 where unknown, at most 120)."""
    import shutil

    return max(40, min(120, shutil.get_terminal_size((80, 24)).columns))


def _plant_types() -> list[str]:
    from mbi_cli.core import registry

    return registry.available()


def _interrupted_exit_code() -> int:
    """130 for SIGINT, SIGTERM or a plain KeyboardInterrupt; 128 + N for signal N otherwise
    (SIGHUP: 129; see mbi_cli.signals)."""
    from mbi_cli import signals

    return signals.exit_code()
