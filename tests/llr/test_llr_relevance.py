"""Algorithm 2 (LLR_Learn) step by step on a hand-computed example.

Five samples on a line, k = 3, gamma = 0.75 (exact in binary), no ridge, so every relevance
and output below is the paper's formulas evaluated by hand:

* new sample:   eps = ||y - f(x)||^2 (0 into an empty memory: there is no model);
* neighbour i:  eps_i <- gamma * eps_i + (1 - gamma) * ||y_i - f(x_i)||^2;
* adjustment:   y_i <- f(x_i) (when on);
* beyond n_max: the least relevant sample is removed.

The samples, in order: (0, 0), (1, 1), (2, 0), (3, 0), (-1, 0). The local fits:

1. (0, 0): empty memory.
2. (1, 1): one neighbour, (0, 0): the fit is its output, f = 0.
3. (2, 0): neighbours (1, 1), (0, 0): the line f(x) = x, exact on both.
4. (3, 0): neighbours (2, 0), (1, 1), (0, 0): the least-squares line has slope 0 and
   f = 1/3 (residuals -1/3, 2/3, -1/3).
5. (-1, 0): neighbours (0, .), (1, .), (2, .): without adjustment the same fit f = 1/3;
   with it, all three now hold 1/3 and fit exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from mbi_cli.llr import LLR

G = 0.75
SAMPLES = [(0.0, 0.0), (1.0, 1.0), (2.0, 0.0), (3.0, 0.0), (-1.0, 0.0)]


def _learn(model: LLR, upto: int) -> list[dict]:
    return [model.learn([x], [y]) for x, y in SAMPLES[:upto]]


def _by_id(model: LLR) -> dict[int, float]:
    return dict(zip(model.ids.tolist(), model.relevance.tolist(), strict=True))


# relevances after step 4, by hand (shared by both adjust settings: residuals are taken
# before the outputs are adjusted)
EPS4 = {
    0: G * 0.0 + (1 - G) * (1 / 3) ** 2,
    1: G * (G * 1.0) + (1 - G) * (2 / 3) ** 2,
    2: G * 4.0 + (1 - G) * (1 / 3) ** 2,
    3: (0 - 1 / 3) ** 2,
}


@pytest.mark.parametrize("adjust", [False, True])
def test_relevance_updates_of_algorithm_2_by_hand(adjust):
    model = LLR(1, 1, k=3, n_max=4, gamma=G, adjust=adjust, ridge=0.0)
    infos = _learn(model, 3)
    # step 1: no model to compare with
    assert infos[0] == {"relevance": 0.0, "evicted_id": None, "n_neighbours": 0}
    # step 2: f = 0 from the single neighbour: new eps = (1 - 0)^2; the neighbour fits itself
    assert infos[1]["relevance"] == 1.0 and infos[1]["n_neighbours"] == 1
    # step 3: f(x) = x: new eps = (0 - 2)^2; both neighbours fit exactly, so each keeps
    # gamma times its old relevance
    assert infos[2]["relevance"] == pytest.approx(4.0, abs=1e-12)
    want3 = {0: G * 0.0, 1: G * 1.0 + (1 - G) * 0.0, 2: 4.0}
    got3 = _by_id(model)
    assert got3.keys() == want3.keys()
    for i, e in want3.items():
        assert got3[i] == pytest.approx(e, abs=1e-12), f"sample {i} after step 3"

    # step 4: f = 1/3 over the three neighbours
    info = model.learn([3.0], [0.0])
    assert info["relevance"] == pytest.approx(1 / 9, abs=1e-12) and info["evicted_id"] is None
    got4 = _by_id(model)
    for i, e in EPS4.items():
        assert got4[i] == pytest.approx(e, abs=1e-12), f"sample {i} after step 4"
    want_y = [1 / 3, 1 / 3, 1 / 3, 0.0] if adjust else [0.0, 1.0, 0.0, 0.0]
    np.testing.assert_allclose(model.outputs[np.argsort(model.ids), 0], want_y, atol=1e-12)

    # step 5: the memory exceeds n_max = 4 and the least relevant sample goes
    info = model.learn([-1.0], [0.0])
    if adjust:  # the neighbours all hold 1/3: an exact, constant fit, zero residuals
        r2 = {0: 0.0, 1: 0.0, 2: 0.0}
    else:  # the same fit as in step 4
        r2 = {0: (1 / 3) ** 2, 1: (2 / 3) ** 2, 2: (1 / 3) ** 2}
    want5 = {i: G * EPS4[i] + (1 - G) * r2[i] for i in r2} | {3: EPS4[3], 4: (0 - 1 / 3) ** 2}
    least = min(want5, key=want5.get)
    assert least == 0  # the oldest, but removed because it is the least relevant
    assert info["evicted_id"] == least and info["relevance"] == pytest.approx(1 / 9)
    got5 = _by_id(model)
    assert sorted(got5) == [1, 2, 3, 4]
    for i in got5:
        assert got5[i] == pytest.approx(want5[i], abs=1e-12), f"sample {i} after step 5"


def test_gamma_one_keeps_each_relevance_at_its_insertion_residual():
    """gamma = 1: the running average never moves; (1 - gamma) weighs the new residual."""
    model = LLR(1, 1, k=3, n_max=10, gamma=1.0, adjust=False, ridge=0.0)
    inserted = [info["relevance"] for info in _learn(model, 5)]
    np.testing.assert_allclose(inserted, [0.0, 1.0, 4.0, 1 / 9, 1 / 9], atol=1e-12)
    np.testing.assert_allclose(model.relevance[np.argsort(model.ids)], inserted, atol=1e-12)
