"""The sweep's 95 % intervals: Wilson's for success rates (a proportion), Student's t for
continuous metrics. Before: Student's t on the rates gave an upper bound of 1.0126."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from mbi_cli.config import load_config
from mbi_cli.sweep import _tables, _wilson, parse_grid


def test_wilson_interval_known_answers():
    # 9 of 10: p = 0.9, the textbook Wilson score interval [0.5958, 0.9821]
    p, lo, hi, runs = _wilson([9], [10])
    assert (p, runs) == (0.9, 1)
    assert lo == pytest.approx(0.59585, abs=1e-4)
    assert hi == pytest.approx(0.98212, abs=1e-4)
    # all successes: the upper end is 1 exactly, the lower one (n / (n + z^2)) below it
    p, lo, hi, _ = _wilson([10, 10], [10, 10])
    z2 = stats.norm.ppf(0.975) ** 2
    assert (p, hi) == (1.0, 1.0)
    assert lo == pytest.approx(20 / (20 + z2), rel=1e-12)
    # runs without a verdict (-1) are left out; none left: NaN
    p, lo, hi, runs = _wilson([-1, 3], [10, 4])  # 3 of 4: [0.3006, 0.9544]
    assert (p, runs) == (0.75, 1)
    assert (lo, hi) == (pytest.approx(0.30064, abs=1e-4), pytest.approx(0.95441, abs=1e-4))
    assert all(math.isnan(x) for x in _wilson([-1], [10])[:3])


def _records(rates_by_seed, episodes=10):
    runs, records = [], []
    for seed, rate in enumerate(rates_by_seed):
        run = {"name": f"k=10-seed{seed}", "params": {"inverse.k": 10}, "seed": seed}
        summary = {"success_rate": rate, "n_success": round(rate * episodes),
                   "n_judged": episodes, "episodes": episodes,
                   "median_time_to_success_s": 1.0 + 0.1 * seed,
                   "tracking_rmse": {"alpha": 0.01 * (seed + 1), "alpha_dot": 0.1}}  # fmt: skip
        runs.append(run)
        records.append((run, {"status": "ok", "evaluation": {"summary": summary}, "wall_s": 1}))
    return records, runs


def test_sweep_summary_rates_stay_within_0_and_1():
    rates = [1.0, 1.0, 0.9, 1.0, 1.0]  # t on these: 0.98 +- 0.056 -> 1.036
    records, runs = _records(rates)
    res = _tables(records, runs, parse_grid(["inverse.k=10"]), load_config("pendulum"))
    s = res.summary
    v = np.array(rates)
    t_high = v.mean() + stats.t.ppf(0.975, 4) * v.std(ddof=1) / math.sqrt(5)
    assert t_high > 1.0  # what the old table printed
    p, lo, hi, n = _wilson([10, 10, 9, 10, 10], [10] * 5)
    assert s["success_rate.mean"][0] == pytest.approx(0.98)
    assert (s["success_rate.ci_low"][0], s["success_rate.ci_high"][0]) == (lo, hi)
    assert 0.0 <= lo < 0.98 < hi <= 1.0, (lo, hi)
    assert s["success_rate.n"][0] == n == 5
    # continuous metrics keep Student's t over seeds
    t = np.array([1.0, 1.1, 1.2, 1.3, 1.4])
    half = stats.t.ppf(0.975, 4) * t.std(ddof=1) / math.sqrt(5)
    assert s["median_time_to_success_s.ci_high"][0] == pytest.approx(t.mean() + half)
