"""docs/library.md's example (a custom plant driven end to end) runs as written."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "library.md"


def _example() -> str:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 1, "docs/library.md should hold one python example"
    return blocks[0]


def test_the_example_is_at_most_30_lines():
    code = [ln for ln in _example().splitlines() if ln.strip()]
    assert len(code) <= 30, len(code)


def test_the_example_runs_and_imitates(tmp_path):
    r = subprocess.run([sys.executable, "-c", _example()], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert float(r.stdout.strip().splitlines()[-1]) >= 0.8
    assert (tmp_path / "runs" / "rail" / "run.h5").is_file()
