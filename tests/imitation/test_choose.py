"""Settings from the data. ``reference.ridge: auto``: chosen from perturbed rollouts of the
demonstrations' reference; ``weights: auto``: 1 / each dimension's spread. Kept in the model
files with their evidence, used from there, shown by ``mbi inspect``."""

from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest

from mbi_cli import pipeline, steps
from mbi_cli.config import load_config
from mbi_cli.core.demo import Demo
from mbi_cli.errors import ConfigError, DataFormatError, InputError
from mbi_cli.imitation.choose import (
    NEEDED_BELOW,
    PLATEAU,
    RIDGE_CANDIDATES,
    choose_ridge,
    choose_weights,
    spread,
)
from mbi_cli.imitation.models import fit_reference, new_inverse, new_reference
from mbi_cli.io.inspect import describe, format_description
from mbi_cli.io.runs import read_run
from mbi_cli.llr import LLR

SHORT = ["run.episodes=1", "episode.duration_s=0.5", "teacher.n_per_direction=1"]


@pytest.fixture(scope="module")
def loop():
    cfg = load_config("edro", ["reference.ridge=auto"])
    return cfg, steps.record(cfg).demos


def test_the_loop_gets_a_ridge_its_unregularised_field_lacks(loop):
    """The known effect: the tilted loop's reference at ridge 1e-12 leaves the path from a
    perturbed start (it fails the loop's closed-loop criterion on most seeds); a ridge of
    1e-3 .. 0.1 stays on it. auto picks inside that range and says why."""
    cfg, demos = loop
    choice = choose_ridge(demos, cfg)
    score = dict(zip(choice.candidates, choice.score, strict=True))
    assert choice.candidates == RIDGE_CANDIDATES
    assert score[1e-12] < NEEDED_BELOW and max(choice.score) > 0.95
    assert 1e-3 <= choice.value <= 0.1
    # the smallest candidate on the plateau of the best: nothing smaller is on it
    smaller = [s for r, s in score.items() if r < choice.value]
    assert score[choice.value] >= max(choice.score) - PLATEAU
    assert all(s < max(choice.score) - PLATEAU for s in smaller)
    assert choose_ridge(demos, cfg).value == choice.value  # a function of the demonstrations
    model = fit_reference(demos, cfg, condition=False)
    assert model.ridge == choice.value
    assert model.chosen["ridge"]["value"] == choice.value
    assert model.chosen["ridge"]["score"] == pytest.approx(choice.score, abs=1e-6)


def test_the_pendulum_swing_ups_keep_a_small_ridge():
    """The pendulum's reference fails in closed loop at ridge 0.03 and more (measured: 16 of 30
    episodes at 0.03, none at 0.1); its unregularised rollouts stay on the demonstrated
    paths, so auto keeps the smallest ridge."""
    cfg = load_config("pendulum", ["reference.ridge=auto"])
    demos = steps.record(cfg).demos
    choice = choose_ridge(demos, cfg)
    assert choice.score[0] >= NEEDED_BELOW  # its unregularised field stays on the paths
    assert choice.value == RIDGE_CANDIDATES[0]
    assert choice.candidates == (RIDGE_CANDIDATES[0],)  # kept: no other is tried


def test_an_explicit_ridge_is_used_as_it_is_and_auto_needs_a_value():
    cfg = load_config("pendulum", ["reference.ridge=0.05"])
    assert new_reference(cfg, ridge=0.3).ridge == 0.05  # the config's number wins
    auto = load_config("pendulum", ["reference.ridge=auto"])
    assert new_reference(auto, ridge=0.3).ridge == 0.3
    with pytest.raises(InputError, match="reference.ridge is auto"):
        new_reference(auto)
    with pytest.raises(ConfigError, match=r"reference\.ridge.*or auto"):
        load_config("pendulum", ["reference.ridge=often"])


def test_the_choice_travels_with_the_file_and_inspect_shows_it(tmp_path):
    cfg = load_config("pendulum", [*SHORT, "reference.ridge=auto"])
    demos, ref = tmp_path / "demos.h5", tmp_path / "ref.h5"
    pipeline.record(cfg, demos)
    rep = pipeline.fit_reference(demos, cfg, ref)
    value = rep.chosen["ridge"]["value"]
    assert value in RIDGE_CANDIDATES
    saved = LLR.load(ref)
    assert saved.ridge == value and saved.chosen == rep.chosen

    # imitate with auto runs the file's ridge and says nothing about it
    out = pipeline.imitate_files(cfg, ref, tmp_path / "inv.h5", tmp_path / "run.h5")
    assert [w for w in out.warnings if "was written with" in w] == []
    changed: list[str] = []
    used = pipeline.load_reference(ref, cfg, changed)
    assert used.ridge == value and used.chosen == rep.chosen and changed == []
    # an explicit number differs from the file's choice: used, reported, the choice dropped
    other = 0.2 if value != 0.2 else 0.25
    explicit = load_config("pendulum", [*SHORT, f"reference.ridge={other}"])
    used = pipeline.load_reference(ref, explicit, changed)
    assert used.ridge == other and "ridge" not in used.chosen
    assert len(changed) == 1 and f"the file was written with {value:g}" in changed[0]

    info = describe(ref)
    assert info["ridge"] == value and info["chosen"]["ridge"]["value"] == value
    text = format_description(info, show_config=False)
    assert f"reference.ridge: auto -> {value:g}" in text
    assert "perturbed rollouts" in text
    assert sum("<- chosen" in line for line in text.splitlines()) == 1


def test_a_damaged_choice_in_a_file_is_refused_by_name(tmp_path, loop):
    cfg, demos = loop
    path = tmp_path / "ref.h5"
    fit_reference(demos, cfg, condition=False).save(path, kind="reference")
    with h5py.File(path, "r+") as f:
        f["memory"].attrs["chosen"] = "[1, 2"
    with pytest.raises(DataFormatError, match=r"attribute 'chosen'.*not valid JSON"):
        LLR.load(path)
    with h5py.File(path, "r+") as f:
        f["memory"].attrs["chosen"] = '{"ridge": 0.1}'
    with pytest.raises(DataFormatError, match="setting names -> objects"):
        LLR.load(path)
    # inspect still shows what is there
    assert describe(path)["chosen"] == {"ridge": 0.1}


def test_the_chosen_ridge_is_one_of_the_candidates_on_any_demonstrations(loop):
    """Shapes nobody tuned on: a single loop cut to its first 80 transitions and the circle."""
    cfg, demos = loop
    d = demos[0]
    short = [Demo(t=d.t[:81], state=d.state[:81], direction=d.direction, source=d.source)]
    assert choose_ridge(short, cfg).value in RIDGE_CANDIDATES
    circle = load_config("edro", ["reference.ridge=auto", "teacher.path.kind=circle"])
    choice = choose_ridge(steps.record(circle).demos, circle)
    assert 1e-3 <= choice.value <= 0.1


# -- weights: auto --------------------------------------------------------------------------


def test_a_spread_is_the_percentile_range_and_an_angles_arc():
    x = np.linspace(0.0, 10.0, 1001)
    assert spread(x) == pytest.approx(9.8)  # 1st to 99th percentile of a uniform 0..10
    # angles around +-pi: the arc they cover, not the range of their values
    a = np.concatenate([np.linspace(2.9, np.pi, 50), np.linspace(-np.pi, -2.9, 50)])
    assert spread(a, periodic=True) == pytest.approx(2 * (np.pi - 2.9), rel=1e-6)
    assert spread(np.linspace(-np.pi, np.pi, 361)[:-1], periodic=True) == pytest.approx(
        2 * np.pi - 2 * np.pi / 360
    )


def test_weights_are_one_over_each_states_spread_the_largest_one():
    """Known answer: a position spread over 2 m, a velocity over 8 m/s, a constant."""
    cfg = load_config("pendulum", ["reference.weights=auto"])
    t = np.arange(201) * 0.03
    x = np.linspace(-1.0, 1.0, 201) / 0.98  # 1-99 percentile range exactly 2
    v = np.linspace(-4.0, 4.0, 201) / 0.98  # 8
    demo = Demo(t=t, state=np.stack([x, v], axis=1), direction="", source="test")
    cfg2 = dataclasses.replace(cfg, system=dataclasses.replace(cfg.system, periodic=(False, False)))
    w = choose_weights([demo], cfg2)
    assert w.spread == pytest.approx([2.0, 8.0])
    assert w.value == pytest.approx((1.0, 0.25))
    still = Demo(t=t, state=np.stack([x, np.zeros_like(x)], axis=1), direction="", source="t")
    assert choose_weights([still], cfg2).value == pytest.approx((1.0, 1.0))  # adds nothing


def test_auto_weights_travel_with_the_models_and_the_run_keeps_numbers(tmp_path):
    cfg = load_config("pendulum", [*SHORT, "reference.weights=auto", "inverse.weights=auto"])
    demos, ref, inv, run = (tmp_path / f"{n}.h5" for n in ("demos", "ref", "inv", "run"))
    pipeline.record(cfg, demos)
    rep = pipeline.fit_reference(demos, cfg, ref)
    wr = rep.chosen["weights"]["value"]
    assert max(wr) == 1.0 and wr[1] < 0.3  # the velocity spreads ~10x the angle
    assert LLR.load(ref).weights.tolist() == pytest.approx(wr)
    with pytest.raises(InputError, match="inverse.weights is auto"):
        new_inverse(cfg)
    out = pipeline.imitate_files(cfg, ref, inv, run)
    saved = LLR.load(inv)
    assert saved.chosen["weights"]["names"] == ["alpha", "alpha_dot", "d_alpha", "d_alpha_dot"]
    assert saved.weights.tolist() == pytest.approx(saved.chosen["weights"]["value"])
    stored = read_run(run).stored_config(())  # numbers, as used, not "auto"
    assert stored.reference.weights == pytest.approx(tuple(wr))
    assert stored.inverse.weights == pytest.approx(tuple(saved.weights))
    assert out.run.meta.get("warnings", []) == [] or all(
        "was written with" not in w for w in out.run.meta["warnings"]
    )
    # reused with auto: the file's weights, silently; with a number: that, and said
    changed: list[str] = []
    assert pipeline.load_inverse(inv, cfg, changed).weights.tolist() == pytest.approx(
        saved.weights.tolist()
    )
    assert changed == []
    ones = load_config("pendulum", [*SHORT, "inverse.weights=[1,1,1,1]"])
    used = pipeline.load_inverse(inv, ones, changed)
    assert used.weights.tolist() == [1, 1, 1, 1] and "weights" not in used.chosen
    assert len(changed) == 1 and "inverse.weights: the file was written with" in changed[0]
    with pytest.raises(ConfigError, match=r"reference\.weights.*or auto"):
        load_config("pendulum", ["reference.weights=wide"])
