"""``mbi`` run in the test's own process (``mbi_cli.cli.main``), its output captured."""

from __future__ import annotations

import pytest

from mbi_cli.cli import main


def run_mbi(capsys: pytest.CaptureFixture, *argv, squash: bool = True) -> tuple[int, str, str]:
    """Run ``mbi ARGV``; return (exit code, stdout, stderr), each with its whitespace runs made
    one space when ``squash`` (rich wraps long lines at the terminal's width)."""
    code = 0
    try:
        main([str(a) for a in argv])
    except SystemExit as exc:
        code = int(exc.code or 0)
    out, err = capsys.readouterr()
    if squash:
        return code, " ".join(out.split()), " ".join(err.split())
    return code, out, err
