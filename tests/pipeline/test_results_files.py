"""Results any tool can read: the sweep table in pandas (one line, CSV, Parquet)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mbi_cli.cli import main
from mbi_cli.sweep import read_table, sweep

from ..inproc import run_mbi

pd = pytest.importorskip("pandas")

TINY = ["run.episodes=2", "teacher.n_per_direction=2", "episode.duration_s=2"]


_mbi = run_mbi


@pytest.fixture(scope="module")
def table(tmp_path_factory) -> Path:
    """A sweep of one ok and one failed run (reference.k = 300 is more than 4 demonstrations
    hold): text, NaN and -1 in the table."""
    out = tmp_path_factory.mktemp("sweep")
    res = sweep("pendulum", ["reference.k=10,300"], "0", out, overrides=TINY, workers=1)
    assert list(res.table["status"]) == ["ok", "failed"]
    return out / "sweep.h5"


def _same(df, columns: dict) -> None:
    assert list(df.columns) == list(columns)
    for key, col in columns.items():
        got = df[key].to_numpy()
        if col.dtype == object:  # pandas reads an empty text field (no error) as NaN
            got = df[key].fillna("").to_numpy()
        if col.dtype.kind == "f":
            np.testing.assert_array_equal(got.astype(float), col)  # NaN == NaN here
        else:
            assert got.tolist() == col.tolist(), key


def test_the_documented_one_liner_reads_the_sweep_table_into_pandas(table):
    runs = pd.DataFrame(read_table(table)[0])
    assert runs["status"].tolist() == ["ok", "failed"]
    assert runs["reference.k"].tolist() == [10, 300]
    assert runs["n_steps"].tolist()[1] == -1 and np.isnan(runs["success_rate"][1])
    summary = pd.DataFrame(read_table(table)[1])
    assert summary["n_ok"].tolist() == [1, 0]


def test_mbi_export_writes_the_sweep_table_as_csv_and_parquet(table, tmp_path, capsys):
    runs, summary = read_table(table)
    csv = tmp_path / "runs.csv"
    code, out, err = _mbi(capsys, "export", table, "--out", csv)
    assert code == 0, err
    assert out == f"wrote {csv}"
    df = pd.read_csv(csv)
    _same(df, runs)
    assert "reference.k = 300" in df["error"][1]
    code, _, err = _mbi(capsys, "export", table, "--out", tmp_path / "s.csv", "--table", "summary")
    assert code == 0, err
    _same(pd.read_csv(tmp_path / "s.csv"), summary)
    pytest.importorskip("pyarrow")
    pq = tmp_path / "runs.parquet"
    assert _mbi(capsys, "export", table, "--out", pq)[0] == 0
    df = pd.read_parquet(pq)
    _same(df, runs)
    assert df["n_steps"].dtype == np.int64 and df["status"].tolist() == ["ok", "failed"]


def test_export_of_a_sweep_table_refuses_other_formats_and_tables(table, tmp_path, capsys):
    code, _, err = _mbi(capsys, "export", table, "--out", tmp_path / "t.npz")
    assert code == 2 and "a sweep table exports to a .csv or .parquet file" in err
    code, _, err = _mbi(capsys, "export", table, "--out", tmp_path / "t.csv", "--table", "x")
    assert code == 2 and "--table: expected runs or summary" in err
    assert not list(tmp_path.iterdir())


# -- run folders: evaluation.json, and a run log that finds its own files ------------------


@pytest.fixture(scope="module")
def arm_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("arm") / "run"
    code = 0
    try:
        main(["run", "-c", "edro", "-o", str(out), "--set", "run.episodes=1",
              "--set", "episode.duration_s=2"])  # fmt: skip
    except SystemExit as exc:
        code = int(exc.code or 0)
    assert code == 0
    return out


@pytest.mark.slow
def test_an_arm_run_folder_keeps_its_evaluation_and_is_evaluated_without_demos(
    arm_run, tmp_path, capsys
):
    import json
    import shutil

    saved = json.loads((arm_run / "evaluation.json").read_text())
    assert saved["plant"] == "edro" and "ee_coverage" in saved["arm"]["summary"]
    code, out, err = _mbi(capsys, "evaluate", arm_run / "run.h5", "--json")
    assert code == 0, err
    assert json.loads(out) == saved  # the run's own demonstrations, found and checked
    # elsewhere, without its demonstrations, or with other ones: as before, --demos needed
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(arm_run / "run.h5", alone / "run.h5")
    code, _, err = _mbi(capsys, "evaluate", alone / "run.h5", "--json")
    assert code == 4 and "give --demos FILE" in err
    other = tmp_path / "other.h5"
    assert _mbi(capsys, "record", "-c", "edro", "-o", other, "--set", "teacher.seed=7")[0] == 0
    shutil.copy(other, alone / "demos.h5")
    code, _, err = _mbi(capsys, "evaluate", alone / "run.h5", "--json")
    assert code == 4 and "give --demos FILE" in err
    (alone / "demos.h5").unlink()
    (alone / "demos.h5").symlink_to(arm_run / "demos.h5")  # the right bytes, but a symlink
    code, _, err = _mbi(capsys, "evaluate", alone / "run.h5", "--json")
    assert code == 4 and "give --demos FILE" in err


def test_a_run_log_uses_only_its_own_folder_and_files_of_the_recorded_checksum(tmp_path):
    from mbi_cli.io.runs import RunLog
    from mbi_cli.storage.siblings import file_checksums, own_file

    made = tmp_path / "made"
    made.mkdir()
    (made / "demos.h5").write_bytes(b"the demonstrations")
    meta = {"demos": str(made / "demos.h5"), "sha256": file_checksums(demos=made / "demos.h5")}
    assert meta["sha256"]["demos"] == (  # sha256sum of those bytes
        "2b759529976ba80d390c04fbacb6c534b16b9663d886f0ef882539489634adaa"
    )
    run = RunLog([], 0.1, ["x"], [""], [False], ["u"], meta=meta)
    read = Path.read_bytes
    assert own_file(run, made / "run.h5", "demos", read) == b"the demonstrations"
    # another folder: only its own file counts, never the path the log names
    there = tmp_path / "there"
    there.mkdir()
    assert own_file(run, there / "run.h5", "demos", read) is None
    (there / "demos.h5").write_bytes(b"other demonstrations")
    assert own_file(run, there / "run.h5", "demos", read) is None
    (there / "demos.h5").unlink()
    (there / "demos.h5").symlink_to(made / "demos.h5")
    assert own_file(run, there / "run.h5", "demos", read) is None
    for named in ("..", "../demos.h5/..", ""):
        bad = RunLog([], 0.1, ["x"], [""], [False], ["u"], meta={**meta, "demos": named})
        assert own_file(bad, made / "run.h5", "demos", read) is None
    unsure = RunLog([], 0.1, ["x"], [""], [False], ["u"], meta={"demos": meta["demos"]})
    assert own_file(unsure, made / "run.h5", "demos", read) is None  # no checksum recorded
