"""Arm metrics that cannot hide a skipped part: coverage of the demonstrated path by the
imitated one, the p95 distance both ways, and the arm's success criterion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mbi_cli.plants.edro.metrics import (
    COVERAGE_TOL_M,
    SUCCESS_COVERAGE,
    SUCCESS_TEXT,
    arm_success,
    path_coverage,
    polyline_distance,
    resample_path,
)
from mbi_cli.plants.edro.spec import FIGURE_EIGHT
from mbi_cli.plants.edro.teacher import WaypointPath


def _circle(radius: float, n: int = 400, turns: float = 1.0, z: float = 0.3) -> np.ndarray:
    """A horizontal circle around (0.3, 0, z), ``n`` points per turn, closed, shape (m, 3)."""
    s = np.linspace(0.0, 2 * math.pi * turns, int(n * turns) + 1)
    return np.stack([0.3 + radius * np.cos(s), radius * np.sin(s), np.full_like(s, z)], axis=1)


def test_resampling_spaces_points_evenly_along_the_length():
    path = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.05, 0.0]])
    pts = resample_path(path, 0.001)
    assert len(pts) == 151  # 150 mm, both ends
    np.testing.assert_allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), 0.001, atol=1e-12)
    np.testing.assert_allclose(pts[[0, 100, -1]], path)
    assert len(resample_path(path[:1])) == 1 and len(resample_path(path[[0, 0]])) == 1


def test_a_complete_imitation_covers_the_whole_path():
    demo = _circle(0.10, turns=2)
    cov, p95 = path_coverage([demo], [_circle(0.10, n=67, turns=3)])
    assert cov == 1.0 and p95 < 1e-3  # a coarser polygon through the same circle


def test_p95_both_ways_on_concentric_circles():
    demo, imitation = _circle(0.10), _circle(0.105, n=2000)
    cov, p95 = path_coverage([demo], [imitation])
    assert cov == 1.0 and p95 == pytest.approx(0.005, abs=1e-5)  # 5 mm everywhere
    back = polyline_distance(imitation, [demo])
    assert np.percentile(back, 95) == pytest.approx(0.005, abs=1e-5)
    cov, p95 = path_coverage([demo], [_circle(0.12, n=2000)])
    assert cov == 0.0 and p95 == pytest.approx(0.02, abs=1e-5)  # 2 cm off: nothing covered


def test_a_spur_shows_one_way_only():
    """An imitation that runs the demonstrated circle and also a spur off it: the
    demonstration is covered (demo -> imitation p95 ~ 0), imitation -> demonstration is not."""
    demo = _circle(0.10)
    spur = np.linspace([0.40, 0.0, 0.3], [0.50, 0.0, 0.3], 50)  # 10 cm outwards from the circle
    imitation = np.vstack([_circle(0.10), spur, spur[::-1], _circle(0.10)])
    cov, p95 = path_coverage([demo], [imitation])
    assert cov == 1.0 and p95 < 1e-6
    back = polyline_distance(imitation, [demo])
    assert np.percentile(back, 95) > 0.05


def test_half_a_circle_covers_about_half():
    demo = _circle(0.10)
    cov, _ = path_coverage([demo], [_circle(0.10, turns=0.5)])
    # half of the 0.628 m circle, plus 1 cm around each end of the arc
    assert cov == pytest.approx(0.5 + 2 * COVERAGE_TOL_M / (2 * math.pi * 0.10), abs=0.005)


def test_a_figure_eight_imitated_as_one_lobe_is_caught():
    """The issue's failure: one lobe, repeated, lies on the demonstration (distance ~0) yet
    skips half of it; coverage is low, and the success criterion fails."""
    path = WaypointPath(FIGURE_EIGHT)
    s = np.linspace(0.0, 2 * math.pi, 2001)
    demo = path.point(np.concatenate([s, s[1:] + 2 * math.pi]))  # two loops
    ws = path.waypoint_s()
    lobe_s = np.linspace(ws[12] - 2 * math.pi, ws[4], 600)  # the right lobe: crossing to crossing
    lobe = path.point(np.concatenate([lobe_s, lobe_s[1:], lobe_s[1:]]))
    on_path = polyline_distance(lobe, [demo])
    assert on_path.max() < 1e-4  # every imitated point lies on the demonstrated path
    cov, p95 = path_coverage([demo], [lobe])
    assert 0.4 < cov < 0.6 and p95 > 0.1  # the other lobe, up to 24 cm away, is missed
    whole = path.point(np.linspace(0.0, 6 * math.pi, 201))  # a full imitation, 67 per loop
    cov_whole, p95_whole = path_coverage([demo], [whole])
    assert cov_whole >= 0.999 and p95_whole < 2e-3
    good = {"ee_coverage": cov_whole, "ee_path_p95_m": 0.004, "ee_path_mean_m": 0.002,
            "period_ratio": 1.0}  # fmt: skip
    assert arm_success(good)
    lobe_row = dict(good, ee_coverage=cov, period_ratio=0.46)  # the numbers
    assert not arm_success(lobe_row)
    assert not arm_success(dict(lobe_row, period_ratio=1.0))  # coverage alone fails it


@pytest.mark.parametrize(
    ("change", "ok"),
    [
        ({}, True),
        ({"ee_coverage": SUCCESS_COVERAGE - 1e-9}, False),
        ({"ee_path_p95_m": 0.0201}, False),
        ({"ee_path_mean_m": 0.0101}, False),
        ({"period_ratio": 0.79}, False),
        ({"period_ratio": 1.21}, False),
        ({"period_ratio": 0.8}, True),
        ({"period_ratio": None}, False),
        ({"ee_coverage": None}, False),
    ],
)
def test_the_success_criterion(change, ok):
    row = {"ee_coverage": SUCCESS_COVERAGE, "ee_path_p95_m": 0.02, "ee_path_mean_m": 0.01,
           "period_ratio": 1.2}  # fmt: skip
    assert arm_success({**row, **change}) is ok
    assert "coverage >= 0.95 within 10 mm" in SUCCESS_TEXT


def test_empty_sides_give_none():
    assert path_coverage([], [_circle(0.1)]) == (None, None)
    assert path_coverage([_circle(0.1)], []) == (None, None)
    cov, _ = path_coverage([_circle(0.1)], [np.array([[0.4, 0.0, 0.3]])])  # one point
    assert 0 < cov < 0.05
