"""A NaN residual sample is not evidence: windows holding one are not tested, the windows
after it are; an infinite sample is overwhelming evidence; no numpy warnings either way."""
import warnings

import numpy as np
import pytest

from toolbox.cli import main
from toolbox.fdi.decision.rules import Decision, glr_statistic
from toolbox.fdi.decision.cusum import cusum_statistic
from toolbox.fdi.decision.detection import window_sums, windowed_statistic


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


def _brute(q, N):
    out = np.full(q.shape, np.nan)
    for k in range(N - 1, q.size):
        w = q[k - N + 1:k + 1]
        out[k] = np.inf if np.isinf(w).any() and not np.isnan(w).any() else w.sum()
    return out


def test_window_sums_skip_windows_holding_a_nan_and_resume_after():
    rng = np.random.default_rng(1)
    q = rng.chisquare(3, 40)
    q[10] = np.nan
    q[25] = np.inf
    got = window_sums(q, 5)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(_brute(q, 5)))
    np.testing.assert_allclose(got[np.isfinite(got)], _brute(q, 5)[np.isfinite(got)], rtol=1e-12)
    assert np.isnan(got[10:15]).all() and np.isfinite(got[15:25]).all()   # tested again after
    assert np.isposinf(got[25:30]).all() and np.isfinite(got[30:]).all()


def test_windowed_statistic_with_missing_samples_like_a_cut_run():
    rng = np.random.default_rng(2)
    r = rng.standard_normal((2, 60, 3))
    r[0, 40:] = np.nan          # cut where it left the data: nothing after is tested
    r[1, 7] = np.nan            # one missing sample
    stat = windowed_statistic(r, np.eye(3), 5)
    assert np.isnan(stat[0, 40:]).all() and np.isfinite(stat[0, 4:40]).all()
    assert np.isnan(stat[1, 7:12]).all() and np.isfinite(stat[1, 12:]).all()
    clean = windowed_statistic(rng.standard_normal((60, 3)), np.eye(3), 5)
    assert np.isfinite(clean[4:]).all()


def test_decision_rules_take_no_evidence_from_nan():
    rng = np.random.default_rng(3)
    z = rng.standard_normal((200, 6))
    z[50:60] = np.nan
    z[150:] += 3.0                                    # a fault after the gap
    for rule in ("chi2", "cusum", "glr"):
        res = Decision(rule, 0.1, 0.1, 5).detect(z)
        t = res.alarm_times_s[0]
        assert not np.any((t >= 5.0) & (t < 6.0)), rule     # nothing from the gap
        assert t.size and t[-1] >= 15.0, rule                # the fault is still found
    g = glr_statistic(z, 5)
    assert np.isnan(g[50:60]).all() and np.isfinite(g[60:]).all()
    # after the gap, windows clear of it: g(61) uses windows of 1 and 2 samples only
    d1, d2 = z[61], z[60] + z[61]
    assert g[61] == pytest.approx(max(d1 @ d1 / 2, d2 @ d2 / 4))


def test_cusum_holds_over_a_nan_sample():
    rng = np.random.default_rng(4)
    r = rng.standard_normal((30, 2)) * 2.0
    r[10] = np.nan
    s = cusum_statistic(r, np.eye(2))
    assert np.isfinite(s).all() and s[10] == s[9]


def test_benchmark_refuses_an_impossible_budget_before_any_setup(capsys, monkeypatch):
    import toolbox.fdi.benchmark.runner as runner

    def boom(*a, **k):
        raise AssertionError("the designs were prepared before the budget was checked")

    monkeypatch.setattr(runner, "resolve_designs", boom)
    monkeypatch.setattr(runner, "run_benchmark", boom)
    assert main(["fdi", "benchmark", "--false-alarms-per-hour", "1e300", "--runs", "2"]) == 2
    err = capsys.readouterr().err
    assert "not a small probability per test" in err and err.count("\n") == 1
