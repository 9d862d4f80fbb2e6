"""Which samples ``rest_mask`` keeps: the documented rule (a rest is 5 or more samples in a
row with every velocity within 2 noise std of 0; only its first ``keep`` samples stay),
checked sample by sample at the edges of the rule."""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.imitation.preprocess import rest_mask

NOISE = np.array([0.01, 0.5])  # (angle, velocity): the band is |velocity| <= 1.0
MOVING, STILL = 3.0, 0.2


def _states(runs: list[tuple[str, int]]) -> np.ndarray:
    """States [angle, velocity] made of runs of moving ("m") and still ("s") samples."""
    vel = np.concatenate([np.full(n, MOVING if kind == "m" else STILL) for kind, n in runs])
    return np.column_stack([np.linspace(0.0, 1.0, len(vel)), vel])


def _dropped(mask: np.ndarray) -> list[int]:
    return np.flatnonzero(~mask).tolist()


def test_a_rest_of_exactly_five_samples_is_thinned_to_its_first_three():
    # samples 3-7 rest (5 in a row), 8-9 move
    s = _states([("m", 3), ("s", 5), ("m", 2)])
    assert _dropped(rest_mask(s, NOISE, [1])) == [6, 7]


def test_four_still_samples_in_a_row_are_not_a_rest():
    s = _states([("m", 3), ("s", 4), ("m", 3)])
    assert rest_mask(s, NOISE, [1]).all()


def test_six_still_samples_lose_all_but_the_first_three():
    s = _states([("m", 2), ("s", 6), ("m", 2)])
    assert _dropped(rest_mask(s, NOISE, [1])) == [5, 6, 7]


@pytest.mark.parametrize(
    "keep, dropped",
    [(1, [4, 5, 6, 7, 14, 15, 16, 17, 18]), (3, [6, 7, 16, 17, 18]), (4, [7, 17, 18]),
     (5, [18]), (6, [])],
)  # fmt: skip
def test_each_rest_keeps_exactly_its_first_keep_samples(keep, dropped):
    # rests at 3-7 (5 samples) and 13-18 (6, to the end); 9-11 is still too, but 3 samples
    s = _states([("m", 3), ("s", 5), ("m", 1), ("s", 4), ("s", 6)])
    s[12, 1] = MOVING  # 9-11 (3 still), 12 moving, 13-18 (6 still)
    assert _dropped(rest_mask(s, NOISE, [1], keep=keep)) == dropped


def test_the_band_is_two_noise_std_inclusive_and_every_velocity_must_be_in_it():
    s = _states([("m", 1), ("s", 5), ("m", 1)])
    s[1:6, 1] = 2.0 * NOISE[1]  # on the edge of the band: still
    assert _dropped(rest_mask(s, NOISE, [1])) == [4, 5]
    s[3, 1] = np.nextafter(2.0 * NOISE[1], np.inf)  # just outside: no run of 5 any more
    assert rest_mask(s, NOISE, [1]).all()
    # two velocities: a rest only where both are still; the angle never counts
    two = np.column_stack([s[:, 0], np.full(7, STILL), np.full(7, STILL)])
    two[:, 0] = 100.0
    assert _dropped(rest_mask(two, np.array([0.01, 0.5, 0.5]), [1, 2])) == [3, 4, 5, 6]
    two[3, 2] = MOVING  # 0-2 and 4-6: 3 samples each
    assert rest_mask(two, np.array([0.01, 0.5, 0.5]), [1, 2]).all()
    # no velocity dimension: never resting
    assert rest_mask(two, np.array([0.01, 0.5, 0.5]), []).all()
