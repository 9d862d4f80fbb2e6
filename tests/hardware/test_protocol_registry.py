"""Serial protocols by name: the built-in ones through the registry, clear refusals."""

from __future__ import annotations

import pytest

from mbi_cli.config import config_from_yaml_text
from mbi_cli.core import protocols
from mbi_cli.errors import ConfigError, InputError
from mbi_cli.hardware import Emulator, Layout, SerialPlant
from mbi_cli.hardware.emulator import LegacyDevice, MbiLineDevice
from mbi_cli.plants import Pendulum


def test_the_built_in_protocols_come_from_the_registry():
    assert protocols.available()[:2] == ["mbi-line", "edro-legacy"]
    line, legacy = protocols.get("mbi-line"), protocols.get("edro-legacy")
    assert (line.calibrated, legacy.calibrated) == (False, True)
    with Emulator(Pendulum(Ts=0.02)) as emu:
        assert isinstance(emu._device, MbiLineDevice)
        with SerialPlant(emu.path, Layout.from_plant(Pendulum(Ts=0.02))) as plant:
            plant.reset()
            assert plant.step(0.0)[0].shape == (2,)
    with pytest.raises(InputError, match="edro-legacy with 3 calibrated joints"):
        Emulator(Pendulum(Ts=0.02), protocol="edro-legacy")  # checked by its device side
    assert LegacyDevice.__init__ is not MbiLineDevice.__init__


def test_unknown_protocols_are_refused_by_name_everywhere():
    with pytest.raises(ConfigError, match=r"serial.protocol: expected one of auto, mbi-line, "
                                          r"edro-legacy, got 'morse'"):  # fmt: skip
        config_from_yaml_text("serial: {protocol: morse}")
    with pytest.raises(ConfigError, match="unknown serial protocol 'morse'"):
        protocols.get("morse")
    with pytest.raises(InputError, match="unknown serial protocol 'morse'"):
        SerialPlant("/dev/null", Layout.from_plant(Pendulum()), protocol="morse")
    with pytest.raises(InputError, match="unknown serial protocol 'morse'"):
        Emulator(Pendulum(), protocol="morse")


def test_registering_checks_names_and_a_missing_device_side():
    with pytest.raises(InputError, match="already registered"):
        protocols.register(protocols.SerialProtocol("mbi-line", host=lambda p, o: None))
    with pytest.raises(InputError, match="not 'auto'"):
        protocols.SerialProtocol("auto", host=lambda p, o: None)
    with pytest.raises(InputError, match="expected a SerialProtocol"):
        protocols.register("mbi-line")
    host_only = protocols.register(
        protocols.SerialProtocol("test-host-only", host=lambda p, o: None), replace=True
    )
    try:
        assert protocols.get("test-host-only") is host_only
        assert "test-host-only" in protocols.available()
        with pytest.raises(InputError, match="'test-host-only' has no device side"):
            Emulator(Pendulum(), protocol="test-host-only")
    finally:  # the registry is the process's: leave it as the other tests expect it
        protocols._registered.pop("test-host-only", None)
