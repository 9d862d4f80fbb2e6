"""The ``mbi`` command line. Thin: parse, call one library function, print."""

from __future__ import annotations

import sys

import typer
from rich.console import Console

from mbi_cli import __version__
from mbi_cli.errors import MbiError

app = typer.Typer(
    name="mbi",
    help=(
        "Model-based imitation: learn a reference model from state-only demonstrations "
        "and an inverse model online, then control the system (Algorithms 1-3 of "
        "'Imitation Learning with Non-Parametric Regression')."
    ),
    no_args_is_help=True,
    add_completion=False,
)
err_console = Console(stderr=True)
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
) -> None:
    _state["debug"] = debug


def main() -> None:
    """Entry point of the ``mbi`` console script."""
    try:
        app(standalone_mode=False)
    except MbiError as exc:
        if _state["debug"]:
            raise
        err_console.print(f"[bold red]error:[/] {exc}")
        sys.exit(1)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except typer.Abort:
        err_console.print("aborted")
        sys.exit(130)
