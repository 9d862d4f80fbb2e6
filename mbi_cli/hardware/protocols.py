"""The built-in serial protocols, registered by name in :mod:`mbi_cli.core.protocols`.

- ``mbi-line``: framed ASCII lines with CRC-16, device-clocked (:mod:`.mbi_line`); the host
  side is :func:`mbi_cli.hardware.serial_plant.mbi_line_link`, the device side
  :class:`mbi_cli.hardware.emulator.MbiLineDevice`.
- ``edro-legacy``: the EdRo arm's byte protocol, host-paced polls (:mod:`.edro_legacy`),
  with the sensor and actuator mapping of ``serial.calibration``.

``docs/protocols.md`` documents both byte by byte, and how to add one.
"""

from __future__ import annotations

from mbi_cli.core.protocols import SerialProtocol

__all__ = ["EDRO_LEGACY", "MBI_LINE"]

MBI_LINE = SerialProtocol(
    "mbi-line",
    host="mbi_cli.hardware.serial_plant:mbi_line_link",
    device="mbi_cli.hardware.emulator:MbiLineDevice",
    description="framed lines with CRC-16, streamed by the device every period",
)

EDRO_LEGACY = SerialProtocol(
    "edro-legacy",
    host="mbi_cli.hardware.serial_plant:legacy_link",
    device="mbi_cli.hardware.emulator:LegacyDevice",
    description="the EdRo arm's byte protocol: the host polls, then commands",
    calibrated=True,
)
