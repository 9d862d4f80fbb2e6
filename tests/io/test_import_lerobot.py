"""``mbi import`` of a LeRobot dataset (issue 20): LeRobot's documented layout (meta/info.json
and parquet files under data/, 2.x one file per episode, 3.0 several), built here with pyarrow
from the pendulum teacher's demonstrations (no network). The states come back as written,
mapped by name, resampled when recorded at another rate; the reference fitted from them is
the one fitted from the same demonstrations through CSV; a broken dataset is one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.errors import DataFormatError
from mbi_cli.io.demos import read_demos
from mbi_cli.io.importers import import_demos

from ..csv_twin import assert_fits_like_csv
from ..paths import ROOT

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

CONFIG = str(ROOT / "configs" / "pendulum.yaml")
DEMOS = ROOT / "data" / "pendulum" / "demos.h5"


def _dataset(folder: Path, states: list[np.ndarray], fps: float, *, names=("alpha", "alpha_dot"),
             per_file: int = 1, dtype: str = "float32", columns=None) -> Path:  # fmt: skip
    """A LeRobot dataset of ``states`` (one (n, k) array per episode) in ``folder``."""
    k = states[0].shape[1]
    info = {
        "codebase_version": "v2.1" if per_file == 1 else "v3.0",
        "fps": fps,
        "total_episodes": len(states),
        "features": {
            "observation.state": {"dtype": dtype, "shape": [k], "names": names},
            "action": {"dtype": "float32", "shape": [1], "names": ["u"]},
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
            "frame_index": {"dtype": "int64", "shape": [1], "names": None},
            "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        },
    }
    (folder / "meta").mkdir(parents=True)
    (folder / "meta" / "info.json").write_text(json.dumps(info))
    data = folder / "data" / "chunk-000"
    data.mkdir(parents=True)
    item = pa.from_numpy_dtype(np.dtype(dtype))
    for start in range(0, len(states), per_file):
        rows: dict[str, list] = {c: [] for c in ("episode_index", "frame_index", "timestamp",
                                                  "observation.state", "action")}  # fmt: skip
        for e in range(start, min(start + per_file, len(states))):
            s = states[e]
            rows["episode_index"] += [e] * len(s)
            rows["frame_index"] += list(range(len(s)))
            rows["timestamp"] += list(np.arange(len(s)) / fps)
            rows["observation.state"] += [list(r) for r in s.astype(dtype)]
            rows["action"] += [[0.0]] * len(s)
        if per_file > 1:  # 3.0 files hold episodes in any row order; frame_index orders them
            order = np.random.default_rng(start).permutation(len(rows["frame_index"]))
            rows = {c: [v[i] for i in order] for c, v in rows.items()}
        table = pa.table({
            "episode_index": pa.array(rows["episode_index"], pa.int64()),
            "frame_index": pa.array(rows["frame_index"], pa.int64()),
            "timestamp": pa.array(rows["timestamp"], pa.float32()),
            "observation.state": pa.array(rows["observation.state"], pa.list_(item)),
            "action": pa.array(rows["action"], pa.list_(pa.float32())),
        })  # fmt: skip
        name = f"episode_{start:06d}.parquet" if per_file == 1 else f"file-{start:03d}.parquet"
        pq.write_table(table, data / name)
    return folder


def test_episodes_come_back_as_written_and_fit_the_reference_csv_gives(tmp_path):
    cfg = load_config(CONFIG)
    demos = read_demos(DEMOS)
    states = [d.state for d in demos.demos]
    ds = _dataset(tmp_path / "ds", states, 1 / cfg.system.Ts, dtype="float64")
    notes: list[str] = []
    got = import_demos(ds, cfg, notes=notes)
    assert len(got.demos) == len(states)
    for a, b in zip(got.demos, states, strict=True):
        np.testing.assert_array_equal(a.state, b)
        np.testing.assert_allclose(a.t, cfg.system.Ts * np.arange(len(b)), rtol=0, atol=1e-12)
    assert any("10 episode(s) of observation.state, at the config's rate" in n for n in notes)
    # through the command line, then fitted: the reference the same demos give through CSV
    out = tmp_path / "lerobot.h5"
    r = subprocess.run([sys.executable, "-c", "from mbi_cli.launch import main; main()", "import",
                        str(ds), "-c", CONFIG, "-o", str(out)], capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert_fits_like_csv(out, DEMOS, cfg, tmp_path)


def test_float32_states_mapped_by_name_from_files_of_several_episodes(tmp_path):
    cfg = load_config(CONFIG)
    states = [d.state for d in read_demos(DEMOS).demos[:4]]
    # a robot's state holds more than the config's, in another order, named by a mapping
    wide = [np.column_stack([s[:, 1], 7.0 * np.ones(len(s)), s[:, 0]]) for s in states]
    names = {"motors": ["alpha_dot", "current", "alpha"]}
    ds = _dataset(tmp_path / "ds", wide, 1 / cfg.system.Ts, names=names, per_file=3)
    got = import_demos(ds, cfg)
    assert len(got.demos) == 4
    for a, b in zip(got.demos, states, strict=True):
        np.testing.assert_allclose(a.state, b.astype(np.float32), rtol=0, atol=0)


def test_another_rate_is_resampled_to_ts(tmp_path):
    cfg = load_config(CONFIG)
    states = [d.state for d in read_demos(DEMOS).demos[:3]]
    Ts = cfg.system.Ts
    fine = []
    for s in states:  # recorded twice as fast: the mid-points by linear interpolation
        t, tf = Ts * np.arange(len(s)), Ts / 2 * np.arange(2 * len(s) - 1)
        alpha = np.interp(tf, t, np.unwrap(s[:, 0]))
        fine.append(np.column_stack([(alpha + np.pi) % (2 * np.pi) - np.pi,
                                     np.interp(tf, t, s[:, 1])]))  # fmt: skip
    notes: list[str] = []
    got = import_demos(_dataset(tmp_path / "ds", fine, 2 / Ts, dtype="float64"), cfg,
                       notes=notes)  # fmt: skip
    for a, b in zip(got.demos, states, strict=True):
        assert a.state.shape == b.shape
        np.testing.assert_allclose(a.state, b, rtol=0, atol=1e-9)
    assert any(f"at {2 / Ts:g} fps, resampled to Ts = {Ts:g} s" in n for n in notes)


def test_a_broken_dataset_is_one_line_naming_what(tmp_path):
    cfg = load_config(CONFIG)
    states = [d.state for d in read_demos(DEMOS).demos[:2]]
    no_state = _dataset(tmp_path / "a", states, 1 / cfg.system.Ts)
    info = json.loads((no_state / "meta" / "info.json").read_text())
    del info["features"]["observation.state"]
    (no_state / "meta" / "info.json").write_text(json.dumps(info))
    with pytest.raises(DataFormatError, match=r"info.json: features: no 'observation.state'"):
        import_demos(no_state, cfg)
    bad = [s.copy() for s in states]
    bad[1][5, 0] = np.nan
    with pytest.raises(DataFormatError, match=r"episode 1, frame 5: a value that is not finite"):
        import_demos(_dataset(tmp_path / "b", bad, 1 / cfg.system.Ts), cfg)
    three = [np.column_stack([s, s[:, :1]]) for s in states]
    with pytest.raises(DataFormatError, match=r"has 3 entries \(no names\); the config's states"):
        import_demos(_dataset(tmp_path / "c", three, 1 / cfg.system.Ts, names=None), cfg)
    empty = tmp_path / "d"
    (empty / "meta").mkdir(parents=True)
    (empty / "meta" / "info.json").write_text(json.dumps({"features": {}}))
    with pytest.raises(DataFormatError, match=r"no 'observation.state'"):
        import_demos(empty, cfg)


def test_export_writes_a_dataset_import_reads_back_bit_for_bit(tmp_path):
    from mbi_cli.errors import OutputError

    cfg = load_config(CONFIG)
    out = tmp_path / "ds"
    r = subprocess.run([sys.executable, "-c", "from mbi_cli.launch import main; main()", "export",
                        str(DEMOS), "-o", str(out)], capture_output=True, text=True,
                       timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["features"]["observation.state"]["names"] == ["alpha", "alpha_dot"]
    assert info["total_episodes"] == 10 and info["fps"] == 1 / cfg.system.Ts
    table = pq.read_table(out / "data" / "chunk-000" / "episode_000003.parquet")
    assert table.column("episode_index").to_pylist()[0] == 3
    back = import_demos(out, cfg)
    for a, b in zip(back.demos, read_demos(DEMOS).demos, strict=True):
        np.testing.assert_array_equal(a.state, b.state)
        np.testing.assert_array_equal(a.t, b.t)
    # replaced only with --force, and only a dataset: never another folder
    again = subprocess.run([sys.executable, "-c", "from mbi_cli.launch import main; main()",
                            "export", str(DEMOS), "-o", str(out)], capture_output=True,
                           text=True, timeout=300)  # fmt: skip
    assert again.returncode == 5 and "exists already" in again.stderr, again.stderr
    pipeline.export_demos_file(DEMOS, out, overwrite=True)
    assert len(import_demos(out, cfg).demos) == 10
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep")
    with pytest.raises(OutputError, match="is not a LeRobot dataset folder"):
        pipeline.export_demos_file(DEMOS, mine, overwrite=True)
    assert (mine / "notes.txt").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_sizes_are_checked_from_the_footer_and_links_are_not_followed(tmp_path, monkeypatch):
    from mbi_cli.io.importers import common

    cfg = load_config(CONFIG)
    states = [d.state for d in read_demos(DEMOS).demos[:2]]
    ds = _dataset(tmp_path / "ds", states, 1 / cfg.system.Ts)
    (ds / "data" / "loop").symlink_to(ds / "data")  # a folder link back: never walked
    assert len(import_demos(ds, cfg).demos) == 2
    monkeypatch.setattr(common, "MAX_IMPORT_BYTES", 1000)  # as if the file inflated past it
    with pytest.raises(DataFormatError, match=r"episode_000000.parquet: .* MiB uncompressed"):
        import_demos(ds, cfg)
