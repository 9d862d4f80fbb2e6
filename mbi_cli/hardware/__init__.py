"""Real rigs over a serial port: protocols, the serial plant and a device emulator.

* :mod:`~mbi_cli.hardware.mbi_line`: the ``mbi-line`` framed protocol (CRC-16, resync).
* :mod:`~mbi_cli.hardware.edro_legacy`: the EdRo arm's legacy byte protocol.
* :class:`SerialPlant`: the Plant protocol over either, for ``--plant serial:PORT``.
* :class:`Emulator`: a simulator served on a pseudo-terminal, with fault injection.
* :func:`record_hand_demo`: one passive (hand-moved) demonstration from any plant.

``docs/protocols.md`` documents both protocols byte by byte.
"""

from mbi_cli.hardware.edro_legacy import Calibration
from mbi_cli.hardware.emulator import Emulator, EmulatorCounters, Faults, serve
from mbi_cli.hardware.mbi_line import FrameParser
from mbi_cli.hardware.recording import HandRecording, record_hand_demo
from mbi_cli.hardware.serial_plant import (
    PROTOCOLS,
    Layout,
    SerialPlant,
    open_port,
    parse_plant_spec,
)

__all__ = [
    "PROTOCOLS",
    "Calibration",
    "Emulator",
    "EmulatorCounters",
    "Faults",
    "FrameParser",
    "HandRecording",
    "Layout",
    "SerialPlant",
    "open_port",
    "parse_plant_spec",
    "record_hand_demo",
    "serve",
]
