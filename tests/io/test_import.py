"""``mbi import`` / ``mbi export``: CSV, NPZ and ROS bags in, checked like recorded demos.

Real files only: CSVs and NPZs written here, ROS 1 and ROS 2 bags written by ``rosbags``.
"""

from __future__ import annotations

import io
import math
import os
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import config_from_yaml_text
from mbi_cli.errors import ConfigError, DataFormatError, InputError
from mbi_cli.io.demos import read_demos
from mbi_cli.io.importers import common, export_demos, import_demos
from mbi_cli.llr import LLR

from ..paths import ROOT

DEMOS = ROOT / "data" / "pendulum" / "demos.h5"
MBI = [sys.executable, "-c", "from mbi_cli.launch import main; main()"]
TS = 0.03
ROS_YAML = """
importer:
  ros:
    topics:
      - topic: /joint_states
        fields:
          alpha: position[pendulum]
          alpha_dot: velocity[pendulum]
"""


@pytest.fixture(scope="module")
def config():
    return config_from_yaml_text("", source="test.yaml")  # the pendulum: alpha, alpha_dot


def _csv(tmp_path: Path, text: str, name: str = "demos.csv") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _rows(n: int = 5, t0: float = 0.0) -> str:
    return "".join(f"{t0 + TS * i!r},{0.1 * i!r},{1.0 + i!r}\n" for i in range(n))


GOOD = "t,alpha,alpha_dot\n" + _rows()


# -- the round trip --------------------------------------------------------------------------


def test_export_import_round_trip_fits_identical_reference_models(tmp_path, config):
    original = read_demos(DEMOS)
    memories = {}
    for fmt in ("csv", "npz"):
        exported = tmp_path / f"demos.{fmt}"
        pipeline.export_demos_file(DEMOS, exported)
        rep = pipeline.import_demos_file(exported, config, tmp_path / f"{fmt}.h5")
        assert rep.notes == []
        back = read_demos(tmp_path / f"{fmt}.h5")
        assert len(back.demos) == len(original.demos) == 10
        for a, b in zip(original.demos, back.demos, strict=True):
            assert np.array_equal(a.t, b.t) and np.array_equal(a.state, b.state)
            assert a.direction == b.direction
        pipeline.fit_reference(tmp_path / f"{fmt}.h5", config, tmp_path / f"ref_{fmt}.h5")
        memories[fmt] = LLR.load(tmp_path / f"ref_{fmt}.h5", kinds=("reference",))
    pipeline.fit_reference(DEMOS, config, tmp_path / "ref.h5")
    ref = LLR.load(tmp_path / "ref.h5", kinds=("reference",))
    for model in memories.values():
        assert len(model) == len(ref) == 660
        assert np.array_equal(model.inputs, ref.inputs)
        assert np.array_equal(model.outputs, ref.outputs)


def test_cli_export_and_import(tmp_path):
    out_csv = tmp_path / "d.csv"
    r = subprocess.run([*MBI, "export", str(DEMOS), "-o", str(out_csv)],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert out_csv.read_text().splitlines()[0] == "demo,direction,t,alpha,alpha_dot"
    cfg = tmp_path / "c.yaml"
    cfg.write_text("{}\n")
    r = subprocess.run([*MBI, "import", str(out_csv), "-c", str(cfg), "-o", str(tmp_path / "x.h5")],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "10 demonstrations, 670 states" in " ".join(r.stdout.split())
    assert len(read_demos(tmp_path / "x.h5").demos) == 10


# -- CSV: what is accepted ---------------------------------------------------------------------


def test_csv_without_demo_column_is_one_demo_from_t_zero(tmp_path, config):
    ds = import_demos(_csv(tmp_path, "t,alpha,alpha_dot\n" + _rows(6, t0=1.5)), config)
    (demo,) = ds.demos
    assert demo.state.shape == (6, 2) and ds.Ts == TS
    assert np.allclose(demo.t, TS * np.arange(6), rtol=0, atol=1e-12)
    assert demo.source == "import:demos.csv"


def test_csv_absolute_clock_keeps_the_step_exact(tmp_path, config):
    # Unix time: as floats the steps would be off by 1e-7 s; t - t[0] is taken from the text
    rows = "".join(f"1700000000.{30 * i:03d},0.1,0.2\n" for i in range(5))
    ds = import_demos(_csv(tmp_path, "t,alpha,alpha_dot\n" + rows), config)
    assert np.array_equal(ds.demos[0].t, [0.0, 0.03, 0.06, 0.09, 0.12])


def test_csv_demo_direction_extra_columns_separator_bom_blank_rows(tmp_path, config):
    text = (
        "\ufeffu;demo;t;alpha_dot;alpha;direction\n"
        "0.5;a;0;1;0.1;cw\n0.5;a;0.03;2;0.2;cw\n\n"
        "0.5;b;7;3;0.3;ccw\n0.5;b;7.03;4;0.4;ccw\n0.5;b;7.06;5;0.5;ccw\n;;;;;\n"
    )
    notes: list[str] = []
    ds = import_demos(_csv(tmp_path, text), config, notes=notes)
    a, b = ds.demos
    assert np.array_equal(a.state, [[0.1, 1.0], [0.2, 2.0]])  # columns by name
    assert b.state.shape == (3, 2) and (a.direction, b.direction) == ("cw", "ccw")
    assert (a.source, b.source) == ("import:demos.csv:a", "import:demos.csv:b")
    assert notes == [f"{tmp_path / 'demos.csv'}: ignored column 'u' (not t, demo, direction or "
                     "a state name)"]  # fmt: skip


def test_csv_unwrapped_angle_is_wrapped_with_a_note(tmp_path, config):
    alpha = [0.5, 2.0, 3.5, 5.0, 6.5, -4.0, math.pi]  # a logger's cumulative encoder angle
    rows = "".join(f"{TS * i!r},{a!r},{10.0 * i}\n" for i, a in enumerate(alpha))
    notes: list[str] = []
    ds = import_demos(_csv(tmp_path, "t,alpha,alpha_dot\n" + rows), config, notes=notes)
    got = ds.demos[0].state
    assert np.all((got[:, 0] >= -np.pi) & (got[:, 0] < np.pi))
    assert np.allclose(np.cos(got[:, 0]), np.cos(alpha)) and np.allclose(
        np.sin(got[:, 0]), np.sin(alpha)
    )
    assert got[0, 0] == 0.5 and got[1, 0] == 2.0  # in range: kept bit for bit
    assert np.array_equal(got[:, 1], 10.0 * np.arange(7))  # not periodic: untouched
    assert len(notes) == 1
    assert "wrapped 5 value(s) of periodic state 'alpha' into [-pi, pi)" in notes[0]
    assert "first at row 4: 3.5 -> -2.78319" in notes[0]


# -- CSV: what is refused, each with one line naming row and column -------------------------

MALFORMED = [
    ("missing column", "t,alpha\n0,1\n0.03,2\n", "row 1 (header): missing column 'alpha_dot'"),
    ("misspelt column", "t,alpah,alpha_dot\n" + _rows(),
     "row 1 (header): missing column 'alpha'; expected a header row naming t, alpha, "
     "alpha_dot (and optionally demo, direction); the header has 'alpah', not state names"),
    ("text in a number", GOOD.replace("0.2,3.0", "abc,3.0"),
     "row 4, column 'alpha': 'abc' is not a number"),
    ("NaN", GOOD.replace("0.1,2.0", "0.1,nan"),
     "row 3, column 'alpha_dot': 'nan' is not finite; expected a finite number"),
    ("inf", GOOD.replace("0.1,2.0", "0.1,-inf"), "row 3, column 'alpha_dot': '-inf' is not finite"),
    ("empty cell", GOOD.replace("0.1,2.0", ",2.0"),
     "row 3, column 'alpha': empty; expected a number"),
    ("non-increasing t", GOOD.replace("0.09,", "0.06,"),
     "row 5, column 't': '0.06' is not greater than '0.06' in row 4; expected t strictly "
     "increasing within a demonstration"),
    ("t going back", GOOD.replace("0.09,", "0.0,"), "row 5, column 't': '0.0' is not greater"),
    ("wrong spacing", GOOD.replace("0.06,", "0.061,"),
     "row 4, column 't': time step 0.031 s after row 3 differs from Ts = 0.03 s (system.Ts of "
     "test.yaml); every demonstration must be sampled at Ts"),
    ("text in t", GOOD.replace("0.03,", "later,"), "row 3, column 't': 'later' is not a number"),
    ("empty file", "", "row 1: no header (the file is empty)"),
    ("blank file", "\n\n", "row 1: no header (the file is empty)"),
    ("header only", "t,alpha,alpha_dot\n", "row 2: no data rows after the header"),
    ("one sample", "t,alpha,alpha_dot\n0,1,2\n", "row 2: the demonstration has 1 sample"),
    ("field count", GOOD.replace("0.1,2.0", "0.1"), "row 3: 2 fields, expected 3 as in the header"),
    ("duplicate header", "t,alpha,alpha,alpha_dot\n",
     "row 1 (header), column 3: 'alpha' appears twice (also column 2)"),
    ("empty header name", "t,,alpha,alpha_dot\n", "row 1 (header), column 2: empty name"),
    ("demo split", "demo,t,alpha,alpha_dot\na,0,1,1\na,0.03,1,1\nb,0,1,1\nb,0.03,1,1\na,0.06,1,1\n",
     "row 6, column 'demo': demonstration 'a' appears again after other rows (it started at "
     "row 2)"),
    ("empty demo name", "demo,t,alpha,alpha_dot\na,0,1,1\n,0.03,1,1\n",
     "row 3, column 'demo': empty; expected the name of the demonstration"),
    ("direction changes", "direction,t,alpha,alpha_dot\ncw,0,1,1\nccw,0.03,1,1\n",
     "row 3, column 'direction': 'ccw' differs from 'cw' in row 2"),
    ("bad quoting", 't,alpha,alpha_dot\n0,1,1\n0.03,"1"x,1\n', "row 3: not valid CSV"),
]  # fmt: skip


@pytest.mark.parametrize(("text", "message"), [m[1:] for m in MALFORMED],
                         ids=[m[0] for m in MALFORMED])  # fmt: skip
def test_malformed_csv_is_one_line_naming_row_and_column(tmp_path, config, text, message):
    path = _csv(tmp_path, text)
    with pytest.raises(DataFormatError) as exc:
        import_demos(path, config)
    text = str(exc.value)
    assert text.startswith(f"{path}: ") and "\n" not in text
    assert message in text, text


def test_non_utf8_csv_names_the_row(tmp_path, config):
    path = tmp_path / "latin1.csv"
    path.write_bytes(("t,alpha,alpha_dot\n" + _rows()).encode() + "0.15,\xe9,1\n".encode("latin-1"))
    with pytest.raises(DataFormatError, match="row 7: not UTF-8 text"):
        import_demos(path, config)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s.replace("0.2,3.0", "abc,3.0"), "row 4, column 'alpha': 'abc' is not a number"),
        (lambda s: s.replace("t,alpha,", "t,"), "row 1 (header): missing column 'alpha'"),
    ],
)
def test_cli_malformed_csv_exits_4_with_one_line(tmp_path, edit, message):
    path = _csv(tmp_path, edit("t,alpha,alpha_dot\n" + _rows()))
    cfg = tmp_path / "c.yaml"
    cfg.write_text("{}\n")
    out = tmp_path / "out.h5"
    r = subprocess.run([*MBI, "import", str(path), "-c", str(cfg), "-o", str(out)],
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 4 and "Traceback" not in r.stderr
    err = " ".join(r.stderr.split())  # rich may wrap a long line on a narrow terminal
    assert err.startswith("error: ") and message in err, r.stderr
    assert not out.exists()


def test_size_limits_and_special_files(tmp_path, config, monkeypatch):
    big = tmp_path / "big.csv"
    with open(big, "wb") as f:
        f.truncate(common.MAX_IMPORT_BYTES + 1)  # sparse: refused from its size alone
    with pytest.raises(DataFormatError, match="larger than the 512 MiB mbi imports"):
        import_demos(big, config)
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    with pytest.raises(DataFormatError, match="FIFO"):  # refused without opening: no hang
        import_demos(fifo, config)
    with pytest.raises(DataFormatError, match="no such file"):
        import_demos(tmp_path / "none.csv", config)
    monkeypatch.setattr(common, "MAX_IMPORT_ROWS", 4)
    with pytest.raises(DataFormatError, match="row 6: more than 4 samples"):
        import_demos(_csv(tmp_path, GOOD), config)


def test_unknown_suffix_and_format(tmp_path, config):
    with pytest.raises(InputError, match="cannot tell the format"):
        import_demos(tmp_path / "x.txt", config)
    with pytest.raises(InputError, match="HDF5"):
        import_demos(DEMOS, config)
    path = _csv(tmp_path, GOOD, name="log.txt")
    assert len(import_demos(path, config, fmt="csv").demos) == 1
    with pytest.raises(InputError, match="expected one of csv, npz, ros"):
        import_demos(path, config, fmt="xlsx")
    with pytest.raises(InputError, match=r"\.csv or \.npz"):
        export_demos(read_demos(DEMOS), tmp_path / "x.h5")


# -- NPZ ------------------------------------------------------------------------------------------


def _npz(tmp_path: Path, **arrays) -> Path:
    p = tmp_path / "demos.npz"
    np.savez(p, **arrays)
    return p


T5 = TS * np.arange(5)
S5 = np.column_stack([0.1 * np.arange(5), np.ones(5)])


def test_npz_columns_by_state_names_and_demo_labels(tmp_path, config):
    t = np.concatenate([T5, 100 + T5])
    state = np.concatenate([S5, S5])[:, ::-1]
    p = _npz(tmp_path, t=t, state=state, state_names=np.array(["alpha_dot", "alpha"]),
             demo=np.repeat([3, 7], 5), extra=np.zeros(2))  # fmt: skip
    notes: list[str] = []
    ds = import_demos(p, config, notes=notes)
    assert len(ds.demos) == 2
    assert np.array_equal(ds.demos[1].state, S5)
    assert np.allclose(ds.demos[1].t, T5, rtol=0, atol=1e-12)
    assert ds.demos[1].source == "import:demos.npz:7"
    assert notes == [f"{p}: ignored 'extra' (not an array mbi reads)"]


@pytest.mark.parametrize(
    ("arrays", "message"),
    [
        ({"state": S5}, "missing array 't'"),
        ({"t": T5}, "missing array 'state'"),
        ({"t": T5[:, None], "state": S5}, "array 't' has shape (5, 1), expected (n,)"),
        ({"t": T5, "state": S5[:4]}, "array 'state' has shape (4, 2), expected (5, 2)"),
        ({"t": T5, "state": np.ones((5, 3))}, "array 'state' has 3 columns, expected 2"),
        ({"t": np.array(["0", "1", "2"]), "state": S5},
         "array 't' has dtype <U1, expected numbers"),
        ({"t": T5, "state": S5, "state_names": np.array(["a", "alpha"])},
         "array 'state_names' lacks 'alpha_dot'"),
        ({"t": T5, "state": np.where(np.eye(5, 2) > 0, np.nan, S5)},
         "state[0, 0] (state 'alpha') is nan; expected finite numbers"),
        ({"t": T5[[0, 1, 1, 2, 3]], "state": S5}, "t[2] = "),
        ({"t": T5 * 1.01, "state": S5}, "t[1]: time step 0.0303 s differs from Ts = 0.03 s"),
        ({"t": T5, "state": S5, "demo": np.array([0, 0, 1, 1, 0])},
         "demo[4]: demonstration '0' appears again"),
        ({"t": T5, "state": S5, "demo": np.array([0, 0, 1, 1])},
         "array 'demo' has shape (4,), expected (5,)"),
        ({"t": T5, "state": S5, "demo": np.array([0, 0, 0, 0, 1])},
         "t[4] (demonstration '1'): 1 sample; expected at least 2"),
    ],
)  # fmt: skip
def test_malformed_npz(tmp_path, config, arrays, message):
    with pytest.raises(DataFormatError) as exc:
        import_demos(_npz(tmp_path, **arrays), config)
    assert message in str(exc.value) and "\n" not in str(exc.value), str(exc.value)


def test_npz_objects_and_pickles_are_refused(tmp_path, config):
    obj = np.empty(5, dtype=object)
    obj[:] = [0.0, 0.03, 0.06, 0.09, 0.12]
    with pytest.raises(DataFormatError, match=r"array 't' holds Python objects \(pickled data\)"):
        import_demos(_npz(tmp_path, t=obj, state=S5), config)
    p = tmp_path / "evil.npz"
    p.write_bytes(pickle.dumps({"t": T5, "state": S5}))
    with pytest.raises(DataFormatError, match="not an NPZ file"):
        import_demos(p, config)


def test_npz_header_claiming_more_than_it_holds_is_refused(tmp_path, config):
    p = tmp_path / "liar.npz"
    with zipfile.ZipFile(p, "w") as zf:
        buf = io.BytesIO()
        np.lib.format.write_array(buf, S5)
        zf.writestr("state.npy", buf.getvalue())
        head = io.BytesIO()
        np.lib.format.write_array_header_1_0(
            head, {"descr": "<f8", "fortran_order": False, "shape": (10**9,)}
        )
        zf.writestr("t.npy", b"\x93NUMPY\x01\x00" + head.getvalue()[8:] + b"\0" * 40)
    with pytest.raises(DataFormatError, match=r"array 't' declares shape \(1000000000,\)"):
        import_demos(p, config)


# -- ROS bags ---------------------------------------------------------------------------------

T0_NS = 1_700_000_000 * 10**9  # bags carry wall-clock stamps


def _alpha(t):  # a swing across +-pi: tests interpolation on the unwrapped angle
    return 2.5 + 2.0 * t + 0.5 * np.sin(2.0 * t)


def _alpha_dot(t):
    return 2.0 + 1.0 * np.cos(2.0 * t)


def _times(seed: int, duration: float, pause: tuple[float, float] | None = None) -> np.ndarray:
    """Irregular message times, s (steps of 5 to 20 ms), optionally with a pause."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.005, 0.02, int(duration / 0.005)))
    t = np.concatenate([[0.0], t[t < duration]])
    if pause is not None:
        t = t[(t < pause[0]) | (t > pause[1])]
    return t


def _write_bag(path: Path, kind: str, topics: dict[str, tuple[str, list]]) -> Path:
    """A bag with ``{topic: (msgtype, [(log time ns, message), ...])}`` (rosbags' writers)."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    store = _store(kind)
    if kind == "ros1":
        writer, serialize = Writer1(path), store.serialize_ros1
    else:
        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer, serialize = Writer2(path, version=9, storage_plugin=plugin), store.serialize_cdr
    with writer:
        for topic, (msgtype, messages) in topics.items():
            conn = writer.add_connection(topic, msgtype, typestore=store)
            for log_ns, msg in messages:
                writer.write(conn, int(log_ns), serialize(msg, msgtype))
    return path


def _store(kind: str):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if kind == "ros1" else Stores.ROS2_HUMBLE)


def _joint_states(kind: str, times: np.ndarray, delay_s: float = 0.004) -> tuple[str, list]:
    """JointState messages of the pendulum (published wrapped, as an encoder reads), the
    header stamp at ``times`` and the log time ``delay_s`` later."""
    store = _store(kind)
    JointState = store.types["sensor_msgs/msg/JointState"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    out = []
    for i, t in enumerate(times):
        ns = T0_NS + round(t * 1e9)
        head = {"stamp": Time(sec=ns // 10**9, nanosec=ns % 10**9), "frame_id": ""}
        if kind == "ros1":
            head["seq"] = i
        angle = (_alpha(t) + np.pi) % (2 * np.pi) - np.pi
        msg = JointState(
            header=Header(**head), name=["base", "pendulum"],
            position=np.array([0.0, angle]), velocity=np.array([0.0, _alpha_dot(t)]),
            effort=np.array([], dtype=float),
        )  # fmt: skip
        out.append((ns + round(delay_s * 1e9), msg))
    return "sensor_msgs/msg/JointState", out


def _check_trajectory(demo, start_s: float, tol: float = 1e-3, rate: float = 1.0) -> None:
    """States at multiples of Ts from ``start_s`` match the trajectory (interpolation error);
    ``rate``: how fast the clock of the demo's time runs against the trajectory's."""
    t = start_s + demo.t / rate
    assert np.array_equal(demo.t, TS * np.arange(demo.t.size))
    err = (demo.state[:, 0] - _alpha(t) + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(err).max() < tol
    assert np.abs(demo.state[:, 1] - _alpha_dot(t)).max() < tol
    assert np.all((demo.state[:, 0] >= -np.pi) & (demo.state[:, 0] < np.pi))


@pytest.fixture(scope="module")
def ros_config():
    return config_from_yaml_text(ROS_YAML, source="ros.yaml")


@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_ros_bag_resampled_to_ts_matches_the_trajectory(tmp_path, ros_config, kind):
    times = _times(seed=1, duration=3.0)
    name = "run.bag" if kind == "ros1" else "run"
    bag = _write_bag(tmp_path / name, kind, {"/joint_states": _joint_states(kind, times)})
    notes: list[str] = []
    ds = import_demos(bag, ros_config, notes=notes)
    (demo,) = ds.demos
    assert demo.t.size == math.floor(times[-1] / TS) + 1  # the span the messages cover
    _check_trajectory(demo, start_s=0.0)  # header stamps, not the 4 ms later log times
    assert demo.source == f"import:{name}"
    assert notes == [f"{bag}: 1 demonstration(s) from /joint_states, resampled to Ts = 0.03 s"]
    out = tmp_path / "demos.h5"
    pipeline.import_demos_file(bag, ros_config, out)  # and it is a valid demos file
    assert np.array_equal(read_demos(out).demos[0].state, demo.state)
    if kind == "sqlite3":  # the storage file alone reads the same
        (db3,) = bag.glob("*.db3")
        assert np.array_equal(import_demos(db3, ros_config).demos[0].state, demo.state)


def test_ros_two_topics_a_pause_and_log_times(tmp_path):
    times = _times(seed=2, duration=4.0, pause=(1.5, 2.5))
    store = _store("ros1")
    Float64 = store.types["std_msgs/msg/Float64"]
    rate_times = np.arange(0.1, 3.9, 0.011)  # another topic, another clock, no header
    rate = [(T0_NS + round(t * 1e9), Float64(data=_alpha_dot(t))) for t in rate_times]
    bag = _write_bag(tmp_path / "two.bag", "ros1", {
        "/joint_states": _joint_states("ros1", times, delay_s=0.0),
        "/rate": ("std_msgs/msg/Float64", rate),
    })  # fmt: skip
    cfg = config_from_yaml_text(
        "importer:\n  ros:\n    gap_s: 0.2\n    topics:\n"
        "      - {topic: /joint_states, fields: {alpha: 'position[1]'}}\n"
        "      - {topic: /rate, fields: {alpha_dot: data}}\n",
        source="two.yaml",
    )
    notes: list[str] = []
    first, second = import_demos(bag, cfg, notes=notes).demos  # split at the pause
    _check_trajectory(first, start_s=0.1)  # from where both topics have begun
    _check_trajectory(second, start_s=times[times > 2.5][0])
    assert (
        second.t.size
        == math.floor((min(times[-1], rate_times[-1]) - times[times > 2.5][0]) / TS) + 1
    )
    assert any("split at pauses longer than gap_s = 0.2 s" in n for n in notes)
    assert any("topic '/rate': no (or unset) header stamps; used log times" in n for n in notes)


def test_ros_stamp_log_uses_the_bags_times(tmp_path):
    times = _times(seed=3, duration=2.0)
    topic = _joint_states("ros1", times, delay_s=0.0)
    drift = [(T0_NS + round(1.02 * (ns - T0_NS)), msg) for ns, msg in topic[1]]  # 2 % fast
    bag = _write_bag(tmp_path / "drift.bag", "ros1", {"/joint_states": (topic[0], drift)})
    cfg = config_from_yaml_text(ROS_YAML + "    stamp: log\n", source="log.yaml")
    (demo,) = import_demos(bag, cfg).demos
    _check_trajectory(demo, start_s=0.0, rate=1.02)  # on the log times' clock
    (demo,) = import_demos(bag, config_from_yaml_text(ROS_YAML)).demos
    _check_trajectory(demo, start_s=0.0)  # auto: the header stamps


def test_ros_errors(tmp_path, ros_config, config):
    bag = _write_bag(tmp_path / "b.bag", "ros1",
                     {"/joint_states": _joint_states("ros1", _times(4, 1.0))})  # fmt: skip
    with pytest.raises(ConfigError, match="test.yaml: importer.ros: not set"):
        import_demos(bag, config)
    cfg = config_from_yaml_text(ROS_YAML.replace("/joint_states", "/js"), source="c.yaml")
    with pytest.raises(
        DataFormatError, match=r"no topic '/js' in the bag \(it has: /joint_states\)"
    ):
        import_demos(bag, cfg)
    cfg = config_from_yaml_text(ROS_YAML.replace("velocity[pendulum]", "velocity[5]"), "c.yaml")
    with pytest.raises(DataFormatError) as exc:
        import_demos(bag, cfg)
    assert str(exc.value) == (
        f"{bag}: topic '/joint_states' (sensor_msgs/msg/JointState), message 0: field "
        "'velocity[5]' (state 'alpha_dot'): index 5 out of range (the sequence has 2 items)"
    )
    cfg = config_from_yaml_text(ROS_YAML.replace("velocity[pendulum]", "effort.x"), "c.yaml")
    with pytest.raises(DataFormatError, match="field 'effort.x' .*: no field 'x' .*ndarray"):
        import_demos(bag, cfg)
    cfg = config_from_yaml_text(ROS_YAML.replace("position[pendulum]", "position[arm]"), "c.yaml")
    with pytest.raises(DataFormatError, match=r"no name 'arm' in the message's field 'name'"):
        import_demos(bag, cfg)
    cfg = config_from_yaml_text(ROS_YAML.replace("alpha_dot:", "omega:"), "c.yaml")
    with pytest.raises(ConfigError, match="'omega' is not a state name"):
        import_demos(bag, cfg)
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x07" * 200)
    with pytest.raises(DataFormatError, match="broken.bag: not a readable ROS bag"):
        import_demos(broken, ros_config)
    (tmp_path / "folder").mkdir()
    with pytest.raises(DataFormatError, match="folder/metadata.yaml: no such file"):
        import_demos(tmp_path / "folder", ros_config)


def test_ros_mapping_is_checked_with_the_config():
    with pytest.raises(ConfigError, match=r"c.yaml: importer.ros: topics: item 0: fields: alpha: "
                       r"'position\[' is not a field path"):  # fmt: skip
        config_from_yaml_text(
            "importer: {ros: {topics: [{topic: /a, fields: {alpha: 'position['}}]}}", "c.yaml"
        )
    with pytest.raises(ConfigError, match=r"importer.ros: stamp: expected one of auto, header"):
        config_from_yaml_text(ROS_YAML + "    stamp: now\n", "c.yaml")
    cfg = config_from_yaml_text(ROS_YAML, "c.yaml")
    assert config_from_yaml_text(cfg.to_yaml()).importer == cfg.importer
    hash(cfg)  # the mapping does not make the config unhashable
