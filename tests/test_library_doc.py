"""docs/library.md's example (a custom plant driven end to end) runs as written, and its plant
passes check_plant."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "library.md"


def _blocks() -> list[str]:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 2, "docs/library.md should hold the example and the check of its plant"
    return blocks


def _example() -> str:
    return _blocks()[0]


def test_the_example_is_at_most_30_lines():
    code = [ln for ln in _example().splitlines() if ln.strip()]
    assert len(code) <= 30, len(code)


def test_the_example_runs_and_imitates_and_its_plant_passes_the_check(tmp_path):
    example, check = _blocks()
    assert "check_plant(Rail(cfg), cfg)" in check
    code = example + check + "\nprint('checked')\n"
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    *_, rate, checked = r.stdout.strip().splitlines()
    assert float(rate) >= 0.8 and checked == "checked"  # check_plant raised nothing
    assert (tmp_path / "runs" / "rail" / "run.h5").is_file()
