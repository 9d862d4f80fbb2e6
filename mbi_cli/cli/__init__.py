"""The ``mbi`` command line. Thin: parse, call one library function, print.

One module per command (``record``, ``fit_reference``, ``imitate``, ...); :mod:`.common` holds
the app, the consoles and the shared options, :mod:`.main` the entry point. Importing this
package registers every command, in the order ``mbi --help`` lists them.
"""

import importlib

from mbi_cli.cli.common import EXIT_CODES, app, console, err_console
from mbi_cli.cli.main import _bare_view as _bare_view  # the tests' bare-view helper
from mbi_cli.cli.main import main

#: The command modules, imported in this order so that ``mbi --help`` lists the commands in it.
COMMAND_MODULES = (
    "root",
    "record",
    "emulate",
    "fit_reference",
    "transfer",
    "imitate",
    "evaluate",
    "run",
    "reproduce",
    "catalog",
    "sweep",
    "view",
    "inspect",
)
for _module in COMMAND_MODULES:
    importlib.import_module(f"mbi_cli.cli.{_module}")

__all__ = ["EXIT_CODES", "app", "console", "err_console", "main"]
