"""Building serial plants and emulators from a config (the glue the CLI uses)."""

from __future__ import annotations

from mbi_cli.config import Config
from mbi_cli.core import protocols
from mbi_cli.errors import InputError, PlantError
from mbi_cli.hardware.edro_legacy import Calibration
from mbi_cli.hardware.emulator import Emulator, Faults
from mbi_cli.hardware.serial_plant import Layout, SerialPlant, parse_plant_spec


def layout(config: Config) -> Layout:
    """The state/input layout of ``config.system`` for a serial link."""
    s = config.system
    return Layout(
        state_names=s.state_names, units=s.units, periodic=s.periodic_mask, Ts=s.Ts,
        u_low=s.u_low, u_high=s.u_high, input_names=s.input_names, input_units=s.input_units,
    )  # fmt: skip


def calibration(config: Config) -> Calibration:
    """The EdRo legacy calibration of ``serial.calibration`` (the section with its mapping;
    its keys were checked when the config was loaded)."""
    return Calibration.of(config.serial.calibration)


def protocol(config: Config) -> str:
    """The serial protocol of the config (``serial.protocol``, ``auto`` resolved)."""
    return config.serial.resolved_protocol(config.plant.type)


def open_serial_plant(config: Config, spec: str) -> SerialPlant:
    """Open ``spec`` = ``serial:URL`` (any pyserial URL) as a plant with the config's layout.

    Raises PlantError when the port cannot be opened or the device does not answer the
    handshake, InputError when ``spec`` is not of the form ``serial:URL``.
    """
    url = parse_plant_spec(spec)
    if url is None:
        raise InputError(f"--plant: expected 'sim' or 'serial:PORT', got {spec!r}")
    proto = protocol(config)
    ser = config.serial
    return SerialPlant(
        url, layout(config), protocol=proto,
        calibration=calibration(config) if protocols.get(proto).calibrated else None,
        baudrate=ser.baudrate, timeout_s=ser.timeout_s, hello_retries=ser.hello_retries,
        reset=ser.reset, reset_pause_s=ser.reset_pause_s,
    )  # fmt: skip


def emulator(config: Config, *, link: str | None = None, passive: bool = False,
             faults: Faults | None = None) -> Emulator:  # fmt: skip
    """A device emulator for the config's simulator: the protocol of ``serial``, the faults
    of ``emulator.faults`` (or ``faults``), and with ``passive`` the teacher's demonstrations
    replayed as if the rig were moved by hand (motors held at zero)."""
    from mbi_cli.plants import make_plant, record_demos

    faults = faults or config.emulator.faults  # the section is the emulator's Faults
    proto = protocol(config)
    try:
        return Emulator(
            make_plant(config), protocol=proto,
            demos=[d.state for d in record_demos(config)] if passive else None,
            faults=faults, watchdog_periods=config.emulator.watchdog_periods,
            calibration=calibration(config) if protocols.get(proto).calibrated else None, link=link,
        )  # fmt: skip
    except OSError as exc:
        raise PlantError(f"emulator: cannot open a pseudo-terminal or link {link}: {exc}") from None
