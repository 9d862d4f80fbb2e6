"""Exception types of mbi.

The library raises only these, each with a sentence the user can act on; only
``mbi_cli.cli`` turns them into output and an exit code.
"""


class MbiError(Exception):
    """Base class of every error mbi raises on purpose."""


class ConfigError(MbiError):
    """A configuration file or override is invalid (names the file and the key path)."""


class DataFormatError(MbiError):
    """A data or model file is missing, of the wrong kind or version, or malformed."""


class InputError(MbiError, ValueError):
    """An argument passed to a library function has the wrong shape, type or value."""


class NotFittedError(MbiError):
    """A model was used before it held any samples."""


class PlantError(MbiError):
    """A plant (simulator or hardware) failed or was used wrongly."""


class OutputError(MbiError):
    """An output file cannot be written (location, permissions, disk space, another writer)."""


class RunNotSavedError(OutputError):
    """A run's outputs could not all be written where asked; ``saved`` says where each went
    (a list of :class:`mbi_cli.io.outputs.Saved`: the asked path, a rescue path, or none)."""

    def __init__(self, message: str, saved: list | None = None):
        super().__init__(message)
        self.saved = list(saved or [])
