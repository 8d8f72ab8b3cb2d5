"""The window statistic's tail model: fitted on fault-free runs, extrapolated to a
false-alarm rate per hour, checked against held-out runs it was not fitted on."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from toolbox.errors import InputError
from toolbox.fdi.augmented.tail import (TailModel, alarm_starts, excursion_peaks, fit_tail,
                                        observed_rate)

DT = 0.01
N = 20


def _window_chi2(runs: int, steps: int, seed: int, heavy: float = 0.0) -> np.ndarray:
    """Sliding-window sums of N squared unit normals (a window chi-square of white
    innovations, windows overlapping by N - 1 steps); ``heavy`` > 0 scales each run's
    noise by a log-normal factor (runs that differ, as flown units do)."""
    rng = np.random.default_rng(seed)
    z = rng.standard_normal((runs, steps + N - 1))
    if heavy:
        z *= np.exp(heavy * rng.standard_normal((runs, 1)))
    c = np.cumsum(np.pad(z ** 2, ((0, 0), (1, 0))), axis=1)
    return c[:, N:] - c[:, :-N]


def test_alarm_starts_merge_short_dips():
    a = np.zeros(100, bool)
    a[10:15] = True
    a[17:20] = True          # back after a 2-step dip: the same alarm
    a[60:61] = True          # 40 steps later: a new one
    np.testing.assert_array_equal(alarm_starts(a, 5), [10, 60])
    np.testing.assert_array_equal(alarm_starts(a, 1), [10, 17, 60])
    assert excursion_peaks(np.where(a, 2.0, 0.0)[None], 1.0, 5).size == 2


def test_level_and_rate_are_inverse():
    for shape in (0.0, 0.2):
        t = TailModel(base_level=100.0, base_rate_per_h=50.0, scale=10.0, shape=shape,
                      episodes=200, flight_hours=4.0)
        for r in (20.0, 1.0, 0.01):
            assert float(t.rate_per_h(t.level_at(r))) == pytest.approx(r, rel=1e-9)
        assert t.level_at(100.0) == 100.0          # above the base rate: the base level
    with pytest.raises(InputError):
        t.level_at(0.0)


def test_threshold_from_the_tail_holds_on_held_out_white_statistics():
    """On a window chi-square of white noise the fitted tail's threshold at a rate far
    below the one of its base level gives that rate on runs it never saw, and matches
    the exact law's level for the windows' exceedances."""
    fit = _window_chi2(300, 3000, seed=1)               # 2.5 h
    held = _window_chi2(1200, 3000, seed=2)             # 10 h
    tail = fit_tail(fit, DT, gap=N, base_episodes=200)
    assert tail.flight_hours == pytest.approx(2.5)
    for rate in (20.0, 5.0):
        level = tail.level_at(rate)
        alarms, hours, per_h = observed_rate(held, level, DT, gap=N)
        expected = rate * hours
        # Poisson: the observed count within 4 standard deviations of the prediction
        assert abs(alarms - expected) < 4.0 * np.sqrt(expected) + 0.2 * expected
    # far into the tail the level stays near the chi-square's at the windows' rate
    level = tail.level_at(0.1)
    exact = stats.chi2.isf(0.1 * DT / 3600.0, N)
    assert 0.85 * exact < level < 1.25 * exact


def test_run_to_run_spread_is_in_the_tail_not_only_the_bulk():
    """Runs whose noise level differs (a heavier tail than chi-square): the tail fitted
    on some runs predicts the rate on others, where a chi-square threshold scaled to the
    bulk alarms far more often."""
    fit = _window_chi2(400, 3000, seed=3, heavy=0.1)
    held = _window_chi2(1200, 3000, seed=4, heavy=0.1)
    tail = fit_tail(fit, DT, gap=N)
    level = tail.level_at(2.0)
    alarms, hours, _ = observed_rate(held, level, DT, gap=N)
    expected = 2.0 * hours
    assert abs(alarms - expected) < 4.0 * np.sqrt(expected) + 0.3 * expected
    naive = stats.chi2.isf(2.0 * DT / 3600.0, N) * np.nanmean(fit) / N
    assert observed_rate(held, naive, DT, gap=N)[0] > 3 * expected


def test_too_few_excursions_refused():
    s = np.zeros((1, 500))
    s[0, 100] = 5.0
    with pytest.raises(InputError):
        fit_tail(s, DT, gap=N, min_episodes=30)


def test_run_tail_counts_alarms_and_fits_the_runs_maxima():
    """The tail of the runs' maxima: its base level is just below the ``base_runs``-th
    largest run maximum, and its base rate counts alarms (a run crossing twice counts
    twice), not runs."""
    from toolbox.fdi.augmented.tail import fit_run_tail

    rng = np.random.default_rng(11)
    runs, n = 60, 3000
    s = rng.uniform(0.0, 1.0, (runs, n))
    peaks = 10.0 + rng.exponential(2.0, runs)
    s[:, 500] = peaks
    s[:, 2000] = peaks - 0.5                  # a second excursion in every run
    t = fit_run_tail(s, DT, gap=N, base_runs=40)
    kth = np.sort(peaks)[::-1][39]
    assert t.base_level == pytest.approx(kth, abs=1e-6)
    hours = runs * n * DT / 3600.0
    above = int((peaks > t.base_level).sum() + (peaks - 0.5 > t.base_level).sum())
    assert t.episodes == above and above > 40
    assert t.base_rate_per_h == pytest.approx(above / hours)
    assert fit_tail(s, DT, gap=N, base_episodes=40, by_run=True) == t
    with pytest.raises(InputError):
        fit_run_tail(s[:10], DT, gap=N, min_runs=30)


def test_run_tail_holds_where_runs_differ():
    """Runs whose noise levels differ (each run's scale a log-normal draw, as flown units
    differ): the tail of the runs' maxima, fitted on some runs, does not predict fewer
    alarms than runs it never saw show, at rates well below its base level's."""
    fit = _window_chi2(600, 3000, seed=7, heavy=0.2)
    held = _window_chi2(1800, 3000, seed=8, heavy=0.2)
    t = fit_tail(fit, DT, gap=N, by_run=True)
    for rate in (3.0, 1.0):
        alarms, hours, _ = observed_rate(held, t.level_at(rate), DT, gap=N)
        assert alarms <= rate * hours + 3.0 * np.sqrt(rate * hours)
