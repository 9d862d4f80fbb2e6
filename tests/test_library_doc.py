"""docs/library.md's examples run as written: a custom plant driven end to end (and its plant
passes check_plant), an import format, a metric and a serial protocol, each added by one file
given to ``mbi --plugin``."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbi_cli.io.demos import packaged_demos, read_demos
from mbi_cli.io.runs import read_run

from .paths import ROOT

DOC = ROOT / "docs" / "library.md"


def _blocks() -> list[str]:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) == 6, (
        "docs/library.md should hold the plant example, the check of its plant, a teacher "
        "section, an import format, a metric and a serial protocol"
    )
    return blocks


def _example() -> str:
    return _blocks()[0]


def test_the_example_is_at_most_30_lines():
    code = [ln for ln in _example().splitlines() if ln.strip()]
    assert len(code) <= 30, len(code)


def test_the_example_runs_and_imitates_and_its_plant_passes_the_check(tmp_path):
    example, check = _blocks()[:2]
    assert "check_plant(Rail(cfg), cfg)" in check
    code = example + check + "\nprint('checked')\n"
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    *_, rate, checked = r.stdout.strip().splitlines()
    assert float(rate) >= 0.8 and checked == "checked"  # check_plant raised nothing
    assert (tmp_path / "runs" / "rail" / "run.h5").is_file()


def test_the_teacher_section_example_is_validated_like_every_key(tmp_path):
    registration = _example().split("cfg = config_from_yaml_text")[0]
    code = (
        registration
        + _blocks()[2]
        + """
from mbi_cli.core.registry import get
from mbi_cli.errors import ConfigError
register(dataclasses.replace(get("rail"), teacher_section=RailTeacher), replace=True)
cfg = config_from_yaml_text("{plant: {type: rail}, teacher: {n_demos: 3, seed: 1}}")
print(cfg.teacher.n_demos, cfg.teacher.seed, cfg.teacher.duration_s)
try:
    config_from_yaml_text("{plant: {type: rail}, teacher: {n_demos: 0}}")
except ConfigError as exc:
    print(exc)
"""
    )
    r = subprocess.run([sys.executable, "-c", "import dataclasses\n" + code], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    values, refusal = r.stdout.strip().splitlines()[-2:]
    assert values == "3 1 2.0"
    assert "teacher.n_demos" in refusal


def _table_fields(heading: str) -> list[str]:
    """The first column of the table after ``heading`` in docs/library.md."""
    text = DOC.read_text().split(heading, 1)[1]
    rows = re.findall(r"^\| `(\w+)` \|", text.split("\n\n**", 1)[0], flags=re.M)
    assert rows, heading
    return rows


def test_the_api_tables_list_every_field_of_demo_and_plant_spec():
    import dataclasses

    from mbi_cli.core.demo import Demo
    from mbi_cli.core.registry import PlantSpec

    assert _table_fields("**`Demo(") == [f.name for f in dataclasses.fields(Demo)]
    assert _table_fields("**`PlantSpec(") == [f.name for f in dataclasses.fields(PlantSpec)]


def _mbi(cwd: Path, *argv: str) -> subprocess.CompletedProcess:
    """``mbi ARGV`` in a process of its own: the plugin's registration stays in it."""
    code = "from mbi_cli.launch import main; main()"
    return subprocess.run([sys.executable, "-c", code, *map(str, argv)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def test_the_import_format_example_reads_a_log_back_exactly(tmp_path):
    (tmp_path / "jsonl_format.py").write_text(_blocks()[3])
    demo = read_demos(packaged_demos()["pendulum"]).demos[0]
    with open(tmp_path / "log.jsonl", "w") as f:  # a logger's own clock: starts at 12.5 s
        for t, (alpha, alpha_dot) in zip(demo.t.tolist(), demo.state.tolist(), strict=True):
            f.write(json.dumps({"t": 12.5 + t, "alpha": alpha, "alpha_dot": alpha_dot}) + "\n")
    r = _mbi(tmp_path, "--plugin", "jsonl_format.py", "import", "log.jsonl", "-c", "pendulum",
             "--out", "demos.h5")  # fmt: skip
    assert r.returncode == 0, r.stderr
    got = read_demos(tmp_path / "demos.h5").demos
    assert len(got) == 1
    np.testing.assert_array_equal(got[0].state, demo.state)  # states bit for bit
    np.testing.assert_allclose(got[0].t, demo.t, rtol=0, atol=1e-12)  # 12.5 + t - 12.5
    r = _mbi(tmp_path, "import", "log.jsonl", "-c", "pendulum", "--out", "again.h5")
    assert r.returncode == 2 and "cannot tell the format" in r.stderr  # no plugin, no format


@pytest.mark.slow
def test_the_metric_example_is_in_the_evaluation_and_the_sweep(tmp_path):
    (tmp_path / "effort.py").write_text(_blocks()[4])
    r = _mbi(tmp_path, "--plugin", "effort.py", "run", "-c", "pendulum", "-n", "2", "--seed",
             "4", "-o", "out")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "metrics: input_effort " in " ".join(r.stdout.split()) and "V^2 s" in r.stdout
    evaluation = json.loads((tmp_path / "out" / "evaluation.json").read_text())
    run = read_run(tmp_path / "out" / "run.h5")
    by_hand = [float(np.dot(ep.u.ravel(), ep.u.ravel()) * run.Ts) for ep in run.episodes]
    got = [row["input_effort"] for row in evaluation["episodes"]]
    assert got == pytest.approx(by_hand, rel=1e-12) and min(by_hand) > 0
    assert evaluation["summary"]["input_effort"] == pytest.approx(np.mean(by_hand), rel=1e-12)
    # the sweep's workers import the plugin too: a column of the table, summarised per point
    r = _mbi(tmp_path, "--plugin", "effort.py", "sweep", "-c", "pendulum", "--grid",
             "inverse.k=8,10", "--seeds", "0-1", "--set", "run.episodes=1", "--out", "sw",
             "--workers", "2")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert "input_effort" in r.stdout
    from mbi_cli.sweep import read_table

    table, summary = read_table(tmp_path / "sw" / "sweep.h5")
    assert len(table["input_effort"]) == 4 and np.all(np.isfinite(table["input_effort"]))
    assert len(summary["input_effort.mean"]) == 2  # one per grid point
    assert np.all(np.isfinite(summary["input_effort.mean"]))


def test_the_protocol_example_serves_the_simulator_exactly_over_a_pty(tmp_path):
    (tmp_path / "ascii_protocol.py").write_text(_blocks()[5])
    # host and device in one process of their own, over a real pseudo-terminal: the states
    # that come back are the simulator's, stepped directly from the same start, bit for bit
    check = """
import sys, numpy as np
from mbi_cli.config import config_from_yaml_text
from mbi_cli.errors import ConfigError
try:
    config_from_yaml_text("serial: {protocol: ascii}")
    sys.exit("the config took an unknown protocol")
except ConfigError as exc:
    assert "expected one of auto, mbi-line, edro-legacy" in str(exc), exc
sys.path.insert(0, ".")
import ascii_protocol  # registers it
cfg = config_from_yaml_text("serial: {protocol: ascii}")
from mbi_cli.hardware import Emulator, Layout, SerialPlant
from mbi_cli.plants import Pendulum
u = np.r_[np.full(20, 3.0), np.full(20, -3.0), np.linspace(-1, 1, 20)]
direct = Pendulum(Ts=0.02)
s, _ = direct.reset()
want = [s] + [direct.step(v)[0] for v in u]
with Emulator(Pendulum(Ts=0.02), protocol="ascii") as emu:
    with SerialPlant(emu.path, Layout.from_plant(direct), protocol="ascii") as plant:
        s, info = plant.reset()
        got = [s] + [plant.step(v)[0] for v in u]
        rtt = [plant.step(0.0)[1]["rtt_s"] for _ in range(3)]
np.testing.assert_array_equal(np.array(got), np.array(want))
assert all(0 < r < 0.5 for r in rtt) and emu.counters.commands_received == 64, emu.counters
print("served", len(got), "states")
"""
    r = subprocess.run([sys.executable, "-c", check], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "served 61 states"
