"""Demos and run files: exact round trips, validation messages, atomic writes, inspect."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from mbi_cli.config import Config
from mbi_cli.core.demo import Demo
from mbi_cli.core.episode import BOOTSTRAP, SATURATED, EpisodeLog
from mbi_cli.errors import DataFormatError, InputError
from mbi_cli.io.demos import DemoSet, append_demo, read_demos, write_demos
from mbi_cli.io.inspect import describe, format_description
from mbi_cli.io.runs import RunLog, read_run, write_run
from mbi_cli.llr.model import LLR
from mbi_cli.storage.hdf5 import atomic_h5, str_list

TS = 0.03
NAMES = ("alpha", "alpha_dot")
UNITS = ("rad", "rad/s")
PERIODIC = np.array([True, False])


def _demo(n: int, seed: int, direction: str = "cw") -> Demo:
    rng = np.random.default_rng(seed)
    state = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.normal(0, 5, n)])
    return Demo(t=TS * np.arange(n), state=state, direction=direction, source="test")


def _demo_set(lengths=(5, 7, 1500)) -> DemoSet:
    demos = [_demo(n, i, "cw" if i % 2 else "ccw") for i, n in enumerate(lengths)]
    return DemoSet(demos, TS, NAMES, UNITS, PERIODIC, config_yaml="system:\n  Ts: 0.03\n")


def _episode(index: int, T: int, seed: int = 0, interrupted: bool = False) -> EpisodeLog:
    rng = np.random.default_rng(seed)
    return EpisodeLog(
        index=index,
        t=TS * np.arange(T),
        state=rng.normal(size=(T + 1, 2)),
        desired=rng.normal(size=(T, 2)),
        u=rng.uniform(-3, 3, size=(T, 1)),
        step_time=rng.uniform(1e-5, 1e-3, T),
        flags=rng.integers(0, 32, T).astype(np.uint8),
        memory_size=np.arange(1, T + 1, dtype=np.int64),
        interrupted=interrupted,
        info={"initial": [3.1, 0.0], "note": "x"},
    )


def _run(episodes) -> RunLog:
    return RunLog(
        episodes=list(episodes),
        Ts=TS,
        state_names=NAMES,
        units=UNITS,
        periodic=PERIODIC,
        input_names=("u",),
        input_units=("V",),
        config_yaml=Config().to_yaml(),
        meta={"reference": "ref.h5", "inverse": None, "seed": 3, "interrupted": False},
    )


def _write_raw_demos(path: Path, demos: list[tuple[np.ndarray, np.ndarray]], Ts=TS) -> None:
    """A demos file written by hand (bypassing write_demos' checks)."""
    with atomic_h5(path, "demos") as f:
        f.attrs["state_names"] = str_list(NAMES)
        f.attrs["units"] = str_list(UNITS)
        f.attrs["periodic"] = PERIODIC
        f.attrs["Ts"] = Ts
        root = f.create_group("demos")
        for i, (t, state) in enumerate(demos):
            g = root.create_group(f"demo_{i:03d}")
            g.create_dataset("t", data=t)
            g.create_dataset("state", data=state)
            g.attrs["direction"] = "cw"
            g.attrs["source"] = "hand"


# -- demos ---------------------------------------------------------------------------------


def test_demos_round_trip_exactly(tmp_path):
    ds = _demo_set()
    path = tmp_path / "demos.h5"
    write_demos(path, ds)
    back = read_demos(path)
    assert back.source == str(path)
    assert (back.Ts, back.state_names, back.units) == (TS, NAMES, UNITS)
    assert back.periodic.tolist() == [True, False]
    assert back.config_yaml == ds.config_yaml
    assert len(back.demos) == 3 and back.n_transitions == 4 + 6 + 1499
    for a, b in zip(ds.demos, back.demos, strict=True):
        assert np.array_equal(a.t, b.t) and np.array_equal(a.state, b.state)
        assert (a.direction, a.source) == (b.direction, b.source)
    with h5py.File(path) as f:  # long demos are compressed, no actions are stored
        assert f["demos/demo_002/state"].compression == "gzip"
        assert set(f["demos/demo_000"]) == {"t", "state"}


def test_demo_set_from_config_takes_the_layout_and_yaml():
    cfg = Config()
    ds = DemoSet.from_config([_demo(4, 0)], cfg)
    assert ds.state_names == cfg.system.state_names and ds.Ts == cfg.system.Ts
    assert ds.config_yaml == cfg.to_yaml()


def test_nan_in_a_demo_names_file_demo_and_field(tmp_path):
    path = tmp_path / "nan.h5"
    good = _demo(5, 0)
    bad = good.state.copy()
    bad[3, 1] = np.nan
    _write_raw_demos(path, [(good.t, good.state), (good.t, bad)])
    with pytest.raises(DataFormatError) as exc:
        read_demos(path)
    msg = str(exc.value)
    assert str(path) in msg and "demo_001" in msg and "'state'" in msg and "NaN" in msg


def test_a_different_ts_names_the_demo_and_both_values(tmp_path):
    path = tmp_path / "ts.h5"
    good = _demo(5, 0)
    _write_raw_demos(path, [(good.t, good.state), (0.02 * np.arange(5), good.state)])
    with pytest.raises(DataFormatError) as exc:
        read_demos(path)
    msg = str(exc.value)
    assert "demo_001" in msg and "0.02" in msg and "0.03" in msg


def test_demos_with_too_few_samples_or_none_are_errors(tmp_path):
    path = tmp_path / "short.h5"
    _write_raw_demos(path, [(np.array([0.0]), np.zeros((1, 2)))])
    with pytest.raises(DataFormatError, match="demo_000.*at least 2"):
        read_demos(path)
    _write_raw_demos(path, [])
    with pytest.raises(DataFormatError, match="no demonstrations"):
        read_demos(path)


def test_demo_shapes_must_agree(tmp_path):
    path = tmp_path / "shape.h5"
    _write_raw_demos(path, [(TS * np.arange(5), np.zeros((4, 2)))])
    with pytest.raises(DataFormatError, match="demo_000: 'state' has shape"):
        read_demos(path)
    _write_raw_demos(path, [(TS * np.arange(5), np.zeros((5, 3)))])
    with pytest.raises(DataFormatError, match="3 columns, expected 2"):
        read_demos(path)


@pytest.mark.parametrize("kind", ["reference", "inverse", "llr"])
def test_a_model_file_given_as_demos_names_both_kinds(tmp_path, kind):
    path = tmp_path / f"{kind}.h5"
    LLR(n_inputs=2, n_outputs=2, k=2).add(np.zeros((3, 2)), np.ones((3, 2))).save(path, kind)
    with pytest.raises(DataFormatError) as exc:
        read_demos(path)
    assert f"'{kind}' file" in str(exc.value) and "'demos'" in str(exc.value)


def test_a_run_file_given_as_demos_and_demos_as_run(tmp_path):
    run_path, demos_path = tmp_path / "run.h5", tmp_path / "demos.h5"
    write_run(run_path, _run([_episode(0, 4)]))
    write_demos(demos_path, _demo_set((3,)))
    with pytest.raises(DataFormatError, match="'run' file, expected 'demos'"):
        read_demos(run_path)
    with pytest.raises(DataFormatError, match="'demos' file, expected 'run'"):
        read_run(demos_path)


def test_missing_file(tmp_path):
    for reader in (read_demos, read_run, describe):
        with pytest.raises(DataFormatError, match="no such file"):
            reader(tmp_path / "nope.h5")


def test_truncated_file_is_a_clear_error(tmp_path):
    path = tmp_path / "demos.h5"
    write_demos(path, _demo_set())
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    for reader in (read_demos, describe):
        with pytest.raises(DataFormatError, match="truncated"):
            reader(path)


def test_not_an_mbi_file(tmp_path):
    text = tmp_path / "notes.h5"
    text.write_text("hello")
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(DataFormatError, match="not a readable HDF5"):
        describe(text)
    with pytest.raises(DataFormatError, match="not an mbi file"):
        describe(plain)
    with pytest.raises(DataFormatError, match="not an mbi file"):
        read_demos(plain)


def test_a_failed_write_leaves_the_old_file_intact(tmp_path):
    path = tmp_path / "demos.h5"
    ds = _demo_set((4, 6))
    write_demos(path, ds)
    before = path.read_bytes()
    # A demo with 3 state columns slips into the (mutable) list after the set was
    # checked: write_demos notices it after the temporary file is open, mid-write.
    ds.demos.append(Demo(t=TS * np.arange(3), state=np.zeros((3, 3)), direction="cw", source="bad"))
    with pytest.raises(InputError, match="demo_002.*3 columns"):
        write_demos(path, ds)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos.h5"]  # no temp file left
    assert len(read_demos(path).demos) == 2


def test_a_failed_run_write_leaves_the_old_file_intact(tmp_path):
    path = tmp_path / "run.h5"
    write_run(path, _run([_episode(0, 4)]))
    before = path.read_bytes()
    bad = _episode(1, 4)
    bad.desired = np.zeros((3, 2))
    with pytest.raises(InputError, match="ep_001: 'desired' has shape"):
        write_run(path, _run([_episode(0, 4), bad]))
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]


def test_demo_set_checks_dimensions_and_ts():
    with pytest.raises(InputError, match=r"demos\[0\].*3 columns"):
        DemoSet([Demo(TS * np.arange(3), np.zeros((3, 3)), "cw", "x")], TS, NAMES, UNITS, PERIODIC)
    with pytest.raises(InputError, match="differs from Ts"):
        DemoSet(
            [Demo(0.01 * np.arange(3), np.zeros((3, 2)), "cw", "x")], TS, NAMES, UNITS, PERIODIC
        )
    with pytest.raises(InputError, match="units"):
        DemoSet([], TS, NAMES, ("rad",), PERIODIC)
    with pytest.raises(InputError, match="no demonstrations"):
        write_demos("unused.h5", DemoSet([], TS, NAMES, UNITS, PERIODIC))


def test_append_demo_saves_after_each_demo(tmp_path):
    path = tmp_path / "rec.h5"
    header = DemoSet([], TS, NAMES, UNITS, PERIODIC, config_yaml="a: 1\n")
    with pytest.raises(InputError, match="header"):
        append_demo(path, _demo(4, 0))
    first = append_demo(path, _demo(4, 0), header=header)
    assert len(first.demos) == 1 and first.source == str(path)
    second = append_demo(path, _demo(6, 1, "ccw"))
    back = read_demos(path)
    assert len(second.demos) == len(back.demos) == 2
    assert back.config_yaml == "a: 1\n" and back.demos[1].direction == "ccw"
    assert np.array_equal(back.demos[1].state, _demo(6, 1).state)
    other = DemoSet([], 0.01, NAMES, UNITS, PERIODIC)
    with pytest.raises(InputError, match="Ts = 0.03"):
        append_demo(path, _demo(4, 2), header=other)
    with pytest.raises(InputError, match="cannot append"):
        append_demo(path, Demo(TS * np.arange(3), np.zeros((3, 3)), "cw", "x"))
    assert len(read_demos(path).demos) == 2


# -- runs ----------------------------------------------------------------------------------


def test_run_round_trip_exactly(tmp_path):
    episodes = [_episode(0, 50, 0), _episode(1, 1100, 1), _episode(2, 0, 2, interrupted=True)]
    run = _run(episodes)
    path = tmp_path / "run.h5"
    write_run(path, run)
    back = read_run(path)
    assert back.source == str(path)
    assert (back.Ts, back.state_names, back.units, back.input_names, back.input_units) == (
        TS,
        NAMES,
        UNITS,
        ("u",),
        ("V",),
    )
    assert back.periodic.tolist() == [True, False]
    assert back.meta == run.meta and back.config_yaml == run.config_yaml
    assert len(back.episodes) == 3 and back.interrupted
    for a, b in zip(episodes, back.episodes, strict=True):
        assert (a.index, a.interrupted, a.info) == (b.index, b.interrupted, b.info)
        for name in ("t", "state", "desired", "u", "step_time", "flags", "memory_size"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.shape == y.shape and x.dtype == y.dtype and np.array_equal(x, y), name
    with h5py.File(path) as f:  # plain h5py / pandas access, as documented
        assert list(f.attrs["state_names"]) == list(NAMES)
        assert json.loads(f.attrs["meta"])["seed"] == 3
        assert f["episodes/ep_001/state"].compression == "gzip"


def test_run_from_config_and_many_episodes_keep_their_order(tmp_path):
    run = RunLog.from_config(Config(), [_episode(i, 2, i) for i in range(12)], {"seed": 1})
    path = tmp_path / "run.h5"
    write_run(path, run)
    assert [ep.index for ep in read_run(path).episodes] == list(range(12))


def test_run_with_inconsistent_shapes_names_episode_and_field(tmp_path):
    path = tmp_path / "run.h5"
    write_run(path, _run([_episode(0, 4), _episode(1, 4)]))
    with h5py.File(path, "r+") as f:
        del f["episodes/ep_001/u"]
        f["episodes/ep_001/u"] = np.zeros((3, 1))
    with pytest.raises(DataFormatError) as exc:
        read_run(path)
    assert "ep_001" in str(exc.value) and "'u'" in str(exc.value) and "(4, 1)" in str(exc.value)
    with h5py.File(path, "r+") as f:
        del f["episodes/ep_001/flags"]
    with pytest.raises(DataFormatError, match="ep_001: missing dataset 'flags'"):
        read_run(path)


def test_run_meta_must_be_json(tmp_path):
    run = _run([_episode(0, 2)])
    run.meta["bad"] = object()
    with pytest.raises(InputError, match="meta"):
        write_run(tmp_path / "run.h5", run)
    assert not (tmp_path / "run.h5").exists()


# -- inspect -------------------------------------------------------------------------------


def test_describe_every_kind(tmp_path):
    cfg_yaml = Config().to_yaml()
    write_demos(tmp_path / "demos.h5", _demo_set((5, 7)))
    d = describe(tmp_path / "demos.h5")
    assert (d["kind"], d["version"], d["n_demos"], d["samples_per_demo"]) == ("demos", 1, 2, [5, 7])
    assert d["Ts"] == TS and d["state_names"] == list(NAMES) and d["n_transitions"] == 10
    assert d["directions"] == {"ccw": 1, "cw": 1} and d["config"].startswith("system:")

    ref = LLR(n_inputs=2, n_outputs=2, k=10, periodic=[True, False], input_names=NAMES)
    ref.add(np.zeros((4, 2)), np.ones((4, 2))).save(tmp_path / "ref.h5", "reference", cfg_yaml)
    m = describe(tmp_path / "ref.h5")
    assert (m["kind"], m["n_samples"], m["n_inputs"], m["n_outputs"], m["k"]) == (
        "reference",
        4,
        2,
        2,
        10,
    )
    assert m["n_max"] is None and m["input_names"] == list(NAMES) and m["config"] == cfg_yaml

    inv = LLR(n_inputs=4, n_outputs=1, k=15, n_max=1000, gamma=0.9)
    inv.save(tmp_path / "inv.h5", "inverse")
    m = describe(tmp_path / "inv.h5")
    assert (m["kind"], m["n_samples"], m["n_max"], m["gamma"], m["k"]) == (
        "inverse",
        0,
        1000,
        0.9,
        15,
    )
    assert m["config"] == ""

    write_run(tmp_path / "run.h5", _run([_episode(0, 4), _episode(1, 6, interrupted=True)]))
    r = describe(tmp_path / "run.h5")
    assert (r["kind"], r["n_episodes"], r["steps_per_episode"], r["n_steps"]) == (
        "run",
        2,
        [4, 6],
        10,
    )
    assert r["interrupted"], r
    assert r["interrupted_episodes"] == [1]
    assert r["final_memory_size"] == 6
    assert r["meta"]["reference"] == "ref.h5"
    for name in ("demos.h5", "ref.h5", "inv.h5", "run.h5"):
        info = describe(tmp_path / name)
        json.dumps(info)
        text = format_description(info)
        assert info["kind"] in text and "mbi_version" in text


def test_flag_bits_survive(tmp_path):
    ep = _episode(0, 3)
    ep.flags = np.array([SATURATED, BOOTSTRAP, SATURATED | BOOTSTRAP], dtype=np.uint8)
    write_run(tmp_path / "run.h5", _run([ep]))
    assert read_run(tmp_path / "run.h5").episodes[0].flags.tolist() == [1, 4, 5]
