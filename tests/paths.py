"""Where the tests find the repository's files, whichever folder of tests/ they are in."""

from __future__ import annotations

from pathlib import Path

#: The repository root (configs/, data/, docs/, README.md).
ROOT = Path(__file__).resolve().parents[1]
#: The shipped pendulum config and demonstrations, the data of most file tests.
PENDULUM_CONFIG = str(ROOT / "configs" / "pendulum.yaml")
PENDULUM_DEMOS = ROOT / "data" / "pendulum" / "demos.h5"
