"""LLR memory files: exact round trip, atomic writes, clear errors on wrong files."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from mbi_cli.errors import DataFormatError
from mbi_cli.llr import LLR
from mbi_cli.storage.hdf5 import atomic_h5


def _learned(seed=0) -> LLR:
    rng = np.random.default_rng(seed)
    m = LLR(3, 2, k=6, weights=[1, 0.5, 2], periodic=[True, False, False], n_max=80,
            gamma=0.95, adjust=True, guard=True, input_names=["a", "b", "c"])  # fmt: skip
    for _ in range(300):
        x = rng.uniform(-4, 4, 3)
        m.learn(x, [np.sin(x[0]) + x[1], x[2] ** 2 + 0.1 * rng.normal()])
    return m


def test_save_load_is_an_exact_round_trip_and_learning_continues_identically(tmp_path):
    a = _learned()
    a.save(tmp_path / "m.h5", kind="inverse", config_yaml="inverse:\n  k: 6\n")
    b = LLR.load(tmp_path / "m.h5")
    assert b.hyperparameters() == a.hyperparameters()
    for name in ("inputs", "outputs", "relevance", "ids"):
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))
    assert b.n_inserted == a.n_inserted
    rng = np.random.default_rng(1)
    for _ in range(100):
        x = rng.uniform(-4, 4, 3)
        y = [x[0] * x[1], np.cos(x[2])]
        assert a.learn(x, y) == b.learn(x, y)
        np.testing.assert_array_equal(a.predict(x), b.predict(x))
    with h5py.File(tmp_path / "m.h5") as f:  # readable by plain h5py, self-describing
        assert f.attrs["mbi_format"] == "inverse/1"
        assert f.attrs["config"].startswith("inverse:")
        assert f["memory/inputs"].shape == (80, 3)


def test_unbounded_memory_round_trip(tmp_path):
    m = LLR(2, 1, k=3).add(np.random.default_rng(0).normal(size=(500, 2)), np.ones((500, 1)))
    m.save(tmp_path / "r.h5", kind="reference")
    r = LLR.load(tmp_path / "r.h5", kinds=("reference",))
    assert r.n_max is None and len(r) == 500
    np.testing.assert_array_equal(r.inputs, m.inputs)


def test_a_failed_save_leaves_the_existing_file_intact(tmp_path):
    path = tmp_path / "m.h5"
    good = _learned(0)
    good.save(path)
    before = path.read_bytes()

    class Broken(LLR):
        def write_group(self, g):  # fails halfway through writing
            g.create_dataset("inputs", data=np.zeros((3, 3)))
            raise OSError("disk full")

    bad = Broken(3, 2, k=6)
    bad.add(np.zeros((1, 3)), np.zeros((1, 2)))
    with pytest.raises(OSError, match="disk full"):
        bad.save(path)
    assert path.read_bytes() == before
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    np.testing.assert_array_equal(LLR.load(path).inputs, good.inputs)


def test_loading_files_that_are_not_llr_memories(tmp_path):
    with pytest.raises(DataFormatError, match="no such file"):
        LLR.load(tmp_path / "missing.h5")
    text = tmp_path / "notes.h5"
    text.write_text("not hdf5")
    with pytest.raises(DataFormatError, match="not a readable HDF5 file"):
        LLR.load(text)
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = 1
    with pytest.raises(DataFormatError, match="not an mbi file"):
        LLR.load(plain)
    demos = tmp_path / "demos.h5"
    with atomic_h5(demos, "demos") as f:
        f.create_group("demos")
    with pytest.raises(DataFormatError, match="is a 'demos' file, expected 'llr'"):
        LLR.load(demos)
    ref = tmp_path / "ref.h5"
    _learned().save(ref, kind="reference")
    with pytest.raises(DataFormatError, match="is a 'reference' file, expected 'inverse'"):
        LLR.load(ref, kinds=("inverse",))
    newer = tmp_path / "newer.h5"
    _learned().save(newer)
    with h5py.File(newer, "a") as f:
        f.attrs["mbi_format"] = "llr/9"
    with pytest.raises(DataFormatError, match="version 9; this mbi reads up to version 1"):
        LLR.load(newer)


def test_truncated_and_tampered_memory_files(tmp_path):
    path = tmp_path / "m.h5"
    _learned().save(path)
    data = path.read_bytes()
    cut = tmp_path / "cut.h5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(DataFormatError, match="cut.h5"):
        LLR.load(cut)
    with h5py.File(path, "a") as f:
        del f["memory/relevance"]
    with pytest.raises(DataFormatError, match="missing dataset 'relevance'"):
        LLR.load(path)
    _learned().save(path)
    with h5py.File(path, "a") as f:
        f["memory/outputs"][0, 0] = np.nan
    with pytest.raises(DataFormatError, match="'outputs' contains NaN"):
        LLR.load(path)
    _learned().save(path)
    with h5py.File(path, "a") as f:
        f["memory"].attrs["gamma"] = 7.0
    with pytest.raises(DataFormatError, match="gamma"):
        LLR.load(path)


def test_saved_files_get_the_usual_permissions(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        _learned().save(tmp_path / "m.h5")
    finally:
        os.umask(umask)
    assert (tmp_path / "m.h5").stat().st_mode & 0o777 == 0o644
