"""Each kind of error ends ``mbi`` with its own exit code, so that a script can tell a config
error from a corrupt file, a full disk, a dead rig or a bug (the real command line, in-process
as the console script runs it; ``mbi --help`` lists the codes)."""

from __future__ import annotations

import contextlib
import re

import pytest

from mbi_cli import cli, errors, pipeline
from mbi_cli.cli import main

from ..inproc import run_mbi
from ..paths import ROOT

CODES = {
    "usage": 2,
    "config": 3,
    "data": 4,
    "output": 5,
    "plant": 6,
    "internal": 7,
}
ONE_DEMO = ["--set", "teacher.n_per_direction=1"]


def _mbi(capsys, *argv: object) -> tuple[int, str]:
    code, _, err = run_mbi(capsys, *argv)
    return code, err


def test_each_kind_of_error_has_its_own_code():
    kinds = {
        "usage": errors.InputError,
        "config": errors.ConfigError,
        "data": errors.DataFormatError,
        "output": errors.OutputError,
        "plant": errors.PlantError,
    }
    assert {k: c.exit_code for k, c in kinds.items()} == {k: CODES[k] for k in kinds}
    assert errors.NotFittedError.exit_code == CODES["data"]  # an empty model file
    assert errors.INTERNAL_EXIT_CODE == CODES["internal"]
    listed = [code for code, _ in cli.EXIT_CODES]
    assert len(set(listed)) == len(listed) and set(CODES.values()) <= set(listed)


def test_a_bad_config_exits_3(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("inverse:\n  kk: 3\n")
    code, err = _mbi(capsys, "record", "-c", bad, "--out", tmp_path / "d.h5")
    assert code == CODES["config"], err
    assert err.startswith("error:") and "inverse.kk" in err
    code, err = _mbi(capsys, "record", "-c", "pendulum", "--set", "inverse.gamma=2",
                     "--out", tmp_path / "d.h5")  # fmt: skip
    assert code == CODES["config"] and "inverse.gamma" in err


def test_a_corrupt_file_exits_4(tmp_path, capsys):
    demos = tmp_path / "demos.h5"
    code, err = _mbi(capsys, "record", "-c", "pendulum", *ONE_DEMO, "--out", demos)
    assert code == 0, err
    cut = tmp_path / "cut.h5"
    cut.write_bytes(demos.read_bytes()[:2000])  # the HDF5 superblock, then nothing
    code, err = _mbi(capsys, "fit-reference", cut, "-c", "pendulum", "--out", tmp_path / "r.h5")
    assert code == CODES["data"], err
    assert err.startswith("error:") and "cut.h5" in err
    assert not (tmp_path / "r.h5").exists()


def test_an_unwritable_output_exits_5(tmp_path, capsys):
    (tmp_path / "a-file").write_text("not a folder")
    code, err = _mbi(capsys, "record", "-c", "pendulum", *ONE_DEMO,
                     "--out", tmp_path / "a-file" / "d.h5")  # fmt: skip
    assert code == CODES["output"], err
    assert "cannot be written there" in err


def test_a_rig_that_cannot_be_reached_exits_6(tmp_path, capsys):
    port = tmp_path / "no-such-tty"
    code, err = _mbi(capsys, "record", "-c", "pendulum", "--plant", f"serial:{port}",
                     "--out", tmp_path / "d.h5")  # fmt: skip
    assert code == CODES["plant"], err
    assert "cannot open serial port" in err and str(port) in err


def test_options_that_do_not_fit_exit_2(tmp_path, capsys):
    code, err = _mbi(capsys, "record", "-c", "pendulum", "--plant", "bogus",
                     "--out", tmp_path / "d.h5")  # fmt: skip
    assert code == CODES["usage"] and "--plant" in err


def test_a_bug_exits_7_in_one_line_and_shows_its_traceback_with_debug(
    tmp_path, capsys, monkeypatch
):
    def broken(*args, **kwargs):
        raise RuntimeError("the teacher fell over\n(on two lines)")

    monkeypatch.setattr(pipeline, "record", broken)
    with pytest.raises(SystemExit) as exc:
        main(["record", "-c", "pendulum", "--out", str(tmp_path / "d.h5")])
    raw = capsys.readouterr().err
    assert exc.value.code == CODES["internal"]
    assert len(raw.strip().splitlines()) == 1, raw  # soft-wrapped: one line in a log
    err = " ".join(raw.split())
    assert err.startswith("internal error: RuntimeError: the teacher fell over (on two lines)")
    assert "report" in err and "--debug" in err and "Traceback" not in err
    with pytest.raises(RuntimeError, match="the teacher fell over"):
        main(["--debug", "record", "-c", "pendulum", "--out", str(tmp_path / "d.h5")])


def test_the_help_and_the_readme_list_the_codes(capsys):
    with contextlib.suppress(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Exit codes", 1)[1].split("\n## ", 1)[0]
    for code, what in cli.EXIT_CODES:
        assert f"{code} {what.split(':')[0]}" in text, (code, text[-1500:])
        assert re.search(rf"^\| {code} \|", section, flags=re.M), code
