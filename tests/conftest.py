"""Fixtures shared by the test folders (which mirror the packages of mbi_cli)."""

from __future__ import annotations

from pathlib import Path

import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config

from .paths import PENDULUM_CONFIG, PENDULUM_DEMOS


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> Path:
    """A pendulum reference model file, fitted once per session from the shipped
    demonstrations with the shipped config (tests copy it before they change it)."""
    out = tmp_path_factory.mktemp("reference") / "ref.h5"
    pipeline.fit_reference(PENDULUM_DEMOS, load_config(PENDULUM_CONFIG), out)
    return out
