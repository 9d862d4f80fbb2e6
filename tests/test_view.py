"""The live view in Rerun (``--view``) and ``mbi view``: recordings read back with the SDK."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mbi_cli.cli import _bare_view
from mbi_cli.config import load_config
from mbi_cli.core.episode import DEADLINE_MISS, EpisodeLog
from mbi_cli.imitation.loop import StepDetail
from mbi_cli.io.demos import read_demos
from mbi_cli.io.runs import RunLog, read_run, write_run

from .inproc import run_mbi
from .paths import ROOT

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

CONFIG = str(ROOT / "configs" / "pendulum.yaml")


_mbi = run_mbi


def _series(path: Path) -> dict[str, dict]:
    """Entity -> {"step"/"time": index values, "values": (rows, k) scalars or positions},
    the non-static rows of an .rrd file in the order of their ``step`` (or ``time``)."""
    rows: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        cols = {name: rb.column(name) for name in rb.schema.names}
        value = next(c for n, c in cols.items() if ":" in n)  # Scalars:scalars, ...:positions
        for i in range(rb.num_rows):
            step = cols["step"][i].as_py() if "step" in cols else None
            t = cols["time"][i].value / 1e9 if "time" in cols else None
            rows.setdefault(str(chunk.entity_path).lstrip("/"), []).append(
                (step if step is not None else t, t, value[i].as_py())
            )
    out = {}
    for entity, r in rows.items():
        r.sort(key=lambda x: x[0])
        out[entity] = {"time": np.array([x[1] for x in r]), "values": [x[2] for x in r]}
    return out


def test_run_with_view_saves_a_recording_of_every_step_and_mbi_view_replays_it(tmp_path, capsys):
    out, rrd = tmp_path / "run", tmp_path / "live.rrd"
    code, text, err = _mbi(
        capsys, "run", "-c", CONFIG, "-o", out, "--set", "run.episodes=2",
        "--set", "episode.duration_s=2.0", "--view", rrd,
    )  # fmt: skip
    assert code == 0, err
    assert f"view: {rrd}" in text
    run, ds = read_run(out / "run.h5"), read_demos(out / "demos.h5")
    live = _series(rrd)
    for name in ("alpha", "alpha_dot"):
        assert len(live[f"state/{name}"]["values"]) == run.n_steps == 2 * 67
    for name in ("input/u", "tracking_error", "memory_size", "deadline_misses"):
        assert len(live[name]["values"]) == run.n_steps
    assert not any(k.startswith(("link/", "world/")) for k in live)  # no link, no 3-D view
    for i, d in enumerate(ds.demos):
        got = np.array(live[f"demos/alpha/demo_{i}"]["values"])[:, 0]
        np.testing.assert_allclose(got, d.state[:, 0])
    # the live values are the run's: measured s_t+1 and desired R(s_t), episodes in a row
    state = np.concatenate([e.state[1:] for e in run.episodes])
    desired = np.concatenate([e.desired for e in run.episodes])
    got = np.array(live["state/alpha"]["values"])
    np.testing.assert_allclose(got[:, 0], state[:, 0])
    np.testing.assert_allclose(got[:, 1], desired[:, 0])
    np.testing.assert_allclose(live["state/alpha"]["time"], (np.arange(run.n_steps) + 1) * run.Ts)
    # an input acts from its step's start: one period before the state it led to
    np.testing.assert_allclose(live["input/u"]["time"], np.arange(run.n_steps) * run.Ts)
    u = np.concatenate([e.u for e in run.episodes])
    np.testing.assert_allclose(np.array(live["input/u"]["values"])[:, 0], u[:, 0])
    mem = np.concatenate([e.memory_size for e in run.episodes])
    # the memory as the step ends: an episode's last transition is learned after it
    got = np.array(live["memory_size"]["values"])[:, 0]
    assert (got <= mem).all() and (got == mem).sum() >= run.n_steps - 2

    replay = tmp_path / "replay.rrd"
    code, text, err = _mbi(capsys, "view", out / "run.h5", "--save", replay)
    assert code == 0, err
    assert text == f"run.h5: {run.n_steps} steps written to {replay}"
    again = _series(replay)
    assert set(again) == {k for k in live if not k.startswith("demos/")}
    last = np.cumsum([e.n_steps for e in run.episodes]) - 1  # where the memory differs
    for k in again:
        a, b = np.array(again[k]["values"]), np.array(live[k]["values"])
        if k == "memory_size":
            a, b = np.delete(a, last, axis=0), np.delete(b, last, axis=0)
        np.testing.assert_allclose(a, b)
        np.testing.assert_allclose(again[k]["time"], live[k]["time"])
    code, text, err = _mbi(capsys, "view", out / "run.h5", "--save", replay)
    assert code == 5 and "exists already" in err
    demos_rrd = tmp_path / "demos.rrd"
    code, text, err = _mbi(capsys, "view", out / "demos.h5", "--save", demos_rrd)
    assert code == 0 and text == f"demos.h5: 10 demonstrations written to {demos_rrd}"
    assert len(_series(demos_rrd)) == 2 * len(ds.demos)


def _arm_run(tmp_path: Path) -> Path:
    cfg = load_config("edro", [])
    rng = np.random.default_rng(0)
    n = 5
    state = rng.uniform(-0.5, 0.5, (n + 1, 6))
    flags = np.zeros(n, dtype=np.uint8)
    flags[[1, 3]] = DEADLINE_MISS
    ep = EpisodeLog(
        index=0, t=np.arange(n) * cfg.system.Ts, state=state, desired=state[1:] + 0.01,
        u=rng.uniform(-1, 1, (n, 3)), step_time=np.full(n, 1e-4), flags=flags,
        memory_size=np.arange(n) + 1, extras={"lost": np.array([0.0, 1, 0, 2, 0])},
    )  # fmt: skip
    path = tmp_path / "arm.h5"
    write_run(path, RunLog.from_config(cfg, [ep]))
    return path


def test_an_arm_run_log_is_shown_in_3d_with_its_link_faults_and_deadline_misses(tmp_path, capsys):
    from mbi_cli.plants.edro.sim import elbow_position, end_effector

    path = _arm_run(tmp_path)
    rrd = tmp_path / "arm.rrd"
    assert _mbi(capsys, "view", path, "--save", rrd)[0] == 0
    got = _series(rrd)
    ep = read_run(path).episodes[0]
    cfg = load_config("edro", [])
    q = ep.state[1:, 0::2]
    ee = np.array(got["world/measured/end_effector"]["values"]).reshape(-1, 3)
    np.testing.assert_allclose(ee, end_effector(q, cfg.plant.params), rtol=1e-6)
    arm = np.array(got["world/measured/arm"]["values"])  # (steps, 1 strip, 4 points, 3)
    np.testing.assert_allclose(arm[:, 0, 2], elbow_position(q, cfg.plant.params), rtol=1e-6)
    desired = np.array(got["world/desired/end_effector"]["values"]).reshape(-1, 3)
    np.testing.assert_allclose(desired, end_effector(ep.desired[:, 0::2], cfg.plant.params),
                               rtol=1e-6)  # fmt: skip
    assert np.array(got["deadline_misses"]["values"])[:, 0].tolist() == [0, 1, 1, 2, 2]
    assert np.array(got["link/lost"]["values"])[:, 0].tolist() == [0, 1, 1, 3, 3]
    assert len(got["input/u_alpha"]["values"]) == 5


def test_the_live_view_counts_what_the_plant_reports_per_step(tmp_path):
    from mbi_cli.view import open_view

    cfg = load_config("edro", [])
    view = open_view(cfg, tmp_path / "live.rrd")
    s = np.zeros(6)
    infos = [{"lost": 1, "rtt_s": 0.002}, {}, {"corrupt": 2, "lost": 0}, {"rtt_s": 0.004}]
    for k, info in enumerate(infos):
        flags = DEADLINE_MISS if k == 1 else 0
        view(k // 2, (k % 2 + 1) * 0.05, 0.1, k, StepDetail(s, s, np.zeros(3), s, flags, info))
    path, problem = view.close()
    assert problem is None and path == tmp_path / "live.rrd"
    got = _series(path)
    assert np.array(got["link/lost"]["values"])[:, 0].tolist() == [1, 1, 1, 1]
    assert np.array(got["link/corrupt"]["values"])[:, 0].tolist() == [0, 0, 2, 2]
    rtt = np.array(got["link/rtt_s"]["values"])[:, 0]
    assert rtt[0] == 0.002 and np.isnan(rtt[1]) and rtt[3] == 0.004
    assert np.array(got["deadline_misses"]["values"])[:, 0].tolist() == [0, 1, 1, 1]
    # episodes follow one another on the time line: 0.05, 0.10 | 0.15, 0.20
    np.testing.assert_allclose(got["memory_size"]["time"], [0.05, 0.1, 0.15, 0.2])
    assert not list(tmp_path.glob(".*.tmp"))


def test_bare_view_opens_a_viewer_and_a_view_file_must_be_rrd():
    assert _bare_view(["run", "--view", "-c", "x"]) == ["run", "--view=", "-c", "x"]
    assert _bare_view(["run", "-c", "x", "--view"]) == ["run", "-c", "x", "--view="]
    assert _bare_view(["run", "--view", "a.RRD"]) == ["run", "--view", "a.RRD"]
    assert _bare_view(["run", "--", "--view"]) == ["run", "--", "--view"]


def test_view_without_a_display_or_of_another_kind_of_file_says_what_to_do(
    tmp_path, capsys, monkeypatch
):
    path = _arm_run(tmp_path)
    if sys.platform.startswith("linux"):
        monkeypatch.delenv("DISPLAY", raising=False)
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        code, _, err = _mbi(capsys, "view", path)
        assert code == 2 and "no display" in err and "--view FILE.rrd" in err
    code, _, err = _mbi(capsys, "view", path, "--save", tmp_path / "x.png")
    assert code == 2 and "an .rrd file" in err
    ref = tmp_path / "ref.h5"
    from mbi_cli.llr import LLR

    model = LLR(n_inputs=1, n_outputs=1, k=1)
    model.learn(np.zeros(1), np.zeros(1))
    model.save(ref, kind="reference")
    code, _, err = _mbi(capsys, "view", ref, "--save", tmp_path / "r.rrd")
    assert code == 4 and "not 'reference' files" in err
    assert not (tmp_path / "r.rrd").exists()


def test_rerun_is_optional_importing_mbi_does_not_import_it_and_its_absence_is_one_line(
    tmp_path,
):
    path = _arm_run(tmp_path)
    code = (
        "import sys\n"
        "import mbi_cli, mbi_cli.cli, mbi_cli.pipeline, mbi_cli.view\n"
        "assert 'rerun' not in sys.modules, 'rerun imported'\n"
        "sys.modules['rerun'] = None  # as if not installed: import rerun fails\n"
        "from mbi_cli.cli import main\n"
        f"main(['view', {str(path)!r}, '--save', {str(tmp_path / 'x.rrd')!r}])\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        "error: the view needs the Rerun SDK, which is not installed: pip install 'mbi-cli[view]'"
    ]
