"""The entry point: run the app, turn every error into one line and its exit code."""

from __future__ import annotations

import sys
import warnings

import typer
from rich.markup import escape

from mbi_cli import __version__
from mbi_cli.cli.common import (
    REPORT_BUGS_TO,
    _interrupted_exit_code,
    _python_showwarning,
    _state,
    app,
    err_console,
)
from mbi_cli.errors import (
    INTERNAL_EXIT_CODE,
    MbiError,
)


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
