"""The package's layers import in one direction, and no plant is imported outside its room.

The contract is ``[tool.importlinter]`` in pyproject.toml, checked by import-linter (the
well-kept tool for exactly this, built on grimp's import graph); function-local imports count,
imports under ``TYPE_CHECKING`` do not (they are annotations only).
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

from mbi_cli.core import registry

from .paths import ROOT

PYPROJECT = ROOT / "pyproject.toml"


def _package_dir() -> Path:
    """The mbi_cli being tested (the installed copy in CI, else the source tree)."""
    return Path(importlib.util.find_spec("mbi_cli").origin).parent


def _lint(config: Path, pythonpath: Path | None = None) -> subprocess.CompletedProcess:
    env = None
    if pythonpath is not None:
        import os

        env = {**os.environ, "PYTHONPATH": str(pythonpath)}
        env.pop("PYTHONSAFEPATH", None)
    code = (
        "import sys; from importlinter.cli import lint_imports; "
        "sys.exit(lint_imports(config_filename=sys.argv[1], no_cache=True))"
    )
    cwd = pythonpath or ROOT / "tests"  # not the repo root: it would come first on sys.path
    return subprocess.run([sys.executable, "-c", code, str(config)], capture_output=True,
                          text=True, timeout=300, env=env, cwd=cwd)  # fmt: skip


def test_the_layer_contract_is_kept():
    r = _lint(PYPROJECT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "2 kept, 0 broken" in r.stdout


def test_an_upward_import_breaks_the_contract(tmp_path):
    # A copy of the package with one upward import added (core -> cli): the same contract
    # must name it, so the test above can fail.
    pkg = tmp_path / "src" / "mbi_cli"
    shutil.copytree(_package_dir(), pkg, ignore=shutil.ignore_patterns("__pycache__"))
    angles = pkg / "core" / "angles.py"
    angles.write_text(angles.read_text() + "\n\ndef _up():\n    import mbi_cli.cli  # noqa\n")
    r = _lint(PYPROJECT, pythonpath=tmp_path / "src")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "each imports only the layers below it BROKEN" in r.stdout
    assert "mbi_cli.core.angles -> mbi_cli.cli" in r.stdout


def _graph() -> grimp.ImportGraph:
    return grimp.build_graph("mbi_cli", exclude_type_checking_imports=True, cache_dir=None)


def _rooms() -> dict[str, str]:
    """Each built-in plant's room: the package of its spec (``mbi_cli.plants.<name>``)."""
    return {name: target.partition(":")[0].rpartition(".")[0]
            for name, target in registry.BUILTIN.items()}  # fmt: skip


#: Plant modules imported elsewhere on purpose: ``mbi reproduce`` reproduces the paper's
#: pendulum section (the swing-up time of its time-optimal bang-bang teacher).
KNOWN = {
    ("mbi_cli.reproduce", "mbi_cli.plants.pendulum.teacher"),
}


def test_every_built_in_plant_has_a_room_of_its_own():
    graph = _graph()
    rooms = _rooms()
    assert len(rooms) >= 3 and len(set(rooms.values())) == len(rooms), rooms
    for name, room in rooms.items():
        assert room.startswith("mbi_cli.plants.") and room.count(".") == 2, (name, room)
        assert f"{room}.spec" in graph.find_children(room), (name, graph.find_children(room))


def test_no_plant_is_imported_outside_its_room():
    graph = _graph()
    rooms = _rooms()
    outside = []
    for name, room in rooms.items():
        for module in sorted(graph.find_descendants(room) | {room}):
            for importer in graph.find_modules_that_directly_import(module):
                if importer == room or importer.startswith(room + "."):
                    continue
                if (importer, module) not in KNOWN:
                    outside.append(f"{importer} -> {module} (plant {name})")
    assert outside == []
    for importer, module in KNOWN:  # an exception that no longer holds is removed from KNOWN
        assert graph.direct_import_exists(importer=importer, imported=module), (importer, module)


@pytest.mark.parametrize("package", ["core", "storage", "llr", "config", "io"])
def test_the_lower_layers_import_nothing_above_them_at_run_time(package):
    # The contract counts imports in the graph; this imports the package in a fresh process
    # and lists what came along, as a user of the library would get it.
    code = (
        "import importlib, pkgutil, sys\n"
        f"p = importlib.import_module('mbi_cli.{package}')\n"
        "for m in pkgutil.walk_packages(p.__path__, p.__name__ + '.'):\n"
        "    importlib.import_module(m.name)\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('mbi_cli'))))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    above = {"core": ("storage", "llr", "config", "io"), "storage": ("llr", "config", "io"),
             "llr": ("config", "io"), "config": ("io",), "io": ()}[package]  # fmt: skip
    higher = ("plants", "imitation", "evaluate", "hardware", "pipeline", "sweep",
              "reproduce", "catalog", "view", "cli", "launch", *above)  # fmt: skip
    loaded = r.stdout.split()
    assert [m for m in loaded if m.split(".")[1:2] and m.split(".")[1] in higher] == []
