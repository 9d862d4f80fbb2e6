"""Usage mistakes look like click's own: a usage line, the error, a --help hint, exit 2, and
no traceback (the ``mbi`` command in a subprocess, as a user types it)."""

from __future__ import annotations

import subprocess
import sys

import pytest

MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


@pytest.mark.parametrize(
    ("args", "error"),
    [
        (["imitate", "--bogus"], "No such option: --bogus"),
        (["evaluate"], "Missing argument"),
        (["frobnicate"], "No such command 'frobnicate'"),
        (["imitate", "-c", "c.yaml", "-r", "r.h5", "--inverse-out", "a.h5", "--run-out",
          "b.h5", "-n", "0"], "--episodes"),
        (["imitate", "[--inverse", "models/inverse.h5]"], "Error"),
    ],
)  # fmt: skip
def test_usage_mistakes_are_short_and_exit_2(args, error):
    r = subprocess.run([*MBI, *args], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and "Usage: mbi" in r.stderr
    assert error in r.stderr and "--help" in r.stderr
    assert len(r.stderr.strip().splitlines()) <= 6
