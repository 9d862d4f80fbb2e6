"""A first run says it is compiling (issue 20: "27 s of nothing after fit-reference"): the
fit and control stages each know whether numba's on-disk cache holds their kernels, so the
status line shows on an empty cache and never on a filled one."""

from __future__ import annotations

import os
import subprocess
import sys

from mbi_cli.cli.common import _kernels_cold
from mbi_cli.llr import warm_up


def test_a_filled_cache_is_warm_for_both_stages():
    warm_up()  # compiles or loads every control kernel, and the fit's batch prediction
    assert not _kernels_cold("fit")
    assert not _kernels_cold("control")


def test_an_empty_cache_is_cold_for_both_stages(tmp_path):
    code = "from mbi_cli.cli.common import _kernels_cold as c; print(c('fit'), c('control'))"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "empty")}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "True"]
