"""A plant in a plain Python file is usable from the command line (issue 20): ``mbi --plugin
rail.py ...`` imports it, ``$MBI_PLUGINS`` carries it to sweep workers and later commands,
and a file that is missing or fails to import is one line naming it. The plant is the one of
docs/library.md, taken from the document itself."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from ..paths import ROOT

MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]
RAIL_YAML = "{plant: {type: rail}, run: {episodes: 3}, episode: {initial: {state: [-1, 0]}}}\n"


def _plugin(folder: Path) -> Path:
    """docs/library.md's example without its last two lines (the run): the registration."""
    doc = (ROOT / "docs" / "library.md").read_text()
    code = re.findall(r"```python\n(.*?)```", doc, flags=re.S)[0]
    lines = [ln for ln in code.splitlines() if not ln.startswith(("cfg = ", "print("))]
    path = folder / "rail.py"
    path.write_text("\n".join(lines) + "\n")
    return path


def _mbi(*argv, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k != "MBI_PLUGINS"}
    env = {**base, "COLUMNS": "200", **(env or {})}
    return subprocess.run([*MBI, *map(str, argv)], cwd=cwd, capture_output=True, text=True,
                          timeout=300, env=env)  # fmt: skip


def _one_line(r: subprocess.CompletedProcess, code: int, *needles: str) -> None:
    assert r.returncode == code, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_a_plant_from_a_file_runs_and_its_run_is_read_with_it(tmp_path):
    rail = _plugin(tmp_path)
    r = _mbi("--plugin", rail.name, "plants", cwd=tmp_path)
    assert r.returncode == 0 and "rail" in r.stdout, r.stdout + r.stderr
    (tmp_path / "rail.yaml").write_text(RAIL_YAML)
    r = _mbi("--plugin", "rail.py", "run", "-c", "rail.yaml", "--out", "runs", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "runs" / "run.h5").is_file()
    # a later command without the plugin cannot judge the run by its own criterion: it says
    # so (the verdict issue's rule), and names the plant type
    r = _mbi("evaluate", "runs/run.h5", cwd=tmp_path)
    assert r.returncode == 3 and "unknown plant type 'rail'" in r.stderr, r.stderr
    r = _mbi("evaluate", "runs/run.h5", cwd=tmp_path, env={"MBI_PLUGINS": str(rail)})
    assert r.returncode == 0, r.stderr
    assert "episodes successful" in " ".join(r.stdout.split())
    r = _mbi("plants", cwd=tmp_path, env={"MBI_PLUGINS": str(rail)})
    assert r.returncode == 0 and "rail" in r.stdout, r.stdout + r.stderr


def test_a_missing_or_failing_plugin_is_one_line(tmp_path):
    _one_line(_mbi("--plugin", "nope.py", "plants", cwd=tmp_path), 2, "--plugin nope.py",
              "no such Python file")  # fmt: skip
    (tmp_path / "boom.py").write_text("raise RuntimeError('boom at import')\n")
    _one_line(_mbi("--plugin", "boom.py", "plants", cwd=tmp_path), 2, "--plugin boom.py",
              "importing it failed: RuntimeError: boom at import")  # fmt: skip
    _one_line(_mbi("--plugin", "no_such_module_xyz", "plants", cwd=tmp_path), 2,
              "no_such_module_xyz", "ModuleNotFoundError")  # fmt: skip
    env = {"MBI_PLUGINS": str(tmp_path / "boom.py")}
    (tmp_path / "rail.yaml").write_text(RAIL_YAML)
    r = _mbi("record", "-c", "rail.yaml", "-o", "d.h5", cwd=tmp_path, env=env)
    _one_line(r, 2, "$MBI_PLUGINS", "boom.py", "boom at import")
    # in the library (a sweep worker) the plant type that needed it names it
    from mbi_cli.core import registry
    from mbi_cli.errors import ConfigError

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MBI_PLUGINS", str(tmp_path / "boom.py"))
        with pytest.raises(
            ConfigError, match=r"plant.type 'no_such_plant'.*MBI_PLUGINS.*boom at import"
        ):
            registry.get("no_such_plant")


@pytest.mark.slow
def test_sweep_workers_find_the_plugin(tmp_path):
    _plugin(tmp_path)
    (tmp_path / "rail.yaml").write_text(RAIL_YAML)
    r = _mbi("--plugin", "rail.py", "sweep", "-c", "rail.yaml", "--grid", "inverse.k=6,8",
             "--seeds", "0", "--workers", "2", "--out", "sw", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    assert len(list((tmp_path / "sw" / "runs").glob("*/run.h5"))) == 2
