"""Thresholds from a false-alarm budget per flight hour: the law behind each rule, and a
Monte Carlo check on white residuals with an exact Poisson interval."""
import numpy as np
import pytest
from scipy import stats

from toolbox.errors import InputError
from toolbox.fdi.decision.rules import (Decision, chi2_upcrossing_probability, glr_statistic,
                                  poisson_rate_interval)

HOURS = 20.0
BUDGET = 50.0   # per hour: enough alarms in 20 simulated hours for a tight interval


@pytest.fixture(scope="module")
def white():
    rng = np.random.default_rng(20261216)
    n = int(HOURS * 3600 / 0.1)
    return rng.standard_normal((8, n // 8, 6))


def test_upcrossing_probability_matches_simulation_of_the_law():
    rng = np.random.default_rng(3)
    N, m, p, eta = 5, 1, 2, 25.0
    q = rng.chisquare(p, size=(2_000_000,))
    c = np.convolve(q, np.ones(N))[N - 1:q.size]
    up = np.mean((c[1:] > eta) & (c[:-1] <= eta))
    u = chi2_upcrossing_probability(eta, N, m, p)
    se = np.sqrt(u / c.size)
    assert abs(up - u) < 4 * se
    # disjoint windows: Sf (1 - Sf)
    sf = stats.chi2.sf(eta, N * p)
    assert chi2_upcrossing_probability(eta, N, N, p) == pytest.approx(sf * (1 - sf), rel=1e-12)


def test_thresholds_small_budgets_and_ordering():
    hs = [Decision("chi2", b, 0.1, 5).threshold(6) for b in (1.0, 0.1, 0.01, 1e-4)]
    assert np.all(np.diff(hs) > 0) and np.all(np.isfinite(hs))
    d = Decision("chi2", 1e-4, 0.1, 5)
    eta = d.threshold(6)
    target = 1e-4 * 0.1 / 3600
    assert chi2_upcrossing_probability(eta, 5, 1, 6) == pytest.approx(target, rel=1e-6)
    assert d.threshold_per_test(6) > eta     # the per-test rule over-counts overlap
    for rule in ("cusum", "glr"):
        h = [Decision(rule, b, 0.1, 5).threshold(6) for b in (1.0, 0.01)]
        assert h[1] > h[0] > 0


@pytest.mark.parametrize("budget", [0.0, -1.0, float("nan"), float("inf")])
def test_non_positive_budget_is_an_input_error(budget):
    with pytest.raises(InputError):
        Decision("chi2", budget)


def test_bad_rule_and_test_rate():
    with pytest.raises(InputError, match="unknown decision rule"):
        Decision("sprt", 1.0)
    with pytest.raises(InputError, match="whole number"):
        Decision("chi2", 1.0, dt_s=0.1, tests_per_s=3.0)


@pytest.mark.parametrize("rule", ["chi2", "cusum"])
def test_false_alarm_rate_monte_carlo(white, rule):
    d = Decision(rule, BUDGET, 0.1, 5)
    res = d.detect(white)
    k = int(np.sum(res.n_alarms))
    rate, lo, hi = poisson_rate_interval(k, HOURS, 0.99)
    assert lo <= BUDGET <= hi, (rule, rate, lo, hi)


def test_chi2_test_rate_stride(white):
    d = Decision("chi2", BUDGET, 0.1, 10, tests_per_s=2.0)   # 10-sample window every 5
    res = d.detect(white)
    untested = np.ones(res.alarms.shape[1], dtype=bool)
    untested[9::5] = False                                   # tests at samples 9, 14, ...
    assert not res.alarms[:, untested].any() and res.alarms.any()
    rate, lo, hi = poisson_rate_interval(int(np.sum(res.n_alarms)), HOURS, 0.99)
    assert lo <= BUDGET <= hi


def test_glr_bound_is_conservative(white):
    d = Decision("glr", BUDGET, 0.1, 5)
    res = d.detect(white)
    rate, lo, hi = poisson_rate_interval(int(np.sum(res.n_alarms)), HOURS, 0.99)
    assert hi < BUDGET            # the Bonferroni bound holds the rate below the budget
    assert rate > 0.3 * BUDGET    # ... without being absurdly loose


def test_cusum_restart_matches_page_recursion():
    from toolbox.fdi.decision.rules import _cusum_restart

    rng = np.random.default_rng(5)
    q = rng.chisquare(3, 5000)
    stat, alarms = _cusum_restart(q, 0.4, 0.9, 4.0, block=64)
    S, ref_s, ref_a = 0.0, [], []
    for x in 0.4 * q - 0.9:
        S = max(0.0, S + x)
        ref_a.append(S > 4.0)
        ref_s.append(S)
        if S > 4.0:
            S = 0.0
    assert np.allclose(stat, ref_s) and np.array_equal(alarms, ref_a) and alarms.sum() > 5


def test_glr_statistic_by_hand_and_detection():
    rng = np.random.default_rng(0)
    z = rng.standard_normal((30, 2))
    g = glr_statistic(z, 4)
    k = 20
    best = max(np.sum(np.sum(z[k - w + 1:k + 1], axis=0) ** 2) / (2 * w) for w in range(1, 5))
    assert g[k] == pytest.approx(best)
    # a mean shift of 3 sigma on one channel from sample 200 is found within a few samples
    z = rng.standard_normal((400, 6))
    z[200:, 2] += 3.0
    for rule in ("chi2", "cusum", "glr"):
        res = Decision(rule, 0.1, 0.1, 5).detect(z, arm_time_s=1.0)
        assert 20.0 <= res.first_alarm_s <= 21.5, rule
