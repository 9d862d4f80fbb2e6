"""Fig. 1 of the paper: memory management and sample adjustment, on several seeds.

Thresholds were set from seeds 0-199 of the default setup (see the module docstring of
:mod:`mbi_cli.llr.illustration`): RMSE(a)/RMSE(b) <= 0.43, at least 93% of the samples of (a) in
the nonlinear half with a density ratio >= 13, oldest-first keeps <= 69% there (50% on
average), RMSE(c)/RMSE(d) is 0.62 on average and at most 0.71 averaged over any 8 consecutive
seeds. On the seeds used here the worst cases are 0.17, 94%, 16.5, 0.66 and 0.83.
"""

from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pytest

from mbi_cli.errors import InputError
from mbi_cli.llr.illustration import (
    NONLINEAR_REGION,
    Fig1Result,
    fig1_experiment,
    fig1_function,
    plot_fig1,
)

from ..paths import ROOT as REPO

SEEDS = range(8)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def results() -> list[Fig1Result]:
    return [fig1_experiment(seed=s) for s in SEEDS]


def test_true_function_is_affine_left_and_smooth_at_zero():
    x = np.linspace(-1, -1e-9, 50)
    np.testing.assert_array_equal(fig1_function(x), 0.5 * x)
    h = 1e-6
    left = (fig1_function(0.0) - fig1_function(-h)) / h
    right = (fig1_function(h) - fig1_function(0.0)) / h
    assert abs(left - right) < 1e-5  # continuously differentiable where the oscillation starts
    assert fig1_function(np.zeros((3, 2))).shape == (3, 2)
    # strongly nonlinear on the right: far from the secant line through its ends
    xr = np.linspace(0, 1, 201)
    assert np.max(np.abs(fig1_function(xr) - 0.5 * xr)) > 0.3


def test_result_holds_four_panels_of_kept_samples(results):
    r = results[0]
    assert [p.label for p in r.panels] == ["a", "b", "c", "d"]
    assert [(p.noisy, p.replace, p.adjust) for p in r.panels] == [
        (False, "relevance", False),
        (False, "oldest", False),
        (True, "relevance", True),
        (True, "relevance", False),
    ]
    m = r.grid.shape[0]
    assert r.truth.shape == (m,) and r.stream_x.shape == r.stream_y_noisy.shape == (1000,)
    np.testing.assert_array_equal(r.truth, fig1_function(r.grid))
    for p in r.panels:
        assert p.inputs.shape == p.outputs.shape == (r.n_max,)
        assert np.all(np.diff(p.inputs) >= 0)  # sorted for drawing
        assert p.prediction.shape == (m,)
        assert not p.inputs.flags.writeable and not p.prediction.flags.writeable
        want = np.sqrt(np.mean((p.prediction - r.truth) ** 2))
        assert p.rmse == pytest.approx(want, rel=1e-12)
        # every kept input is one of the stream's
        assert np.all(np.isin(p.inputs, r.stream_x))
    # deterministic panels keep exact outputs (no adjustment, no noise)
    for label in "ab":
        p = r.panel(label)
        np.testing.assert_allclose(p.outputs, fig1_function(p.inputs), rtol=0, atol=1e-15)
    assert r.rmse == {p.label: p.rmse for p in r.panels}
    with pytest.raises(KeyError):
        r.panel("e")
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.seed = 1  # type: ignore[misc]


def test_same_seed_same_result_other_seed_other_stream(results):
    again = fig1_experiment(seed=0)
    for p, q in zip(results[0].panels, again.panels, strict=True):
        np.testing.assert_array_equal(p.inputs, q.inputs)
        np.testing.assert_array_equal(p.prediction, q.prediction)
    assert not np.array_equal(results[0].stream_x, results[1].stream_x)


def test_memory_management_beats_oldest_first(results):
    for r in results:
        a, b = r.rmse["a"], r.rmse["b"]
        assert a <= 0.7 * b, (r.seed, a, b)
        # "fits the true function nearly perfectly": tiny next to the function's range (~1)
        assert a < 0.02, (r.seed, a)


def test_kept_samples_are_densest_where_the_function_is_nonlinear(results):
    for r in results:
        a = r.panel("a")
        assert a.nonlinear_fraction >= 0.8, (r.seed, a.nonlinear_fraction)
        assert a.density_ratio >= 4.0, (r.seed, a.density_ratio)
        lo, hi = NONLINEAR_REGION
        assert np.count_nonzero(a.inputs < lo) >= 1  # the linear part is not abandoned
    # without memory management the memory is the latest samples, spread uniformly
    fifo = np.array([r.panel("b").nonlinear_fraction for r in results])
    assert fifo.mean() <= 0.65, fifo
    managed = np.array([r.panel("a").nonlinear_fraction for r in results])
    assert np.all(managed >= fifo + 0.2)


def test_sample_adjustment_reduces_the_error_of_noisy_samples(results):
    ratio = np.array([r.rmse["c"] / r.rmse["d"] for r in results])
    assert ratio.mean() <= 0.8, ratio
    assert np.all(ratio <= 1.1), ratio  # and no seed gets much worse
    # noise keeps the approximation from becoming perfect, adjusted or not
    assert min(r.rmse["c"] for r in results) > max(r.rmse["a"] for r in results)


def test_plot_writes_a_png(results, tmp_path):
    out = plot_fig1(results[0], tmp_path / "fig1.png")
    assert out == tmp_path / "fig1.png"
    data = out.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 20_000


def test_script_draws_and_reports(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("fig1_script", REPO / "scripts" / "fig1.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "f.png"
    assert script.main(["--out", str(out), "--seed", "3"]) == 0
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    text = capsys.readouterr().out
    r = fig1_experiment(seed=3)
    for p in r.panels:
        assert f"({p.label}) " in text and f"{p.rmse:.4f}" in text
        assert f"{p.nonlinear_fraction:.2f}" in text


@pytest.mark.parametrize(
    "kwargs",
    [{"n_stream": 0}, {"n_stream": 2.5}, {"noise_std": -0.1}, {"noise_std": np.nan}, {"n_grid": 1}],
)
def test_bad_arguments_are_rejected(kwargs):
    with pytest.raises(InputError):
        fig1_experiment(**kwargs)
