"""The smaller defects of issue 22: ``import`` and ``export`` replaced outputs without
``--force``; four inputs ended in a traceback (a stored config with a bad UTF-8 byte on a
strict stdout, a finite 1e308 in a demo, ``next_id = 2**63 - 1`` in an inverse model, an
integer of more than 4300 digits in YAML or ``--set``). Each now ends with a clear one-line
error (exit 1) and untouched outputs, or (inspect) prints the byte escaped.

Real files, ``mbi`` in subprocesses."""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.errors import InputError
from mbi_cli.io.demos import read_demos, write_demos

from ..paths import ROOT

CONFIG = str(ROOT / "configs" / "pendulum.yaml")
DEMOS = ROOT / "data" / "pendulum" / "demos.h5"
MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]


def _mbi(*args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([*MBI, *args], capture_output=True, text=True, timeout=300,
                          env=None if env is None else {**os.environ, **env})  # fmt: skip


def _one_line_error(r: subprocess.CompletedProcess, code: int, *needles: str) -> None:
    """One ``error:`` line holding ``needles``, exit ``code`` (mbi_cli.errors: 3 config,
    4 data, 5 output)."""
    assert r.returncode == code, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


# -- import and export refuse an existing output without --force ---------------------------


def test_export_and_import_refuse_existing_outputs_without_force(tmp_path):
    csv, h5 = tmp_path / "demos.csv", tmp_path / "imported.h5"
    assert _mbi("export", str(DEMOS), "--out", str(csv)).returncode == 0
    assert _mbi("import", str(csv), "-c", CONFIG, "--out", str(h5)).returncode == 0
    exported, imported = csv.read_bytes(), h5.read_bytes()
    os.utime(csv, (1, 1))
    r = _mbi("export", str(DEMOS), "--out", str(csv))
    _one_line_error(r, 5, str(csv), "exists already", "--force")
    r = _mbi("import", str(csv), "-c", CONFIG, "--out", str(h5))
    _one_line_error(r, 5, str(h5), "exists already", "--force")
    assert csv.read_bytes() == exported and h5.read_bytes() == imported
    assert os.stat(csv).st_mtime == 1  # not even rewritten with the same bytes
    assert _mbi("export", str(DEMOS), "--out", str(csv), "--force").returncode == 0
    assert _mbi("import", str(csv), "-c", CONFIG, "--out", str(h5), "-f").returncode == 0
    assert os.stat(csv).st_mtime > 1
    assert len(read_demos(h5).demos) == len(read_demos(DEMOS).demos)


# -- inspect --show-config: a bad UTF-8 byte, a strict stdout --------------------------------


@pytest.mark.parametrize("encoding", ["utf-8:strict", "ascii:strict"])
def test_inspect_shows_a_config_with_a_bad_utf8_byte_escaped(reference, tmp_path, encoding):
    """One byte of the stored config made invalid UTF-8: with a strict stdout it was a
    UnicodeEncodeError; now the config is printed with the byte as \\xff and a note."""
    bad = tmp_path / "bad-config.h5"
    shutil.copy(reference, bad)
    with h5py.File(bad, "r+") as f:
        raw = f.attrs["config"].encode()
        del f.attrs["config"]
        damaged = raw.replace(b"pendulum", b"pend\xffulum", 1)
        f.attrs.create("config", damaged, dtype=h5py.string_dtype("utf-8"))
        # the digest of the bytes as stored: only the encoding is at fault here (a digest
        # that does not match is refused: tests/storage/test_files_checksums.py)
        f.attrs["config_sha256"] = np.bytes_(hashlib.sha256(damaged).hexdigest())
    r = _mbi("inspect", str(bad), "--show-config", env={"PYTHONIOENCODING": encoding})
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr and r.stderr == ""
    assert "config: (not valid UTF-8: bytes shown as \\xNN)" in r.stdout
    assert "name: pend\\xffulum" in r.stdout


# -- a finite 1e308 in a demo ------------------------------------------------------------------


def test_a_huge_finite_value_in_a_demo_is_refused_naming_demo_and_state(tmp_path):
    """1e308 is finite, and it passed validation; fit-reference then died of an OverflowError.
    Now reading the file refuses it, naming the demo, the sample and the state."""
    ds = read_demos(DEMOS)
    demo = ds.demos[3]
    state = demo.state.copy()
    state[5, 1] = 1e308
    ds.demos[3] = dataclasses.replace(demo, state=state)
    with pytest.raises(InputError, match="beyond"):  # the writer checks too
        write_demos(tmp_path / "x.h5", ds)
    huge = tmp_path / "huge.h5"
    shutil.copy(DEMOS, huge)
    with h5py.File(huge, "r+") as f:
        dset = f["demos/demo_003/state"]
        values = dset[()]
        values[5, 1] = 1e308
        dset[...] = values
    out = tmp_path / "ref.h5"
    r = _mbi("fit-reference", str(huge), "-c", CONFIG, "--out", str(out))
    _one_line_error(r, 4, str(huge), "demo_003", "1e+308", "sample 5", "state 'alpha_dot'")
    assert not out.exists()
    csv = tmp_path / "huge.csv"
    csv.write_text("t,alpha,alpha_dot\n0,0.1,0\n0.03,0.1,1e308\n0.06,0.1,0\n")
    r = _mbi("import", str(csv), "-c", CONFIG, "--out", str(tmp_path / "imp.h5"))
    _one_line_error(r, 4, "1e+308", "state 'alpha_dot'")
    assert not (tmp_path / "imp.h5").exists()


# -- next_id = 2**63 - 1 in an inverse model -----------------------------------------------


def test_an_inverse_with_next_id_at_the_int64_limit_is_refused_at_load(reference, tmp_path):
    """imitate --inverse used to start, then die of an OverflowError at its first learning
    step with nothing saved; now the file is refused before the run, naming the attribute."""
    inv = tmp_path / "start.h5"
    cfg = load_config(CONFIG, ["episode.duration_s=0.5"])
    pipeline.imitate_files(cfg, reference, inv, tmp_path / "warm.h5", episodes=1)
    with h5py.File(inv, "r+") as f:
        f["memory"].attrs["next_id"] = np.int64(2**63 - 1)
    out = tmp_path / "out"
    r = _mbi("imitate", "-c", CONFIG, "-r", str(reference), "--inverse", str(inv),
             "--inverse-out", str(out / "inv.h5"), "--run-out", str(out / "run.h5"),
             "-n", "1")  # fmt: skip
    _one_line_error(r, 4, str(inv), "next_id", str(2**63 - 1))
    assert not (out / "inv.h5").exists() and not (out / "run.h5").exists()


# -- integers of more than 4300 digits -------------------------------------------------------


def test_an_integer_too_long_for_python_is_a_config_error(tmp_path):
    digits = "9" * 5000
    r = _mbi("fit-reference", str(DEMOS), "-c", CONFIG, "--out", str(tmp_path / "a.h5"),
             "--set", f"inverse.k={digits}")  # fmt: skip
    _one_line_error(r, 3, "--set inverse.k=", "an integer of 5000 characters", "4300")
    text = Path(CONFIG).read_text().replace("  k: 10 ", f"  k: {digits} ", 1)
    assert digits in text
    cfg = tmp_path / "long-int.yaml"
    cfg.write_text(text)
    r = _mbi("fit-reference", str(DEMOS), "-c", str(cfg), "--out", str(tmp_path / "b.h5"))
    line = 1 + text[: text.index(digits)].count("\n")
    _one_line_error(r, 3, str(cfg), f"line {line}", "an integer of 5000 characters")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long-int.yaml"]
