"""The ``mbi`` console script: signal handling first, then the command line.

Importing the command line (Typer, rich) takes a noticeable fraction of a second; a SIGTERM
or Ctrl-C in that time must already be handled as everywhere else (exit 130), so this module
imports nothing heavy before :func:`mbi_cli.signals.install`.
"""

from __future__ import annotations


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``mbi``: install the signal handlers, then run :func:`mbi_cli.cli.main`."""
    from mbi_cli import signals

    signals.install()
    from mbi_cli.cli import main as cli_main

    cli_main(argv)
