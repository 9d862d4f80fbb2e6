"""Serial protocols by name: ``serial.protocol: NAME`` -> :class:`SerialProtocol`.

A protocol is two parts, named as ``"module:attribute"`` (imported only when the protocol is
used) or given as the objects themselves:

- ``host`` ``(plant, options) -> link``: the host side that :class:`~mbi_cli.hardware.SerialPlant`
  drives: ``link.handshake()`` at connect, ``link.reset(state) -> (state, info)`` at each
  episode, ``link.step(u) -> (state, info)`` each period and ``link.send_zero()`` at close
  (``plant`` is the SerialPlant: its ``n_state``, ``Ts``, ``periodic``, ``url`` and
  ``io``, the port's read/write with the link's errors turned into PlantError;
  ``options`` a :class:`~mbi_cli.hardware.serial_plant.LinkOptions`). The info of ``step``
  holds ``lost``, ``corrupt``, ``rtt_s``, ``deadline_miss``, ``watchdog``, ``not_learned``.
- ``device`` ``(emulator) -> device``, optional: the device side that
  :class:`~mbi_cli.hardware.Emulator` (``mbi emulate``) serves on a pseudo-terminal:
  ``device.run()`` until ``emulator.stopping()``, with the emulator's services (see
  ``docs/protocols.md``, "A protocol of your own").

Where protocols come from, as plants do (:mod:`mbi_cli.core.registry`): :func:`register`
called by imported code (a plugin file given to ``mbi --plugin``), the built-in ones
(:data:`BUILTIN`), and installed packages' entry points in the group ``mbi.protocols``.
The config checks ``serial.protocol`` against :func:`available` without importing any.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import metadata
from typing import Any

from mbi_cli.core import registry as plant_registry
from mbi_cli.errors import ConfigError, InputError

__all__ = ["BUILTIN", "ENTRY_POINT_GROUP", "SerialProtocol", "available", "get", "register"]

#: Entry-point group through which other packages add protocols.
ENTRY_POINT_GROUP = "mbi.protocols"

#: Protocols of this package: name -> "module:attribute" of their SerialProtocol.
BUILTIN: dict[str, str] = {
    "mbi-line": "mbi_cli.hardware.protocols:MBI_LINE",
    "edro-legacy": "mbi_cli.hardware.protocols:EDRO_LEGACY",
}


def resolve(target: str | Callable) -> Callable:
    """A ``"module:attribute"`` target imported (or the callable itself)."""
    if callable(target):
        return target
    module, _, attr = target.partition(":")
    obj: Any = importlib.import_module(module)
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


@dataclass(frozen=True)
class SerialProtocol:
    """One serial protocol (see the module docstring).

    Attributes
    ----------
    name : str
        ``serial.protocol: NAME``.
    host : str or callable
        ``(plant, options) -> link``.
    device : str or callable, optional
        ``(emulator) -> device``; None: ``mbi emulate`` cannot serve it.
    description : str
        One line for listings.
    calibrated : bool
        The link reads ``serial.calibration`` (the EdRo's sensor and actuator mapping).
    """

    name: str
    host: str | Callable
    device: str | Callable | None = None
    description: str = ""
    calibrated: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name.strip()) or self.name == "auto":
            raise InputError(f"SerialProtocol: name must be a non-empty name, not {self.name!r}")

    def make_link(self, plant: Any, options: Any) -> Any:
        """The host side for ``plant`` (a SerialPlant)."""
        return resolve(self.host)(plant, options)

    def make_device(self, emulator: Any) -> Any:
        """The device side for ``emulator``.

        Raises InputError when the protocol has none."""
        if self.device is None:
            raise InputError(f"serial protocol {self.name!r} has no device side to emulate")
        return resolve(self.device)(emulator)


_registered: dict[str, SerialProtocol] = {}


def register(protocol: SerialProtocol, *, replace: bool = False) -> SerialProtocol:
    """Make ``protocol`` available as ``serial.protocol: protocol.name``; returns it.

    Raises InputError when the name is taken by another protocol and ``replace`` is False.
    """
    if not isinstance(protocol, SerialProtocol):
        raise InputError(f"register: expected a SerialProtocol, got {type(protocol).__name__}")
    old = _registered.get(protocol.name)
    if (old is not None and old is not protocol or protocol.name in BUILTIN) and not replace:
        raise InputError(
            f"serial protocol {protocol.name!r} is already registered; pass replace=True"
        )
    _registered[protocol.name] = protocol
    return protocol


def _entry_points() -> dict[str, metadata.EntryPoint]:
    try:
        return {ep.name: ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}
    except Exception:  # noqa: BLE001 - a broken installed distribution must not break mbi
        return {}


def available() -> list[str]:
    """Names of every protocol that can be looked up (registered, built in, installed, and
    those of the plugins ``$MBI_PLUGINS`` names)."""
    try:
        plant_registry.load_env_plugins()
    except InputError:  # a broken plugin is reported where it is imported for its plant
        pass
    return [*BUILTIN, *sorted(({*_registered, *_entry_points()}) - set(BUILTIN))]


def get(name: str) -> SerialProtocol:
    """The protocol named ``name``, importing its module on first use.

    Raises
    ------
    ConfigError
        No such protocol (the message lists the known ones) or its module failed to load.
    """
    if name in _registered:
        return _registered[name]
    target = BUILTIN.get(name)
    if target is None and name in (eps := _entry_points()):
        target = eps[name].value
    if target is None:
        plant_registry.load_env_plugins()
        if name in _registered:
            return _registered[name]
        raise ConfigError(
            f"unknown serial protocol {name!r} (expected one of: {', '.join(available())})"
        )
    try:
        obj = resolve(target)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"serial protocol {name!r}: cannot import {target} ({exc})") from None
    if not isinstance(obj, SerialProtocol):
        raise ConfigError(f"serial protocol {name!r}: {target} is not a SerialProtocol")
    return _registered.setdefault(name, obj)
