"""Validation primitives of the configuration: typed settings, nested sections, messages.

Shared by the core configuration (:mod:`mbi_cli.config`) and every plant's own section
(:mod:`mbi_cli.plants`): both import this module and nothing of each other. A schema is a
frozen dataclass whose fields are :func:`setting` (a default and a checker) or
:func:`section` (a nested schema); :func:`build` checks a YAML mapping against it, so that
every error names the file (or the ``--set`` override) and the key path, e.g.::

    configs/pendulum.yaml: inverse.gamma: expected a number in (0, 1], got 'abc'

A schema class may define ``__mbi_convert__(values: dict)`` (a staticmethod) to build its
value from the checked keys (a simulator's parameter object instead of the schema itself),
and a ``__post_init__`` that checks across its keys: an InputError raised by either is
reported like any bad value, naming the origin and the section's path. Older spellings are
read for a while: ``__mbi_renamed__`` (a dict old key -> new key; a ``--set`` of either
beats the file's) and ``__mbi_upgrade__(data: dict) -> list of (key, note)`` (a staticmethod
that rewrites old values in place before they are checked); each is issued as a
:class:`ConfigDeprecationWarning` naming where the old spelling came from (the ``mbi``
command prints it as a one-line note).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import field
from typing import Any

from mbi_cli.errors import ConfigError, InputError

# -- bounds ----------------------------------------------------------------------------------
# Values that are valid numbers but absurd would otherwise surface as MemoryError,
# OverflowError or a run without end; each has a bound and a message instead.

#: Largest magnitude of any number in a config unless a key has its own bounds.
MAX_MAGNITUDE = 1e9
#: Largest integer in a config unless a key has its own bounds (fits an int64).
MAX_INTEGER = 2**63 - 1
#: Most items in any list of a config.
MAX_LIST_ITEMS = 1000
#: Longest config text (file or stored in an mbi file), characters.
MAX_CONFIG_CHARS = 1 << 20
#: Deepest nesting of mappings and lists in a config document.
MAX_DEPTH = 20
#: Most samples in one demonstration or one imitation episode (duration_s / Ts).
MAX_STEPS = 10_000_000
#: Most control steps of a run over all episodes, and samples over all simulated demos.
MAX_TOTAL_STEPS = 10_000_000
#: Longest demonstration or episode, s (one day).
MAX_DURATION_S = 86_400.0
#: Largest inverse memory (inverse.n_max) and bootstrap length.
MAX_MEMORY = 10_000_000
#: Largest k of a model.
MAX_K = 100_000
#: Largest |input limit| (system.u_low, system.u_high).
MAX_INPUT = 1e6


class ConfigDeprecationWarning(FutureWarning):
    """A config uses an old spelling that is still read (for one version) as the new one."""


# -- value checkers ------------------------------------------------------------------------
# Each checker takes the raw YAML value and returns the typed value, or raises Invalid
# with the tail of the message ("expected ..., got ...").


class Invalid(Exception):
    pass


Checker = Callable[[Any], Any]


def got(value: Any) -> str:
    if isinstance(value, dict | list):
        return f"got {type(value).__name__}"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**30:
        return f"got an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return f"got {text}" if len(text) <= 60 else f"got {text[:57]}..."


def is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> Checker:
    if lo is not None and hi is not None:
        desc = f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    elif lo is not None:
        desc = f"a number {'>' if lo_open else '>='} {lo:g}"
    else:
        desc = "a number"

    def check(value: Any) -> float:
        if not is_number(value):
            raise Invalid(f"expected {desc}, {got(value)}")
        try:
            v = float(value)  # a huge YAML integer does not fit a float
        except OverflowError:
            v = math.inf
        if not math.isfinite(v):
            raise Invalid(f"expected {desc}, {got(value)}")
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise Invalid(f"expected {desc}, {got(value)}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise Invalid(f"expected {desc}, {got(value)}")
        if abs(v) > MAX_MAGNITUDE:
            raise Invalid(f"expected {desc} of magnitude at most {MAX_MAGNITUDE:g}, {got(value)}")
        return v

    return check


def integer(lo: int, hi: int = MAX_INTEGER) -> Checker:
    def check(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise Invalid(f"expected an integer >= {lo}, {got(value)}")
        if value > hi:
            raise Invalid(f"expected an integer <= {hi}, {got(value)}")
        return int(value)

    return check


def boolean(value: Any) -> bool:
    if not isinstance(value, bool):
        raise Invalid(f"expected true or false, {got(value)}")
    return value


def choice(*options: str) -> Checker:
    def check(value: Any) -> str:
        if value not in options:
            raise Invalid(f"expected one of {', '.join(options)}, {got(value)}")
        return value

    return check


def text(value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise Invalid(f"expected a non-empty string, {got(value)}")
    return value


def unit(value: Any) -> str:
    """A unit: any string, empty for a dimensionless quantity."""
    if not isinstance(value, str):
        raise Invalid(f"expected a string (a unit, '' for none), {got(value)}")
    return value


def optional(check: Checker, meaning: str) -> Checker:
    """``check``, or null (None: ``meaning``, e.g. "the plant's default")."""
    return _or_word(None, check, f"or null for {meaning}")


def or_auto(check: Checker, meaning: str) -> Checker:
    """``check``, or the word ``auto`` (kept as it is: chosen later, as ``meaning`` says)."""
    return _or_word("auto", check, f"or auto: {meaning}")


def _or_word(word: Any, check: Checker, note: str) -> Checker:
    def either(value: Any) -> Any:
        if value == word if word is not None else value is None:
            return value
        try:
            return check(value)
        except Invalid as exc:
            raise Invalid(f"{exc} ({note})") from None

    return either


def list_of(check: Checker, what: str, min_len: int = 1) -> Checker:
    def check_list(value: Any) -> tuple:
        if not isinstance(value, list) or len(value) < min_len:
            raise Invalid(f"expected a list of {what} (at least {min_len}), {got(value)}")
        if len(value) > MAX_LIST_ITEMS:
            raise Invalid(
                f"expected a list of {what} (at most {MAX_LIST_ITEMS}), got {len(value)} items"
            )
        return _each(check, value)

    return check_list


def interval(value: Any) -> tuple[float, float]:
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(is_number(v) and math.isfinite(v) for v in value)
        or value[0] > value[1]
    ):
        raise Invalid(f"expected [low, high], two numbers with low <= high, {got(value)}")
    return (float(value[0]), float(value[1]))


def vector(n: int, check: Checker, what: str) -> Checker:
    """Exactly ``n`` items, each passed through ``check``."""

    def check_vector(value: Any) -> tuple:
        if not isinstance(value, list) or len(value) != n:
            raise Invalid(f"expected a list of {n} {what}, {got(value)}")
        return _each(check, value)

    return check_vector


def _each(check: Checker, items: list) -> tuple:
    """``check`` applied to every item; an error names the item's index."""
    out = []
    for i, item in enumerate(items):
        try:
            out.append(check(item))
        except Invalid as exc:
            raise Invalid(f"item {i}: {exc}") from None
    return tuple(out)


class NamedValues(tuple):
    """A mapping setting's value: ``((name, value), ...)`` in file order; hashable, so configs
    stay frozen, and written back to YAML as a mapping."""

    def as_dict(self) -> dict[str, Any]:
        """The pairs as a dict."""
        return dict(self)


def mapping_of(check: Checker, what: str) -> Checker:
    """A mapping name -> value (each passed through ``check``), kept as a tuple of pairs in
    file order (hashable, so configs stay frozen and comparable)."""

    def check_mapping(value: Any) -> tuple:
        if not isinstance(value, dict) or not value:
            raise Invalid(f"expected a mapping of {what}, {got(value)}")
        if len(value) > MAX_LIST_ITEMS:
            raise Invalid(f"expected at most {MAX_LIST_ITEMS} entries, got {len(value)}")
        out = []
        for key, item in value.items():
            if not isinstance(key, str) or not key:
                raise Invalid(f"expected names as keys, {got(key)}")
            try:
                out.append((key, check(item)))
            except Invalid as exc:
                raise Invalid(f"{key}: {exc}") from None
        return NamedValues(out)

    return check_mapping


def setting(default: Any, check: Checker) -> Any:
    """A leaf setting with its default and checker."""
    if isinstance(default, list | dict):
        raise TypeError("use a tuple or a section for non-scalar defaults")
    return field(default=default, metadata={"check": check})


def section(
    cls: type,
    *,
    default: Callable[[], Any] | None = None,
    dispatch: Callable[[Any, tuple[str, ...], Context], type] | None = None,
) -> Any:
    """A nested section (a frozen dataclass) defaulting to its own defaults.

    Parameters
    ----------
    cls : the section's schema (a frozen dataclass of settings and sections)
    default : optional; the value when the section is absent (default: the schema's own
        defaults, through its ``__mbi_convert__`` if it has one)
    dispatch : optional; picks the schema from the raw data (e.g. by a ``type`` key); the
        section is then always built, present or not
    """
    if default is None:
        convert = getattr(cls, "__mbi_convert__", None)
        default = (lambda: convert({})) if convert is not None else cls
    return field(default_factory=default, metadata={"section": cls, "dispatch": dispatch})


class Context:
    """Where values came from, so errors name the file or the override that set them."""

    def __init__(
        self,
        source: str,
        overrides: Mapping[tuple[str, ...], str],
        given: Iterable[tuple[str, ...]] = (),
    ) -> None:
        self.source = source
        self.overrides = dict(overrides)
        self.plant_spec: Any = None  # the PlantSpec of the config being built
        # key paths the file or an override set (not a default), for checks that a default
        # cannot stand in for a value the user must choose
        self.given_paths = frozenset(given)

    def given(self, path: tuple[str, ...]) -> bool:
        """Whether the file or an override set the key ``path`` (a default did not)."""
        return tuple(path) in self.given_paths

    def alias(self, old: tuple[str, ...], new: tuple[str, ...]) -> None:
        """Key ``new`` came from wherever ``old`` (an older spelling of it) came from."""
        if old in self.overrides:
            self.overrides[new] = self.overrides[old]
        if old in self.given_paths:
            self.given_paths = self.given_paths | {new}

    def origin(self, path: tuple[str, ...]) -> str:
        best: tuple[str, ...] | None = None
        for opath in self.overrides:
            n = min(len(opath), len(path))
            if opath[:n] == path[:n] and (best is None or len(opath) > len(best)):
                best = opath
        return f"--set {self.overrides[best]}" if best is not None else self.source

    def error(self, path: tuple[str, ...], message: str) -> ConfigError:
        return ConfigError(f"{self.origin(path)}: {'.'.join(path)}: {message}")

    def unknown(self, path: tuple[str, ...], known: Iterable[str]) -> ConfigError:
        return ConfigError(
            f"{self.origin(path)}: unknown key {'.'.join(path)} "
            f"(expected one of: {', '.join(known)})"
        )


def build(cls: type, data: Any, path: tuple[str, ...], ctx: Context) -> Any:
    """Check ``data`` (a YAML mapping) against the schema ``cls``; return the frozen value.

    Unknown keys and bad values raise ConfigError naming the origin and the key path.
    """
    if data is None:
        data = {}
    shorthand = getattr(cls, "__mbi_shorthand__", None)
    if shorthand is not None and isinstance(data, str):  # e.g. plant.rig: typical
        data = {shorthand: data}
    if not isinstance(data, dict):
        where = ".".join(path) if path else "top level"
        raise ConfigError(f"{ctx.origin(path)}: {where}: expected a mapping of keys, {got(data)}")
    data = _upgraded(cls, data, path, ctx)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
    for key in data:
        if key not in fields:
            raise ctx.unknown((*path, str(key)), fields)
    values = {}
    for name, f in fields.items():
        sub = (*path, name)
        if "section" in f.metadata:
            dispatch = f.metadata.get("dispatch")
            if name not in data and dispatch is None:
                continue
            section_cls = dispatch(data.get(name), sub, ctx) if dispatch else f.metadata["section"]
            values[name] = build(section_cls, data.get(name), sub, ctx)
        elif name in data:
            try:
                values[name] = f.metadata["check"](data[name])
            except Invalid as exc:
                raise ctx.error(sub, str(exc)) from None
    convert = getattr(cls, "__mbi_convert__", None)
    try:  # a schema's own checks across its keys (__post_init__) raise InputError
        return convert(values) if convert is not None else cls(**values)
    except InputError as exc:
        raise ctx.error(path, str(exc)) from None


def _upgraded(cls: type, data: dict, path: tuple[str, ...], ctx: Context) -> dict:
    """``data`` with the older spellings of ``cls`` rewritten, each with a deprecation note."""
    renamed = getattr(cls, "__mbi_renamed__", {})
    upgrade = getattr(cls, "__mbi_upgrade__", None)
    if not (upgrade or any(old in data for old in renamed)):
        return data
    data = dict(data)
    notes: list[tuple[str, str]] = []
    for old, new in renamed.items():
        if old not in data:
            continue
        value = data.pop(old)
        old_set, new_set = (*path, old) in ctx.overrides, (*path, new) in ctx.overrides
        if new in data and old_set == new_set:  # both in the file, or both --set
            raise ctx.error((*path, old), f"the old name of {new}: give only {new}")
        if new not in data or old_set:  # an override beats the file, whatever its spelling
            data[new] = value
            ctx.alias((*path, old), (*path, new))
        notes.append(
            (old, f"now called {new}: write that (the old name is read until the next version)")
        )
    if upgrade is not None:
        notes += upgrade(data)
    for key, note in notes:
        where = (*path, key)
        warnings.warn(
            f"{ctx.origin(where)}: {'.'.join(where)}: {note}",
            ConfigDeprecationWarning,
            stacklevel=3,
        )
    return data


def to_plain(obj: Any) -> Any:
    """A config value as plain YAML data (dicts, lists, scalars)."""
    if isinstance(obj, NamedValues):
        return {k: to_plain(v) for k, v in obj}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_plain(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if f.name != "source"
        }
    if isinstance(obj, tuple | list):
        return [to_plain(v) for v in obj]
    return obj
