"""Demonstration conditioning (``reference.preprocess``): noise estimates, the RTS smoother on
position/velocity chains across the +-pi seam, the config section, the report of
``fit-reference`` and the warning for a start the reference model would hold still."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mbi_cli import pipeline
from mbi_cli.cli import main
from mbi_cli.config import config_from_yaml_text, load_config
from mbi_cli.core.angles import wrap_angle, wrapped_diff
from mbi_cli.core.demo import Demo
from mbi_cli.errors import ConfigError, InputError
from mbi_cli.imitation.models import fit_reference, leave_one_demo_out
from mbi_cli.imitation.preprocess import (
    chains_of,
    condition_demos,
    condition_states,
    velocity_pairs,
)
from mbi_cli.io.demos import DemoSet, write_demos
from mbi_cli.llr import LLR
from mbi_cli.plants import record_demos

from ..paths import ROOT

CONFIG = str(ROOT / "configs" / "pendulum.yaml")
TS = 0.03
PAIR = chains_of(["x", "x_dot"], [True, False])


def smooth_motion(n: int = 300, Ts: float = TS) -> np.ndarray:
    """A known smooth motion that winds through the +-pi seam twice: (n, 2) [angle, rate]."""
    t = Ts * np.arange(n)
    p = 2.6 + 1.2 * t + 0.8 * np.sin(3.0 * t)  # rad: crosses pi at ~0.3 s and ~3.7 s
    v = 1.2 + 2.4 * np.cos(3.0 * t)  # rad/s
    return np.column_stack([p, v])


def noisy(truth: np.ndarray, std, seed: int = 0) -> np.ndarray:
    """``truth`` (angle unwrapped) plus Gaussian noise, the angle wrapped into [-pi, pi)."""
    rng = np.random.default_rng(seed)
    z = truth + rng.standard_normal(truth.shape) * np.asarray(std)
    z[:, 0] = wrap_angle(z[:, 0])
    return z


def rms_error(x: np.ndarray, truth: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(wrapped_diff(x, truth, np.array([True, False])) ** 2, axis=0))


def test_the_smoother_recovers_a_known_motion_better_than_the_raw_samples_across_the_seam():
    truth = smooth_motion()
    z = noisy(truth, (0.01, 0.2))
    out, info = condition_states(z, TS, PAIR)
    raw, smoothed = rms_error(z, truth), rms_error(out, truth)
    assert np.all(smoothed < 0.6 * raw), (raw, smoothed)
    # wrapped back into [-pi, pi), and no 2 pi jumps left where the seam was crossed
    assert np.all(out[:, 0] >= -math.pi) and np.all(out[:, 0] < math.pi)
    assert np.max(np.abs(wrapped_diff(out, truth, np.array([True, False]))[:, 0])) < 0.05
    crossings = np.flatnonzero(np.abs(np.diff(z[:, 0])) > math.pi)
    assert len(crossings) >= 2  # the test data do cross the seam
    assert info.change_rms[0] < 0.02 and info.change_rms[1] < 0.3


def test_positions_and_velocities_come_out_consistent():
    truth = smooth_motion()
    out, _ = condition_states(noisy(truth, (0.01, 0.2), seed=1), TS, PAIR)
    steps = wrapped_diff(out[1:, :1], out[:-1, :1], np.array([True]))[:, 0]
    trapezoid = TS * (out[1:, 1] + out[:-1, 1]) / 2
    raw = noisy(truth, (0.01, 0.2), seed=1)
    raw_steps = wrapped_diff(raw[1:, :1], raw[:-1, :1], np.array([True]))[:, 0]
    raw_gap = np.std(raw_steps - TS * (raw[1:, 1] + raw[:-1, 1]) / 2)
    assert np.std(steps - trapezoid) < 0.1 * raw_gap


@pytest.mark.parametrize("std", [(0.01, 0.2), (0.02, 0.5)])
def test_the_noise_estimate_is_close_to_the_true_noise(std):
    # the pendulum teacher's demonstrations through the plant's noisy sensor
    cfg = load_config(CONFIG, ["teacher.seed=7", f"plant.sensor.noise_std=[{std[0]}, {std[1]}]"])
    _, rep = condition_demos(record_demos(cfg), cfg)
    table = rep.noise_table()  # (10 demos of 67 samples, 2)
    median = np.median(table, axis=0)
    assert abs(median[0] / std[0] - 1) < 0.1  # the angle's noise shows everywhere
    # the velocity's mostly where the pendulum rests (half of each demo): looser, and low
    assert 0.7 < median[1] / std[1] < 1.1
    assert np.all(table[:, 0] / std[0] > 0.7) and np.all(table[:, 0] / std[0] < 1.4)


def test_the_noise_estimate_of_a_slow_smooth_motion():
    truth = smooth_motion(400)
    for std in ((0.01, 0.2), (0.005, 0.05)):
        _, info = condition_states(noisy(truth, std, seed=3), TS, PAIR)
        assert abs(info.noise_std[0] / std[0] - 1) < 0.15
        # documented bias: the model's white acceleration takes up to ~1/3 of the velocity
        # noise of a motion that changes little within a period
        assert 0.6 < info.noise_std[1] / std[1] < 1.1


def test_exact_samples_are_left_unchanged():
    truth = smooth_motion()
    z = truth.copy()
    z[:, 0] = wrap_angle(z[:, 0])
    out, info = condition_states(z, TS, PAIR)
    np.testing.assert_array_equal(out, z)
    np.testing.assert_array_equal(info.noise_std, [0.0, 0.0])


def test_a_position_without_velocity_is_smoothed_alone():
    t = TS * np.arange(300)
    truth = np.column_stack([np.sin(2.0 * t) + 0.3 * t])
    z = truth + np.random.default_rng(4).standard_normal(truth.shape) * 0.02
    out, info = condition_states(z, TS, chains_of(["y"], [False]))
    assert np.sqrt(np.mean((out - truth) ** 2)) < 0.6 * np.sqrt(np.mean((z - truth) ** 2))
    assert 0.015 < info.noise_std[0] < 0.025


def test_explicit_settings_are_used_as_given():
    truth = smooth_motion()
    z = noisy(truth, (0.01, 0.2), seed=5)
    light, _ = condition_states(z, TS, PAIR, noise_std=(0.01, 0.2), accel_std={0: 1e4})
    heavy, info = condition_states(z, TS, PAIR, noise_std=(0.01, 0.2), accel_std={0: 5.0})
    assert rms_error(heavy, z)[1] > rms_error(light, z)[1]  # smaller accel_std smooths more
    assert info.accel_std.tolist() == [5.0, 5.0] and not np.any(info.noise_std != [0.01, 0.2])
    with pytest.raises(InputError, match="accel_std"):
        condition_states(z, TS, PAIR, noise_std=(0.01, 0.2), accel_std={})


def test_velocity_pairs_by_name_by_mapping_and_errors():
    names = ["alpha", "alpha_dot", "delta", "delta_dot", "grip"]
    assert velocity_pairs(names, None) == {1: 0, 3: 2}
    assert velocity_pairs(names, {"grip": "delta"}) == {4: 2}
    assert velocity_pairs(names, {}) == {}
    chains = chains_of(names, [True, False, True, False, False])
    assert [c.dims for c in chains] == [(0, 1), (2, 3), (4,)]
    assert [c.periodic for c in chains] == [True, True, False]
    with pytest.raises(InputError, match="'beta' is not a state"):
        velocity_pairs(names, {"beta": "alpha"})
    with pytest.raises(InputError, match="two velocities"):
        velocity_pairs(names, {"alpha_dot": "alpha", "grip": "alpha"})
    with pytest.raises(InputError, match="periodic"):
        chains_of(["a", "b"], [True, True], {"b": "a"})


def test_config_section_defaults_yaml_off_and_explicit_checks(tmp_path):
    cfg = load_config(CONFIG)
    assert cfg.reference.preprocess.mode == "auto"
    assert config_from_yaml_text(cfg.to_yaml()) == cfg
    # YAML 1.1 reads a bare off as false: it means off
    off = config_from_yaml_text("reference:\n  preprocess:\n    mode: off\n")
    assert off.reference.preprocess.mode == "off"
    assert config_from_yaml_text(off.to_yaml()).reference.preprocess.mode == "off"
    none = config_from_yaml_text("reference:\n  preprocess:\n    velocity_of: {}\n")
    assert none.reference.preprocess.velocity_of == ()
    bad = tmp_path / "bad.yaml"
    bad.write_text("reference:\n  preprocess:\n    mode: explicit\n    noise_std: [0.01, 0.2]\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: reference.preprocess.accel_std: required"):
        load_config(bad)
    with pytest.raises(ConfigError, match=r"preprocess.noise_std: expected 2 values"):
        load_config(CONFIG, ["reference.preprocess.noise_std=[0.1]"])
    with pytest.raises(ConfigError, match=r"preprocess.velocity_of: 'theta' is not a state"):
        load_config(CONFIG, ["reference.preprocess.velocity_of.alpha_dot=theta"])


def _mbi(*argv: str) -> int:
    """Run ``mbi`` as the console script does; return its exit code."""
    try:
        main([str(a) for a in argv])
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def _demo(state: np.ndarray) -> Demo:
    return Demo(t=TS * np.arange(len(state)), state=state, direction="", source="test")


def test_condition_demos_off_keeps_the_demos_and_auto_reports_each():
    cfg = load_config(CONFIG)
    truth = smooth_motion(100)
    demos = [_demo(noisy(truth, (0.01, 0.2), seed=s)) for s in range(3)]
    same, rep = condition_demos(demos, load_config(CONFIG, ["reference.preprocess.mode=off"]))
    assert rep.mode == "off" and same[0] is demos[0] and rep.noise_table() is None
    out, rep = condition_demos(demos, cfg)
    assert rep.chains == [("alpha", "alpha_dot")] and rep.noise_table().shape == (3, 2)
    assert not np.array_equal(out[0].state, demos[0].state)
    assert rep.as_dict(cfg.system.state_names)["demos"][0]["noise_std"].keys() == {
        "alpha",
        "alpha_dot",
    }


def _demo_file(path: Path, demos: list[Demo]) -> Path:
    write_demos(path, DemoSet.from_config(demos, load_config(CONFIG), source=str(path)))
    return path


def test_fit_reference_reports_noise_both_errors_and_stores_the_setting(tmp_path, capsys):
    truth = smooth_motion(80)
    demos = [_demo(noisy(truth, (0.01, 0.2), seed=s)) for s in range(4)]
    path = _demo_file(tmp_path / "demos.h5", demos)
    rep = pipeline.fit_reference(path, load_config(CONFIG), tmp_path / "ref.h5")
    assert rep.conditioning.mode == "auto" and rep.loo_rmse_raw is not None
    assert rep.loo_rmse["alpha"] < rep.loo_rmse_raw["alpha"]  # smoothed demos agree better
    assert not rep.warnings
    stored = LLR.load(tmp_path / "ref.h5")
    assert np.abs(stored.inputs[:50] - demos[0].state[:50]).max() > 1e-3  # the smoothed states

    assert _mbi("fit-reference", path, "-c", CONFIG, "--out", tmp_path / "r2.h5") == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "reference.preprocess.mode: auto" in out and "alpha (rad), alpha_dot (rad/s)" in out
    assert "demo 3:" in out and "conditioned" in out and "as recorded" in out


def test_a_reference_that_holds_a_demonstration_start_still_is_warned_about(tmp_path, capsys):
    # a rig left at rest for the first 20 samples before the hand moves it: R(s_0) = 0
    start = np.array([-math.pi, 0.0])

    def still_then(rate: float) -> np.ndarray:
        moving = np.column_stack([wrap_angle(-math.pi + rate * np.arange(1, 41) ** 1.5),
                                  np.zeros(40)])  # fmt: skip
        moving[:, 1] = np.gradient(np.unwrap(moving[:, 0]), TS)
        return np.vstack([np.tile(start, (20, 1)), moving])

    # two different paths (two copies of one path are refused as degenerate)
    demos = [_demo(still_then(0.02)), _demo(still_then(0.025))]
    path = _demo_file(tmp_path / "still.h5", demos)
    cfg = load_config(CONFIG, ["reference.preprocess.mode=off"])
    rep = pipeline.fit_reference(path, cfg, tmp_path / "ref.h5")
    assert len(rep.warnings) == 2 and "start of demonstration 0" in rep.warnings[0]
    assert "never leave it" in rep.warnings[0]
    args = ("--out", tmp_path / "r.h5", "--set", "reference.preprocess.mode=off")
    assert _mbi("fit-reference", path, "-c", CONFIG, *args) == 0
    err = " ".join(capsys.readouterr().err.split())
    assert "warning" in err and "~0 at the start of demonstration 1" in err

    # demos that move from their first sample on draw no warning
    cfg = load_config(CONFIG, ["teacher.n_per_direction=1"])
    moving_demos = record_demos(cfg)
    assert not pipeline.fit_reference(
        _demo_file(tmp_path / "ok.h5", moving_demos), cfg, tmp_path / "ok_ref.h5"
    ).warnings


def test_auto_leaves_noise_free_teacher_demos_as_recorded():
    cfg = load_config(CONFIG, ["teacher.n_per_direction=2"])
    demos = record_demos(cfg)
    auto = fit_reference(demos, cfg)
    off = fit_reference(demos, load_config(CONFIG, ["reference.preprocess.mode=off"]))
    np.testing.assert_array_equal(auto.inputs, off.inputs)
    np.testing.assert_array_equal(auto.outputs, off.outputs)


def test_a_rest_is_kept_as_its_first_samples_and_splits_the_demonstration():
    t = TS * np.arange(60)
    p = np.where(t < 0.6, 0.5 * np.sin(np.pi * t / 0.6) ** 2, 0.0)  # a bump, then rest...
    p = p + np.where(t > 1.2, 0.5 * np.sin(np.pi * (t - 1.2) / 0.6) ** 2, 0.0)  # ...a bump
    truth = np.column_stack([p, np.gradient(p, TS)])
    cfg = load_config(CONFIG)
    demos = [_demo(noisy(truth, (0.01, 0.2), seed=s)) for s in range(2)]
    out, rep = condition_demos(demos, cfg)
    # each split where it rested (the rest may read as several, the residual noise
    # poking out of the band now and then), the moving parts kept whole
    assert sorted(rep.origin) == rep.origin and rep.origin.count(0) >= 2
    assert rep.origin.count(1) >= 2
    assert all(d.rest_dropped > 5 for d in rep.demos)
    for o in (0, 1):
        pieces = [d for d, i in zip(out, rep.origin, strict=True) if i == o]
        times = np.concatenate([d.t for d in pieces])
        for d in pieces:
            np.testing.assert_allclose(np.diff(d.t), TS)  # a piece is contiguous
        assert np.all(np.isin(np.round(t[(t < 0.5) | (t > 1.3)] / TS), np.round(times / TS)))
    # off keeps every sample; rest_keep: null too
    kept, rep = condition_demos(demos, load_config(CONFIG, ["reference.preprocess.rest_keep=null"]))
    assert rep.origin == [0, 1] and sum(len(d.state) for d in kept) == 120
    # pieces of one demonstration are left out together
    out, rep = condition_demos(demos, cfg)
    loo = leave_one_demo_out(out, cfg, groups=rep.origin)
    assert len(loo["per_demo"]) == 2
