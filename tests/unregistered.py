"""Names that no plant is registered under, checked against the registry when asked.

A test of "unknown plant type" must not pick a name some installed distribution may
provide through the ``mbi.plants`` entry points (a user's own ``cartpole``, say).
"""

from __future__ import annotations

import uuid

from mbi_cli.core import registry


def plant_type() -> str:
    """A ``plant.type`` that is neither registered, built in nor installed right now."""
    taken = set(registry.available())
    while True:
        name = f"no_such_plant_{uuid.uuid4().hex[:8]}"
        if name not in taken:
            return name
