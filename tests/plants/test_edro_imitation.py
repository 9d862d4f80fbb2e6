"""The EdRo arm end to end (paper, Section V-B): imitation, no-extrapolation safety, an
unexpected obstacle against a trajectory tracker, reuse of the inverse model, bad input."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.config import load_config
from mbi_cli.errors import ConfigError, DataFormatError

ARM = "configs/edro.yaml"
OBSTACLE = "configs/edro-obstacle.yaml"


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    """Demos, reference and a learned inverse model on the tilted loop (8 episodes)."""
    out = tmp_path_factory.mktemp("edro")
    cfg = load_config(ARM)
    demos, ref, inv, run = (out / f"{n}.h5" for n in ("demos", "ref", "inv", "run"))
    pipeline.record(cfg, demos)
    pipeline.fit_reference(demos, cfg, ref)
    pipeline.imitate_files(cfg, ref, inv, run, episodes=8, demos_path=demos)
    return out, demos, ref, inv, run


@pytest.mark.slow
def test_imitated_path_follows_the_demonstration(learned):
    out, demos, *_, run = learned
    result, plots = pipeline.evaluate(run, out / "plots", demos)
    s = result["summary"]
    assert s["ee_path_mean_m"] <= 0.02 and s["ee_path_p95_m"] <= 0.05
    assert 0.8 <= s["period_ratio"] <= 1.2
    assert s["ee_coverage"] >= 0.9  # the whole loop, not a part of it
    rows = result["arm"]["episodes"]
    assert all(isinstance(r["success"], bool) for r in rows)
    assert [r["success"] for r in rows] == [r["success"] for r in result["episodes"]]
    assert set(s["tracking_rmse"]) == {"alpha", "alpha_dot", "delta", "delta_dot", "phi",
                                       "phi_dot"}  # fmt: skip
    assert {p.name for p in plots} >= {"arm_joints.png", "arm_paths.png"}


@pytest.mark.slow
def test_without_the_guard_the_circle_grows_beyond_the_demonstration(tmp_path):
    sizes = {}
    for guard in ("true", "false"):
        cfg = load_config(ARM, ["teacher.path.kind=circle", f"reference.guard={guard}"])
        d, r, i, run = (tmp_path / f"{guard}-{n}.h5" for n in ("d", "r", "i", "run"))
        pipeline.record(cfg, d)
        pipeline.fit_reference(d, cfg, r)
        pipeline.imitate_files(cfg, r, i, run, episodes=6, demos_path=d)
        sizes[guard] = pipeline.evaluate(run, None, d)[0]["arm"]["episodes"][1:]  # after bootstrap
    on, off = sizes["true"], sizes["false"]
    # guard on: within the demonstrations; off: it leaves them, the circle's size drifts
    inside = max(e["max_state_distance"] for e in on)
    outside = min(e["max_state_distance"] for e in off)
    assert max(e["ee_extent_ratio"] for e in on) < 1.15
    assert inside < 1.0
    assert max(e["ee_extent_ratio"] for e in off) > 1.5
    # every episode without the guard leaves the demonstrations far further than any with it
    # (measured: at least 2.4 against at most 0.27 at reference.ridge auto = 0.03; 4.7 against
    # 0.37 at 0.1; > 5 at 1e-12)
    assert outside > 4 * inside, (outside, inside)
    assert outside > 1.5, outside


@pytest.mark.slow
def test_obstacle_imitation_presses_less_than_the_tracker_and_keeps_moving(learned, tmp_path):
    """Over three seeds of learning on the loop (the fixture's and two more): against the box
    the imitation presses with less than 0.7 of the tracker's mean force on each, with less
    impulse in all, and moves on from the collision. (Measured, the loop at ridge auto = 0.03
    and the obstacle config's 1e-12: mean 9.0 / 3.1 / 2.4 N against the tracker's 14.9 N,
    impulse 23 against 40 N s in all; on one seed alone the impulse can exceed the
    tracker's: seed 0, 20.8 against 13.4 N s, as the arm keeps pushing along the box.)"""
    _, demos, ref0, inv0, _ = learned
    rows = []
    for seed in (0, 1, 2):
        sd = [f"run.seed={seed}", f"inverse.bootstrap.seed={seed}"]
        ref, inv = ref0, inv0
        if seed:
            ref, inv = tmp_path / f"ref{seed}.h5", tmp_path / f"inv{seed}.h5"
            cfg = load_config(ARM, sd)
            pipeline.fit_reference(demos, cfg, ref)
            pipeline.imitate_files(cfg, ref, inv, tmp_path / f"run{seed}.h5", episodes=8,
                                   demos_path=demos)  # fmt: skip
        cfg = load_config(OBSTACLE, sd)
        row = {}
        for ctl in ("mbi", "tracking"):
            run = tmp_path / f"{ctl}{seed}.h5"
            pipeline.imitate_files(cfg, ref, tmp_path / f"{ctl}{seed}-inv.h5", run,
                                   inverse_path=inv, episodes=1, controller=ctl,
                                   demos_path=demos)  # fmt: skip
            row[ctl] = pipeline.evaluate(run, None, demos)[0]["arm"]["episodes"][0]
        rows.append(row)
    for row in rows:
        mbi, tracker = row["mbi"], row["tracking"]
        assert tracker["contact_time_s"] > 0 and mbi["contact_time_s"] > 0  # both hit the box
        assert mbi["contact_mean_n"] < 0.7 * tracker["contact_mean_n"]
        assert mbi["travel_after_contact_m"] > 0.2  # it moves on from the collision state

    def impulse(r: dict) -> float:
        return r["contact_time_s"] * r["contact_mean_n"]

    assert sum(impulse(r["mbi"]) for r in rows) < sum(impulse(r["tracking"]) for r in rows)


@pytest.mark.slow
def test_a_reused_inverse_model_beats_a_fresh_one_on_a_new_path(learned, tmp_path):
    _, _, _, inv, _ = learned
    cfg = load_config(ARM, ["teacher.path.kind=circle"])
    d, r = tmp_path / "d.h5", tmp_path / "r.h5"
    pipeline.record(cfg, d)
    pipeline.fit_reference(d, cfg, r)
    err = {}
    for label, start in (("reused", inv), ("fresh", None)):
        run = tmp_path / f"{label}.h5"
        pipeline.imitate_files(cfg, r, tmp_path / f"{label}-inv.h5", run, inverse_path=start,
                               episodes=1, seed=3)  # fmt: skip
        rmse = pipeline.evaluate(run, None, d)[0]["summary"]["tracking_rmse"]
        err[label] = np.sqrt(np.mean(np.square(list(rmse.values()))))
    assert err["reused"] < 0.5 * err["fresh"]


def test_bad_arm_inputs_are_refused(tmp_path, learned):
    _, demos, ref, *_ = learned
    cfg = load_config(ARM)
    pend = load_config("configs/pendulum.yaml")
    pd, pr = tmp_path / "pd.h5", tmp_path / "pr.h5"
    pipeline.record(pend, pd)
    pipeline.fit_reference(pd, pend, pr)
    with pytest.raises(DataFormatError, match=r"maps 2 -> 2.*state has 6"):
        pipeline.imitate_files(cfg, pr, tmp_path / "i.h5", tmp_path / "r.h5", episodes=1)
    with pytest.raises(DataFormatError, match="demonstrations have states"):
        pipeline.fit_reference(pd, cfg, tmp_path / "x.h5")
    with pytest.raises(ConfigError, match="obstacle"):
        load_config(OBSTACLE, ["plant.obstacles=[{center: [3.0, 0.0, 0.3], "
                               "half_size: [0.04, 0.02, 0.04], appear_at_s: 5.0}]"])  # fmt: skip
    bent = tmp_path / "bent.h5"
    bent.write_bytes(demos.read_bytes())
    with h5py.File(bent, "a") as f:
        f["demos/demo_000/state"][40, 2] = 2.9  # the shoulder far past its limit
    with pytest.raises(DataFormatError, match=r"bent.h5.*demo_000.*delta"):
        pipeline.fit_reference(bent, cfg, tmp_path / "y.h5")


def test_the_learning_curve_shows_what_an_arm_episode_is_judged_by(learned, tmp_path):
    # before: "time to success" of a periodic task (0 s for successes, 0.05 s for failures)
    from PIL import Image

    from mbi_cli.plants.edro.metrics import JUDGED_BY

    _, demos, _, _, run = learned
    result, plots = pipeline.evaluate(run, tmp_path, demos)
    keys = [q["key"] for q in JUDGED_BY]
    assert [q["key"] for q in result["summary"]["success_judged_by"]] == keys
    for row, arm in zip(result["episodes"], result["arm"]["episodes"], strict=True):
        assert row["judged"] == {k: arm[k] for k in keys}
        assert row["success"] == arm["success"]
    curve = next(p for p in plots if p.name == "learning_curve.png")
    # one RMSE panel per state (6) and one per judged quantity (4): 2.2 in each at 120 dpi
    assert Image.open(curve).size[1] == round((2.2 * (6 + len(keys)) + 0.6) * 120)
