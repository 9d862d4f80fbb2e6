"""CI runs the suite against the installed package (.ci/run sets MBI_TEST_INSTALLED=1)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ..paths import ROOT

pytestmark = pytest.mark.skipif(
    os.environ.get("MBI_TEST_INSTALLED") != "1",
    reason="not a run against the installed package (only .ci/run sets MBI_TEST_INSTALLED=1)",
)


def test_the_package_under_test_is_the_installed_one():
    import mbi_cli

    where = Path(mbi_cli.__file__).resolve()
    assert ROOT not in where.parents, f"mbi_cli imported from the source tree: {where}"


def test_subprocesses_import_the_installed_package_and_its_data():
    # a test's subprocess runs with cwd = the repository: it must still get the installed copy
    code = (
        "import mbi_cli, mbi_cli.config as c; print(mbi_cli.__file__);"
        "print(c.load_config('edro-figure8').system.name)"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    path, name = r.stdout.split()
    assert ROOT not in Path(path).resolve().parents, path
    assert name == "edro"


def test_the_example_demonstrations_ship_with_the_package():
    from mbi_cli.io.demos import packaged_demos, read_demos, resolve_demos_path

    path = packaged_demos()["pendulum"]
    assert ROOT not in path.resolve().parents, path
    assert resolve_demos_path("pendulum") == path
    assert len(read_demos(path).demos) == 10
