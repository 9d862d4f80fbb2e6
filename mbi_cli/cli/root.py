"""``mbi`` itself: ``--version``, ``--debug``, ``--plugin`` before any command."""

from __future__ import annotations

import typer

from mbi_cli import __version__
from mbi_cli.cli.common import (
    _state,
    app,
)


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
