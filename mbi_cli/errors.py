"""Exception types of mbi.

The library raises only these, each with a sentence the user can act on; only
``mbi_cli.cli`` turns them into output and an exit code: each class's ``exit_code``, so that
a script can tell a config error from a dead rig (``mbi --help`` and the README list them).
Codes 1 and 2 are shared with the rest of the command line (1: the command ran but did not
do all it was asked; 2: a usage error, as click reports its own); 128 + N is signal N.
"""


class MbiError(Exception):
    """Base class of every error mbi raises on purpose."""

    exit_code = 1


class ConfigError(MbiError):
    """A configuration file or override is invalid (names the file and the key path)."""

    exit_code = 3


class DataFormatError(MbiError):
    """A data or model file is missing, of the wrong kind or version, or malformed."""

    exit_code = 4


class InputError(MbiError, ValueError):
    """An argument passed to a library function has the wrong shape, type or value.

    At the command line: options that do not fit together, a usage error.
    """

    exit_code = 2


class NotFittedError(MbiError):
    """A model was used before it held any samples (at the command line: an empty model
    file, a data error)."""

    exit_code = 4


class PlantError(MbiError):
    """A plant (simulator or hardware) failed or was used wrongly."""

    exit_code = 6


class OutputError(MbiError):
    """An output file cannot be written (location, permissions, disk space, another writer)."""

    exit_code = 5


class RunNotSavedError(OutputError):
    """A run's outputs could not all be written where asked; ``saved`` says where each went
    (a list of :class:`mbi_cli.storage.outputs.Saved`: the asked path, a rescue path, or none)."""

    def __init__(self, message: str, saved: list | None = None):
        super().__init__(message)
        self.saved = list(saved or [])


#: Exit code of an unexpected exception (a bug in mbi, not in its input).
INTERNAL_EXIT_CODE = 7


def optional_module(name: str, needs: str, extra: str, error: type[MbiError] = InputError):
    """The module ``name`` of an optional extra, or ``error`` saying who ``needs`` it and
    which extra installs it (``pip install 'mbi-cli[EXTRA]'``)."""
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError:
        raise error(f"{needs}, which is not installed: pip install 'mbi-cli[{extra}]'") from None
